//! Cloth on the GPU, headless: a 64 x 64 cloth pinned at two corners falls and swings,
//! stepped for one second by the XPBD kernels (`xpbd_cloth.wgsl`) and by the explicit
//! spring kernel (`springs_explicit.wgsl`) on whatever wgpu adapter is present, and by
//! the CPU (the f64 `MassSpringSimulation` and the kernels' f32 twins). Prints the largest
//! difference between GPU and CPU positions and the time per simulated second.
//!
//! Timings on a software driver (lavapipe, llvmpipe, SwiftShader) measure the CPU that
//! emulates the GPU, not GPU speed.
//!
//! `cargo run --release --example 25_gpu_cloth`

use std::time::Instant;

use sinew::geometry::glam::{DVec3, Vec3};
use sinew::solver::gpu::GpuContext;
use sinew::solver::gpu::springs::{ExplicitSprings, ExplicitSpringsGpu, XpbdCloth, XpbdClothGpu};
use sinew::solver::sim::{
    ClothParams, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions,
    MassSpringSystem, cloth_grid, pin_grid_corners,
};

/// Particles per side.
const N: usize = 64;
/// Frames of 1/60 s (one simulated second).
const FRAMES: usize = 60;

fn scene() -> Result<MassSpringSystem, Box<dyn std::error::Error>> {
    let params = ClothParams {
        stretch: 2000.0,
        shear: 200.0,
        bend: 2.0,
        damping: 0.2,
        mass: 1.0 / (N * N) as f64,
    };
    let mut cloth = cloth_grid(N, N, 1.0, 1.0, &params)?;
    // Horizontal, so it falls and swings about the pinned corners.
    for p in cloth.particles.pos.iter_mut() {
        *p = DVec3::new(p.x - 0.5, 0.5, p.y + 0.5);
    }
    pin_grid_corners(&mut cloth, N, N, &["top-left", "top-right"])?;
    cloth.environment.drag = 0.001;
    Ok(cloth)
}

fn max_difference(gpu: &[Vec3], cpu: impl Iterator<Item = DVec3>) -> f64 {
    gpu.iter()
        .zip(cpu)
        .map(|(g, c)| g.as_dvec3().distance(c))
        .fold(0.0, f64::max)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let ctx = match GpuContext::headless() {
        Ok(ctx) => ctx,
        Err(e) => {
            println!(
                "no GPU adapter ({e}); nothing to run (the CPU path is sim::MassSpringSimulation)"
            );
            return Ok(());
        }
    };
    let info = &ctx.adapter_info;
    println!(
        "adapter: {} ({:?}, {:?})",
        info.name, info.backend, info.device_type
    );
    println!(
        "(on a software driver, device type Cpu, the GPU timings are the CPU emulating a GPU, not GPU speed)"
    );
    let cloth = scene()?;
    println!(
        "cloth: {} particles, {} springs, one simulated second in {FRAMES} frames",
        cloth.len(),
        cloth.springs.len()
    );

    // XPBD: the small-steps recipe, 10 substeps of one iteration per frame.
    let settings = MassSpringStepOptions {
        dt: 1.0 / 60.0,
        substeps: 10,
        iterations: 1,
        ..Default::default()
    };
    let mut sim = MassSpringSimulation::new(scene()?, MassSpringIntegrator::Xpbd, settings)?;
    let start = Instant::now();
    for _ in 0..FRAMES {
        sim.step()?;
    }
    let cpu_f64 = start.elapsed();
    let mut twin = XpbdCloth::new(&cloth, settings.h(), settings.iterations)?;
    let gpu = XpbdClothGpu::new(&ctx, &twin)?;
    let start = Instant::now();
    twin.substep_cpu(FRAMES * settings.substeps)?;
    let cpu_f32 = start.elapsed();
    let start = Instant::now();
    for _ in 0..FRAMES {
        gpu.step(&ctx, settings.substeps)?;
    }
    let positions = gpu.positions(&ctx)?;
    let gpu_time = start.elapsed();
    println!(
        "xpbd ({} substeps x {} iteration, {} colours): CPU f64 {:.1} ms, CPU f32 twin {:.1} ms, GPU {:.1} ms (incl. one readback)",
        settings.substeps,
        settings.iterations,
        twin.colours.len(),
        cpu_f64.as_secs_f64() * 1e3,
        cpu_f32.as_secs_f64() * 1e3,
        gpu_time.as_secs_f64() * 1e3,
    );
    println!(
        "  largest |GPU - CPU f64| {:.2e} m, |GPU - f32 twin| {:.2e} m",
        max_difference(&positions, sim.system.particles.pos.iter().copied()),
        max_difference(&positions, twin.positions().iter().map(|p| p.as_dvec3())),
    );

    // How the f32 / f64 difference grows: the two in lockstep, frame by frame.
    let mut sim = MassSpringSimulation::new(scene()?, MassSpringIntegrator::Xpbd, settings)?;
    let mut twin = XpbdCloth::new(&cloth, settings.h(), settings.iterations)?;
    let mut growth = Vec::new();
    for frame in 1..=FRAMES {
        sim.step()?;
        twin.substep_cpu(settings.substeps)?;
        if [1, 5, 10, 20, 30, 45, 60].contains(&frame) {
            let d = max_difference(&twin.positions(), sim.system.particles.pos.iter().copied());
            growth.push(format!("frame {frame}: {d:.1e}"));
        }
    }
    println!("  |f32 twin - CPU f64| (m) by frame: {}", growth.join(", "));

    // Explicit springs: symplectic Euler at half the critical step.
    let h = 0.5 * cloth.critical_time_step();
    let steps = ((1.0 / h).ceil() as usize).max(1);
    let mut sim = MassSpringSimulation::new(
        scene()?,
        MassSpringIntegrator::SymplecticEuler,
        MassSpringStepOptions {
            dt: h,
            ..Default::default()
        },
    )?;
    let start = Instant::now();
    for _ in 0..steps {
        sim.step()?;
    }
    let cpu_f64 = start.elapsed();
    let model = ExplicitSprings::new(&cloth, h)?;
    let mut gpu = ExplicitSpringsGpu::new(&ctx, &model)?;
    let start = Instant::now();
    for _ in 0..FRAMES {
        gpu.step(&ctx, steps / FRAMES)?;
    }
    gpu.step(&ctx, steps % FRAMES)?;
    let positions = gpu.positions(&ctx)?;
    let gpu_time = start.elapsed();
    println!(
        "explicit springs ({steps} steps of {h:.2e} s): CPU f64 {:.1} ms, GPU {:.1} ms (incl. one readback)",
        cpu_f64.as_secs_f64() * 1e3,
        gpu_time.as_secs_f64() * 1e3,
    );
    println!(
        "  largest |GPU - CPU f64| {:.2e} m",
        max_difference(&positions, sim.system.particles.pos.iter().copied())
    );
    Ok(())
}
