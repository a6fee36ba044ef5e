//! A Stable Neo-Hookean jelly cube dropped on the ground, stepped by implicit Euler with
//! two inner solvers: Newton (projected Hessian, Cholesky refactorization every
//! iteration) and L-BFGS with a prefactored rest-shape Hessian (Liu, Bouaziz and Kavan
//! 2017). Both solve every frame to the same absolute residual; the table prints per
//! frame time, iterations and residual, and the ratio of the mean frame times.
//!
//! `cargo run --release --example 17_jelly [CELLS]` (default 8 cells per side).

use std::time::Instant;

use sinew::geometry::generate;
use sinew::geometry::glam::DVec3;
use sinew::solver::fem::{
    FemParams, FemSystem, Ground, Integrator, Lame, Material, Model, Simulation, SimulationOptions,
};

fn jelly(
    cells: usize,
    integrator: Integrator,
    tolerance: f64,
) -> Result<Simulation, Box<dyn std::error::Error>> {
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
    let mut options = SimulationOptions {
        dt: 0.01,
        ..SimulationOptions::default()
    };
    options.newton.tolerance = 0.0;
    options.newton.absolute_tolerance = tolerance;
    options.lbfgs.tolerance = 0.0;
    options.lbfgs.absolute_tolerance = tolerance;
    options.lbfgs.max_iterations = 2000;
    Ok(Simulation::new(sys, integrator, options)?)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cells: usize = std::env::args().nth(1).map_or(Ok(8), |s| s.parse())?;
    let tolerance = 1e-6;
    let mut newton = jelly(cells, Integrator::ImplicitEuler, tolerance)?;
    let mut lbfgs = jelly(cells, Integrator::ImplicitEulerLbfgs, tolerance)?;
    println!(
        "jelly: {} nodes, {} tets, dt = 0.01 s, residual target {tolerance:e} N",
        newton.system().node_count(),
        newton.system().elements().len()
    );
    println!(
        "{:>5} {:>10} {:>6} {:>9} {:>10} {:>6} {:>9} {:>9}",
        "frame", "newton ms", "iters", "residual", "lbfgs ms", "iters", "residual", "lowest y"
    );
    let (mut t_newton, mut t_lbfgs) = (0.0, 0.0);
    let frames = 40;
    for frame in 0..frames {
        let start = Instant::now();
        let a = newton.step()?;
        let ta = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let b = lbfgs.step()?;
        let tb = start.elapsed().as_secs_f64();
        t_newton += ta;
        t_lbfgs += tb;
        let lowest = lbfgs
            .positions()
            .iter()
            .map(|p| p.y)
            .fold(f64::INFINITY, f64::min);
        if frame % 4 == 0 || frame == frames - 1 {
            println!(
                "{frame:>5} {:>10.2} {:>6} {:>9.1e} {:>10.2} {:>6} {:>9.1e} {lowest:>9.4}",
                1e3 * ta,
                a.iterations,
                a.residual,
                1e3 * tb,
                b.iterations,
                b.residual
            );
        }
        if !(a.converged && b.converged) {
            println!("frame {frame}: not converged (newton {a:?}, lbfgs {b:?})");
        }
    }
    let diff = newton
        .positions()
        .iter()
        .zip(lbfgs.positions())
        .map(|(p, q)| (*p - *q).length())
        .fold(0.0, f64::max);
    println!(
        "mean frame: Newton {:.2} ms, L-BFGS {:.2} ms, ratio Newton / L-BFGS = {:.2}; trajectories differ by {diff:.1e} m",
        1e3 * t_newton / frames as f64,
        1e3 * t_lbfgs / frames as f64,
        t_newton / t_lbfgs
    );
    Ok(())
}
