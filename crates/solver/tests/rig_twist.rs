//! The candy-wrapper test: a two-bone capsule arm with automatic (bone-heat) weights,
//! the second bone twisted about the arm's axis. The cross-section at the joint keeps
//! its area under dual quaternion skinning; under linear blend skinning it shrinks by
//! `cos^2(theta / 2)` where the weights are 1/2 (the blend of `p` and `R p` has radius
//! `r cos(theta / 2)`) and collapses at 180 degrees.

use glam::{Mat4, Quat, Vec3};
use sinew_geometry::generate;
use sinew_solver::rig::{
    BoneHeatOptions, BonePalette, BoneSegment, Influences, bone_heat_weights, dual_quaternion_skin,
    linear_blend_skin,
};

/// Area of the polygon `ring` (in order) projected on the y-z plane.
fn yz_area(ring: &[Vec3]) -> f32 {
    let mut twice = 0.0;
    for (k, p) in ring.iter().enumerate() {
        let q = ring[(k + 1) % ring.len()];
        twice += p.y * q.z - q.y * p.z;
    }
    (0.5 * twice).abs()
}

#[test]
fn dqs_keeps_the_cross_section_where_lbs_collapses() {
    let segments = 24;
    let arm = generate::capsule_arm(2.0, 0.15, 2, 10, segments).unwrap();
    let bones: Vec<BoneSegment> = arm
        .bones
        .iter()
        .map(|&[a, b]| BoneSegment {
            head: arm.joints[a],
            tail: arm.joints[b],
        })
        .collect();
    let (weights, report) =
        bone_heat_weights(&arm.mesh, &bones, &BoneHeatOptions::default()).unwrap();
    assert!(report.partition_error < 1e-9);
    let influences = Influences::from_sparse(&weights, 2).unwrap();
    let rest: Vec<Vec3> = arm.mesh.positions().iter().map(|p| p.as_vec3()).collect();
    // The ring at the joint (x = 1).
    let ring: Vec<usize> = (0..rest.len())
        .filter(|&v| (rest[v].x - 1.0).abs() < 1e-6)
        .collect();
    assert_eq!(ring.len(), segments);
    let rest_area = yz_area(&ring.iter().map(|&v| rest[v]).collect::<Vec<_>>());
    let w_second = ring
        .iter()
        .map(|&v| {
            let (j, w) = influences.vertex(v).unwrap();
            j.iter()
                .zip(w)
                .filter(|(b, _)| **b == 1)
                .map(|(_, w)| *w)
                .sum::<f32>()
        })
        .sum::<f32>()
        / ring.len() as f32;
    let mut out = vec![Vec3::ZERO; rest.len()];
    for degrees in [90.0f32, 180.0] {
        let twist = Mat4::from_quat(Quat::from_rotation_x(degrees.to_radians()));
        let matrices = [Mat4::IDENTITY, twist];
        let mut palette = BonePalette::new(2);
        palette.set_matrices(&matrices).unwrap();
        linear_blend_skin(&rest, &influences, &palette, &mut out).unwrap();
        let lbs = yz_area(&ring.iter().map(|&v| out[v]).collect::<Vec<_>>()) / rest_area;
        dual_quaternion_skin(&rest, &influences, &palette, &mut out).unwrap();
        let dqs = yz_area(&ring.iter().map(|&v| out[v]).collect::<Vec<_>>()) / rest_area;
        // LBS at weight w on the twisted bone: |(1 - w) + w e^{i theta}|^2.
        let theta = degrees.to_radians();
        let expected_lbs =
            (1.0 - w_second + w_second * theta.cos()).powi(2) + (w_second * theta.sin()).powi(2);
        println!(
            "twist {degrees:>5.1} deg: area ratio LBS {lbs:.4} (closed form {expected_lbs:.4} at mean weight {w_second:.3}), DQS {dqs:.4}"
        );
        assert!((dqs - 1.0).abs() < 1e-3, "DQS area ratio {dqs}");
        assert!(
            (lbs - expected_lbs).abs() < 0.05,
            "LBS {lbs} vs {expected_lbs}"
        );
        if degrees == 180.0 {
            assert!(lbs < 0.1, "LBS should collapse at 180 degrees: {lbs}");
        } else {
            assert!(lbs < 0.75);
        }
    }
}
