//! A cloth pinned at two corners falls onto a sphere and the ground, with the same scene
//! stepped by implicit Euler, XPBD and projective dynamics: kinetic energy, largest
//! strain and the lowest point every half second, and the time per frame.
//!
//! `cargo run --release --example 13_cloth`

use std::time::Instant;

use sinew::geometry::glam::DVec3;
use sinew::solver::sim::{
    ClothParams, Collider, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions,
    MassSpringSystem, Shape, cloth_grid, pin_grid_corners,
};

fn scene() -> Result<MassSpringSystem, Box<dyn std::error::Error>> {
    let n = 32;
    let params = ClothParams {
        stretch: 2000.0,
        shear: 200.0,
        bend: 2.0,
        damping: 0.2,
        mass: 1.0 / (n * n) as f64,
    };
    let mut cloth = cloth_grid(n, n, 1.0, 1.0, &params)?;
    // Horizontal, 0.2 m above a ball.
    for p in cloth.particles.pos.iter_mut() {
        *p = DVec3::new(p.x - 0.5, 0.5, p.y + 0.5);
    }
    pin_grid_corners(&mut cloth, n, n, &["top-left", "top-right"])?;
    cloth.environment.drag = 0.001;
    cloth.colliders.push(
        Collider::new(Shape::Sphere {
            center: DVec3::new(0.0, 0.0, 0.1),
            radius: 0.3,
        })?
        .with_material(0.0, 0.3)?,
    );
    cloth.colliders.push(Collider::new(Shape::Plane {
        point: DVec3::new(0.0, -0.6, 0.0),
        normal: DVec3::Y,
    })?);
    Ok(cloth)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for (integrator, substeps, iterations) in [
        (MassSpringIntegrator::ImplicitEuler, 1, 5),
        (MassSpringIntegrator::Xpbd, 10, 1),
        (MassSpringIntegrator::Projective, 1, 10),
    ] {
        let settings = MassSpringStepOptions {
            dt: 1.0 / 30.0,
            substeps,
            iterations,
            ..Default::default()
        };
        let mut sim = MassSpringSimulation::new(scene()?, integrator, settings)?;
        println!(
            "{} ({substeps} substeps, {iterations} iterations)",
            integrator.name()
        );
        println!("  time  kinetic (J)  max strain  lowest y");
        let start = Instant::now();
        let frames = 90;
        for frame in 1..=frames {
            let report = sim.step()?;
            if frame % 15 == 0 {
                let lowest = sim
                    .system
                    .particles
                    .pos
                    .iter()
                    .map(|p| p.y)
                    .fold(f64::MAX, f64::min);
                println!(
                    "{:6.2} {:12.4e} {:11.4} {:9.4}",
                    report.time, report.energy.kinetic, report.max_strain, lowest
                );
            }
        }
        println!(
            "  {:.2} ms per frame\n",
            start.elapsed().as_secs_f64() * 1e3 / frames as f64
        );
    }
    Ok(())
}
