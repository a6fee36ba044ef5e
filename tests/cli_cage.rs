//! `sinew cage`, run as a user would: the bunny (and the knight) in an offset box cage
//! moved by an affine map (exact to round-off with mean value coordinates, within the
//! grid bound with harmonic ones), the output's vertex order, and the errors for
//! mismatched, open and too-small cages.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinew::geometry::glam::{DMat3, DVec3};
use sinew::geometry::{TriMesh, generate, io};
use sinew_testsupport::testdata;

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-cli-cage-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A closed box from `lo` to `hi`, two outward triangles per face.
fn box_cage(lo: DVec3, hi: DVec3) -> TriMesh {
    generate::box_surface(lo, hi).unwrap()
}

fn run_cage(mesh: &Path, cage: &Path, deformed: &Path, extra: &[&str], out: &Path) -> Output {
    sinew()
        .arg("cage")
        .arg(mesh)
        .arg("--cage")
        .arg(cage)
        .arg("--deformed")
        .arg(deformed)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// Writes the mesh's offset bounding-box cage and its image under `x -> a x + t`, runs
/// both kinds of coordinates, and checks the output against the affine map.
fn affine_cage_map_moves_the_mesh(name: &str, mesh_path: &Path) {
    let dir = scratch(name);
    let mesh = io::read_tri_mesh(mesh_path).unwrap();
    let bounds = mesh.bounds().unwrap();
    let size = bounds.max - bounds.min;
    let diagonal = size.length();
    // Offset: more room below and on one side than above.
    let lo = bounds.min - DVec3::new(0.12, 0.05, 0.2) * diagonal;
    let hi = bounds.max + DVec3::new(0.06, 0.15, 0.08) * diagonal;
    let cage = box_cage(lo, hi);
    let a = DMat3::from_cols(
        DVec3::new(1.4, 0.0, 0.1),
        DVec3::new(0.2, 0.8, 0.0),
        DVec3::new(0.0, -0.1, 1.1),
    );
    let t = DVec3::new(0.3, -0.2, 0.5) * diagonal;
    let mut moved = cage.clone();
    moved.map_positions(|p| a * p + t).unwrap();
    let (cage_path, moved_path) = (dir.join("cage.obj"), dir.join("moved.obj"));
    io::obj::write_file(&cage_path, &cage).unwrap();
    io::obj::write_file(&moved_path, &moved).unwrap();
    let expected: Vec<DVec3> = mesh.positions().iter().map(|&p| a * p + t).collect();
    // Frobenius norm: a bound on how far `a` stretches the linear-precision error.
    let norm: f64 = [a.x_axis, a.y_axis, a.z_axis]
        .iter()
        .map(|c| c.length_squared())
        .sum::<f64>()
        .sqrt();
    let resolution = 24;
    let longest = (hi - lo).max_element();
    for (coordinates, tolerance) in [
        ("mvc", 1e-9 * diagonal),
        // Linear precision within the largest boundary offset, below 2h.
        ("harmonic", norm * 2.0 * longest / resolution as f64),
    ] {
        let out_path = dir.join(format!("{coordinates}.obj"));
        let output = run_cage(
            mesh_path,
            &cage_path,
            &moved_path,
            &[
                "--coordinates",
                coordinates,
                "--resolution",
                &resolution.to_string(),
            ],
            &out_path,
        );
        assert!(
            output.status.success(),
            "{name} {coordinates}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        let result = io::obj::read(&out_path).unwrap();
        assert_eq!(
            result.vertex_count(),
            mesh.vertex_count(),
            "{name} {coordinates}"
        );
        assert_eq!(result.triangles(), mesh.triangles(), "{name} {coordinates}");
        let error = result
            .positions()
            .iter()
            .zip(&expected)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0, f64::max);
        println!(
            "{name} ({} vertices), {coordinates}: affine map reproduced within {error:.3e} (tolerance {tolerance:.3e}); {}",
            mesh.vertex_count(),
            String::from_utf8_lossy(&output.stderr).trim()
        );
        assert!(
            error <= tolerance,
            "{name} {coordinates}: {error:.3e} > {tolerance:.3e}"
        );
    }
}

#[test]
fn the_bunny_follows_an_affine_map_of_its_cage() {
    let Some(path) = testdata::file("assets/mesh/bunny.off") else {
        return;
    };
    affine_cage_map_moves_the_mesh("bunny", &path);
}

#[test]
fn the_knight_follows_an_affine_map_of_its_cage() {
    let Some(path) = testdata::file("assets/mesh/decimated-knight.off") else {
        return;
    };
    affine_cage_map_moves_the_mesh("knight", &path);
}

#[test]
fn a_generated_sphere_follows_an_affine_map_of_its_cage() {
    let dir = scratch("sphere");
    let path = dir.join("sphere.off");
    io::off::write_file(&path, &generate::icosphere(0.7, 3).unwrap()).unwrap();
    affine_cage_map_moves_the_mesh("sphere", &path);
}

/// With `--tets`, harmonic coordinates on a tet mesh of the cage reproduce an affine map
/// to round-off (linear elements are exact on linear functions).
#[test]
fn harmonic_coordinates_on_a_given_tet_mesh_reproduce_an_affine_map() {
    let dir = scratch("tets");
    let mesh = generate::icosphere(0.4, 2).unwrap();
    let mut mesh = mesh;
    mesh.map_positions(|p| p + DVec3::splat(0.5)).unwrap();
    let mesh_path = dir.join("sphere.off");
    io::off::write_file(&mesh_path, &mesh).unwrap();
    let tets = generate::tet_box(DVec3::ONE, [4, 4, 4]).unwrap();
    let tets_path = dir.join("box.mesh");
    // Medit's text format, indices from 1.
    let mut text = String::from("MeshVersionFormatted 1\nDimension 3\nVertices\n");
    text += &format!("{}\n", tets.vertex_count());
    for p in tets.positions() {
        text += &format!("{} {} {} 0\n", p.x, p.y, p.z);
    }
    text += &format!("Tetrahedra\n{}\n", tets.tet_count());
    for t in tets.tets() {
        text += &format!("{} {} {} {} 0\n", t[0] + 1, t[1] + 1, t[2] + 1, t[3] + 1);
    }
    text += "End\n";
    std::fs::write(&tets_path, text).unwrap();
    let cage = box_cage(DVec3::ZERO, DVec3::ONE);
    let a = DMat3::from_cols(
        DVec3::new(1.2, 0.1, 0.0),
        DVec3::new(0.0, 0.9, 0.2),
        DVec3::new(0.1, 0.0, 1.3),
    );
    let t = DVec3::new(1.0, -2.0, 0.5);
    let mut moved = cage.clone();
    moved.map_positions(|p| a * p + t).unwrap();
    let (cage_path, moved_path) = (dir.join("cage.obj"), dir.join("moved.obj"));
    io::obj::write_file(&cage_path, &cage).unwrap();
    io::obj::write_file(&moved_path, &moved).unwrap();
    let out = dir.join("out.obj");
    let tets_arg = tets_path.to_string_lossy().to_string();
    let o = run_cage(
        &mesh_path,
        &cage_path,
        &moved_path,
        &["--coordinates", "harmonic", "--tets", &tets_arg],
        &out,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let result = io::obj::read(&out).unwrap();
    let error = result
        .positions()
        .iter()
        .zip(mesh.positions())
        .map(|(p, q)| p.distance(a * *q + t))
        .fold(0.0, f64::max);
    assert!(error < 1e-12, "{error:.3e}");
    let o = run_cage(
        &mesh_path,
        &cage_path,
        &moved_path,
        &["--coordinates", "mvc", "--tets", &tets_arg],
        &out,
    );
    assert!(!o.status.success());
}

#[test]
fn mismatched_open_and_too_small_cages_are_refused() {
    let dir = scratch("errors");
    let mesh = generate::icosphere(0.5, 2).unwrap();
    let mesh_path = dir.join("sphere.off");
    io::off::write_file(&mesh_path, &mesh).unwrap();
    let cage = box_cage(DVec3::splat(-1.0), DVec3::splat(1.0));
    let cage_path = dir.join("cage.obj");
    io::obj::write_file(&cage_path, &cage).unwrap();
    let out = dir.join("out.obj");
    let stderr = |o: &Output| String::from_utf8_lossy(&o.stderr).to_string();

    // A deformed cage with another vertex count.
    let other = generate::icosphere(1.0, 1).unwrap();
    let other_path = dir.join("other.obj");
    io::obj::write_file(&other_path, &other).unwrap();
    for coordinates in ["mvc", "harmonic"] {
        let o = run_cage(
            &mesh_path,
            &cage_path,
            &other_path,
            &["--coordinates", coordinates],
            &out,
        );
        assert!(!o.status.success());
        assert!(
            stderr(&o).contains("has 42 vertices") && stderr(&o).contains("has 8"),
            "{}",
            stderr(&o)
        );
    }

    // An open cage: the box without its last triangle.
    let open = TriMesh::new(cage.positions().to_vec(), cage.triangles()[..11].to_vec()).unwrap();
    let open_path = dir.join("open.obj");
    io::obj::write_file(&open_path, &open).unwrap();
    for coordinates in ["mvc", "harmonic"] {
        let o = run_cage(
            &mesh_path,
            &open_path,
            &open_path,
            &["--coordinates", coordinates],
            &out,
        );
        assert!(!o.status.success());
        assert!(stderr(&o).contains("not closed"), "{}", stderr(&o));
    }

    // A cage that does not hold the mesh: harmonic coordinates are refused outside it.
    let small = box_cage(DVec3::splat(-0.2), DVec3::splat(0.2));
    let small_path = dir.join("small.obj");
    io::obj::write_file(&small_path, &small).unwrap();
    let o = run_cage(
        &mesh_path,
        &small_path,
        &small_path,
        &["--coordinates", "harmonic"],
        &out,
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("outside the cage"), "{}", stderr(&o));

    // A bad resolution names the option.
    let o = run_cage(
        &mesh_path,
        &cage_path,
        &cage_path,
        &["--coordinates", "harmonic", "--resolution", "2"],
        &out,
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("resolution"), "{}", stderr(&o));
}
