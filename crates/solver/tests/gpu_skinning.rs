//! The skinning (LBS, DQS) and blendshape kernels on a real wgpu adapter (lavapipe in
//! CI) against the f64 CPU path of `sinew_solver::rig` and the kernels' CPU twins, and
//! their `#[repr(C)]` mirrors against naga's layout of the WGSL.
//!
//! Tolerance: 1e-5 absolute, on a unit-size mesh (a cylinder of height 1 and radius 0.2,
//! bone translations up to 0.3), for positions and unit normals. The GPU works in f32
//! (inputs rounded to f32), the references in f64: the differences are f32 rounding of a
//! few dozen operations, about 1e-7 relative.

use sinew_testsupport::gpu;

use glam::{DMat3, DQuat, DVec3, Mat4, Quat, Vec3};
use gpu::{context, wgsl_struct, wgsl_workgroup_size};
use sinew_solver::Error;
use sinew_solver::geometry::generate;
use sinew_solver::gpu::GpuContext;
use sinew_solver::gpu::blendshape::{
    self, BlendshapeMeshGpu, BlendshapePipeline, MorphDelta, MorphParams, SparseMorphTarget,
    blend_shapes_cpu,
};
use sinew_solver::gpu::skinning::{
    self, DqsBone, LbsBone, SkinParams, SkinnedMeshGpu, SkinnedVertex, SkinningMethod,
    SkinningPipeline, skin_dqs_cpu, skin_lbs_cpu,
};
use sinew_solver::linalg::rotation::closest_rotation;
use sinew_solver::rig::{self, BoneTransform, SkinWeights};

const TOLERANCE: f32 = 1e-5;

/// xorshift64*: reproducible pseudo-random numbers without a dependency.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    fn unit_vector(&mut self) -> DVec3 {
        loop {
            let v = DVec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let l = v.length();
            if l > 0.1 && l <= 1.0 {
                return v / l;
            }
        }
    }
}

const BONES: usize = 80;

/// The test mesh: a capless cylinder of height 1 along +Y (32 x 81 = 2592 vertices) with
/// its vertex normals, and weights on `BONES` bones stacked along it: vertex 0 has 1
/// influence, vertex 1 has 8, the others 1 to 8 of the bones nearest to their height.
struct Fixture {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    positions64: Vec<DVec3>,
    weights: SkinWeights,
}

fn fixture() -> Fixture {
    let mesh = generate::cylinder(0.2, 1.0, 32, 80, false).unwrap();
    let positions64 = mesh.positions().to_vec();
    let positions: Vec<Vec3> = positions64.iter().map(|p| p.as_vec3()).collect();
    let normals: Vec<Vec3> = mesh.vertex_normals().iter().map(|n| n.as_vec3()).collect();
    let n = positions.len();
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let mut dense = vec![0.0; n * BONES];
    for (v, p) in positions64.iter().enumerate() {
        let influences = match v {
            0 => 1,
            1 => 8,
            _ => 1 + rng.below(8),
        };
        let nearest = ((p.y * BONES as f64) as usize).min(BONES - 1);
        let first = nearest
            .saturating_sub(influences / 2)
            .min(BONES - influences);
        let row = &mut dense[v * BONES..(v + 1) * BONES];
        let mut sum = 0.0;
        for w in &mut row[first..first + influences] {
            *w = rng.range(0.2, 1.0);
            sum += *w;
        }
        for w in row.iter_mut() {
            *w /= sum;
        }
    }
    let weights = SkinWeights::from_dense(n, BONES, &dense).unwrap();
    assert_eq!(weights.vertex(0).unwrap().0.len(), 1);
    assert_eq!(weights.vertex(1).unwrap().0.len(), 8);
    Fixture {
        positions,
        normals,
        positions64,
        weights,
    }
}

/// Random rigid bone motions: rotations up to 2.5 rad about random axes (so that some
/// neighbouring bones' quaternions lie in opposite hemispheres), translations up to 0.3.
fn random_rigid_pose(rng: &mut Rng) -> Vec<BoneTransform> {
    (0..BONES)
        .map(|_| BoneTransform {
            rotation: DQuat::from_axis_angle(rng.unit_vector(), rng.range(-2.5, 2.5)),
            translation: rng.unit_vector() * rng.range(0.0, 0.3),
        })
        .collect()
}

fn to_matrices(pose: &[BoneTransform]) -> Vec<Mat4> {
    pose.iter()
        .map(|b| Mat4::from_rotation_translation(b.rotation.as_quat(), b.translation.as_vec3()))
        .collect()
}

/// Random affine bones: non-uniform scale in [0.5, 1.5], a rotation, a translation.
fn random_scaled_pose(rng: &mut Rng) -> Vec<Mat4> {
    (0..BONES)
        .map(|_| {
            let scale = Vec3::new(
                rng.range(0.5, 1.5) as f32,
                rng.range(0.5, 1.5) as f32,
                rng.range(0.5, 1.5) as f32,
            );
            let rotation =
                Quat::from_axis_angle(rng.unit_vector().as_vec3(), rng.range(-2.5, 2.5) as f32);
            let translation = (rng.unit_vector() * rng.range(0.0, 0.3)).as_vec3();
            Mat4::from_scale_rotation_translation(scale, rotation, translation)
        })
        .collect()
}

fn worst_position(gpu: &[SkinnedVertex], reference: &[DVec3]) -> f32 {
    assert_eq!(gpu.len(), reference.len());
    gpu.iter()
        .zip(reference)
        .map(|(g, r)| (g.position() - r.as_vec3()).abs().max_element())
        .fold(0.0, f32::max)
}

fn worst_vertex(gpu: &[SkinnedVertex], cpu: &[SkinnedVertex]) -> (f32, f32) {
    assert_eq!(gpu.len(), cpu.len());
    gpu.iter()
        .zip(cpu)
        .fold((0.0f32, 0.0f32), |(p, n), (g, c)| {
            (
                p.max((g.position() - c.position()).abs().max_element()),
                n.max((g.normal() - c.normal()).abs().max_element()),
            )
        })
}

fn skin_gpu(
    ctx: &GpuContext,
    method: SkinningMethod,
    f: &Fixture,
    bones: &[Mat4],
) -> Vec<SkinnedVertex> {
    let pipeline = SkinningPipeline::new(ctx, method).unwrap();
    let mut mesh =
        SkinnedMeshGpu::new(ctx, &pipeline, &f.positions, &f.normals, &f.weights).unwrap();
    mesh.set_bones(ctx, bones).unwrap();
    mesh.run(ctx).unwrap();
    mesh.read_vertices(ctx).unwrap()
}

#[test]
fn lbs_matches_the_f64_cpu_path_on_random_poses() {
    let Some(ctx) = context() else { return };
    let f = fixture();
    let pipeline = SkinningPipeline::new(&ctx, SkinningMethod::Linear).unwrap();
    let mut mesh =
        SkinnedMeshGpu::new(&ctx, &pipeline, &f.positions, &f.normals, &f.weights).unwrap();
    assert_eq!(mesh.bone_count(), BONES);
    let mut rng = Rng(7);
    // Two frames on the same resident mesh: only the palette changes.
    for frame in 0..2 {
        let pose = random_rigid_pose(&mut rng);
        let bones = to_matrices(&pose);
        mesh.set_bones(&ctx, &bones).unwrap();
        mesh.run(&ctx).unwrap();
        let gpu = mesh.read_vertices(&ctx).unwrap();

        let mut reference = vec![DVec3::ZERO; f.positions.len()];
        rig::linear_blend(&f.positions64, &f.weights, &pose, &mut reference).unwrap();
        let worst = worst_position(&gpu, &reference);
        eprintln!("LBS frame {frame}: positions vs rig::linear_blend {worst:e}");
        assert!(
            worst <= TOLERANCE,
            "frame {frame}: positions differ by {worst}"
        );

        let mut twin = vec![SkinnedVertex::default(); f.positions.len()];
        skin_lbs_cpu(&f.positions, &f.normals, &f.weights, &bones, &mut twin).unwrap();
        let (p, n) = worst_vertex(&gpu, &twin);
        eprintln!("LBS frame {frame}: vs twin, positions {p:e}, normals {n:e}");
        assert!(p <= TOLERANCE && n <= TOLERANCE, "frame {frame}: {p}, {n}");
    }
}

/// LBS normals against a closed form: one bone moves a vertex by `M = [A | t]`, so its
/// normal is `normalize(A^-T n)`; with blended affine bones, the twin.
#[test]
fn lbs_with_scaled_bones_and_normals() {
    let Some(ctx) = context() else { return };
    let f = fixture();
    let bones = random_scaled_pose(&mut Rng(11));
    let gpu = skin_gpu(&ctx, SkinningMethod::Linear, &f, &bones);
    let mut twin = vec![SkinnedVertex::default(); f.positions.len()];
    skin_lbs_cpu(&f.positions, &f.normals, &f.weights, &bones, &mut twin).unwrap();
    let (p, n) = worst_vertex(&gpu, &twin);
    eprintln!("LBS scaled: vs twin, positions {p:e}, normals {n:e}");
    assert!(p <= TOLERANCE && n <= TOLERANCE, "{p}, {n}");

    // Vertex 0 has one influence: the bone's own affine map and inverse transpose.
    let (ids, _) = f.weights.vertex(0).unwrap();
    let m = bones[ids[0] as usize].as_dmat4();
    let a = DMat3::from_mat4(m);
    let want_p = m.transform_point3(f.positions64[0]);
    let want_n = (a.inverse().transpose() * f.normals[0].as_dvec3()).normalize();
    assert!((gpu[0].position().as_dvec3() - want_p).abs().max_element() <= 1e-5);
    assert!((gpu[0].normal().as_dvec3() - want_n).abs().max_element() <= 1e-5);
}

#[test]
fn dqs_matches_the_f64_cpu_path_on_random_poses() {
    let Some(ctx) = context() else { return };
    let f = fixture();
    let pipeline = SkinningPipeline::new(&ctx, SkinningMethod::DualQuaternion).unwrap();
    let mut mesh =
        SkinnedMeshGpu::new(&ctx, &pipeline, &f.positions, &f.normals, &f.weights).unwrap();
    let mut rng = Rng(13);
    for frame in 0..2 {
        let pose = random_rigid_pose(&mut rng);
        let bones = to_matrices(&pose);
        mesh.set_bones(&ctx, &bones).unwrap();
        mesh.run(&ctx).unwrap();
        let gpu = mesh.read_vertices(&ctx).unwrap();

        let mut reference = vec![DVec3::ZERO; f.positions.len()];
        rig::dual_quaternion(&f.positions64, &f.weights, &pose, &mut reference).unwrap();
        let worst = worst_position(&gpu, &reference);
        eprintln!("DQS frame {frame}: positions vs rig::dual_quaternion {worst:e}");
        assert!(
            worst <= TOLERANCE,
            "frame {frame}: positions differ by {worst}"
        );

        let mut twin = vec![SkinnedVertex::default(); f.positions.len()];
        skin_dqs_cpu(&f.positions, &f.normals, &f.weights, &bones, &mut twin).unwrap();
        let (p, n) = worst_vertex(&gpu, &twin);
        eprintln!("DQS frame {frame}: vs twin, positions {p:e}, normals {n:e}");
        assert!(p <= TOLERANCE && n <= TOLERANCE, "frame {frame}: {p}, {n}");
    }
}

/// Two-phase DQS (Kavan et al. 2008) with non-uniformly scaled bones against an
/// oracle assembled here: `S_b = R_b^T A_b` with `R_b` the polar rotation, each vertex
/// moved to `(sum_b w_b S_b) x`, then `rig::dual_quaternion` with the rigid parts.
#[test]
fn dqs_two_phase_scale_matches_the_oracle() {
    let Some(ctx) = context() else { return };
    let f = fixture();
    let bones = random_scaled_pose(&mut Rng(17));
    let gpu = skin_gpu(&ctx, SkinningMethod::DualQuaternion, &f, &bones);

    let mut rigid = Vec::new();
    let mut scales = Vec::new();
    for m in &bones {
        let m = m.as_dmat4();
        let a = DMat3::from_mat4(m);
        let r = closest_rotation(a);
        rigid.push(BoneTransform {
            rotation: DQuat::from_mat3(&r),
            translation: m.w_axis.truncate(),
        });
        scales.push(r.transpose() * a);
    }
    let scaled: Vec<DVec3> = (0..f.positions.len())
        .map(|v| {
            let (ids, ws) = f.weights.vertex(v).unwrap();
            let s = ids
                .iter()
                .zip(ws)
                .fold(DMat3::ZERO, |s, (&b, &w)| s + scales[b as usize] * w);
            s * f.positions64[v]
        })
        .collect();
    let mut reference = vec![DVec3::ZERO; f.positions.len()];
    rig::dual_quaternion(&scaled, &f.weights, &rigid, &mut reference).unwrap();
    let worst = worst_position(&gpu, &reference);
    eprintln!("DQS scaled: positions vs two-phase oracle {worst:e}");
    assert!(worst <= TOLERANCE, "positions differ by {worst}");

    let mut twin = vec![SkinnedVertex::default(); f.positions.len()];
    skin_dqs_cpu(&f.positions, &f.normals, &f.weights, &bones, &mut twin).unwrap();
    let (p, n) = worst_vertex(&gpu, &twin);
    eprintln!("DQS scaled: vs twin, positions {p:e}, normals {n:e}");
    assert!(p <= TOLERANCE && n <= TOLERANCE, "{p}, {n}");

    // A vertex with one influence moves by its bone's matrix exactly (scale included).
    let (ids, _) = f.weights.vertex(0).unwrap();
    let m = bones[ids[0] as usize].as_dmat4();
    let want = m.transform_point3(f.positions64[0]);
    assert!((gpu[0].position().as_dvec3() - want).abs().max_element() <= 1e-5);
}

/// One motion for every bone: rigid motions (and a uniformly scaled one for DQS, and
/// any affine one for LBS) are reproduced exactly, normals rotated.
#[test]
fn one_motion_for_all_bones_is_reproduced() {
    let Some(ctx) = context() else { return };
    let f = fixture();
    let rotation = Quat::from_axis_angle(Vec3::new(1.0, 2.0, -3.0).normalize(), 2.2);
    let translation = Vec3::new(0.3, -0.25, 0.1);
    for (label, scale) in [("rigid", 1.0f32), ("uniform scale 1.3", 1.3)] {
        let m = Mat4::from_scale_rotation_translation(Vec3::splat(scale), rotation, translation);
        let bones = vec![m; BONES];
        for method in [SkinningMethod::Linear, SkinningMethod::DualQuaternion] {
            let gpu = skin_gpu(&ctx, method, &f, &bones);
            let (mut wp, mut wn) = (0.0f32, 0.0f32);
            for (v, g) in gpu.iter().enumerate() {
                let want_p = m.as_dmat4().transform_point3(f.positions64[v]);
                let want_n = rotation.as_dquat() * f.normals[v].as_dvec3().normalize();
                wp = wp.max((g.position().as_dvec3() - want_p).abs().max_element() as f32);
                wn = wn.max((g.normal().as_dvec3() - want_n).abs().max_element() as f32);
            }
            eprintln!("{method:?}, {label}: positions {wp:e}, normals {wn:e}");
            assert!(wp <= TOLERANCE, "{method:?} {label}: positions {wp}");
            assert!(wn <= TOLERANCE, "{method:?} {label}: normals {wn}");
        }
    }
}

/// The candy wrapper (Kavan et al. 2008, figure 1): a near half twist about the bone axis
/// collapses the LBS mid-ring towards the axis, while DQS keeps its radius (a closed
/// form: the blended rotation is a rotation about the axis).
#[test]
fn dqs_keeps_the_radius_under_a_twist() {
    let Some(ctx) = context() else { return };
    let mesh = generate::cylinder(0.2, 1.0, 32, 20, false).unwrap();
    let positions: Vec<Vec3> = mesh.positions().iter().map(|p| p.as_vec3()).collect();
    let normals: Vec<Vec3> = mesh.vertex_normals().iter().map(|n| n.as_vec3()).collect();
    let mut dense = Vec::new();
    for p in mesh.positions() {
        let w = ((p.y - 0.25) / 0.5).clamp(0.0, 1.0);
        dense.extend([1.0 - w, w]);
    }
    let weights = SkinWeights::from_dense(positions.len(), 2, &dense).unwrap();
    let twist = Mat4::from_rotation_y(std::f32::consts::PI * 0.95);
    let bones = [Mat4::IDENTITY, twist];
    let mid: Vec<usize> = (0..positions.len())
        .filter(|&v| (positions[v].y - 0.5).abs() < 1e-6)
        .collect();
    assert_eq!(mid.len(), 32);
    let radius = |v: &SkinnedVertex| (v.position[0].powi(2) + v.position[2].powi(2)).sqrt();
    for method in [SkinningMethod::Linear, SkinningMethod::DualQuaternion] {
        let pipeline = SkinningPipeline::new(&ctx, method).unwrap();
        let mut gpu_mesh =
            SkinnedMeshGpu::new(&ctx, &pipeline, &positions, &normals, &weights).unwrap();
        gpu_mesh.set_bones(&ctx, &bones).unwrap();
        gpu_mesh.run(&ctx).unwrap();
        let gpu = gpu_mesh.read_vertices(&ctx).unwrap();
        for &v in &mid {
            let r = radius(&gpu[v]);
            match method {
                // cos(0.95 pi / 2) = 0.078: LBS scales the mid ring by that factor.
                SkinningMethod::Linear => {
                    assert!((r - 0.2 * (0.475 * std::f32::consts::PI).cos()).abs() <= 1e-5)
                }
                SkinningMethod::DualQuaternion => assert!((r - 0.2).abs() <= 1e-5, "{r}"),
            }
        }
    }
}

/// Sparse morph targets (some with normal deltas, some without), fractional and
/// negative weights; the targets cover overlapping random subsets of the vertices.
fn morph_targets(f: &Fixture) -> Vec<SparseMorphTarget> {
    let mut rng = Rng(23);
    (0..5)
        .map(|t| {
            let mut target = SparseMorphTarget::default();
            for v in 0..f.positions.len() {
                if rng.below(10) < 3 {
                    target.indices.push(v as u32);
                    target
                        .position_deltas
                        .push((rng.unit_vector() * rng.range(0.0, 0.1)).as_vec3());
                    if t % 2 == 0 {
                        target
                            .normal_deltas
                            .push((rng.unit_vector() * rng.range(0.0, 0.5)).as_vec3());
                    }
                }
            }
            target
        })
        .collect()
}

#[test]
fn blendshapes_match_the_cpu_twin() {
    let Some(ctx) = context() else { return };
    let f = fixture();
    let targets = morph_targets(&f);
    let pipeline = BlendshapePipeline::new(&ctx).unwrap();
    let mut mesh =
        BlendshapeMeshGpu::new(&ctx, &pipeline, &f.positions, &f.normals, &targets).unwrap();
    assert_eq!(mesh.target_count(), targets.len());

    // Before any weights: the base mesh (normals renormalized).
    mesh.run(&ctx).unwrap();
    let gpu = mesh.read_vertices(&ctx).unwrap();
    for (v, g) in gpu.iter().enumerate() {
        assert_eq!(g.position(), f.positions[v]);
        assert!((g.normal() - f.normals[v].normalize()).length() <= TOLERANCE);
    }

    for weights in [[0.3, -0.7, 1.25, 0.5, -0.1], [-1.5, 0.0, 0.25, 2.0, 0.75]] {
        mesh.set_weights(&ctx, &weights).unwrap();
        mesh.run(&ctx).unwrap();
        let gpu = mesh.read_vertices(&ctx).unwrap();
        let mut cpu = vec![SkinnedVertex::default(); f.positions.len()];
        blend_shapes_cpu(&f.positions, &f.normals, &targets, &weights, &mut cpu).unwrap();
        let (p, n) = worst_vertex(&gpu, &cpu);
        eprintln!("blendshapes {weights:?}: positions {p:e}, normals {n:e}");
        assert!(p <= TOLERANCE && n <= TOLERANCE, "{p}, {n}");
        // The weights change something: the comparison is not base against base.
        let moved = gpu
            .iter()
            .zip(&f.positions)
            .filter(|(g, p)| (g.position() - **p).length() > 1e-3)
            .count();
        assert!(moved > f.positions.len() / 4, "only {moved} vertices moved");
    }
}

/// Morph, then skin, on the GPU in one command encoder (the skinning pass reads the
/// blendshape output buffer), against the CPU twins chained on the CPU.
#[test]
fn morph_then_skin_chains_on_the_gpu() {
    let Some(ctx) = context() else { return };
    let f = fixture();
    let targets = morph_targets(&f);
    let weights = [0.8, -0.4, 0.6, 1.1, -0.3];
    let pose = random_rigid_pose(&mut Rng(29));
    let bones = to_matrices(&pose);

    let morph_pipeline = BlendshapePipeline::new(&ctx).unwrap();
    let mut morph =
        BlendshapeMeshGpu::new(&ctx, &morph_pipeline, &f.positions, &f.normals, &targets).unwrap();
    morph.set_weights(&ctx, &weights).unwrap();

    let mut morphed = vec![SkinnedVertex::default(); f.positions.len()];
    blend_shapes_cpu(&f.positions, &f.normals, &targets, &weights, &mut morphed).unwrap();
    let morphed_p: Vec<Vec3> = morphed.iter().map(|v| v.position()).collect();
    let morphed_n: Vec<Vec3> = morphed.iter().map(|v| v.normal()).collect();

    for method in [SkinningMethod::Linear, SkinningMethod::DualQuaternion] {
        let pipeline = SkinningPipeline::new(&ctx, method).unwrap();
        let mut skin = SkinnedMeshGpu::from_vertex_buffer(
            &ctx,
            &pipeline,
            morph.output_buffer(),
            morph.vertex_count(),
            &f.weights,
        )
        .unwrap();
        assert!(skin.reads_external_input());
        skin.set_bones(&ctx, &bones).unwrap();
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        morph.dispatch(&mut encoder);
        skin.dispatch(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
        let gpu = skin.read_vertices(&ctx).unwrap();

        let mut cpu = vec![SkinnedVertex::default(); f.positions.len()];
        match method {
            SkinningMethod::Linear => {
                skin_lbs_cpu(&morphed_p, &morphed_n, &f.weights, &bones, &mut cpu)
            }
            SkinningMethod::DualQuaternion => {
                skin_dqs_cpu(&morphed_p, &morphed_n, &f.weights, &bones, &mut cpu)
            }
        }
        .unwrap();
        let (p, n) = worst_vertex(&gpu, &cpu);
        eprintln!("morph then {method:?}: positions {p:e}, normals {n:e}");
        assert!(p <= TOLERANCE && n <= TOLERANCE, "{method:?}: {p}, {n}");

        // Positions also against the f64 rig path applied to the morphed mesh.
        let morphed64: Vec<DVec3> = morphed_p.iter().map(|p| p.as_dvec3()).collect();
        let mut reference = vec![DVec3::ZERO; f.positions.len()];
        match method {
            SkinningMethod::Linear => {
                rig::linear_blend(&morphed64, &f.weights, &pose, &mut reference)
            }
            SkinningMethod::DualQuaternion => {
                rig::dual_quaternion(&morphed64, &f.weights, &pose, &mut reference)
            }
        }
        .unwrap();
        let worst = worst_position(&gpu, &reference);
        assert!(worst <= TOLERANCE, "{method:?}: positions vs rig {worst}");
    }
}

#[test]
fn output_is_a_drawable_vertex_buffer() {
    let Some(ctx) = context() else { return };
    let f = fixture();
    let pipeline = SkinningPipeline::new(&ctx, SkinningMethod::Linear).unwrap();
    let mesh = SkinnedMeshGpu::new(&ctx, &pipeline, &f.positions, &f.normals, &f.weights).unwrap();
    let usage = mesh.output_buffer().usage();
    assert!(usage.contains(
        wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC
    ));
    assert_eq!(
        mesh.output_buffer().size(),
        f.positions.len() as u64 * SkinnedVertex::STRIDE
    );
    let layout = SkinnedVertex::buffer_layout();
    assert_eq!(layout.array_stride, 24);
    assert_eq!(layout.attributes[1].offset, 12);
    // Identity palette before the first set_bones: the rest pose.
    mesh.run(&ctx).unwrap();
    let gpu = mesh.read_vertices(&ctx).unwrap();
    assert_eq!(gpu[5].position(), f.positions[5]);
}

/// A minimal render shader for [`skinned_output_draws_as_a_vertex_buffer`]: the vertex's
/// position goes straight to clip space, its normal to the colour.
const DRAW_WGSL: &str = "
struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec3<f32>,
}
@vertex
fn vs(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>) -> VertexOut {
    var out: VertexOut;
    out.clip = vec4<f32>(position.xy, 0.5, 1.0);
    out.color = normal * 0.5 + vec3<f32>(0.5);
    return out;
}
@fragment
fn fs(input: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(input.color, 1.0);
}
";

/// The skinning output, bound as a vertex buffer with [`SkinnedVertex::buffer_layout`]
/// (the app's `MeshVertex` layout), draws each skinned vertex as a point at the pixel
/// of its CPU-skinned position, coloured by its CPU-skinned normal: both attributes are
/// where a renderer looks for them.
#[test]
fn skinned_output_draws_as_a_vertex_buffer() {
    let Some(ctx) = context() else { return };
    const SIZE: u32 = 64;
    // Pixel centres in normalized device coordinates (y up, row 0 at the top).
    let ndc = |col: u32, row: u32| {
        Vec3::new(
            (col as f32 + 0.5) * 2.0 / SIZE as f32 - 1.0,
            1.0 - (row as f32 + 0.5) * 2.0 / SIZE as f32,
            0.0,
        )
    };
    let positions = vec![ndc(10, 20), ndc(40, 12), ndc(33, 50), ndc(5, 5)];
    let normals = vec![
        Vec3::new(1.0, 2.0, 3.0).normalize(),
        Vec3::new(-1.0, 0.5, 0.2).normalize(),
        Vec3::Z,
        Vec3::new(0.3, -0.9, 0.1).normalize(),
    ];
    let weights = SkinWeights::from_dense(4, 1, &[1.0; 4]).unwrap();
    // A quarter turn about z and a shift by whole pixels keep pixel centres on centres.
    let bone = Mat4::from_rotation_translation(
        Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        Vec3::new(8.0 * 2.0 / SIZE as f32, -4.0 * 2.0 / SIZE as f32, 0.0),
    );
    let pipeline = SkinningPipeline::new(&ctx, SkinningMethod::Linear).unwrap();
    let mut mesh = SkinnedMeshGpu::new(&ctx, &pipeline, &positions, &normals, &weights).unwrap();
    mesh.set_bones(&ctx, &[bone]).unwrap();
    let mut expected = vec![SkinnedVertex::default(); 4];
    skin_lbs_cpu(&positions, &normals, &weights, &[bone], &mut expected).unwrap();

    let device = &ctx.device;
    let format = wgpu::TextureFormat::Rgba8Unorm;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("draw skinned points"),
        source: wgpu::ShaderSource::Wgsl(DRAW_WGSL.into()),
    });
    let render = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("draw skinned points"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[Some(SkinnedVertex::buffer_layout())],
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::PointList,
            ..Default::default()
        },
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("points target"),
        size: wgpu::Extent3d {
            width: SIZE,
            height: SIZE,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = texture.create_view(&Default::default());
    let row_bytes = 4 * SIZE;
    let pixels = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("points pixels"),
        size: u64::from(row_bytes * SIZE),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    mesh.dispatch(&mut encoder);
    {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("draw skinned points"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&render);
        pass.set_vertex_buffer(0, mesh.output_buffer().slice(..));
        pass.draw(0..4, 0..1);
    }
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &pixels,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row_bytes),
                rows_per_image: Some(SIZE),
            },
        },
        wgpu::Extent3d {
            width: SIZE,
            height: SIZE,
            depth_or_array_layers: 1,
        },
    );
    ctx.queue.submit([encoder.finish()]);
    let image: Vec<u8> = ctx
        .read_buffer(&pixels, (row_bytes * SIZE) as usize)
        .unwrap();

    let lit = image.chunks(4).filter(|p| p[3] != 0).count();
    assert_eq!(lit, 4, "expected exactly one lit pixel per vertex");
    for (v, e) in expected.iter().enumerate() {
        let col = ((e.position[0] + 1.0) * 0.5 * SIZE as f32).floor() as usize;
        let row = ((1.0 - e.position[1]) * 0.5 * SIZE as f32).floor() as usize;
        let pixel = &image[4 * (row * SIZE as usize + col)..][..4];
        assert_eq!(pixel[3], 255, "vertex {v}: pixel ({col}, {row}) not drawn");
        for (c, (&n, &byte)) in e.normal.iter().zip(pixel).enumerate() {
            let want = n * 0.5 + 0.5;
            let got = f32::from(byte) / 255.0;
            assert!(
                (got - want).abs() <= 1.5 / 255.0,
                "vertex {v}, channel {c}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let Some(ctx) = context() else { return };
    let f = fixture();
    let pipeline = SkinningPipeline::new(&ctx, SkinningMethod::DualQuaternion).unwrap();
    let short = &f.positions[..10];
    assert!(matches!(
        SkinnedMeshGpu::new(&ctx, &pipeline, short, &f.normals[..10], &f.weights),
        Err(Error::DimensionMismatch { .. })
    ));
    let mut nan = f.positions.clone();
    nan[3].y = f32::NAN;
    assert!(matches!(
        SkinnedMeshGpu::new(&ctx, &pipeline, &nan, &f.normals, &f.weights),
        Err(Error::NonFinite {
            what: "rest_positions",
            index: 3
        })
    ));
    let mut mesh =
        SkinnedMeshGpu::new(&ctx, &pipeline, &f.positions, &f.normals, &f.weights).unwrap();
    assert!(matches!(
        mesh.set_bones(&ctx, &[Mat4::IDENTITY; 3]),
        Err(Error::DimensionMismatch { .. })
    ));
    let mut bones = vec![Mat4::IDENTITY; BONES];
    bones[42].w_axis.x = f32::INFINITY;
    assert!(matches!(
        mesh.set_bones(&ctx, &bones),
        Err(Error::NonFinite {
            what: "bones",
            index: 42
        })
    ));

    let morph_pipeline = BlendshapePipeline::new(&ctx).unwrap();
    let small =
        BlendshapeMeshGpu::new(&ctx, &morph_pipeline, short, &f.normals[..10], &[]).unwrap();
    assert!(matches!(
        SkinnedMeshGpu::from_vertex_buffer(
            &ctx,
            &pipeline,
            small.output_buffer(),
            f.positions.len(),
            &f.weights
        ),
        Err(Error::InvalidParameter { name: "input", .. })
    ));
    let targets = morph_targets(&f);
    let mut morph =
        BlendshapeMeshGpu::new(&ctx, &morph_pipeline, &f.positions, &f.normals, &targets).unwrap();
    assert!(matches!(
        morph.set_weights(&ctx, &[1.0]),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        morph.set_weights(&ctx, &[0.0, 0.0, f32::NAN, 0.0, 0.0]),
        Err(Error::NonFinite {
            what: "weights",
            index: 2
        })
    ));
    let bad = SparseMorphTarget {
        indices: vec![u32::MAX],
        position_deltas: vec![Vec3::X],
        normal_deltas: vec![],
    };
    assert!(matches!(
        BlendshapeMeshGpu::new(&ctx, &morph_pipeline, &f.positions, &f.normals, &[bad]),
        Err(Error::InvalidParameter {
            name: "targets",
            ..
        })
    ));
}

// ---------------------------------------------------------------------------------------
// Layouts (naga, no GPU needed).

#[test]
fn mirrors_match_the_wgsl_layouts() {
    use std::mem::{offset_of, size_of};
    for source in [skinning::LBS_SOURCE, skinning::DQS_SOURCE] {
        let (size, members) = wgsl_struct(source, "SkinParams");
        assert_eq!(size, size_of::<SkinParams>());
        assert_eq!(members[0], ("vertex_count".into(), 0));
        assert_eq!(members[1].1 as usize, offset_of!(SkinParams, bone_count));
        assert_eq!(wgsl_workgroup_size(source), skinning::WORKGROUP_SIZE);
    }
    let (size, members) = wgsl_struct(skinning::LBS_SOURCE, "LbsBone");
    assert_eq!(size, size_of::<LbsBone>());
    assert_eq!(members[0].1, 0);

    let (size, members) = wgsl_struct(skinning::DQS_SOURCE, "DqsBone");
    assert_eq!(size, size_of::<DqsBone>());
    let names: Vec<&str> = members.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["real", "dual", "scale0", "scale1", "scale2"]);
    assert_eq!(members[0].1 as usize, offset_of!(DqsBone, real));
    assert_eq!(members[1].1 as usize, offset_of!(DqsBone, dual));
    for (k, (_, offset)) in members[2..].iter().enumerate() {
        assert_eq!(*offset as usize, offset_of!(DqsBone, scale) + 16 * k);
    }

    let (size, members) = wgsl_struct(blendshape::SOURCE, "MorphParams");
    assert_eq!(size, size_of::<MorphParams>());
    assert_eq!(members[1].1 as usize, offset_of!(MorphParams, target_count));
    let (size, members) = wgsl_struct(blendshape::SOURCE, "MorphDelta");
    assert_eq!(size, size_of::<MorphDelta>());
    assert_eq!(members[0].1 as usize, offset_of!(MorphDelta, target_index));
    assert_eq!(members[1].1 as usize, offset_of!(MorphDelta, position));
    assert_eq!(members[4].1 as usize, offset_of!(MorphDelta, normal));
    assert_eq!(
        wgsl_workgroup_size(blendshape::SOURCE),
        blendshape::WORKGROUP_SIZE
    );
}
