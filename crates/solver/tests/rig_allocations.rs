//! A skinning frame allocates nothing once the buffers are sized: filling the one
//! [`BonePalette`] both methods read, then linear blend and dual quaternion skinning of
//! positions and normals.

use sinew_testsupport::allocations;
sinew_testsupport::count_allocations!();

use allocations::allocations_during;
use glam::{Mat4, Quat, Vec3};
use sinew_solver::rig::{
    BonePalette, Influences, SkinWeights, dual_quaternion_skin, dual_quaternion_skin_normals,
    linear_blend_skin, linear_blend_skin_normals,
};

#[test]
fn skinning_frames_do_not_allocate() {
    // A bar along x over two bones, the weight of the second rising along it.
    let n = 5000;
    let rest: Vec<Vec3> = (0..n)
        .map(|i| {
            Vec3::new(
                i as f32 / n as f32,
                (i % 7) as f32 * 0.01,
                (i % 3) as f32 * 0.01,
            )
        })
        .collect();
    let normals = vec![Vec3::Y; n];
    let dense: Vec<f64> = (0..n)
        .flat_map(|i| {
            let w = i as f64 / n as f64;
            [1.0 - w, w]
        })
        .collect();
    let weights = SkinWeights::from_dense(n, 2, &dense).unwrap();
    let influences = Influences::from_sparse(&weights, 4).unwrap();
    let frame = |t: f32| {
        [
            Mat4::IDENTITY,
            Mat4::from_rotation_translation(Quat::from_rotation_x(t), Vec3::new(0.0, t, 0.0)),
        ]
    };
    let mut palette = BonePalette::new(2);
    let mut linear = BonePalette::linear_only(2);
    let (mut out, mut out_normals) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
    let mut skin = |t: f32, palette: &mut BonePalette, linear: &mut BonePalette| {
        palette.set_matrices(&frame(t)).unwrap();
        linear.set_matrices(&frame(t)).unwrap();
        linear_blend_skin(&rest, &influences, linear, &mut out).unwrap();
        linear_blend_skin(&rest, &influences, palette, &mut out).unwrap();
        linear_blend_skin_normals(
            &rest,
            &normals,
            &influences,
            palette,
            &mut out,
            &mut out_normals,
        )
        .unwrap();
        dual_quaternion_skin(&rest, &influences, palette, &mut out).unwrap();
        dual_quaternion_skin_normals(
            &rest,
            &normals,
            &influences,
            palette,
            &mut out,
            &mut out_normals,
        )
        .unwrap();
    };
    // The first frame starts rayon's pool.
    skin(0.1, &mut palette, &mut linear);
    // Skinning runs on rayon's pool; this counts the calling thread.
    assert_eq!(
        allocations_during(|| skin(0.7, &mut palette, &mut linear)),
        0
    );
}
