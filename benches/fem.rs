//! FEM benchmarks (issue 7): assembly of energy, gradient and projected Hessian (Stable
//! Neo-Hookean; on a twisted and stretched state and on a compressed one), one Newton
//! iteration and one L-BFGS iteration of an implicit Euler
//! step, on `tet_box` meshes of about 1k, 10k and 50k tets, with 1 and 2 rayon threads.
//!
//! `cargo bench --bench fem`; `SINEW_BENCH_LARGE=0` skips the 50k mesh.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use sinew::geometry::generate;
use sinew::geometry::glam::{DQuat, DVec3};
use sinew::solver::fem::{
    FemParams, FemSystem, Fixed, Inertia, Lame, Lbfgs, LbfgsOptions, Material, Model, Newton,
    NewtonOptions,
};

fn resolutions() -> Vec<[usize; 3]> {
    let large = std::env::var("SINEW_BENCH_LARGE").map_or(true, |v| v != "0");
    let mut r = vec![[6, 6, 5], [12, 12, 12]];
    if large {
        r.push([20, 20, 21]);
    }
    r
}

/// A box clamped at x = 0 and its state twisted about x by up to 0.5 rad and stretched
/// 10%: every element strained, some Hessians indefinite.
fn setup(res: [usize; 3]) -> (FemSystem, Vec<DVec3>) {
    let mesh = generate::tet_box(DVec3::new(2.0, 1.0, 1.0), res).unwrap();
    let fixed: Vec<Fixed> = mesh
        .positions()
        .iter()
        .enumerate()
        .filter(|(_, p)| p.x <= 1e-9)
        .map(|(vertex, &position)| Fixed { vertex, position })
        .collect();
    let material = Material::new(
        Model::StableNeoHookean,
        Lame::from_young_poisson(1e5, 0.45).unwrap(),
    )
    .unwrap();
    let params = FemParams {
        gravity: DVec3::new(0.0, -9.81, 0.0),
        ..FemParams::default()
    };
    let sys = FemSystem::new(&mesh, material, &params, &fixed).unwrap();
    let x = mesh
        .positions()
        .iter()
        .map(|p| {
            let q = DQuat::from_rotation_x(0.25 * p.x);
            let c = DVec3::new(0.0, 0.5, 0.5);
            let r = q * (*p - DVec3::new(p.x, c.y, c.z));
            DVec3::new(1.1 * p.x, c.y, c.z) + r
        })
        .collect();
    (sys, x)
}

fn pools() -> Vec<(usize, rayon::ThreadPool)> {
    [1, 2]
        .into_iter()
        .map(|n| {
            (
                n,
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .unwrap(),
            )
        })
        .collect()
}

/// Energy + gradient + projected Hessian assembly in the group `name`, at the state
/// `state(system, twisted state)` of each mesh.
fn assembly_group(
    c: &mut Criterion,
    name: &str,
    state: impl Fn(&FemSystem, Vec<DVec3>) -> Vec<DVec3>,
) {
    let mut group = c.benchmark_group(name);
    group
        .measurement_time(Duration::from_secs(3))
        .sample_size(10);
    for res in resolutions() {
        let (mut sys, twisted) = setup(res);
        let x = state(&sys, twisted);
        let tets = sys.elements().len();
        let mut g = vec![DVec3::ZERO; x.len()];
        group.throughput(Throughput::Elements(tets as u64));
        for (threads, pool) in pools() {
            group.bench_function(BenchmarkId::new(format!("{threads}thr"), tets), |b| {
                pool.install(|| b.iter(|| black_box(sys.assemble(&x, None, true, &mut g).unwrap())))
            });
        }
    }
    group.finish();
}

fn assembly(c: &mut Criterion) {
    assembly_group(c, "fem_assembly", |_, twisted| twisted);
}

/// The same assembly on the box compressed uniformly by 5%: there the Stable Neo-Hookean
/// rotation (twist) modes have negative eigenvalues, so every element goes through the
/// SVD and the projection rather than the closed-form definite path.
fn assembly_compressed(c: &mut Criterion) {
    assembly_group(c, "fem_assembly_compressed", |sys, _| {
        sys.rest_positions().iter().map(|p| *p * 0.95).collect()
    });
}

fn iterations(c: &mut Criterion) {
    let mut group = c.benchmark_group("fem_iteration");
    group
        .measurement_time(Duration::from_secs(3))
        .sample_size(10);
    let dt = 0.01;
    for res in resolutions() {
        let (mut sys, x) = setup(res);
        let tets = sys.elements().len();
        let target = x.clone();
        let rest = sys.rest_positions().to_vec();
        let mut newton = Newton::new(
            &sys,
            NewtonOptions {
                max_iterations: 1,
                tolerance: 0.0,
                ..NewtonOptions::default()
            },
        )
        .unwrap();
        let mut lbfgs = Lbfgs::new(
            &mut sys,
            Some(1.0 / (dt * dt)),
            LbfgsOptions {
                max_iterations: 1,
                tolerance: 0.0,
                ..LbfgsOptions::default()
            },
        )
        .unwrap();
        let inertia = Inertia::new(&target, 1.0 / (dt * dt));
        let mut state = rest.clone();
        for (threads, pool) in pools() {
            group.bench_function(
                BenchmarkId::new(format!("newton_{threads}thr"), tets),
                |b| {
                    pool.install(|| {
                        b.iter(|| {
                            state.copy_from_slice(&rest);
                            black_box(
                                newton
                                    .minimize(&mut sys, &mut state, Some(&inertia))
                                    .unwrap(),
                            )
                        })
                    })
                },
            );
            group.bench_function(BenchmarkId::new(format!("lbfgs_{threads}thr"), tets), |b| {
                pool.install(|| {
                    b.iter(|| {
                        state.copy_from_slice(&rest);
                        black_box(
                            lbfgs
                                .minimize(&mut sys, &mut state, Some(&inertia))
                                .unwrap(),
                        )
                    })
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, assembly, assembly_compressed, iterations);
criterion_main!(benches);
