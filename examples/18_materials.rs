//! Stress-strain curves of the hyperelastic models in uniaxial stretch
//! `F = diag(s, 1, 1)` (laterally constrained, so no inner solve is needed): the nominal
//! stress `P_11(s)` of each model, with the Stable Neo-Hookean energies reparametrized so
//! that all models share the same linearization (`E = 1 MPa`, `nu = 0.3`). Near `s = 1`
//! the columns agree to first order; in compression Neo-Hookean diverges at `s -> 0`,
//! StVK softens and turns back, and the Stable Neo-Hookean energies stay finite through
//! inversion.
//!
//! `cargo run --release --example 18_materials`

use sinew::geometry::glam::{DMat3, DVec3};
use sinew::solver::fem::{Hyperelastic, Lame, Material, Model};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let lame = Lame::from_young_poisson(1e6, 0.3)?;
    let materials: Vec<Material> = Model::ALL
        .iter()
        .map(|&m| Material::linearizing_to(m, lame))
        .collect::<Result<_, _>>()?;
    println!(
        "P_11 (MPa) at F = diag(s, 1, 1); lambda + 2 mu = {:.4} MPa is the slope at s = 1",
        (lame.lambda + 2.0 * lame.mu) / 1e6
    );
    print!("{:>6}", "s");
    for m in &materials {
        print!(" {:>14}", m.model().name());
    }
    println!();
    for k in -6..=6 {
        let s = 1.0 + 0.2 * k as f64;
        print!("{s:>6.2}");
        let f = DMat3::from_diagonal(DVec3::new(s, 1.0, 1.0));
        for m in &materials {
            match m.pk1(f) {
                Ok(p) => print!(" {:>14.5}", p.x_axis.x / 1e6),
                Err(_) => print!(" {:>14}", "undefined"),
            }
        }
        println!();
    }
    Ok(())
}
