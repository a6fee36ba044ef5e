//! The integrators on a harmonic oscillator (one particle on a spring to a pinned one, no
//! gravity) against the closed form: convergence orders, energy behaviour over long runs,
//! the stability limit and the blow-up error; and stiff cloth at a film time step.

use glam::DVec3;
use sinew_solver::Error;
use sinew_solver::sim::{
    ClothParams, Environment, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions,
    MassSpringSystem, Particles, SpringKind, Springs, cloth_grid, pin_grid_corners,
};

const REST: f64 = 1.0;
const AMPLITUDE: f64 = 0.1;

/// Particle 0 pinned at the origin, particle 1 of mass `m` at `REST + AMPLITUDE` on +x,
/// at rest, joined by a spring of stiffness `k`: `x(t) = REST + A cos(omega t)`,
/// `omega = sqrt(k/m)`.
fn oscillator(k: f64, m: f64) -> MassSpringSystem {
    let positions = vec![DVec3::ZERO, DVec3::new(REST + AMPLITUDE, 0.0, 0.0)];
    let mut particles = Particles::with_masses(positions, &[m, m]).unwrap();
    particles.pin(0).unwrap();
    let springs = Springs::new(
        2,
        vec![[0, 1]],
        vec![REST],
        vec![k],
        vec![0.0],
        vec![SpringKind::Structural],
    )
    .unwrap();
    let mut system = MassSpringSystem::new(particles, springs).unwrap();
    system.environment = Environment {
        gravity: DVec3::ZERO,
        ..Default::default()
    };
    system
}

fn simulator(
    system: MassSpringSystem,
    integrator: MassSpringIntegrator,
    dt: f64,
) -> MassSpringSimulation {
    let settings = MassSpringStepOptions {
        dt,
        iterations: 20,
        tolerance: 1e-13,
        ..Default::default()
    };
    MassSpringSimulation::new(system, integrator, settings).unwrap()
}

/// Position error at `t_end` against `REST + A cos(omega t)`.
fn error_at(integrator: MassSpringIntegrator, omega: f64, h: f64, t_end: f64) -> f64 {
    let mut sim = simulator(oscillator(omega * omega, 1.0), integrator, h);
    let steps = (t_end / h).round() as usize;
    for _ in 0..steps {
        sim.step().unwrap();
    }
    let exact = REST + AMPLITUDE * (omega * sim.time()).cos();
    let exact_v = -AMPLITUDE * omega * (omega * sim.time()).sin();
    let p = &sim.system.particles;
    ((p.pos[1].x - exact).powi(2) + ((p.vel[1].x - exact_v) / omega).powi(2)).sqrt()
}

/// Observed order from errors at h, h/2, h/4: the mean of the two log2 ratios.
fn observed_order(integrator: MassSpringIntegrator, h: f64) -> f64 {
    let omega = 2.0;
    let e: Vec<f64> = [h, h / 2.0, h / 4.0]
        .iter()
        .map(|&h| error_at(integrator, omega, h, 1.0))
        .collect();
    let o1 = (e[0] / e[1]).log2();
    let o2 = (e[1] / e[2]).log2();
    println!(
        "{}: errors {e:?}, orders {o1:.4} {o2:.4}",
        integrator.name()
    );
    0.5 * (o1 + o2)
}

#[test]
fn convergence_orders_on_the_harmonic_oscillator() {
    for (integrator, h, expected) in [
        (MassSpringIntegrator::ExplicitEuler, 0.01, 1.0),
        (MassSpringIntegrator::SymplecticEuler, 0.01, 1.0),
        (MassSpringIntegrator::ImplicitEuler, 0.01, 1.0),
        (MassSpringIntegrator::Verlet, 0.01, 2.0),
        (MassSpringIntegrator::Rk4, 0.05, 4.0),
    ] {
        let order = observed_order(integrator, h);
        assert!(
            (order - expected).abs() < 0.15,
            "{}: observed order {order}, expected {expected}",
            integrator.name()
        );
    }
}

/// Total energy after each of `steps` steps.
fn energy_history(integrator: MassSpringIntegrator, omega: f64, h: f64, steps: usize) -> Vec<f64> {
    let mut sim = simulator(oscillator(omega * omega, 1.0), integrator, h);
    (0..steps)
        .map(|_| sim.step().unwrap().energy.total)
        .collect()
}

#[test]
fn symplectic_schemes_keep_energy_bounded_over_a_hundred_thousand_steps() {
    let omega = 2.0;
    let h = 0.01;
    let e0 = 0.5 * omega * omega * AMPLITUDE * AMPLITUDE;
    for integrator in [
        MassSpringIntegrator::SymplecticEuler,
        MassSpringIntegrator::Verlet,
    ] {
        let history = energy_history(integrator, omega, h, 100_000);
        let deviation = |window: &[f64]| {
            window
                .iter()
                .map(|e| (e - e0).abs() / e0)
                .fold(0.0, f64::max)
        };
        let first = deviation(&history[..10_000]);
        let last = deviation(&history[90_000..]);
        println!(
            "{}: max relative energy deviation first 1e4 steps {first:.3e}, last 1e4 {last:.3e}",
            integrator.name()
        );
        // Symplectic Euler's energy oscillates by O(h omega), Verlet's by O((h omega)^2);
        // neither drifts: the last window deviates no more than the first.
        let bound = if integrator == MassSpringIntegrator::Verlet {
            (h * omega).powi(2)
        } else {
            h * omega
        };
        assert!(first <= bound && last <= bound, "{}", integrator.name());
        assert!(last <= first * (1.0 + 1e-6), "{} drifts", integrator.name());
    }
}

#[test]
fn explicit_euler_gains_and_implicit_euler_loses_energy_at_the_closed_form_rate() {
    // On a linear oscillator each explicit Euler step multiplies the energy by exactly
    // 1 + (h omega)^2 (the squared modulus of its amplification 1 + i h omega); each
    // implicit Euler step divides it by the same factor.
    let omega = 2.0;
    let h = 0.001;
    let steps = 100_000;
    let e0 = 0.5 * omega * omega * AMPLITUDE * AMPLITUDE;
    let factor = 1.0 + (h * omega).powi(2);
    let explicit = *energy_history(MassSpringIntegrator::ExplicitEuler, omega, h, steps)
        .last()
        .unwrap();
    let implicit = *energy_history(MassSpringIntegrator::ImplicitEuler, omega, h, steps)
        .last()
        .unwrap();
    let expected_gain = factor.powi(steps as i32);
    println!(
        "explicit gain {}, implicit loss {}",
        explicit / e0,
        implicit / e0
    );
    assert!(explicit > 1.4 * e0);
    assert!(implicit < 0.7 * e0);
    assert!(((explicit / e0) / expected_gain - 1.0).abs() < 1e-8);
    assert!(((implicit / e0) * expected_gain - 1.0).abs() < 1e-8);
}

#[test]
fn critical_time_step_is_two_over_omega_on_the_oscillator() {
    let omega: f64 = 10.0;
    let system = oscillator(omega * omega, 1.0);
    let true_limit = 2.0 / omega;
    // The Gershgorin estimate is exact for one particle on a spring to a pinned one.
    assert!((system.critical_time_step() / true_limit - 1.0).abs() < 1e-12);

    // Symplectic Euler just below the limit stays bounded...
    let mut sim = simulator(
        oscillator(omega * omega, 1.0),
        MassSpringIntegrator::SymplecticEuler,
        0.99 * true_limit,
    );
    for _ in 0..10_000 {
        let report = sim.step().unwrap();
        assert!(report.finite);
    }
    // ...and just above it is stopped with the critical time step in the error.
    for (integrator, dt) in [
        (MassSpringIntegrator::SymplecticEuler, 1.05 * true_limit),
        (MassSpringIntegrator::ExplicitEuler, 1.05 * true_limit),
        (MassSpringIntegrator::Verlet, 1.05 * true_limit),
    ] {
        let mut sim = simulator(oscillator(omega * omega, 1.0), integrator, dt);
        let error = (0..100_000)
            .find_map(|_| sim.step().err())
            .unwrap_or_else(|| panic!("{} did not blow up", integrator.name()));
        match error {
            Error::Unstable {
                dt_critical,
                integrator: name,
                ..
            } => {
                assert_eq!(name, integrator.name());
                assert!((dt_critical / true_limit - 1.0).abs() < 1e-12);
            }
            other => panic!("expected Unstable, got {other}"),
        }
        let message = format!(
            "{}",
            Error::Unstable {
                integrator: "x",
                step: 1,
                time: 0.0,
                dt,
                dt_critical: true_limit,
                reason: "r"
            }
        );
        assert!(message.contains("critical time step"));
    }
}

/// A 16 x 16 cloth of stiff springs, pinned at the top corners.
fn stiff_cloth() -> MassSpringSystem {
    let params = ClothParams {
        stretch: 1e5,
        shear: 1e4,
        bend: 10.0,
        damping: 0.1,
        mass: 0.01,
    };
    let mut cloth = cloth_grid(16, 16, 1.0, 1.0, &params).unwrap();
    pin_grid_corners(&mut cloth, 16, 16, &["top-left", "top-right"]).unwrap();
    cloth
}

#[test]
fn stiff_cloth_at_a_thirtieth_of_a_second() {
    let dt = 1.0 / 30.0;
    let cloth = stiff_cloth();
    let dt_crit = cloth.critical_time_step();
    println!("stiff cloth: estimated critical dt {dt_crit:.3e} s");
    assert!(dt > 10.0 * dt_crit);

    let mut explicit = simulator(stiff_cloth(), MassSpringIntegrator::ExplicitEuler, dt);
    let error = (0..100).find_map(|_| explicit.step().err());
    assert!(
        matches!(error, Some(Error::Unstable { .. })),
        "explicit Euler should be stopped, got {error:?}"
    );

    for integrator in [
        MassSpringIntegrator::ImplicitEuler,
        MassSpringIntegrator::Xpbd,
        MassSpringIntegrator::Projective,
    ] {
        let settings = MassSpringStepOptions {
            dt,
            iterations: 10,
            substeps: if integrator == MassSpringIntegrator::Xpbd {
                10
            } else {
                1
            },
            ..Default::default()
        };
        let mut sim = MassSpringSimulation::new(stiff_cloth(), integrator, settings).unwrap();
        let mut last = None;
        for _ in 0..60 {
            let report = sim.step().unwrap();
            assert!(report.finite, "{}", integrator.name());
            last = Some(report);
        }
        let last = last.unwrap();
        println!(
            "{}: after 2 s, kinetic {:.3e} J, max strain {:.3e}",
            integrator.name(),
            last.energy.kinetic,
            last.max_strain
        );
        // Stiff springs stay close to their rest length: no blow-up, no collapse.
        assert!(last.max_strain < 0.2, "{}", integrator.name());
    }
}
