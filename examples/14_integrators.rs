//! The seven integrators side by side on one undamped spring chain (a rope of 10 springs
//! pinned at one end, released horizontally under gravity), for several time steps:
//! the relative drift of the total energy after 5 s, and whether the scheme stayed
//! stable. The estimated critical time step of the explicit schemes is printed first.
//!
//! `cargo run --release --example 14_integrators`

use sinew::solver::Error;
use sinew::solver::sim::{
    ClothParams, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions,
    MassSpringSystem, rope,
};

fn chain() -> Result<MassSpringSystem, Error> {
    let params = ClothParams {
        stretch: 500.0,
        bend: 0.0,
        damping: 0.0,
        mass: 0.01,
        ..Default::default()
    };
    let mut r = rope(10, 1.0, &params)?;
    r.particles.pin(0)?;
    Ok(r)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dt_crit = chain()?.critical_time_step();
    println!("estimated critical time step (2 / omega_max): {dt_crit:.3e} s\n");
    let steps = [1e-4, 1e-3, 3e-3, 1.0 / 60.0, 1.0 / 30.0];
    print!("{:18}", "integrator");
    for dt in steps {
        print!(" | dt = {dt:<9.2e}");
    }
    println!();
    println!("{}", "-".repeat(18 + steps.len() * 17));
    for integrator in MassSpringIntegrator::ALL {
        print!("{:18}", integrator.name());
        for dt in steps {
            let settings = MassSpringStepOptions {
                dt,
                iterations: 10,
                ..Default::default()
            };
            let mut sim = MassSpringSimulation::new(chain()?, integrator, settings)?;
            let e0 = sim.system.energy().total;
            let frames = (5.0 / dt).round() as usize;
            let mut cell = String::new();
            for _ in 0..frames {
                match sim.step() {
                    Ok(_) => {}
                    Err(Error::Unstable { step, .. }) => {
                        cell = format!("blew up @{step}");
                        break;
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            if cell.is_empty() {
                // Energy is measured against the initial total; the scale is the rope's
                // weight times its length (about 1 J here).
                let drift = (sim.system.energy().total - e0) / 1.0;
                cell = format!("{drift:+.3e} J");
            }
            print!(" | {cell:<15}");
        }
        println!();
    }
    println!(
        "\nExplicit schemes blow up above the critical step (explicit Euler gains energy at any\nstep); implicit Euler and projective dynamics lose energy (numerical damping), XPBD too;\nsymplectic Euler and Verlet keep it bounded while stable."
    );
    Ok(())
}
