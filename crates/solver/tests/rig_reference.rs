//! Skinning of libigl's arm (`$SINEW_TESTDATA/assets/skin/arm.*`) against libigl 2.5.1's
//! `forward_kinematics`, `lbs_matrix` and `dqs` (`$SINEW_TESTDATA/reference/arm_pose_*`).

use sinew_testsupport::testdata;

use glam::{DQuat, DVec3};
use sinew_geometry::io;
use sinew_solver::rig::{self, SkinWeights};

fn positions(m: &io::dmat::DenseMatrix) -> Vec<DVec3> {
    assert_eq!(m.cols(), 3);
    m.data()
        .chunks(3)
        .map(|c| DVec3::new(c[0], c[1], c[2]))
        .collect()
}

#[test]
fn arm_lbs_and_dqs_match_libigl() {
    let (Some(mesh), Some(tgf), Some(weights), Some(pose), Some(lbs), Some(dqs)) = (
        testdata::file("assets/skin/arm.obj"),
        testdata::file("assets/skin/arm.tgf"),
        testdata::file("assets/skin/arm-weights.dmat"),
        testdata::file("reference/arm_pose_local_rotations_xyzw.txt"),
        testdata::file("reference/arm_pose_lbs.dmat"),
        testdata::file("reference/arm_pose_dqs.dmat"),
    ) else {
        return;
    };
    let mesh = io::obj::read(&mesh).unwrap();
    let skeleton = io::tgf::read(&tgf).unwrap();
    let w = io::dmat::read(&weights).unwrap();
    let weights = SkinWeights::from_dense(w.rows(), w.cols(), w.data()).unwrap();
    let relative: Vec<DQuat> = std::fs::read_to_string(pose)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let q: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            DQuat::from_xyzw(q[0], q[1], q[2], q[3])
        })
        .collect();
    assert_eq!(relative.len(), skeleton.bones.len());
    let bones = rig::tgf_forward_kinematics(
        &skeleton.joints,
        &skeleton.bones,
        &skeleton.bone_parents(),
        &relative,
    )
    .unwrap();
    let rest = mesh.positions();
    let mut out = vec![DVec3::ZERO; rest.len()];
    for (name, expected) in [("LBS", lbs), ("DQS", dqs)] {
        let expected = positions(&io::dmat::read(&expected).unwrap());
        if name == "LBS" {
            rig::linear_blend(rest, &weights, &bones, &mut out).unwrap();
        } else {
            rig::dual_quaternion(rest, &weights, &bones, &mut out).unwrap();
        }
        let error = out
            .iter()
            .zip(&expected)
            .map(|(a, b)| (*a - *b).abs().max_element())
            .fold(0.0, f64::max);
        println!("{name}: max |difference| to libigl = {error:.3e}");
        assert!(error <= 1e-6, "{name}: {error}");
    }
}
