//! GPU skinning, headless: a generated two-bone capsule arm, bent and twisted at the
//! elbow, skinned by the LBS and DQS compute kernels on whatever wgpu adapter is present,
//! compared with the f64 CPU path (`rig::linear_blend`, `rig::dual_quaternion`), and
//! then morphed and skinned in one GPU submission (a blendshape pass feeding the
//! skinning pass) against the CPU twins. Prints the largest errors and timings.
//!
//! Timings on a software driver (lavapipe, llvmpipe, SwiftShader) measure the CPU that
//! emulates the GPU, not GPU speed.
//!
//! `cargo run --release --example 11_gpu_skinning`

use std::time::Instant;

use sinew::geometry::generate;
use sinew::geometry::glam::{DQuat, DVec3, Mat4, Vec3};
use sinew::solver::gpu::GpuContext;
use sinew::solver::gpu::blendshape::{
    BlendshapeMeshGpu, BlendshapePipeline, SparseMorphTarget, blend_shapes_cpu,
};
use sinew::solver::gpu::skinning::{
    SkinnedMeshGpu, SkinnedVertex, SkinningMethod, SkinningPipeline, skin_dqs_cpu,
};
use sinew::solver::rig::{self, BoneTransform, SkinWeights};

/// Frames timed per method.
const FRAMES: usize = 20;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let ctx = match GpuContext::headless() {
        Ok(ctx) => ctx,
        Err(e) => {
            println!("no GPU adapter ({e}); nothing to run (the CPU path is rig::linear_blend)");
            return Ok(());
        }
    };
    let info = &ctx.adapter_info;
    println!(
        "adapter: {} ({:?}, {:?})",
        info.name, info.backend, info.device_type
    );
    // A software rasterizer reports itself as a CPU device (wgpu's DeviceType::Cpu).
    let software = format!("{:?}", info.device_type) == "Cpu";
    if software {
        println!("  this is a software driver: the timings below are CPU emulation, not GPU speed");
    }

    // The arm: length 1 along +x, radius 0.08, two bones meeting at the elbow x = 0.5.
    let arm = generate::capsule_arm(1.0, 0.08, 2, 100, 64)?;
    let rest64 = arm.mesh.positions().to_vec();
    let rest: Vec<Vec3> = rest64.iter().map(|p| p.as_vec3()).collect();
    let normals: Vec<Vec3> = arm
        .mesh
        .vertex_normals()
        .iter()
        .map(|n| n.as_vec3())
        .collect();
    let n = rest.len();
    // Weights: a smoothstep from the upper arm to the forearm over x in [0.4, 0.6].
    let mut dense = Vec::with_capacity(2 * n);
    for p in &rest64 {
        let s = ((p.x - 0.4) / 0.2).clamp(0.0, 1.0);
        let w = s * s * (3.0 - 2.0 * s);
        dense.extend([1.0 - w, w]);
    }
    let weights = SkinWeights::from_dense(n, 2, &dense)?;
    println!("mesh: {n} vertices, 2 bones");

    // Pose: the forearm twists by 150 degrees about its axis, then bends 60 degrees
    // about z, both about the elbow.
    let elbow = DVec3::new(0.5, 0.0, 0.0);
    let rotation =
        DQuat::from_rotation_z(60f64.to_radians()) * DQuat::from_rotation_x(150f64.to_radians());
    let pose = [
        BoneTransform::IDENTITY,
        BoneTransform {
            rotation,
            translation: elbow - rotation * elbow,
        },
    ];
    let bones: Vec<Mat4> = pose
        .iter()
        .map(|b| Mat4::from_rotation_translation(b.rotation.as_quat(), b.translation.as_vec3()))
        .collect();

    for (method, label) in [
        (SkinningMethod::Linear, "LBS"),
        (SkinningMethod::DualQuaternion, "DQS"),
    ] {
        let pipeline = SkinningPipeline::new(&ctx, method)?;
        let t0 = Instant::now();
        let mut mesh = SkinnedMeshGpu::new(&ctx, &pipeline, &rest, &normals, &weights)?;
        let upload = t0.elapsed();
        mesh.set_bones(&ctx, &bones)?;
        mesh.run(&ctx)?;
        let gpu = mesh.read_vertices(&ctx)?;
        // Frames: palette upload, dispatch and read-back (the read-back waits for the GPU).
        let t1 = Instant::now();
        for _ in 0..FRAMES {
            mesh.set_bones(&ctx, &bones)?;
            mesh.run(&ctx)?;
            mesh.read_vertices(&ctx)?;
        }
        let gpu_frame = t1.elapsed() / FRAMES as u32;

        let mut reference = vec![DVec3::ZERO; n];
        let t2 = Instant::now();
        match method {
            SkinningMethod::Linear => rig::linear_blend(&rest64, &weights, &pose, &mut reference)?,
            SkinningMethod::DualQuaternion => {
                rig::dual_quaternion(&rest64, &weights, &pose, &mut reference)?
            }
        }
        let cpu_time = t2.elapsed();
        let worst = gpu
            .iter()
            .zip(&reference)
            .map(|(g, r)| (g.position().as_dvec3() - *r).abs().max_element())
            .fold(0.0, f64::max);
        // Radius at the elbow: LBS collapses it (candy wrapper), DQS keeps it.
        let middle = rest64
            .iter()
            .enumerate()
            .filter(|(_, p)| (p.x - 0.5).abs() < 1e-9)
            .map(|(v, _)| v)
            .collect::<Vec<_>>();
        let radius = middle
            .iter()
            .map(|&v| (gpu[v].position().as_dvec3() - elbow).length())
            .fold(f64::INFINITY, f64::min);
        println!(
            "{label}: max |GPU - CPU f64| = {worst:.2e}; smallest elbow-ring radius {radius:.4} (rest 0.0800)"
        );
        println!(
            "     upload once {:.2} ms; per frame (bones + dispatch + read-back) {:.3} ms; CPU f64 {:.3} ms",
            upload.as_secs_f64() * 1e3,
            gpu_frame.as_secs_f64() * 1e3,
            cpu_time.as_secs_f64() * 1e3
        );
    }

    // Morph, then skin: a bulge target on the biceps (sparse: only the vertices it
    // moves), weight 0.7, then DQS, in one command encoder.
    let mut bulge = SparseMorphTarget::default();
    for (v, p) in rest64.iter().enumerate() {
        let s = (p.x - 0.25) / 0.12;
        if s.abs() < 1.0 {
            let outward = DVec3::new(0.0, p.y, p.z).normalize_or_zero();
            let amount = 0.02 * (1.0 - s * s) * (1.0 - s * s);
            bulge.indices.push(v as u32);
            bulge.position_deltas.push((outward * amount).as_vec3());
        }
    }
    let morph_weights = [0.7f32];
    let morph_pipeline = BlendshapePipeline::new(&ctx)?;
    let mut morph = BlendshapeMeshGpu::new(
        &ctx,
        &morph_pipeline,
        &rest,
        &normals,
        std::slice::from_ref(&bulge),
    )?;
    morph.set_weights(&ctx, &morph_weights)?;
    let skin_pipeline = SkinningPipeline::new(&ctx, SkinningMethod::DualQuaternion)?;
    let mut skin = SkinnedMeshGpu::from_vertex_buffer(
        &ctx,
        &skin_pipeline,
        morph.output_buffer(),
        morph.vertex_count(),
        &weights,
    )?;
    skin.set_bones(&ctx, &bones)?;
    let t3 = Instant::now();
    morph.run(&ctx)?;
    skin.run(&ctx)?;
    let chained = skin.read_vertices(&ctx)?;
    let chain_time = t3.elapsed();

    let mut morphed = vec![SkinnedVertex::default(); n];
    blend_shapes_cpu(
        &rest,
        &normals,
        &[bulge.clone()],
        &morph_weights,
        &mut morphed,
    )?;
    let mp: Vec<Vec3> = morphed.iter().map(|v| v.position()).collect();
    let mn: Vec<Vec3> = morphed.iter().map(|v| v.normal()).collect();
    let mut cpu = vec![SkinnedVertex::default(); n];
    skin_dqs_cpu(&mp, &mn, &weights, &bones, &mut cpu)?;
    let (worst_p, worst_n) = chained
        .iter()
        .zip(&cpu)
        .fold((0.0f32, 0.0f32), |(a, b), (g, c)| {
            (
                a.max((g.position() - c.position()).abs().max_element()),
                b.max((g.normal() - c.normal()).abs().max_element()),
            )
        });
    println!(
        "morph ({} of {n} vertices in the target) then DQS on the GPU: max error positions {worst_p:.2e}, normals {worst_n:.2e}; {:.3} ms with read-back",
        bulge.indices.len(),
        chain_time.as_secs_f64() * 1e3
    );
    if software {
        println!("(software driver: timings are not GPU speed)");
    }
    Ok(())
}
