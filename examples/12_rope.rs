//! A rope pinned at one end, released horizontally: it swings down and, with damping,
//! comes to hang straight, each segment stretched by the weight below it. Printed: the
//! tip's path and the energy every half second, then the rest shape against the closed
//! form `l_s = L + (n - s) m g / k`.
//!
//! `cargo run --release --example 12_rope`

use sinew::geometry::glam::DVec3;
use sinew::solver::sim::{
    ClothParams, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions, rope,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (segments, length) = (20, 1.0);
    let params = ClothParams {
        stretch: 2000.0,
        bend: 0.0,
        damping: 0.5,
        mass: 0.01,
        ..Default::default()
    };
    let mut system = rope(segments, length, &params)?;
    system.particles.pin(0)?;
    system.environment.drag = 0.02;
    let settings = MassSpringStepOptions {
        dt: 1.0 / 120.0,
        iterations: 10,
        ..Default::default()
    };
    let mut sim = MassSpringSimulation::new(system, MassSpringIntegrator::ImplicitEuler, settings)?;
    println!("  time   tip x    tip y    kinetic (J)  potential (J)");
    for frame in 1..=120 * 20 {
        let report = sim.step()?;
        if frame % 60 == 0 && frame <= 120 * 5 {
            let tip = sim.system.particles.pos[segments];
            println!(
                "{:6.2} {:8.4} {:8.4} {:12.4e} {:12.4e}",
                report.time, tip.x, tip.y, report.energy.kinetic, report.energy.potential
            );
        }
    }
    let pos = &sim.system.particles.pos;
    let rest = length / segments as f64;
    let mut worst: f64 = 0.0;
    for s in 0..segments {
        let expected = rest + (segments - s) as f64 * params.mass * 9.81 / params.stretch;
        worst = worst.max((pos[s].distance(pos[s + 1]) - expected).abs());
    }
    let sideways = pos.iter().map(|p| p.x.abs()).fold(0.0, f64::max);
    println!(
        "after 20 s: kinetic {:.2e} J, worst segment length error {worst:.2e} m, largest |x| {sideways:.2e} m",
        sim.system.energy().kinetic
    );
    println!(
        "tip at {:.6} (straight down: {:.6})",
        pos[segments],
        DVec3::new(
            0.0,
            -(0..segments)
                .map(|s| rest + (segments - s) as f64 * params.mass * 9.81 / params.stretch)
                .sum::<f64>(),
            0.0
        )
    );
    Ok(())
}
