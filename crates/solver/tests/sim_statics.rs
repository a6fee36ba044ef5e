//! Static equilibria: a hanging rope against Newton's method on the static forces, and a
//! damped cloth pinned at two corners coming to rest.

use glam::DVec3;
use nalgebra::{DMatrix, DVector};
use sinew_solver::sim::{
    ClothParams, Environment, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions,
    MassSpringSystem, cloth_grid, pin_grid_corners, rope,
};

const G: f64 = 9.81;

/// The static force on the free particles of a chain `x` (all particles, pinned ones
/// included) with segment stiffness `k`, rest length `rest` and mass `m`, written
/// independently of the library: gravity plus Hooke forces of the segments.
fn static_force(x: &[DVec3], k: f64, rest: f64, m: f64) -> Vec<DVec3> {
    let mut f = vec![DVec3::new(0.0, -m * G, 0.0); x.len()];
    for s in 0..x.len() - 1 {
        let d = x[s] - x[s + 1];
        let l = d.length();
        let fs = -k * (l - rest) * d / l;
        f[s] += fs;
        f[s + 1] -= fs;
    }
    f
}

/// Solves `F(x) = 0` for the free particles by Newton's method with a central-difference
/// Jacobian (dense LU); `pinned` particles keep their positions.
fn newton_equilibrium(
    mut x: Vec<DVec3>,
    pinned: &[usize],
    k: f64,
    rest: f64,
    m: f64,
) -> Vec<DVec3> {
    let free: Vec<usize> = (0..x.len()).filter(|i| !pinned.contains(i)).collect();
    let dof = 3 * free.len();
    let residual = |x: &[DVec3]| -> DVector<f64> {
        let f = static_force(x, k, rest, m);
        DVector::from_iterator(dof, free.iter().flat_map(|&i| f[i].to_array()))
    };
    for _ in 0..50 {
        let r = residual(&x);
        if r.norm() < 1e-12 {
            break;
        }
        let mut j = DMatrix::zeros(dof, dof);
        let eps = 1e-6;
        for (c, &i) in free.iter().enumerate() {
            for a in 0..3 {
                let mut plus = x.clone();
                let mut minus = x.clone();
                plus[i][a] += eps;
                minus[i][a] -= eps;
                let col = (residual(&plus) - residual(&minus)) / (2.0 * eps);
                j.set_column(3 * c + a, &col);
            }
        }
        let step = j.lu().solve(&(-r)).expect("the static Jacobian is regular");
        for (c, &i) in free.iter().enumerate() {
            x[i] += DVec3::new(step[3 * c], step[3 * c + 1], step[3 * c + 2]);
        }
    }
    assert!(residual(&x).norm() < 1e-10, "Newton did not converge");
    x
}

fn hanging_rope(segments: usize, k: f64, m: f64, damping: f64) -> MassSpringSystem {
    let params = ClothParams {
        stretch: k,
        bend: 0.0,
        damping,
        mass: m,
        ..Default::default()
    };
    let mut r = rope(segments, 1.0, &params).unwrap();
    r.environment = Environment {
        gravity: DVec3::new(0.0, -G, 0.0),
        drag: 0.05,
        wind: DVec3::ZERO,
    };
    r
}

fn run_to_rest(mut sim: MassSpringSimulation, max_steps: usize) -> Vec<DVec3> {
    for _ in 0..max_steps {
        let report = sim.step().unwrap();
        if report.energy.kinetic < 1e-26 {
            break;
        }
    }
    sim.system.particles.pos.clone()
}

#[test]
fn hanging_rope_matches_the_discrete_equilibrium() {
    let (segments, k, m) = (10, 200.0, 0.05);
    let rest = 1.0 / segments as f64;
    // Pinned at vertex 0 (hangs straight down) and pinned at both ends with the far end
    // moved in to 0.7 m (a sagging, catenary-like chain).
    for case in ["one end", "both ends"] {
        let mut system = hanging_rope(segments, k, m, 2.0);
        let mut pinned = vec![0];
        if case == "both ends" {
            system.particles.pos[segments].x = 0.7;
            for i in 1..segments {
                // Start slack and slightly below the line, so gravity picks the sag side.
                let t = i as f64 / segments as f64;
                system.particles.pos[i] = DVec3::new(0.7 * t, -0.1 * t * (1.0 - t), 0.0);
            }
            pinned.push(segments);
        }
        for &p in &pinned {
            system.particles.pin(p).unwrap();
        }
        // An independent initial guess for Newton: one end — straight down, each segment
        // stretched by the weight below it; both ends — a parabola of the rope's length.
        let guess: Vec<DVec3> = (0..=segments)
            .map(|i| {
                let t = i as f64 / segments as f64;
                if case == "one end" {
                    DVec3::new(0.0, -t, 0.0)
                } else {
                    DVec3::new(0.7 * t, -0.35 * 4.0 * t * (1.0 - t), 0.0)
                }
            })
            .collect();
        let mut guess = guess;
        guess[0] = system.particles.pos[0];
        if case == "both ends" {
            guess[segments] = system.particles.pos[segments];
        }
        let expected = newton_equilibrium(guess, &pinned, k, rest, m);

        for integrator in [
            MassSpringIntegrator::ImplicitEuler,
            MassSpringIntegrator::Projective,
        ] {
            let settings = MassSpringStepOptions {
                dt: 0.02,
                iterations: if integrator == MassSpringIntegrator::Projective {
                    50
                } else {
                    20
                },
                tolerance: 1e-14,
                ..Default::default()
            };
            let mut copy = hanging_rope(segments, k, m, 2.0);
            copy.particles = system.particles.clone();
            let sim = MassSpringSimulation::new(copy, integrator, settings).unwrap();
            let got = run_to_rest(sim, 20_000);
            let error = got
                .iter()
                .zip(&expected)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f64::max);
            println!(
                "{case}, {}: max distance to the Newton equilibrium {error:.3e} m",
                integrator.name()
            );
            assert!(error < 1e-6, "{case}, {}: {error}", integrator.name());
        }
        // The equilibrium is a real one: the one-end chain hangs straight down with
        // segment s stretched by the weight of the (segments - s) particles below it.
        if case == "one end" {
            for s in 0..segments {
                let l = expected[s].distance(expected[s + 1]);
                let below = (segments - s) as f64 * m * G;
                assert!((l - rest - below / k).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn cloth_pinned_at_two_corners_comes_to_rest() {
    let (c, r) = (12, 12);
    let params = ClothParams {
        stretch: 500.0,
        shear: 50.0,
        bend: 1.0,
        damping: 0.2,
        mass: 0.01,
    };
    let mut cloth = cloth_grid(c, r, 1.0, 1.0, &params).unwrap();
    // Hang it out of its plane so it swings: lay it horizontal (x-z) first.
    for p in cloth.particles.pos.iter_mut() {
        *p = DVec3::new(p.x, 0.0, p.y);
    }
    cloth.environment.drag = 0.01;
    pin_grid_corners(&mut cloth, c, r, &["top-left", "top-right"]).unwrap();
    let settings = MassSpringStepOptions {
        dt: 1.0 / 30.0,
        iterations: 5,
        ..Default::default()
    };
    let mut sim =
        MassSpringSimulation::new(cloth, MassSpringIntegrator::ImplicitEuler, settings).unwrap();
    let mut peak: f64 = 0.0;
    let mut at_20 = 0.0;
    let mut last = 0.0;
    for frame in 0..900 {
        let report = sim.step().unwrap();
        peak = peak.max(report.energy.kinetic);
        last = report.energy.kinetic;
        if frame == 600 {
            at_20 = last;
        }
    }
    println!("cloth: peak kinetic {peak:.3e} J, after 20 s {at_20:.3e} J, after 30 s {last:.3e} J");
    assert!(peak > 0.1, "the cloth should swing first");
    // Below a micro-joule (the cloth's weight is 1.44 N, its potential-energy range about
    // 1 J), and still decaying.
    assert!(
        last < 1e-6,
        "kinetic energy {last} J after 30 s (peak {peak})"
    );
    assert!(last < at_20);
    // At rest it hangs below the pinned edge.
    let lowest = sim
        .system
        .particles
        .pos
        .iter()
        .map(|p| p.y)
        .fold(f64::MAX, f64::min);
    assert!(lowest < -0.9);
}
