//! The mass-spring kernels (`springs_explicit.wgsl`, `xpbd_cloth.wgsl`) on a real wgpu
//! adapter (lavapipe in CI) against the f64 [`MassSpringSimulation`] of `sinew_solver::sim` and the
//! kernels' f32 CPU twins, their `#[repr(C)]` mirrors against naga's layout of the WGSL,
//! and their refusals of bad input.
//!
//! Tolerances (positions, metres, on a 1 m cloth):
//! - f32 (GPU or twin) against the f64 simulator: 1e-4, the figure the GPU issue asks of
//!   XPBD after 100 steps. The f32 runs start from the f64 state rounded to f32 (relative
//!   6e-8) and round each of the few dozen operations of a particle update (relative
//!   6e-8 each); over 100 steps of a damped, stable scheme that accumulates to a few 1e-6,
//!   so 1e-4 leaves a factor of about 30 for the growth of perturbations in the dynamics.
//! - GPU against the f32 twin: 1e-5. Both round in f32 in the same order; they differ
//!   only where the driver fuses a multiply-add or rounds `sqrt` and division within the
//!   2.5 ulp WGSL allows, a few 1e-8 per step.

use sinew_testsupport::gpu;

use glam::{DVec3, Vec3};
use gpu::{context, wgsl_struct, wgsl_workgroup_size};
use sinew_solver::Error;
use sinew_solver::gpu::springs::{
    self, ColourRange, DistanceConstraint, ExplicitSprings, ExplicitSpringsGpu, GpuCollider,
    GpuHandleTarget, Incidence, SpringParams, XpbdCloth, XpbdClothGpu, XpbdParams,
};
use sinew_solver::sim::{
    ClothParams, Collider, HandleTarget, MassSpringIntegrator, MassSpringSimulation,
    MassSpringStepOptions, MassSpringSystem, Shape, cloth_grid, grid_corner, pin_grid_corners,
};

/// f32 against f64, after the steps of each test (see the module documentation).
const F32_VS_F64: f64 = 1e-4;
/// GPU against the f32 CPU twin.
const GPU_VS_TWIN: f32 = 1e-5;

/// A `size` x `size` cloth of 1 m, horizontal (in the xz plane), pinned at its two
/// top corners, so it falls and swings about them under gravity.
fn pinned_cloth(size: usize, params: &ClothParams) -> MassSpringSystem {
    let mut cloth = cloth_grid(size, size, 1.0, 1.0, params).unwrap();
    for p in cloth.particles.pos.iter_mut() {
        *p = DVec3::new(p.x, 0.0, p.y);
    }
    cloth.particles.prev_pos = cloth.particles.pos.clone();
    pin_grid_corners(&mut cloth, size, size, &["top-left", "top-right"]).unwrap();
    cloth.environment.drag = 0.01;
    cloth
}

/// Largest distance between corresponding f32 and f64 positions.
fn max_error_f64(a: &[Vec3], b: &[DVec3]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(a, b)| a.as_dvec3().distance(*b))
        .fold(0.0, f64::max)
}

/// Largest distance between corresponding positions.
fn max_error(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max)
}

/// Largest displacement of any particle from `start` (the motion the comparison is
/// measured against: it must be far above the tolerance).
fn max_motion(start: &[DVec3], end: &[DVec3]) -> f64 {
    start
        .iter()
        .zip(end)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max)
}

// ---------------------------------------------------------------------------------------
// Layouts (naga, no GPU needed).

/// Asserts that the WGSL struct's members sit at `expected` (name, Rust offset) and its
/// size is `size`.
fn assert_layout(source: &str, name: &str, size: usize, expected: &[(&str, usize)]) {
    let (wgsl_size, members) = wgsl_struct(source, name);
    assert_eq!(wgsl_size, size, "size of {name}");
    let got: Vec<(&str, usize)> = members
        .iter()
        .filter(|(n, _)| !n.starts_with('_'))
        .map(|(n, o)| (n.as_str(), *o as usize))
        .collect();
    assert_eq!(got, expected, "members of {name}");
}

/// Both kernels parse and validate (naga, all checks), and the XPBD file has its three
/// entry points, each with the workgroup size of the constant.
#[test]
fn kernels_validate() {
    for source in [springs::EXPLICIT_SOURCE, springs::XPBD_SOURCE] {
        let module = naga::front::wgsl::parse_str(source).unwrap();
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{}", e.emit_to_string(source)));
        for entry in &module.entry_points {
            assert_eq!(entry.workgroup_size, [springs::WORKGROUP_SIZE, 1, 1]);
        }
    }
    let module = naga::front::wgsl::parse_str(springs::XPBD_SOURCE).unwrap();
    let names: Vec<&str> = module
        .entry_points
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(
        names,
        [
            "drive_handles",
            "predict",
            "project",
            "update_velocity",
            "collide",
            "settle_handles"
        ]
    );
}

#[test]
fn mirrors_match_the_wgsl_layouts() {
    use std::mem::{offset_of, size_of};
    assert_layout(
        springs::EXPLICIT_SOURCE,
        "SpringParams",
        size_of::<SpringParams>(),
        &[
            ("gravity", offset_of!(SpringParams, gravity)),
            ("drag", offset_of!(SpringParams, drag)),
            ("wind", offset_of!(SpringParams, wind)),
            ("h", offset_of!(SpringParams, h)),
            ("particle_count", offset_of!(SpringParams, particle_count)),
        ],
    );
    assert_layout(
        springs::EXPLICIT_SOURCE,
        "Incidence",
        size_of::<Incidence>(),
        &[
            ("other", offset_of!(Incidence, other)),
            ("rest", offset_of!(Incidence, rest)),
            ("stiffness", offset_of!(Incidence, stiffness)),
            ("damping", offset_of!(Incidence, damping)),
        ],
    );
    assert_layout(
        springs::XPBD_SOURCE,
        "XpbdParams",
        size_of::<XpbdParams>(),
        &[
            ("gravity", offset_of!(XpbdParams, gravity)),
            ("drag", offset_of!(XpbdParams, drag)),
            ("wind", offset_of!(XpbdParams, wind)),
            ("h", offset_of!(XpbdParams, h)),
            ("particle_count", offset_of!(XpbdParams, particle_count)),
            ("constraint_count", offset_of!(XpbdParams, constraint_count)),
            ("inv_h", offset_of!(XpbdParams, inv_h)),
            ("inv_h2", offset_of!(XpbdParams, inv_h2)),
            ("collider_count", offset_of!(XpbdParams, collider_count)),
            ("handle_count", offset_of!(XpbdParams, handle_count)),
        ],
    );
    assert_layout(
        springs::XPBD_SOURCE,
        "Collider",
        size_of::<GpuCollider>(),
        &[
            ("a", offset_of!(GpuCollider, a)),
            ("kind", offset_of!(GpuCollider, kind)),
            ("b", offset_of!(GpuCollider, b)),
            ("radius", offset_of!(GpuCollider, radius)),
            ("restitution", offset_of!(GpuCollider, restitution)),
            ("friction", offset_of!(GpuCollider, friction)),
        ],
    );
    assert_layout(
        springs::XPBD_SOURCE,
        "HandleTarget",
        size_of::<GpuHandleTarget>(),
        &[
            ("position", offset_of!(GpuHandleTarget, position)),
            ("particle", offset_of!(GpuHandleTarget, particle)),
        ],
    );
    assert_layout(
        springs::XPBD_SOURCE,
        "ColourRange",
        size_of::<ColourRange>(),
        &[
            ("offset", offset_of!(ColourRange, offset)),
            ("count", offset_of!(ColourRange, count)),
        ],
    );
    assert_layout(
        springs::XPBD_SOURCE,
        "DistanceConstraint",
        size_of::<DistanceConstraint>(),
        &[
            ("i", offset_of!(DistanceConstraint, i)),
            ("j", offset_of!(DistanceConstraint, j)),
            ("rest", offset_of!(DistanceConstraint, rest)),
            ("compliance", offset_of!(DistanceConstraint, compliance)),
            ("damping", offset_of!(DistanceConstraint, damping)),
            ("enabled", offset_of!(DistanceConstraint, enabled)),
        ],
    );
    // Positions and velocities are array<vec4<f32>>: 16 bytes, glam's Vec4.
    assert_eq!(size_of::<glam::Vec4>(), 16);
    for source in [springs::EXPLICIT_SOURCE, springs::XPBD_SOURCE] {
        assert_eq!(wgsl_workgroup_size(source), springs::WORKGROUP_SIZE);
    }
}

// ---------------------------------------------------------------------------------------
// The f32 models and twins against the f64 simulator (no GPU needed).

/// The XPBD model uses the CPU solver's colours: every spring once, colours contiguous
/// and covering the sweep, no particle twice in a colour.
#[test]
fn xpbd_model_uses_independent_colours_covering_every_spring() {
    let cloth = pinned_cloth(16, &ClothParams::default());
    let model = XpbdCloth::new(&cloth, 1.0 / 240.0, 2).unwrap();
    assert_eq!(model.constraints.len(), cloth.springs.len());
    let mut next = 0;
    let mut seen_springs = std::collections::HashSet::new();
    for colour in &model.colours {
        assert_eq!(colour.offset, next);
        next += colour.count;
        let mut seen = vec![false; cloth.len()];
        for con in &model.constraints[colour.offset as usize..next as usize] {
            for p in [con.i, con.j] {
                assert!(!seen[p as usize], "particle {p} twice in a colour");
                seen[p as usize] = true;
            }
            assert!(seen_springs.insert((con.i.min(con.j), con.i.max(con.j))));
        }
    }
    assert_eq!(next as usize, cloth.springs.len());
    assert!(model.colours.len() >= 12);
}

/// The XPBD cloth: 16 x 16 particles of 1/256 kg (1 kg in all), default stiffnesses.
fn xpbd_cloth() -> MassSpringSystem {
    pinned_cloth(
        16,
        &ClothParams {
            mass: 1.0 / 256.0,
            ..Default::default()
        },
    )
}

/// Settings of the XPBD comparisons: 100 steps of 1/60 s, 4 substeps, 2 iterations.
fn xpbd_settings() -> MassSpringStepOptions {
    MassSpringStepOptions {
        dt: 1.0 / 60.0,
        substeps: 4,
        iterations: 2,
        ..Default::default()
    }
}

/// The f64 reference: the CPU XPBD simulator, `steps` steps.
fn xpbd_reference(cloth: MassSpringSystem, steps: usize) -> Vec<DVec3> {
    let mut sim =
        MassSpringSimulation::new(cloth, MassSpringIntegrator::Xpbd, xpbd_settings()).unwrap();
    for _ in 0..steps {
        sim.step().unwrap();
    }
    sim.system.particles.pos.clone()
}

#[test]
fn xpbd_twin_matches_the_f64_simulator_after_100_steps() {
    let cloth = xpbd_cloth();
    let start = cloth.particles.pos.clone();
    let settings = xpbd_settings();
    let mut model = XpbdCloth::new(&cloth, settings.h(), settings.iterations).unwrap();
    model.substep_cpu(100 * settings.substeps).unwrap();
    let reference = xpbd_reference(cloth, 100);
    let error = max_error_f64(&model.positions(), &reference);
    let motion = max_motion(&start, &reference);
    eprintln!("XPBD f32 twin vs f64 simulator: max error {error:.3e} m, motion {motion:.3} m");
    assert!(motion > 0.3, "the cloth should swing down, moved {motion}");
    assert!(error < F32_VS_F64, "error {error:e}");
}

/// Step size of the explicit comparisons: half the critical step `2 / omega_max`.
fn explicit_h(cloth: &MassSpringSystem) -> f64 {
    0.5 * cloth.critical_time_step()
}

/// The f64 reference: the CPU symplectic Euler simulator, `steps` steps of `h`.
fn explicit_reference(cloth: MassSpringSystem, h: f64, steps: usize) -> Vec<DVec3> {
    let settings = MassSpringStepOptions {
        dt: h,
        ..Default::default()
    };
    let mut sim =
        MassSpringSimulation::new(cloth, MassSpringIntegrator::SymplecticEuler, settings).unwrap();
    for _ in 0..steps {
        sim.step().unwrap();
    }
    sim.system.particles.pos.clone()
}

fn explicit_cloth() -> MassSpringSystem {
    let mut cloth = pinned_cloth(
        12,
        &ClothParams {
            mass: 0.01,
            ..Default::default()
        },
    );
    cloth.environment.wind = DVec3::new(0.5, 0.0, 0.2);
    // A reproducible, non-smooth initial velocity field, so that every spring works.
    for i in 0..cloth.len() {
        if !cloth.particles.is_pinned(i) {
            let k = i as f64;
            cloth.particles.vel[i] =
                DVec3::new((1.7 * k).sin(), (2.3 * k).cos(), (0.9 * k).sin()) * 2.0;
        }
    }
    cloth
}

#[test]
fn explicit_twin_matches_the_f64_simulator_after_50_steps() {
    let cloth = explicit_cloth();
    let h = explicit_h(&cloth);
    let start = cloth.particles.pos.clone();
    let mut model = ExplicitSprings::new(&cloth, h).unwrap();
    model.step_cpu(50).unwrap();
    let reference = explicit_reference(cloth, h, 50);
    let error = max_error_f64(&model.positions(), &reference);
    let motion = max_motion(&start, &reference);
    eprintln!(
        "explicit f32 twin vs f64 simulator (h = {h:.3e} s): max error {error:.3e} m, motion {motion:.3e} m"
    );
    assert!(motion > 100.0 * F32_VS_F64, "motion {motion}");
    assert!(error < F32_VS_F64, "error {error:e}");
}

// ---------------------------------------------------------------------------------------
// GPU against the twins and the f64 simulator.

#[test]
fn gpu_xpbd_matches_the_cpu_after_100_steps() {
    let Some(ctx) = context() else { return };
    let cloth = xpbd_cloth();
    let settings = xpbd_settings();
    let mut model = XpbdCloth::new(&cloth, settings.h(), settings.iterations).unwrap();
    let gpu = XpbdClothGpu::new(&ctx, &model).unwrap();
    for _ in 0..100 {
        gpu.step(&ctx, settings.substeps).unwrap();
    }
    let positions = gpu.positions(&ctx).unwrap();
    let velocities = gpu.velocities(&ctx).unwrap();
    model.substep_cpu(100 * settings.substeps).unwrap();
    let pins: Vec<usize> = (0..cloth.len())
        .filter(|&i| cloth.particles.is_pinned(i))
        .collect();
    let start = cloth.particles.pos.clone();
    let reference = xpbd_reference(cloth, 100);
    let vs_f64 = max_error_f64(&positions, &reference);
    let vs_twin = max_error(&positions, &model.positions());
    let vel_vs_twin = max_error(
        &velocities,
        &model.vel.iter().map(|v| v.truncate()).collect::<Vec<_>>(),
    );
    eprintln!(
        "XPBD GPU vs f64 simulator: {vs_f64:.3e} m; vs f32 twin: {vs_twin:.3e} m, velocities {vel_vs_twin:.3e} m/s"
    );
    assert!(vs_f64 < F32_VS_F64, "GPU vs f64 simulator: {vs_f64:e}");
    assert!(vs_twin < GPU_VS_TWIN, "GPU vs twin: {vs_twin:e}");
    // Pinned corners do not move at all.
    assert_eq!(pins.len(), 2);
    for i in pins {
        assert_eq!(positions[i], start[i].as_vec3(), "pinned particle {i}");
        assert_eq!(velocities[i], Vec3::ZERO, "pinned particle {i}");
    }
}

/// A 64 x 64 cloth (24k constraints, colours of about 2000: many workgroups per colour
/// on the GPU, and the CPU solver's parallel sweep), 10 frames of the small-steps recipe
/// (10 substeps of one iteration).
#[test]
fn gpu_xpbd_matches_the_cpu_on_a_large_cloth() {
    let Some(ctx) = context() else { return };
    let cloth = pinned_cloth(
        64,
        &ClothParams {
            mass: 1.0 / 4096.0,
            ..Default::default()
        },
    );
    let settings = MassSpringStepOptions {
        dt: 1.0 / 60.0,
        substeps: 10,
        iterations: 1,
        ..Default::default()
    };
    let mut model = XpbdCloth::new(&cloth, settings.h(), settings.iterations).unwrap();
    // At least one colour takes the CPU's parallel path (2 x 1024 constraints or more).
    assert!(model.colours.iter().any(|c| c.count >= 2048));
    let gpu = XpbdClothGpu::new(&ctx, &model).unwrap();
    gpu.step(&ctx, 10 * settings.substeps).unwrap();
    let positions = gpu.positions(&ctx).unwrap();
    model.substep_cpu(10 * settings.substeps).unwrap();
    let mut sim = MassSpringSimulation::new(cloth, MassSpringIntegrator::Xpbd, settings).unwrap();
    for _ in 0..10 {
        sim.step().unwrap();
    }
    let vs_f64 = max_error_f64(&positions, &sim.system.particles.pos);
    let vs_twin = max_error(&positions, &model.positions());
    eprintln!("XPBD 64 x 64, 10 frames: GPU vs f64 {vs_f64:.3e} m, vs twin {vs_twin:.3e} m");
    assert!(vs_f64 < F32_VS_F64, "GPU vs f64 simulator: {vs_f64:e}");
    assert!(vs_twin < GPU_VS_TWIN, "GPU vs twin: {vs_twin:e}");
}

#[test]
fn gpu_explicit_springs_match_the_cpu_after_50_steps() {
    let Some(ctx) = context() else { return };
    let cloth = explicit_cloth();
    let h = explicit_h(&cloth);
    let mut model = ExplicitSprings::new(&cloth, h).unwrap();
    let mut gpu = ExplicitSpringsGpu::new(&ctx, &model).unwrap();
    // In uneven chunks, so both ping-pong parities end a submission.
    for chunk in [1, 2, 7, 40] {
        gpu.step(&ctx, chunk).unwrap();
    }
    let positions = gpu.positions(&ctx).unwrap();
    let velocities = gpu.velocities(&ctx).unwrap();
    model.step_cpu(50).unwrap();
    let reference = explicit_reference(cloth, h, 50);
    let vs_f64 = max_error_f64(&positions, &reference);
    let vs_twin = max_error(&positions, &model.positions());
    let vel_vs_twin = max_error(
        &velocities,
        &model.vel.iter().map(|v| v.truncate()).collect::<Vec<_>>(),
    );
    eprintln!(
        "explicit GPU vs f64 simulator: {vs_f64:.3e} m; vs f32 twin: {vs_twin:.3e} m, velocities {vel_vs_twin:.3e} m/s"
    );
    assert!(vs_f64 < F32_VS_F64, "GPU vs f64 simulator: {vs_f64:e}");
    assert!(vs_twin < GPU_VS_TWIN, "GPU vs twin: {vs_twin:e}");
    // Pinned corners do not move at all.
    let start = explicit_cloth();
    for i in (0..start.len()).filter(|&i| start.particles.is_pinned(i)) {
        assert_eq!(positions[i], start.particles.pos[i].as_vec3(), "pinned {i}");
        assert_eq!(velocities[i], Vec3::ZERO, "pinned particle {i}");
    }
}

// ---------------------------------------------------------------------------------------
// Bad input.

fn assert_invalid(result: Result<impl std::fmt::Debug, Error>, field: &str) {
    match result {
        Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, field),
        other => panic!("expected InvalidParameter({field}), got {other:?}"),
    }
}

#[test]
fn bad_systems_and_parameters_are_refused() {
    let cloth = || pinned_cloth(4, &ClothParams::default());
    for h in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-300] {
        assert_invalid(ExplicitSprings::new(&cloth(), h), "h");
        assert_invalid(XpbdCloth::new(&cloth(), h, 1), "h");
    }
    assert_invalid(XpbdCloth::new(&cloth(), 0.01, 0), "iterations");

    let mut with_collider = cloth();
    with_collider.colliders.push(
        Collider::new(Shape::Plane {
            point: DVec3::ZERO,
            normal: DVec3::Y,
        })
        .unwrap(),
    );
    assert_invalid(ExplicitSprings::new(&with_collider, 0.01), "colliders");
    // XPBD resolves contacts and drives handles.
    let model = XpbdCloth::new(&with_collider, 0.01, 1).unwrap();
    assert_eq!(model.colliders.len(), 1);

    let mut with_handle = cloth();
    with_handle
        .add_handle(3, HandleTarget::Fixed(DVec3::ONE))
        .unwrap();
    assert_invalid(ExplicitSprings::new(&with_handle, 0.01), "handles");
    let model = XpbdCloth::new(&with_handle, 0.01, 1).unwrap();
    assert_eq!(model.handles.len(), 1);
    assert_eq!(model.handles[0].particle, 3);
    assert_eq!(model.inv_mass[3], 0.0);

    let mut negative = cloth();
    negative.particles.inv_mass[5] = -1.0;
    assert_invalid(XpbdCloth::new(&negative, 0.01, 1), "inv_mass");

    // NaN, and a value finite in f64 but not in f32: the error names the array and index.
    for bad in [f64::NAN, 1e300] {
        let mut system = cloth();
        system.particles.pos[7].y = bad;
        match ExplicitSprings::new(&system, 0.01) {
            Err(Error::NonFinite { what, index }) => {
                assert_eq!((what, index), ("particle positions", 7))
            }
            other => panic!("expected NonFinite, got {other:?}"),
        }
        let mut system = cloth();
        system.particles.vel[2].x = bad;
        match XpbdCloth::new(&system, 0.01, 1) {
            Err(Error::NonFinite { what, index }) => {
                assert_eq!((what, index), ("particle velocities", 2))
            }
            other => panic!("expected NonFinite, got {other:?}"),
        }
    }
}

#[test]
fn twins_refuse_mismatched_arrays() {
    let cloth = pinned_cloth(4, &ClothParams::default());
    let mut model = ExplicitSprings::new(&cloth, 0.001).unwrap();
    model.vel.pop();
    assert!(matches!(
        model.step_cpu(1),
        Err(Error::DimensionMismatch { what: "vel_in", .. })
    ));
    let mut model = XpbdCloth::new(&cloth, 0.001, 1).unwrap();
    model.lambda.push(0.0);
    assert!(matches!(
        model.substep_cpu(1),
        Err(Error::DimensionMismatch { what: "lambda", .. })
    ));
}

#[test]
fn gpu_objects_refuse_inconsistent_models() {
    let Some(ctx) = context() else { return };
    let cloth = pinned_cloth(4, &ClothParams::default());
    let mut model = ExplicitSprings::new(&cloth, 0.001).unwrap();
    model.offsets.pop();
    assert!(matches!(
        ExplicitSpringsGpu::new(&ctx, &model),
        Err(Error::DimensionMismatch {
            what: "offsets",
            ..
        })
    ));
    let mut model = XpbdCloth::new(&cloth, 0.001, 1).unwrap();
    model.colours[0].count += 1000;
    assert_invalid(XpbdClothGpu::new(&ctx, &model), "colours");
    let mut model = XpbdCloth::new(&cloth, 0.001, 1).unwrap();
    model.iterations = 0;
    assert_invalid(XpbdClothGpu::new(&ctx, &model), "iterations");
}

// ---------------------------------------------------------------------------------------
// Colliders and moving handles.

/// The cloth of the contact comparisons: 16 x 16, 1 kg (in x in [0, 1], z in [-1, 0]),
/// pinned at one corner of its z = 0 edge, the other corner dragged by a keyframed
/// handle, falling onto a sphere under its middle, then swinging down past a thin capsule
/// under the pinned edge onto a tilted ground plane (friction everywhere, a little
/// restitution on the plane); each is hit within the 100 steps.
///
/// Contact makes the comparison with the f64 simulator more sensitive than the smooth
/// tests: a particle that just touches a collider in one run and just misses it in the
/// other takes a kink. Measured while writing this test: a 1e-7 m perturbation of the
/// f64 run's initial positions grows to 1.3e-5 m by step 20 (contact onset) and stays
/// there; the f32 runs end 2.2e-5 m from the f64 run, inside the 1e-4 m of the smooth
/// tests.
fn cloth_with_colliders() -> MassSpringSystem {
    let size = 16;
    let mut cloth = pinned_cloth(
        size,
        &ClothParams {
            mass: 1.0 / 256.0,
            ..Default::default()
        },
    );
    cloth.colliders.push(
        Collider::new(Shape::Sphere {
            center: DVec3::new(0.5, -0.35, -0.5),
            radius: 0.3,
        })
        .unwrap()
        .with_material(0.0, 0.3)
        .unwrap(),
    );
    cloth.colliders.push(
        Collider::new(Shape::Plane {
            point: DVec3::new(0.0, -0.4, 0.0),
            normal: DVec3::new(0.1, 1.0, 0.0),
        })
        .unwrap()
        .with_material(0.2, 0.5)
        .unwrap(),
    );
    cloth.colliders.push(
        Collider::new(Shape::Capsule {
            a: DVec3::new(-0.2, -0.3, 0.0),
            b: DVec3::new(1.2, -0.3, 0.0),
            radius: 0.05,
        })
        .unwrap(),
    );
    let corner = grid_corner("top-right", size, size).unwrap();
    let start = cloth.particles.pos[corner];
    cloth
        .add_handle(
            corner,
            HandleTarget::Keyframes(vec![
                (0.0, start),
                (1.0, start + DVec3::new(0.3, 0.2, 0.0)),
                (2.0, start + DVec3::new(0.3, 0.2, 0.4)),
            ]),
        )
        .unwrap();
    cloth
}

/// `steps` frames of the f32 model on the CPU twin or on the GPU, one handle write per
/// substep (the handle moves), as an app drives it.
fn step_with_moving_handles(
    cloth: &MassSpringSystem,
    model: &mut XpbdCloth,
    gpu: Option<(&sinew_solver::gpu::GpuContext, &XpbdClothGpu)>,
    steps: usize,
) {
    let settings = xpbd_settings();
    let h = settings.h();
    let mut t = 0.0;
    for _ in 0..steps * settings.substeps {
        t += h;
        model.set_handle_targets(cloth, t).unwrap();
        match gpu {
            Some((ctx, gpu)) => {
                gpu.write_handles(ctx, model).unwrap();
                gpu.step(ctx, 1).unwrap();
            }
            None => model.substep_cpu(1).unwrap(),
        }
    }
}

#[test]
fn xpbd_twin_with_colliders_and_a_moving_handle_matches_the_f64_simulator() {
    let cloth = cloth_with_colliders();
    let settings = xpbd_settings();
    let mut model = XpbdCloth::new(&cloth, settings.h(), settings.iterations).unwrap();
    step_with_moving_handles(&cloth, &mut model, None, 100);
    let mut sim =
        MassSpringSimulation::new(cloth_with_colliders(), MassSpringIntegrator::Xpbd, settings)
            .unwrap();
    let mut contacts = [0usize; 3];
    for _ in 0..100 {
        sim.step().unwrap();
        for (c, collider) in sim.system.colliders.iter().enumerate() {
            contacts[c] += sim
                .system
                .particles
                .pos
                .iter()
                .filter(|p| collider.signed_distance(**p).0 < 1e-6)
                .count();
        }
    }
    let reference = &sim.system.particles.pos;
    let error = max_error_f64(&model.positions(), reference);
    eprintln!("XPBD twin with colliders and a handle vs f64: {error:.3e} m; contacts {contacts:?}");
    // Every collider is touched, so the comparison covers the contact rule.
    assert!(contacts.iter().all(|&c| c > 0), "contacts {contacts:?}");
    assert!(error < F32_VS_F64, "error {error:e}");
    // The handle sits on its keyframed target at t = 100 / 60 s.
    let corner = grid_corner("top-right", 16, 16).unwrap();
    let expected = cloth.handles()[0].target.at(sim.time());
    assert!(reference[corner].distance(expected) < 1e-12);
    assert!(model.positions()[corner].as_dvec3().distance(expected) < 1e-6);
}

#[test]
fn gpu_xpbd_with_colliders_and_a_moving_handle_matches_the_cpu() {
    let Some(ctx) = context() else { return };
    let cloth = cloth_with_colliders();
    let settings = xpbd_settings();
    let mut model = XpbdCloth::new(&cloth, settings.h(), settings.iterations).unwrap();
    let gpu = XpbdClothGpu::new(&ctx, &model).unwrap();
    step_with_moving_handles(&cloth, &mut model.clone(), Some((&ctx, &gpu)), 100);
    let positions = gpu.positions(&ctx).unwrap();
    step_with_moving_handles(&cloth, &mut model, None, 100);
    let mut sim =
        MassSpringSimulation::new(cloth_with_colliders(), MassSpringIntegrator::Xpbd, settings)
            .unwrap();
    for _ in 0..100 {
        sim.step().unwrap();
    }
    let vs_f64 = max_error_f64(&positions, &sim.system.particles.pos);
    let vs_twin = max_error(&positions, &model.positions());
    eprintln!(
        "XPBD GPU with colliders and a handle: vs f64 {vs_f64:.3e} m, vs twin {vs_twin:.3e} m"
    );
    assert!(vs_f64 < F32_VS_F64, "GPU vs f64 simulator: {vs_f64:e}");
    assert!(vs_twin < GPU_VS_TWIN, "GPU vs twin: {vs_twin:e}");
    // Nothing is inside a collider (beyond f32 rounding).
    for p in &positions {
        for collider in &sim.system.colliders {
            assert!(
                collider.signed_distance(p.as_dvec3()).0 > -1e-5,
                "{p} inside"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// Particle positions to drawable vertices (particle_surface.wgsl).

mod surface {
    use super::*;
    use sinew_solver::gpu::skinning::SkinnedVertex;
    use sinew_solver::gpu::surface::{
        self, ParticleSurface, ParticleSurfaceGpu, SurfaceParams, particle_surface_cpu,
    };

    #[test]
    fn kernel_validates_and_mirrors_match() {
        let module = naga::front::wgsl::parse_str(surface::SOURCE).unwrap();
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{}", e.emit_to_string(surface::SOURCE)));
        assert_eq!(
            wgsl_workgroup_size(surface::SOURCE),
            surface::WORKGROUP_SIZE
        );
        use std::mem::{offset_of, size_of};
        assert_layout(
            surface::SOURCE,
            "SurfaceParams",
            size_of::<SurfaceParams>(),
            &[
                ("vertex_count", offset_of!(SurfaceParams, vertex_count)),
                ("triangle_count", offset_of!(SurfaceParams, triangle_count)),
            ],
        );
    }

    fn vec4s(points: &[Vec3]) -> Vec<glam::Vec4> {
        points.iter().map(|p| p.extend(0.0)).collect()
    }

    /// A flat grid has the plane's normal everywhere; on a tent (two planes meeting
    /// along a ridge) a ridge vertex gets the area-weighted mean of the two planes'
    /// normals and the others their own plane's: closed forms.
    #[test]
    fn twin_gives_plane_normals_and_area_weighted_ridge_normals() {
        let grid = sinew_geometry::generate::grid(5, 5, 1.0, 1.0).unwrap();
        let flat: Vec<Vec3> = grid
            .positions()
            .iter()
            .map(|p| Vec3::new(p.x as f32, 0.0, p.y as f32))
            .collect();
        let model = ParticleSurface::new(flat.len(), grid.triangles()).unwrap();
        let mut out = vec![SkinnedVertex::default(); flat.len() + 3];
        let sentinel = SkinnedVertex {
            position: [7.0; 3],
            normal: [7.0; 3],
        };
        out[flat.len()..].fill(sentinel);
        let pos = vec4s(&flat);
        particle_surface_cpu(
            &model.params,
            &pos,
            &model.offsets,
            &model.incident,
            &model.triangles,
            &mut out,
        )
        .unwrap();
        let up = out[0].normal()[1].signum();
        for (v, vertex) in out[..flat.len()].iter().enumerate() {
            assert_eq!(vertex.position(), flat[v]);
            assert!((vertex.normal() - Vec3::Y * up).length() < 1e-6, "{v}");
        }
        // Vertices past the particles are not touched.
        assert!(out[flat.len()..].iter().all(|v| *v == sentinel));

        // A tent: z = 1 - |x| over x in [-1, 1], y in [0, 1]: two triangles each side.
        let p = [
            Vec3::new(-1.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let tris = [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]];
        let model = ParticleSurface::new(6, &tris).unwrap();
        let mut out = vec![SkinnedVertex::default(); 6];
        particle_surface_cpu(
            &model.params,
            &vec4s(&p),
            &model.offsets,
            &model.incident,
            &model.triangles,
            &mut out,
        )
        .unwrap();
        let left = Vec3::new(-1.0, 0.0, 1.0).normalize();
        let right = Vec3::new(1.0, 0.0, 1.0).normalize();
        for v in [0, 3] {
            assert!(
                (out[v].normal() - left).length() < 1e-6,
                "{v}: {}",
                out[v].normal()
            );
        }
        for v in [2, 5] {
            assert!(
                (out[v].normal() - right).length() < 1e-6,
                "{v}: {}",
                out[v].normal()
            );
        }
        // Ridge vertices: all four triangles have the same area, vertex 1 touches one on
        // the left and two on the right, vertex 4 two on the left and one on the right,
        // so their normals are normalize(n_left + 2 n_right) = (1, 0, 3) / sqrt(10) and
        // normalize(2 n_left + n_right) = (-1, 0, 3) / sqrt(10).
        let ridge = [
            (1, Vec3::new(1.0, 0.0, 3.0)),
            (4, Vec3::new(-1.0, 0.0, 3.0)),
        ];
        for (v, expected) in ridge {
            let expected = expected / 10f32.sqrt();
            assert!(
                (out[v].normal() - expected).length() < 1e-6,
                "{v}: {}",
                out[v].normal()
            );
        }
        assert!(matches!(
            ParticleSurface::new(3, &[[0, 1, 3]]),
            Err(Error::ParticleIndex { index: 3, .. })
        ));
    }

    /// The kernel on the GPU writes what the twin writes, into the first vertices of a
    /// larger vertex buffer, from the cloth simulated on the GPU.
    #[test]
    fn gpu_surface_matches_the_twin_on_a_simulated_cloth() {
        let Some(ctx) = context() else { return };
        let cloth = cloth_with_colliders();
        let settings = xpbd_settings();
        let model = XpbdCloth::new(&cloth, settings.h(), settings.iterations).unwrap();
        let gpu = XpbdClothGpu::new(&ctx, &model).unwrap();
        gpu.step(&ctx, 20 * settings.substeps).unwrap();
        let grid = sinew_geometry::generate::grid(16, 16, 1.0, 1.0).unwrap();
        let surface_model = ParticleSurface::new(cloth.len(), grid.triangles()).unwrap();
        let extra = 5;
        let output = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("test draw buffer"),
            size: (cloth.len() + extra) as u64 * SkinnedVertex::STRIDE,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::VERTEX
                | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let kernel =
            ParticleSurfaceGpu::new(&ctx, &surface_model, gpu.position_buffer(), &output).unwrap();
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        kernel.dispatch(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
        let floats = ctx.read_buffer::<f32>(&output, 6 * cloth.len()).unwrap();
        let got: &[SkinnedVertex] = bytemuck::cast_slice(&floats);
        let positions = gpu.positions(&ctx).unwrap();
        let mut expected = vec![SkinnedVertex::default(); cloth.len()];
        particle_surface_cpu(
            &surface_model.params,
            &vec4s(&positions),
            &surface_model.offsets,
            &surface_model.incident,
            &surface_model.triangles,
            &mut expected,
        )
        .unwrap();
        let mut worst = 0.0f32;
        for (g, e) in got.iter().zip(&expected) {
            assert_eq!(g.position(), e.position());
            worst = worst.max((g.normal() - e.normal()).length());
        }
        eprintln!("surface normals GPU vs twin: {worst:.3e}");
        assert!(worst < 1e-5, "normals differ by {worst}");
        // Too small an output buffer is refused, naming it.
        let small = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: 64,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        assert_invalid(
            ParticleSurfaceGpu::new(&ctx, &surface_model, gpu.position_buffer(), &small),
            "output",
        );
    }

    /// The non-blocking readback delivers the positions the blocking one reads, after
    /// some polls, and refuses a second request while one is in flight.
    #[test]
    fn async_readback_delivers_the_buffer_without_blocking() {
        use sinew_solver::gpu::readback::{AsyncReadback, ReadbackPhase};
        let Some(ctx) = context() else { return };
        let cloth = xpbd_cloth();
        let settings = xpbd_settings();
        let model = XpbdCloth::new(&cloth, settings.h(), settings.iterations).unwrap();
        let gpu = XpbdClothGpu::new(&ctx, &model).unwrap();
        gpu.step(&ctx, 8).unwrap();
        let bytes = 16 * cloth.len() as u64;
        let mut readback = AsyncReadback::new(&ctx, "test readback", 2 * bytes).unwrap();
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        let copies = [
            (gpu.position_buffer(), bytes),
            (gpu.velocity_buffer(), bytes),
        ];
        assert!(readback.record(&mut encoder, &copies).unwrap());
        assert!(!readback.record(&mut encoder, &copies).unwrap(), "busy");
        ctx.queue.submit([encoder.finish()]);
        readback.submitted();
        assert_eq!(readback.phase(), ReadbackPhase::Mapping);
        let mut out = vec![0u8; 2 * bytes as usize];
        let started = std::time::Instant::now();
        let mut polls = 0;
        while !readback.poll(&ctx, &mut out).unwrap() {
            polls += 1;
            assert!(
                started.elapsed().as_secs() < 30,
                "no data after {polls} polls"
            );
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!(readback.phase(), ReadbackPhase::Idle);
        let data: &[glam::Vec4] = bytemuck::cast_slice(&out);
        let positions = gpu.positions(&ctx).unwrap();
        let velocities = gpu.velocities(&ctx).unwrap();
        for i in 0..cloth.len() {
            assert_eq!(data[i].truncate(), positions[i]);
            assert_eq!(data[cloth.len() + i].truncate(), velocities[i]);
        }
        assert!(positions.iter().any(|p| p.y < -1e-4), "the cloth moved");
        assert_invalid(AsyncReadback::new(&ctx, "bad", 6), "size");
    }
}
