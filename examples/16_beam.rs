//! A cantilever of linear tetrahedra against Euler-Bernoulli beam theory: a beam
//! `L x h x h` (`L/h = 10`), clamped at `x = 0`, under a total tip load `P` spread over
//! the end face, has the tip deflection `P L^3 / (3 E I)`, `I = h^4 / 12` (plus a
//! Timoshenko shear correction of `3 E I / (kappa G A L^2) = 0.6%` with `nu = 0`). Linear
//! tets lock in bending, so the error falls as about `1/n^2` with `n` cells through the
//! height.
//!
//! `cargo run --release --example 16_beam`

use std::time::Instant;

use sinew::geometry::generate;
use sinew::geometry::glam::DVec3;
use sinew::solver::fem::{
    FemParams, FemSystem, Fixed, Lame, Material, Model, Newton, NewtonOptions,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (length, height, youngs, load): (f64, f64, f64, f64) = (10.0, 1.0, 1e6, 1.0);
    let exact = load * length.powi(3) / (3.0 * youngs * height.powi(4) / 12.0);
    println!(
        "cantilever {length} x {height} x {height}, E = {youngs}, nu = 0, P = {load}: Euler-Bernoulli {exact:.6e}"
    );
    println!(
        "{:>14} {:>8} {:>14} {:>8} {:>8}",
        "cells", "tets", "tip", "error", "time"
    );
    for (along, across, deep) in [(25, 5, 2), (50, 10, 2), (100, 20, 2), (150, 30, 3)] {
        let start = Instant::now();
        let mesh = generate::tet_box(DVec3::new(length, height, height), [along, across, deep])?;
        let fixed: Vec<Fixed> = mesh
            .positions()
            .iter()
            .enumerate()
            .filter(|(_, x)| x.x <= 1e-9)
            .map(|(vertex, &position)| Fixed { vertex, position })
            .collect();
        let material = Material::new(Model::Linear, Lame::from_young_poisson(youngs, 0.0)?)?;
        let mut sys = FemSystem::new(&mesh, material, &FemParams::default(), &fixed)?;
        let tip: Vec<usize> = (0..mesh.vertex_count())
            .filter(|&v| mesh.positions()[v].x >= length - 1e-9)
            .collect();
        let mut loads = vec![DVec3::ZERO; mesh.vertex_count()];
        for &v in &tip {
            loads[v].y = -load / tip.len() as f64;
        }
        sys.set_loads(&loads)?;
        let mut newton = Newton::new(
            &sys,
            NewtonOptions {
                tolerance: 1e-6,
                ..NewtonOptions::default()
            },
        )?;
        let mut x = mesh.positions().to_vec();
        newton.minimize(&mut sys, &mut x, None)?;
        let d = tip
            .iter()
            .map(|&v| mesh.positions()[v].y - x[v].y)
            .sum::<f64>()
            / tip.len() as f64;
        println!(
            "{:>14} {:>8} {d:>14.6e} {:>7.2}% {:>7.2}s",
            format!("{along}x{across}x{deep}"),
            mesh.tet_count(),
            100.0 * (d - exact).abs() / exact,
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
