//! The 1D bar: `n` linear elements on `[0, L]`, fixed at `X = 0`, pulled by a traction `t`
//! at `X = L`. Linear elements reproduce the exact `u(X) = t X / E` at the nodes (to
//! rounding, on any mesh); for nonlinear StVK and Neo-Hookean bars, Newton's method finds
//! the uniform stretch `s*` with `P(s*) = t`, checked against a bisection of the closed
//! form.
//!
//! `cargo run --release --example 15_bar_1d`

use sinew::solver::fem::Lame;
use sinew::solver::fem::bar::{Bar, BarMaterial};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (length, e, t) = (2.0, 2.0e5, 150.0);
    println!(
        "linear bar: L = {length} m, E = {e} Pa, t = {t} Pa, u(L) exact = {:.6e} m",
        t * length / e
    );
    println!("{:>9} {:>16} {:>12}", "elements", "u(L)", "max |u - t X/E|");
    for n in [1, 2, 5, 10, 100, 1000] {
        let bar = Bar::uniform(length, n, BarMaterial::Linear { youngs_modulus: e })?;
        let sol = bar.solve(t)?;
        let worst = sol
            .displacements
            .iter()
            .zip(bar.nodes())
            .map(|(u, x)| (u - t * x / e).abs())
            .fold(0.0, f64::max);
        println!("{n:>9} {:>16.10e} {worst:>12.2e}", sol.displacements[n]);
    }

    let lame = Lame::from_young_poisson(1e4, 0.3)?;
    println!("\nnonlinear bars (20 elements): stretch from Newton vs the closed form P(s) = t");
    println!(
        "{:>12} {:>10} {:>14} {:>14} {:>10} {:>6}",
        "material", "t", "s (FEM)", "s (exact)", "|P(s) - t|", "iters"
    );
    for (name, material, t) in [
        (
            "StVK",
            BarMaterial::Stvk {
                youngs_modulus: 1e4,
            },
            3e3,
        ),
        ("Neo-Hookean", BarMaterial::NeoHookean { lame }, 4e3),
        ("Neo-Hookean", BarMaterial::NeoHookean { lame }, -2e3),
    ] {
        let bar = Bar::uniform(1.0, 20, material)?;
        let sol = bar.solve(t)?;
        let s = sol.positions[20];
        let exact = material.exact_stretch(t)?;
        println!(
            "{name:>12} {t:>10.1} {s:>14.10} {exact:>14.10} {:>10.2e} {:>6}",
            (material.stress(s) - t).abs(),
            sol.iterations
        );
    }
    Ok(())
}
