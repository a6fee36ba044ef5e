//! Mass-spring benchmarks: explicit (symplectic Euler) spring cloth at 128 x 128 and
//! 256 x 256 particles (criterion's throughput is spring-substeps per second; its
//! inverse is the time per spring per substep), XPBD distance-constraint sweeps
//! (constraint iterations per second) and projective dynamics on an 81 x 81 cloth at
//! 10 local-global iterations per frame.
//!
//! The groups without a suffix measure the real-time f32 paths
//! (`sim::realtime::{ExplicitClothF32, XpbdF32}`), the ones the targets are
//! about; the `_f64` groups measure the same scenes through the f64 reference
//! `MassSpringSimulation`, whose every step also evaluates the energy and strain it reports.
//!
//! `cargo bench --bench sim`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sinew::solver::sim::realtime::{ExplicitClothF32, XpbdF32};
use sinew::solver::sim::{
    ClothParams, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions,
    MassSpringSystem, cloth_grid, pin_grid_corners,
};

fn cloth(n: usize) -> MassSpringSystem {
    let params = ClothParams {
        stretch: 1000.0,
        shear: 100.0,
        bend: 1.0,
        damping: 0.1,
        mass: 0.01,
    };
    let mut c = cloth_grid(n, n, 1.0, 1.0, &params).expect("valid cloth");
    pin_grid_corners(&mut c, n, n, &["top-left", "top-right"]).expect("pins");
    c
}

const SUBSTEPS: usize = 16;

fn explicit_settings() -> MassSpringStepOptions {
    MassSpringStepOptions {
        dt: SUBSTEPS as f64 * 2e-4,
        substeps: SUBSTEPS,
        ..Default::default()
    }
}

fn explicit_cloth(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim/explicit_cloth_substep");
    group.sample_size(10);
    for n in [128, 256] {
        let system = cloth(n);
        let springs = system.springs.len();
        let mut fast = ExplicitClothF32::new(&system, explicit_settings()).expect("f32 cloth");
        println!("explicit f32 cloth {n}x{n}: {springs} springs");
        // One element = one spring in one substep.
        group.throughput(Throughput::Elements((springs * SUBSTEPS) as u64));
        group.bench_function(format!("{n}x{n}"), |b| {
            b.iter(|| fast.step().expect("stable"))
        });
    }
    group.finish();
}

fn explicit_cloth_f64(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim/explicit_cloth_substep_f64");
    group.sample_size(10);
    for n in [128, 256] {
        let system = cloth(n);
        let springs = system.springs.len();
        let mut sim = MassSpringSimulation::new(
            system,
            MassSpringIntegrator::SymplecticEuler,
            explicit_settings(),
        )
        .expect("simulator");
        println!("explicit f64 cloth {n}x{n}: {springs} springs");
        group.throughput(Throughput::Elements((springs * SUBSTEPS) as u64));
        group.bench_function(format!("{n}x{n}"), |b| {
            b.iter(|| black_box(sim.step().expect("stable")))
        });
    }
    group.finish();
}

const SWEEPS: usize = 20;

fn xpbd_settings() -> MassSpringStepOptions {
    MassSpringStepOptions {
        dt: 1.0 / 60.0,
        substeps: 1,
        iterations: SWEEPS,
        ..Default::default()
    }
}

fn xpbd(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim/xpbd_sweep");
    group.sample_size(10);
    for n in [128, 256] {
        let system = cloth(n);
        let mut fast = XpbdF32::new(&system, xpbd_settings()).expect("f32 xpbd");
        // Constraints between two pinned particles are dropped; count what is swept.
        let constraints = fast.constraint_count();
        println!("xpbd f32 cloth {n}x{n}: {constraints} constraints, {SWEEPS} sweeps per frame");
        group.throughput(Throughput::Elements((constraints * SWEEPS) as u64));
        group.bench_function(format!("{n}x{n}"), |b| {
            b.iter(|| fast.step().expect("xpbd"))
        });
    }
    group.finish();
}

fn xpbd_f64(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim/xpbd_sweep_f64");
    group.sample_size(10);
    for n in [128, 256] {
        let system = cloth(n);
        let springs = system.springs.len();
        let mut sim =
            MassSpringSimulation::new(system, MassSpringIntegrator::Xpbd, xpbd_settings())
                .expect("simulator");
        println!("xpbd f64 cloth {n}x{n}: {springs} constraints, {SWEEPS} sweeps per frame");
        group.throughput(Throughput::Elements((springs * SWEEPS) as u64));
        group.bench_function(format!("{n}x{n}"), |b| {
            b.iter(|| black_box(sim.step().expect("xpbd")))
        });
    }
    group.finish();
}

fn projective(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim/projective_frame");
    group.sample_size(10);
    let system = cloth(81);
    let settings = MassSpringStepOptions {
        dt: 1.0 / 30.0,
        iterations: 10,
        ..Default::default()
    };
    let mut sim = MassSpringSimulation::new(system, MassSpringIntegrator::Projective, settings)
        .expect("simulator");
    group.bench_function("81x81_10_iterations", |b| {
        b.iter(|| black_box(sim.step().expect("pd")))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    targets = explicit_cloth, explicit_cloth_f64, xpbd, xpbd_f64, projective
}
criterion_main!(benches);
