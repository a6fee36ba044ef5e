//! A Stable Neo-Hookean jelly cube dropped on the ground, stepped by implicit Euler with
//! two inner solvers: Newton (projected Hessian, Cholesky refactorization every
//! iteration) and L-BFGS with a prefactored rest-shape Hessian (Liu, Bouaziz and Kavan
//! 2017). Both solve every frame to the same absolute residual.
//!
//! Each solver runs the whole drop on its own (as it would in an application: the other
//! solver's data does not share its caches), five times, alternating. A Newton run and
//! the L-BFGS run right after it make a pair; the figure is the median over the pairs of
//! the ratio of their mean frame times (two runs back to back see the same phase of a
//! noisy machine). The table prints per frame time, iterations and residual of the runs
//! with the median mean frame time.
//!
//! `cargo run --release --example 17_jelly [CELLS]` (default 8 cells per side).

use std::time::Instant;

use sinew::geometry::generate;
use sinew::geometry::glam::DVec3;
use sinew::solver::fem::{
    FemIntegrator, FemParams, FemSimulation, FemStepOptions, FemStepReport, FemSystem, Ground,
    Lame, Material, Model,
};

const FRAMES: usize = 40;
const RUNS: usize = 5;

fn jelly(
    cells: usize,
    integrator: FemIntegrator,
    tolerance: f64,
) -> Result<FemSimulation, Box<dyn std::error::Error>> {
    let mut mesh = generate::tet_box(DVec3::splat(0.2), [cells; 3])?;
    for p in mesh.positions_mut() {
        p.y += 0.05;
    }
    let params = FemParams {
        density: 1000.0,
        gravity: DVec3::new(0.0, -9.81, 0.0),
        ground: Some(Ground {
            height: 0.0,
            stiffness: 1e4,
        }),
    };
    let material = Material::new(Model::StableNeoHookean, Lame::from_young_poisson(1e5, 0.4)?)?;
    let sys = FemSystem::new(&mesh, material, &params, &[])?;
    let mut options = FemStepOptions {
        dt: 0.01,
        ..FemStepOptions::default()
    };
    options.newton.tolerance = 0.0;
    options.newton.absolute_tolerance = tolerance;
    options.lbfgs.tolerance = 0.0;
    options.lbfgs.absolute_tolerance = tolerance;
    options.lbfgs.max_iterations = 2000;
    Ok(FemSimulation::new(sys, integrator, options)?)
}

/// One drop: per frame seconds and reports, the lowest node per frame, final positions.
struct Run {
    seconds: Vec<f64>,
    reports: Vec<FemStepReport>,
    lowest: Vec<f64>,
    positions: Vec<DVec3>,
}

impl Run {
    fn mean(&self) -> f64 {
        self.seconds.iter().sum::<f64>() / self.seconds.len() as f64
    }
}

fn drop_jelly(
    cells: usize,
    integrator: FemIntegrator,
    tolerance: f64,
) -> Result<Run, Box<dyn std::error::Error>> {
    let mut sim = jelly(cells, integrator, tolerance)?;
    let mut run = Run {
        seconds: Vec::with_capacity(FRAMES),
        reports: Vec::with_capacity(FRAMES),
        lowest: Vec::with_capacity(FRAMES),
        positions: Vec::new(),
    };
    for frame in 0..FRAMES {
        let start = Instant::now();
        let report = sim.step()?;
        run.seconds.push(start.elapsed().as_secs_f64());
        if !report.converged {
            println!("{integrator:?}, frame {frame}: not converged ({report:?})");
        }
        run.reports.push(report);
        run.lowest.push(
            sim.positions()
                .iter()
                .map(|p| p.y)
                .fold(f64::INFINITY, f64::min),
        );
    }
    run.positions = sim.positions().to_vec();
    Ok(run)
}

/// The run with the median mean frame time.
fn median(mut runs: Vec<Run>) -> Run {
    runs.sort_by(|a, b| a.mean().total_cmp(&b.mean()));
    runs.swap_remove(runs.len() / 2)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cells: usize = std::env::args().nth(1).map_or(Ok(8), |s| s.parse())?;
    let tolerance = 1e-6;
    let probe = jelly(cells, FemIntegrator::ImplicitEuler, tolerance)?;
    println!(
        "jelly: {} nodes, {} tets, dt = 0.01 s, residual target {tolerance:e} N, {FRAMES} frames, median of {RUNS} runs per solver",
        probe.system().node_count(),
        probe.system().elements().len()
    );
    let (mut newton_runs, mut lbfgs_runs) = (Vec::new(), Vec::new());
    for _ in 0..RUNS {
        newton_runs.push(drop_jelly(cells, FemIntegrator::ImplicitEuler, tolerance)?);
        lbfgs_runs.push(drop_jelly(
            cells,
            FemIntegrator::ImplicitEulerLbfgs,
            tolerance,
        )?);
    }
    let means = |runs: &[Run]| {
        runs.iter()
            .map(|r| format!("{:.2}", 1e3 * r.mean()))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let (newton_means, lbfgs_means) = (means(&newton_runs), means(&lbfgs_runs));
    let mut ratios: Vec<f64> = newton_runs
        .iter()
        .zip(&lbfgs_runs)
        .map(|(a, b)| a.mean() / b.mean())
        .collect();
    ratios.sort_by(f64::total_cmp);
    let pair_ratios = ratios
        .iter()
        .map(|r| format!("{r:.2}"))
        .collect::<Vec<_>>()
        .join(" ");
    let (newton, lbfgs) = (median(newton_runs), median(lbfgs_runs));
    println!(
        "{:>5} {:>10} {:>6} {:>9} {:>10} {:>6} {:>9} {:>9}",
        "frame", "newton ms", "iters", "residual", "lbfgs ms", "iters", "residual", "lowest y"
    );
    for frame in 0..FRAMES {
        if frame % 4 == 0 || frame == FRAMES - 1 {
            let (a, b) = (&newton.reports[frame], &lbfgs.reports[frame]);
            println!(
                "{frame:>5} {:>10.2} {:>6} {:>9.1e} {:>10.2} {:>6} {:>9.1e} {:>9.4}",
                1e3 * newton.seconds[frame],
                a.iterations,
                a.residual,
                1e3 * lbfgs.seconds[frame],
                b.iterations,
                b.residual,
                lbfgs.lowest[frame]
            );
        }
    }
    let iterations = |run: &Run| run.reports.iter().map(|r| r.iterations).sum::<usize>();
    let diff = newton
        .positions
        .iter()
        .zip(&lbfgs.positions)
        .map(|(p, q)| (*p - *q).length())
        .fold(0.0, f64::max);
    println!(
        "mean frame, each run: Newton {newton_means} ms, L-BFGS {lbfgs_means} ms; iterations in all: Newton {}, L-BFGS {}",
        iterations(&newton),
        iterations(&lbfgs)
    );
    println!(
        "median mean frame: Newton {:.2} ms, L-BFGS {:.2} ms; trajectories differ by {diff:.1e} m",
        1e3 * newton.mean(),
        1e3 * lbfgs.mean(),
    );
    println!(
        "ratio Newton / L-BFGS per pair: {pair_ratios}; median {:.2}",
        ratios[ratios.len() / 2]
    );
    Ok(())
}
