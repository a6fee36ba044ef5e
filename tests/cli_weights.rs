//! Automatic skin weights: bounded biharmonic weights against libigl 2.6.3's `bbw` (the
//! bent arm of `examples/23_bbw.rs`, reference written by `tools/bbw-reference/`), and
//! `sinew weights` with bbw, bone heat and inverse distance, its output and its errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinew::geometry::glam::DVec3;
use sinew::geometry::{generate, io};
use sinew::solver::rig::{
    BbwDomain, BbwHandle, BbwOptions, BoneHeatOptions, BoneSegment, bbw_boundary_conditions,
    bone_heat_weights, bounded_biharmonic_weights,
};
use sinew_testsupport::testdata;

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-cli-weights-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The bent arm's handles: its bones, then the joints of no bone as point handles
/// (the order of the reference's columns).
fn arm_handles(tgf: &io::tgf::Tgf) -> Vec<BbwHandle> {
    let mut handles: Vec<BbwHandle> = tgf
        .bones
        .iter()
        .map(|&[a, b]| {
            BbwHandle::Bone(BoneSegment {
                head: tgf.joints[a],
                tail: tgf.joints[b],
            })
        })
        .collect();
    for (j, &p) in tgf.joints.iter().enumerate() {
        if !tgf.bones.iter().any(|b| b.contains(&j)) {
            handles.push(BbwHandle::Point(p));
        }
    }
    handles
}

/// libigl's boundary conditions: `(vertex, values)` per line.
fn read_bc(path: &Path) -> Vec<(usize, Vec<f64>)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let mut words = l.split_whitespace();
            let v = words.next().unwrap().parse().unwrap();
            (v, words.map(|w| w.parse().unwrap()).collect())
        })
        .collect()
}

/// Every weight within 1e-4 of libigl's active set run to convergence; bounds to 1e-12;
/// the boundary conditions are libigl's, exactly, and hold exactly.
#[test]
fn bounded_biharmonic_weights_match_libigl_on_the_bent_arm() {
    let mesh = io::read_tet_mesh(&data("bbw_arm.mesh")).unwrap();
    let tgf = io::tgf::read(&data("bbw_arm.tgf")).unwrap();
    let expected = io::dmat::read(&data("bbw_arm_expected.dmat")).unwrap();
    let libigl_bc = read_bc(&data("bbw_arm_bc.txt"));
    let handles = arm_handles(&tgf);
    let m = handles.len();
    assert_eq!((expected.rows(), expected.cols()), (mesh.vertex_count(), m));

    let diagonal = mesh.bounds().unwrap().diagonal();
    let bc = bbw_boundary_conditions(mesh.positions(), &handles, 1e-6 * diagonal).unwrap();
    assert_eq!(bc.vertices.len(), libigl_bc.len());
    for (r, (v, values)) in libigl_bc.iter().enumerate() {
        assert_eq!(bc.vertices[r], *v);
        assert_eq!(
            &bc.values[r * m..(r + 1) * m],
            values.as_slice(),
            "vertex {v}"
        );
    }

    let (w, report) = bounded_biharmonic_weights(
        BbwDomain::Tetrahedra(&mesh),
        &handles,
        &BbwOptions::default(),
    )
    .unwrap();
    let mut worst = (0.0f64, 0, 0);
    for v in 0..mesh.vertex_count() {
        for h in 0..m {
            let (got, want) = (w.data[v * m + h], expected.data()[v * m + h]);
            assert!(
                (-1e-12..=1.0 + 1e-12).contains(&got),
                "vertex {v} handle {h}: {got}"
            );
            if (got - want).abs() > worst.0 {
                worst = ((got - want).abs(), v, h);
            }
        }
    }
    eprintln!("largest difference from libigl {worst:?}; {report:?}");
    assert!(worst.0 <= 1e-4, "largest difference {worst:?}, {report:?}");
    for (r, &v) in bc.vertices.iter().enumerate() {
        assert_eq!(&w.data[v * m..(v + 1) * m], &bc.values[r * m..(r + 1) * m]);
    }
}

fn run_weights(mesh: &Path, tgf: &Path, method: &str, extra: &[&str], out: &Path) -> Output {
    sinew()
        .arg("weights")
        .arg(mesh)
        .arg("--skeleton")
        .arg(tgf)
        .args(["--method", method])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `sinew weights --method bbw` on the bent arm's tet mesh writes libigl's weights: its
/// bones' columns, then the point handle's (the TGF joint of no bone).
#[test]
fn cli_bbw_on_a_tet_mesh_matches_libigl() {
    let dir = scratch("bbw");
    let out_path = dir.join("w.dmat");
    let out = run_weights(
        &data("bbw_arm.mesh"),
        &data("bbw_arm.tgf"),
        "bbw",
        &[],
        &out_path,
    );
    assert_ok(&out);
    let expected = io::dmat::read(&data("bbw_arm_expected.dmat")).unwrap();
    let got = io::dmat::read(&out_path).unwrap();
    let m = expected.cols();
    assert_eq!((got.rows(), got.cols()), (expected.rows(), m));
    for v in 0..got.rows() {
        for h in 0..m {
            let (g, e) = (got.data()[v * m + h], expected.data()[v * m + h]);
            assert!((g - e).abs() <= 1e-4, "vertex {v} handle {h}: {g} vs {e}");
        }
    }
    // --partition-unity (a constraint) or --normalize, with --influences: rows sum to 1,
    // at most K weights each.
    for flag in ["--partition-unity", "--normalize"] {
        let out = run_weights(
            &data("bbw_arm.mesh"),
            &data("bbw_arm.tgf"),
            "bbw",
            &[flag, "--influences", "2"],
            &out_path,
        );
        assert_ok(&out);
        let got = io::dmat::read(&out_path).unwrap();
        for row in got.data().chunks(m) {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{flag}");
            assert!(row.iter().filter(|&&w| w != 0.0).count() <= 2);
            assert!(row.iter().all(|&w| (0.0..=1.0).contains(&w)));
        }
    }
    // Without --influences, the constrained rows sum to 1 as solved.
    let out = run_weights(
        &data("bbw_arm.mesh"),
        &data("bbw_arm.tgf"),
        "bbw",
        &["--partition-unity"],
        &out_path,
    );
    assert_ok(&out);
    let got = io::dmat::read(&out_path).unwrap();
    for row in got.data().chunks(m) {
        assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(row.iter().all(|&w| (0.0..=1.0).contains(&w)));
    }
}

/// On the shared arm (a surface, the skeleton inside it): bone heat writes the library's
/// weights; bbw says which bone has no vertex on it, unless the tolerance reaches the
/// surface; and the other bad inputs give messages that name the problem.
#[test]
fn cli_on_the_shared_arm_and_bad_input() {
    let dir = scratch("arm");
    let out_path = dir.join("w.dmat");
    if let (Some(mesh), Some(tgf)) = (
        testdata::file("assets/skin/arm.obj"),
        testdata::file("assets/skin/arm.tgf"),
    ) {
        let out = run_weights(&mesh, &tgf, "bone-heat", &["--influences", "4"], &out_path);
        assert_ok(&out);
        let got = io::dmat::read(&out_path).unwrap();
        let tri = io::read_tri_mesh(&mesh).unwrap();
        let skeleton = io::tgf::read(&tgf).unwrap();
        let bones: Vec<BoneSegment> = skeleton
            .bones
            .iter()
            .map(|&[a, b]| BoneSegment {
                head: skeleton.joints[a],
                tail: skeleton.joints[b],
            })
            .collect();
        let (heat, _) = bone_heat_weights(&tri, &bones, &BoneHeatOptions::default()).unwrap();
        let m = bones.len();
        assert_eq!((got.rows(), got.cols()), (tri.vertex_count(), m));
        for v in 0..tri.vertex_count() {
            let (ids, ws) = heat.vertex(v).unwrap();
            let mut row = vec![0.0; m];
            for (&b, &w) in ids.iter().zip(ws) {
                row[b as usize] = w;
            }
            // DMAT keeps 17 significant digits.
            for (g, w) in got.data()[v * m..(v + 1) * m].iter().zip(&row) {
                assert!((g - w).abs() < 1e-15);
            }
        }

        let out = run_weights(&mesh, &tgf, "bbw", &[], &out_path);
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("bone 1 (joint 1 to joint 2) has no mesh vertex"),
            "{stderr}"
        );

        // With a tolerance that reaches the surface (the bones are 0.004-0.065 inside
        // it), bbw binds the nearby vertices to each bone and solves on the surface:
        // bounded, and 1 on the vertices near one bone only.
        let out = run_weights(&mesh, &tgf, "bbw", &["--tolerance", "0.08"], &out_path);
        assert_ok(&out);
        let got = io::dmat::read(&out_path).unwrap();
        assert_eq!((got.rows(), got.cols()), (tri.vertex_count(), m));
        assert!(got.data().iter().all(|&w| (0.0..=1.0).contains(&w)));
        let mut bound = 0;
        for (v, &p) in tri.positions().iter().enumerate() {
            let near: Vec<usize> = (0..m).filter(|&b| bones[b].distance(p) <= 0.08).collect();
            if let [b] = near[..] {
                assert_eq!(got.data()[v * m + b], 1.0, "vertex {v}");
                bound += 1;
            }
        }
        assert!(bound > 0);
    }

    // A skeleton outside the mesh: the bone is named.
    let tet = dir.join("box.mesh");
    let boxed = generate::tet_box(DVec3::ONE, [4, 4, 4]).unwrap();
    let mut text = format!(
        "MeshVersionFormatted 1\nDimension 3\nVertices\n{}\n",
        boxed.vertex_count()
    );
    for p in boxed.positions() {
        text.push_str(&format!("{} {} {} 0\n", p.x, p.y, p.z));
    }
    text.push_str(&format!("Tetrahedra\n{}\n", boxed.tet_count()));
    for t in boxed.tets() {
        text.push_str(&format!(
            "{} {} {} {} 0\n",
            t[0] + 1,
            t[1] + 1,
            t[2] + 1,
            t[3] + 1
        ));
    }
    text.push_str("End\n");
    std::fs::write(&tet, text).unwrap();
    let skeleton = dir.join("out.tgf");
    std::fs::write(
        &skeleton,
        "1 0.5 0.5 0.5\n2 0.5 0.5 1\n3 3 0.5 0.5\n4 4 0.5 0.5\n#\n1 2\n3 4\n#\n",
    )
    .unwrap();
    let out = run_weights(&tet, &skeleton, "bbw", &[], &out_path);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("bone 2 (joint 3 to joint 4) has no mesh vertex"),
        "{stderr}"
    );

    // Bone heat on a tet mesh, a skeleton without bones, zero influences.
    let inside = dir.join("in.tgf");
    std::fs::write(&inside, "1 0.5 0.5 0.5\n2 0.5 0.5 1\n#\n1 2\n#\n").unwrap();
    let out = run_weights(&tet, &inside, "bone-heat", &[], &out_path);
    assert!(String::from_utf8_lossy(&out.stderr).contains("bone-heat needs a triangle mesh"));
    let bare = dir.join("bare.tgf");
    std::fs::write(&bare, "1 0 0 0\n#\n#\n").unwrap();
    let out = run_weights(&tet, &bare, "distance", &[], &out_path);
    assert!(String::from_utf8_lossy(&out.stderr).contains("has no bones"));
    let out = run_weights(&tet, &inside, "distance", &["--influences", "0"], &out_path);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--influences must be at least 1"));

    // Inverse distance and bbw on the box with a bone inside: one column, all ones.
    for method in ["distance", "bbw"] {
        let out = run_weights(&tet, &inside, method, &[], &out_path);
        assert_ok(&out);
        let got = io::dmat::read(&out_path).unwrap();
        assert_eq!((got.rows(), got.cols()), (boxed.vertex_count(), 1));
        assert!(
            got.data().iter().all(|&w| (w - 1.0).abs() < 1e-9),
            "{method}"
        );
    }
}
