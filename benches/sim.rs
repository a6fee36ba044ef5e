//! Mass-spring benchmarks: explicit (symplectic Euler) spring cloth at 128 x 128 and
//! 256 x 256 particles (time per substep; divide by the spring count for ns per spring
//! per substep), XPBD distance-constraint sweeps (constraint iterations per second) and
//! projective dynamics on an 81 x 81 cloth at 10 local-global iterations per frame.
//!
//! `cargo bench --bench sim`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sinew::solver::sim::{
    ClothParams, Integrator, MassSpringSystem, Simulator, StepSettings, cloth_grid, grid_corner,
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
    for corner in ["top-left", "top-right"] {
        c.particles
            .pin(grid_corner(corner, n, n).expect("corner"))
            .expect("pin");
    }
    c
}

const SUBSTEPS: usize = 16;

fn explicit_cloth(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim/explicit_cloth_substep");
    group.sample_size(10);
    for n in [128, 256] {
        let system = cloth(n);
        let springs = system.springs.len();
        let settings = StepSettings {
            dt: SUBSTEPS as f64 * 2e-4,
            substeps: SUBSTEPS,
            ..Default::default()
        };
        let mut sim =
            Simulator::new(system, Integrator::SymplecticEuler, settings).expect("simulator");
        println!("explicit cloth {n}x{n}: {springs} springs");
        // One element = one spring in one substep.
        group.throughput(Throughput::Elements((springs * SUBSTEPS) as u64));
        group.bench_function(format!("{n}x{n}"), |b| {
            b.iter(|| black_box(sim.step().expect("stable")))
        });
    }
    group.finish();
}

fn xpbd(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim/xpbd_sweep");
    group.sample_size(10);
    for n in [128, 256] {
        let system = cloth(n);
        let springs = system.springs.len();
        let settings = StepSettings {
            dt: 1.0 / 60.0,
            substeps: 1,
            iterations: 20,
            ..Default::default()
        };
        let mut sim = Simulator::new(system, Integrator::Xpbd, settings).expect("simulator");
        println!("xpbd cloth {n}x{n}: {springs} constraints, 20 sweeps per frame");
        group.throughput(Throughput::Elements((springs * 20) as u64));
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
    let settings = StepSettings {
        dt: 1.0 / 30.0,
        iterations: 10,
        ..Default::default()
    };
    let mut sim = Simulator::new(system, Integrator::Projective, settings).expect("simulator");
    group.bench_function("81x81_10_iterations", |b| {
        b.iter(|| black_box(sim.step().expect("pd")))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    targets = explicit_cloth, xpbd, projective
}
criterion_main!(benches);
