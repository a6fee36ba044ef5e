//! The solver's spinning thread paths against plain rayon (and, for the triangular
//! sweeps, against faer's own solve) on the work that uses them, at the thread count of
//! rayon's global pool.
//!
//! ```text
//! RAYON_NUM_THREADS=2 cargo run --release --example threads
//! taskset -c 0 env RAYON_NUM_THREADS=2 cargo run --release --example threads   # oversubscribed
//! ```
//!
//! `scripts/threads.sh` runs the whole matrix (1 and 2 threads on one and two cores,
//! and the oversubscribed pools).
//!
//! Strategies (`sinew::solver::threads::Strategy`):
//!
//! - `spin`: the lock-step barrier spins, the solvers' pair helper spins;
//! - `rayon`: nothing spins: the pair's joins are `rayon::join`, and the lock-step
//!   barrier waits as an idle rayon worker does (a few yields, then sleep until woken),
//!   the cost of a rayon fork-join per phase;
//! - `auto`: the solver's rule (spin only with two threads or more, a pool no larger
//!   than the cores, and work worth splitting);
//! - `faer` (sweeps only): faer's own supernodal solve of the same three columns on
//!   rayon's pool, against the solver's interleaved sweeps.
//!
//! Work (the sizes of `benches/sim.rs`, `benches/fem.rs` and
//! `benches/cholesky_interleaved.rs`):
//!
//! - `explicit`: `ExplicitClothF32::step`, 64 x 64 cloth, 16 substeps (lock-step);
//! - `xpbd`: `XpbdF32::step`, 64 x 64 and 81 x 81 cloth, 20 sweeps (lock-step);
//! - `projective`: a projective-dynamics frame, 81 x 81 cloth, 10 iterations (pair);
//! - `newton`: one Newton iteration, `tet_box` of about 1k tets (pair);
//! - `lbfgs`: one L-BFGS iteration, `tet_box` of about 10k tets (pair);
//! - `sweeps`: the f32 three-column solve `solve_vec3_f32` on `M - L` of a
//!   10k-vertex icosphere in geometric nested-dissection order (pair or `rayon::join`
//!   for the split sweeps; faer).
//!
//! One line per (work, strategy): the median and the minimum time per call over
//! `THREADS_RUNS` runs (default 7) of batches of at least `THREADS_BATCH_MS`
//! milliseconds (default 40). `THREADS_WORK` (comma-separated names) picks the work,
//! `THREADS_QUICK=1` shrinks everything for a smoke test.

use std::hint::black_box;
use std::time::Instant;

use sinew::geometry::generate;
use sinew::geometry::glam::{DQuat, DVec3, Vec3A};
use sinew::geometry::operators::{self, MassKind};
use sinew::solver::fem::{
    FemParams, FemSystem, Fixed, Inertia, Lame, Lbfgs, LbfgsOptions, Material, Model, Newton,
    NewtonOptions,
};
use sinew::solver::linalg::{CholeskyOptions, Ordering, SparseCholesky};
use sinew::solver::sim::realtime::{ExplicitClothF32, XpbdF32};
use sinew::solver::sim::{
    ClothParams, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions,
    MassSpringSystem, cloth_grid, pin_grid_corners,
};
use sinew::solver::threads::{self, Strategy};

type Error = Box<dyn std::error::Error>;

struct Config {
    runs: usize,
    batch_s: f64,
    quick: bool,
    work: Option<Vec<String>>,
}

impl Config {
    fn from_env() -> Self {
        let var = |name: &str| std::env::var(name).ok().filter(|v| !v.is_empty());
        let quick = var("THREADS_QUICK").is_some_and(|v| v != "0");
        let runs = var("THREADS_RUNS")
            .and_then(|v| v.parse().ok())
            .unwrap_or(if quick { 3 } else { 7 });
        let batch_ms: f64 = var("THREADS_BATCH_MS")
            .and_then(|v| v.parse().ok())
            .unwrap_or(if quick { 5.0 } else { 40.0 });
        let work = var("THREADS_WORK").map(|v| v.split(',').map(|s| s.trim().to_owned()).collect());
        Config {
            runs: runs.max(1),
            batch_s: batch_ms / 1e3,
            quick,
            work,
        }
    }

    fn wants(&self, name: &str) -> bool {
        self.work
            .as_ref()
            .is_none_or(|w| w.iter().any(|x| x == name))
    }
}

/// Times `call` under `strategy` and prints its line.
fn measure(
    config: &Config,
    work: &str,
    strategy: &str,
    mut call: impl FnMut() -> Result<(), Error>,
) -> Result<(), Error> {
    match strategy {
        "spin" => threads::set_strategy(Strategy::Spin),
        "rayon" => threads::set_strategy(Strategy::Rayon),
        _ => threads::set_strategy(Strategy::Auto),
    }
    // Warm-up, and the batch size from its time.
    let start = Instant::now();
    call()?;
    let once = start.elapsed().as_secs_f64().max(1e-7);
    let batch = ((config.batch_s / once).ceil() as usize).clamp(1, 100_000);
    let mut times = Vec::with_capacity(config.runs);
    for _ in 0..config.runs {
        let start = Instant::now();
        for _ in 0..batch {
            call()?;
        }
        times.push(start.elapsed().as_secs_f64() / batch as f64);
    }
    threads::set_strategy(Strategy::Auto);
    times.sort_by(f64::total_cmp);
    println!(
        "work={work:<22} strategy={strategy:<6} threads={} cores={} median_us={:.1} min_us={:.1} runs={}x{batch}",
        rayon::current_num_threads(),
        threads::cores(),
        times[times.len() / 2] * 1e6,
        times[0] * 1e6,
        config.runs,
    );
    Ok(())
}

const STRATEGIES: [&str; 3] = ["spin", "rayon", "auto"];

fn cloth(n: usize) -> Result<MassSpringSystem, Error> {
    let params = ClothParams {
        stretch: 1000.0,
        shear: 100.0,
        bend: 1.0,
        damping: 0.1,
        mass: 0.01,
    };
    let mut c = cloth_grid(n, n, 1.0, 1.0, &params)?;
    pin_grid_corners(&mut c, n, n, &["top-left", "top-right"])?;
    Ok(c)
}

fn explicit(config: &Config, n: usize) -> Result<(), Error> {
    const SUBSTEPS: usize = 16;
    let settings = MassSpringStepOptions {
        dt: SUBSTEPS as f64 * 2e-4,
        substeps: SUBSTEPS,
        ..Default::default()
    };
    let mut cloth = ExplicitClothF32::new(&cloth(n)?, settings)?;
    let work = format!("explicit_{n}x{n}");
    for strategy in STRATEGIES {
        measure(config, &work, strategy, || Ok(cloth.step()?))?;
    }
    Ok(())
}

fn xpbd(config: &Config, n: usize) -> Result<(), Error> {
    let settings = MassSpringStepOptions {
        dt: 1.0 / 60.0,
        substeps: 1,
        iterations: 20,
        ..Default::default()
    };
    let mut cloth = XpbdF32::new(&cloth(n)?, settings)?;
    let work = format!("xpbd_{n}x{n}");
    for strategy in STRATEGIES {
        measure(config, &work, strategy, || Ok(cloth.step()?))?;
    }
    Ok(())
}

fn projective(config: &Config, n: usize) -> Result<(), Error> {
    let settings = MassSpringStepOptions {
        dt: 1.0 / 30.0,
        iterations: 10,
        ..Default::default()
    };
    let mut sim = MassSpringSimulation::new(cloth(n)?, MassSpringIntegrator::Projective, settings)?;
    let work = format!("projective_{n}x{n}");
    for strategy in STRATEGIES {
        measure(config, &work, strategy, || {
            black_box(sim.step()?);
            Ok(())
        })?;
    }
    Ok(())
}

/// The box of `benches/fem.rs`: clamped at x = 0, twisted and stretched.
fn fem_box(res: [usize; 3]) -> Result<(FemSystem, Vec<DVec3>), Error> {
    let mesh = generate::tet_box(DVec3::new(2.0, 1.0, 1.0), res)?;
    let fixed: Vec<Fixed> = mesh
        .positions()
        .iter()
        .enumerate()
        .filter(|(_, p)| p.x <= 1e-9)
        .map(|(vertex, &position)| Fixed { vertex, position })
        .collect();
    let material = Material::new(
        Model::StableNeoHookean,
        Lame::from_young_poisson(1e5, 0.45)?,
    )?;
    let params = FemParams {
        gravity: DVec3::new(0.0, -9.81, 0.0),
        ..FemParams::default()
    };
    let sys = FemSystem::new(&mesh, material, &params, &fixed)?;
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
    Ok((sys, x))
}

fn newton(config: &Config, res: [usize; 3]) -> Result<(), Error> {
    let dt = 0.01;
    let (mut sys, target) = fem_box(res)?;
    let rest = sys.rest_positions().to_vec();
    let inertia = Inertia::new(&target, 1.0 / (dt * dt));
    let options = NewtonOptions {
        max_iterations: 1,
        tolerance: 0.0,
        ..NewtonOptions::default()
    };
    let mut newton = Newton::new(&sys, options)?;
    let mut state = rest.clone();
    let work = format!("newton_{}tets", sys.elements().len());
    for strategy in STRATEGIES {
        measure(config, &work, strategy, || {
            state.copy_from_slice(&rest);
            black_box(newton.minimize(&mut sys, &mut state, Some(&inertia))?);
            Ok(())
        })?;
    }
    Ok(())
}

fn lbfgs(config: &Config, res: [usize; 3]) -> Result<(), Error> {
    let dt = 0.01;
    let (mut sys, target) = fem_box(res)?;
    let rest = sys.rest_positions().to_vec();
    let inertia = Inertia::new(&target, 1.0 / (dt * dt));
    let options = LbfgsOptions {
        max_iterations: 1,
        tolerance: 0.0,
        ..LbfgsOptions::default()
    };
    let mut lbfgs = Lbfgs::new(&mut sys, Some(1.0 / (dt * dt)), options)?;
    let mut state = rest.clone();
    let work = format!("lbfgs_{}tets", sys.elements().len());
    for strategy in STRATEGIES {
        measure(config, &work, strategy, || {
            state.copy_from_slice(&rest);
            black_box(lbfgs.minimize(&mut sys, &mut state, Some(&inertia))?);
            Ok(())
        })?;
    }
    Ok(())
}

fn sweeps(config: &Config, subdivisions: u32) -> Result<(), Error> {
    let mesh = generate::icosphere(1.0, subdivisions)?;
    let l = operators::cotangent_laplacian(&mesh)?;
    let m = operators::mass_matrix(&mesh, MassKind::Voronoi)?;
    let a = &m - &l;
    let options = CholeskyOptions {
        ordering: Ordering::Geometric(mesh.positions().to_vec()),
        // faer's solve on rayon's pool; the interleaved sweeps split in two regardless.
        threads: 0,
        ..CholeskyOptions::default()
    };
    let mut chol = SparseCholesky::with_options(&a, &options)?;
    let n = chol.dim();
    let rhs: Vec<Vec3A> = (0..n)
        .map(|i| {
            let t = i as f32;
            Vec3A::new(t.sin(), (0.5 * t).cos(), 1.0)
        })
        .collect();
    let mut out = vec![Vec3A::ZERO; n];
    let work = format!("sweeps_{n}rows");
    if !chol.sweeps_split() {
        println!("# {work}: the elimination tree has no split; spin and rayon are one path");
    }
    // Ten solves per call, as one projective-dynamics frame makes.
    const SOLVES: usize = 10;
    for strategy in STRATEGIES {
        measure(config, &work, strategy, || {
            if strategy == "rayon" {
                // The public solve: its split sweeps go through `rayon::join`.
                for _ in 0..SOLVES {
                    chol.solve_vec3_f32(&rhs, &mut out)?;
                }
            } else {
                chol.solve_vec3_f32_paired(&rhs, &mut out, SOLVES)?;
            }
            black_box(&out);
            Ok(())
        })?;
    }
    let mut columns = vec![0.0f32; 3 * n];
    measure(config, &work, "faer", || {
        for _ in 0..SOLVES {
            for (i, r) in rhs.iter().enumerate() {
                columns[i] = r.x;
                columns[n + i] = r.y;
                columns[2 * n + i] = r.z;
            }
            chol.solve_in_place_f32(&mut columns, 3)?;
        }
        black_box(&columns);
        Ok(())
    })?;
    Ok(())
}

fn main() -> Result<(), Error> {
    let config = Config::from_env();
    println!(
        "# rayon pool {} threads, {} cores available{}",
        rayon::current_num_threads(),
        threads::cores(),
        if config.quick { ", quick sizes" } else { "" }
    );
    let q = config.quick;
    if config.wants("explicit") {
        explicit(&config, if q { 32 } else { 64 })?;
    }
    if config.wants("xpbd") {
        for n in if q { vec![32] } else { vec![64, 81] } {
            xpbd(&config, n)?;
        }
    }
    if config.wants("projective") {
        projective(&config, if q { 41 } else { 81 })?;
    }
    if config.wants("newton") {
        newton(&config, [6, 6, 5])?;
    }
    if config.wants("lbfgs") {
        lbfgs(&config, if q { [6, 6, 5] } else { [12, 12, 12] })?;
    }
    if config.wants("sweeps") {
        sweeps(&config, if q { 4 } else { 5 })?;
    }
    Ok(())
}
