//! A libigl rig as other tools write it: a TGF that lists every bone before its parent
//! (as libigl's tutorial hand does) and weights with small negatives and row sums off by
//! up to 5e-9 (bounded biharmonic weights from libigl's active-set solver). The rig is
//! derived in the test from the shared arm (`$SINEW_TESTDATA/assets/skin`), and
//! `sinew skin` on it is compared with libigl 2.5.1 on the same rig
//! (`tests/data/hand_rig_reference.txt`, written by `tests/data/hand_rig_reference.py`,
//! which derives the rig with the same floating-point operations).
//!
//! Before: the TGF's bone order made forward kinematics fail ("bone 0's parent 1 comes
//! after it") and the negative weights were refused. Now both are taken as libigl takes
//! them, the result matches libigl to 1e-6 of the bounding-box diagonal, and a warning
//! names the most negative weight.

use sinew_testsupport::testdata;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use sinew::geometry::glam::{DVec3, Quat, Vec3};
use sinew::geometry::io;
use sinew::solver::rig::{self, Influences, SkinWeights};

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

/// The derived rig's files and its parts.
struct Rig {
    mesh: PathBuf,
    tgf: PathBuf,
    weights: PathBuf,
    pose: PathBuf,
    /// Row-major `vertices x bones`, in the derived bone order.
    dense: Vec<f64>,
    bones: usize,
}

/// Derives the children-first rig from the arm (see `hand_rig_reference.py`).
fn derive_rig(dir: &Path) -> Option<Rig> {
    let (Some(mesh), Some(tgf), Some(weights), Some(pose)) = (
        testdata::file("assets/skin/arm.obj"),
        testdata::file("assets/skin/arm.tgf"),
        testdata::file("assets/skin/arm-weights.dmat"),
        testdata::file("reference/arm_pose_local_rotations_xyzw.txt"),
    ) else {
        return None;
    };
    let skeleton = io::tgf::read(&tgf).unwrap();
    let (nj, nb) = (skeleton.joints.len(), skeleton.bones.len());
    // Joints renumbered in reverse, bones listed in reverse: every bone before its parent.
    let mut text = String::new();
    for j in 0..nj {
        let p = skeleton.joints[nj - 1 - j];
        writeln!(text, "{} {:?} {:?} {:?}", j + 1, p.x, p.y, p.z).unwrap();
    }
    text.push_str("#\n");
    for b in (0..nb).rev() {
        let [tail, tip] = skeleton.bones[b];
        writeln!(text, "{} {}", nj - tail, nj - tip).unwrap();
    }
    text.push_str("#\n");
    let tgf_out = dir.join("hand.tgf");
    std::fs::write(&tgf_out, text).unwrap();

    let w = io::dmat::read(&weights).unwrap();
    let rows = w.rows();
    let mut dense = vec![0.0; rows * nb];
    for v in 0..rows {
        let row = &mut dense[v * nb..(v + 1) * nb];
        for (k, x) in row.iter_mut().enumerate() {
            *x = w.data()[v * nb + (nb - 1 - k)];
        }
        // The first smallest and the first largest weight, as Python's list.index.
        let (mut s, mut l) = (0, 0);
        for k in 1..nb {
            if row[k] < row[s] {
                s = k;
            }
            if row[k] > row[l] {
                l = k;
            }
        }
        if s == l {
            continue;
        }
        let delta = 0.004 * ((v * 7919) % 1000) as f64 / 1000.0;
        row[s] -= delta;
        row[l] += delta;
        row[l] += 5e-9 * ((v % 3) as f64 - 1.0);
    }
    // libigl's ASCII DMAT: `cols rows`, then column-major entries.
    let mut text = format!("{nb} {rows}\n");
    for k in 0..nb {
        for v in 0..rows {
            writeln!(text, "{:?}", dense[v * nb + k]).unwrap();
        }
    }
    let weights_out = dir.join("hand-weights.dmat");
    std::fs::write(&weights_out, text).unwrap();

    let lines: Vec<String> = std::fs::read_to_string(pose)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(str::to_string)
        .collect();
    assert_eq!(lines.len(), nb);
    let pose_out = dir.join("hand-pose.txt");
    let reversed: Vec<&str> = lines.iter().rev().map(String::as_str).collect();
    std::fs::write(&pose_out, reversed.join("\n") + "\n").unwrap();
    Some(Rig {
        mesh,
        tgf: tgf_out,
        weights: weights_out,
        pose: pose_out,
        dense,
        bones: nb,
    })
}

/// libigl's positions: `(vertex, lbs, dqs)` for every seventh vertex.
fn reference() -> Vec<(usize, DVec3, DVec3)> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/hand_rig_reference.txt");
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let x: Vec<f64> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
            (
                x[0] as usize,
                DVec3::new(x[1], x[2], x[3]),
                DVec3::new(x[4], x[5], x[6]),
            )
        })
        .collect()
}

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-rig-order-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn children_first_rig_with_negative_weights_matches_libigl() {
    let dir = scratch();
    let Some(rig) = derive_rig(&dir) else {
        return;
    };
    // The derived TGF really lists children first, and the weights really are BBW-like.
    let skeleton = io::tgf::read(&rig.tgf).unwrap();
    let parents = skeleton.bone_parents();
    assert!(
        parents
            .iter()
            .enumerate()
            .all(|(b, p)| p.is_none_or(|p| p > b)),
        "every bone before its parent: {parents:?}"
    );
    let most_negative = rig.dense.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        (-0.0041..-0.0039).contains(&most_negative),
        "{most_negative}"
    );
    let worst_sum = rig
        .dense
        .chunks(rig.bones)
        .map(|r| (r.iter().sum::<f64>() - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(worst_sum > 4e-9 && worst_sum < 6e-9, "{worst_sum}");

    let expected = reference();
    assert_eq!(expected.len(), 1188);
    let mesh = io::obj::read(&rig.mesh).unwrap();
    let (lo, hi) = mesh.positions().iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let tolerance = 1e-6 * (hi - lo).length();
    for method in ["lbs", "dqs"] {
        let out_path = dir.join(format!("{method}.obj"));
        let out = sinew()
            .arg("skin")
            .arg(&rig.mesh)
            .arg("--skeleton")
            .arg(&rig.tgf)
            .arg("--weights")
            .arg(&rig.weights)
            .arg("--pose")
            .arg(&rig.pose)
            .args(["--method", method, "--out"])
            .arg(&out_path)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        assert!(
            stderr.contains("negative skin weights") && stderr.contains("taken as given"),
            "the warning names the most negative weight: {stderr}"
        );
        assert!(
            !stderr.contains("do not sum to 1"),
            "row sums off by 5e-9 are within the warning threshold: {stderr}"
        );
        let got = io::obj::read(&out_path).unwrap();
        assert_eq!(got.vertex_count(), mesh.vertex_count());
        let mut worst = 0.0f64;
        for &(v, lbs, dqs) in &expected {
            let want = if method == "lbs" { lbs } else { dqs };
            worst = worst.max((got.positions()[v] - want).length());
        }
        assert!(
            worst <= tolerance,
            "{method}: {worst:e} from libigl (tolerance {tolerance:e})"
        );
        eprintln!("{method}: worst distance from libigl {worst:e} (tolerance {tolerance:e})");
    }
}

/// The real-time f32 path takes the same weights as given: its LBS and DQS agree with
/// the f64 reference path (to f32 rounding) on the derived rig, negatives included.
#[test]
fn realtime_path_takes_negative_weights_as_given() {
    let dir = scratch();
    let Some(rig) = derive_rig(&dir) else {
        return;
    };
    let mesh = io::obj::read(&rig.mesh).unwrap();
    let skeleton = io::tgf::read(&rig.tgf).unwrap();
    let n = mesh.vertex_count();
    let weights = SkinWeights::from_dense(n, rig.bones, &rig.dense).unwrap();
    let relative: Vec<_> = std::fs::read_to_string(&rig.pose)
        .unwrap()
        .lines()
        .map(|l| {
            let q: Vec<f64> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
            sinew::geometry::glam::DQuat::from_xyzw(q[0], q[1], q[2], q[3])
        })
        .collect();
    let bones = rig::tgf_forward_kinematics(
        &skeleton.joints,
        &skeleton.bones,
        &skeleton.bone_parents(),
        &relative,
    )
    .unwrap();
    let mut lbs = vec![DVec3::ZERO; n];
    let mut dqs = vec![DVec3::ZERO; n];
    rig::linear_blend(mesh.positions(), &weights, &bones, &mut lbs).unwrap();
    rig::dual_quaternion(mesh.positions(), &weights, &bones, &mut dqs).unwrap();

    let influences = Influences::from_sparse(&weights, rig.bones).unwrap();
    let rest: Vec<Vec3> = mesh.positions().iter().map(|p| p.as_vec3()).collect();
    let affine: Vec<_> = bones
        .iter()
        .map(|b| {
            sinew::geometry::glam::Affine3A::from_rotation_translation(
                b.rotation.as_quat(),
                b.translation.as_vec3(),
            )
        })
        .collect();
    let mut palette = rig::BonePalette::new(rig.bones);
    for (k, b) in bones.iter().enumerate() {
        let r: Quat = b.rotation.as_quat();
        palette.set_rigid(k, r, b.translation.as_vec3()).unwrap();
    }
    let mut linear = rig::BonePalette::linear_only(rig.bones);
    let matrices: Vec<_> = affine
        .iter()
        .map(|a| sinew::geometry::glam::Mat4::from(*a))
        .collect();
    linear.set_matrices(&matrices).unwrap();
    let mut out = vec![Vec3::ZERO; n];
    rig::linear_blend_skin(&rest, &influences, &linear, &mut out).unwrap();
    let lbs_error = out
        .iter()
        .zip(&lbs)
        .map(|(a, b)| (a.as_dvec3() - *b).length())
        .fold(0.0, f64::max);
    rig::dual_quaternion_skin(&rest, &influences, &palette, &mut out).unwrap();
    let dqs_error = out
        .iter()
        .zip(&dqs)
        .map(|(a, b)| (a.as_dvec3() - *b).length())
        .fold(0.0, f64::max);
    // f32 rounding of positions near 1 and of the weights: a few 1e-7.
    assert!(lbs_error < 2e-6, "LBS f32 vs f64: {lbs_error:e}");
    assert!(dqs_error < 2e-6, "DQS f32 vs f64: {dqs_error:e}");
}
