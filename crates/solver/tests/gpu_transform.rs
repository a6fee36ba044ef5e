//! The transform kernel on a real wgpu adapter (lavapipe in CI) against its CPU twin,
//! and its uniform mirror against naga's layout of the WGSL.

use sinew_testsupport::gpu;

use glam::{Mat4, Quat, Vec3, Vec4};
use gpu::context;
use sinew_solver::gpu::transform::{
    SOURCE, TransformParams, TransformPipeline, WORKGROUP_SIZE, transform_points_cpu,
};

#[test]
fn gpu_transform_matches_cpu() {
    let Some(ctx) = context() else { return };
    let pipeline = TransformPipeline::new(&ctx).unwrap();
    let matrix = Mat4::from_scale_rotation_translation(
        Vec3::new(1.5, 0.5, 2.0),
        Quat::from_axis_angle(Vec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
        Vec3::new(-1.0, 4.0, 0.25),
    );
    // Not a multiple of the workgroup size: the bounds guard must hold.
    let n = 10 * WORKGROUP_SIZE as usize + 37;
    let input: Vec<Vec4> = (0..n)
        .map(|i| {
            let t = i as f32 * 0.01;
            Vec4::new(t.sin() * 3.0, t.cos(), (2.0 * t).sin() - 1.0, 7.0)
        })
        .collect();
    let gpu = pipeline.run(&ctx, matrix, &input).unwrap();
    let mut cpu = vec![Vec4::ZERO; n];
    transform_points_cpu(matrix, &input, &mut cpu);
    let worst = gpu
        .iter()
        .zip(&cpu)
        .map(|(g, c)| (*g - *c).abs().max_element())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "GPU and CPU differ by {worst}");
}

#[test]
fn uniform_mirror_matches_wgsl_layout() {
    let module = naga::front::wgsl::parse_str(SOURCE).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, _) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("TransformParams"))
        .expect("TransformParams in the WGSL");
    assert_eq!(
        layouter[handle].size as usize,
        std::mem::size_of::<TransformParams>()
    );
    let wgsl_workgroup = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some("WORKGROUP_SIZE"))
        .map(|(_, c)| match module.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::U32(v)) => v,
            ref other => panic!("WORKGROUP_SIZE is {other:?}"),
        })
        .expect("WORKGROUP_SIZE in the WGSL");
    assert_eq!(wgsl_workgroup, WORKGROUP_SIZE);
}
