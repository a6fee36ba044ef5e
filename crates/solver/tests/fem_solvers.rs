//! Static and dynamic FEM solves against closed forms: the cantilever against
//! Euler-Bernoulli, Stable Neo-Hookean recovering from a reflected mesh, L-BFGS
//! reaching Newton's residual on a dropped jelly block, and Rayleigh stiffness damping.

use glam::DVec3;
use sinew_geometry::generate;
use sinew_solver::Error;
use sinew_solver::fem::{
    FemIntegrator, FemParams, FemSimulation, FemStepOptions, FemSystem, Fixed, Ground, Lame,
    Material, Model, Newton, NewtonOptions,
};

/// Tip deflection of a clamped linear-elastic beam `[0, L] x [0, h] x [0, h]` (clamped
/// at `x = 0`) under a total downward tip load `p` spread evenly over the nodes of the
/// end face, by one static Newton solve.
fn cantilever_tip_deflection(
    length: f64,
    height: f64,
    resolution: [usize; 3],
    youngs: f64,
    p: f64,
) -> f64 {
    let mesh = generate::tet_box(DVec3::new(length, height, height), resolution).unwrap();
    // nu = 0: no Poisson coupling at the clamp, so Euler-Bernoulli applies as is.
    let lame = Lame::from_young_poisson(youngs, 0.0).unwrap();
    let fixed: Vec<Fixed> = mesh
        .positions()
        .iter()
        .enumerate()
        .filter(|(_, x)| x.x <= 1e-9)
        .map(|(vertex, &position)| Fixed { vertex, position })
        .collect();
    let mut sys = FemSystem::new(
        &mesh,
        Material::new(Model::Linear, lame).unwrap(),
        &FemParams::default(),
        &fixed,
    )
    .unwrap();
    let tip: Vec<usize> = (0..mesh.vertex_count())
        .filter(|&v| mesh.positions()[v].x >= length - 1e-9)
        .collect();
    let mut loads = vec![DVec3::ZERO; mesh.vertex_count()];
    for &v in &tip {
        loads[v] = DVec3::new(0.0, -p / tip.len() as f64, 0.0);
    }
    sys.set_loads(&loads).unwrap();
    // The residual's rounding floor is about 2e-7 of the load on the finest mesh (internal
    // forces far larger than the load, summed in floating point).
    let options = NewtonOptions {
        tolerance: 1e-6,
        ..NewtonOptions::default()
    };
    let mut newton = Newton::new(&sys, options).unwrap();
    let mut x = mesh.positions().to_vec();
    let report = newton.minimize(&mut sys, &mut x, None).unwrap();
    assert!(report.converged, "{report:?}");
    // Linear elasticity is quadratic: Newton's first step is the answer (later ones refine rounding).
    assert!(report.iterations <= 3, "{report:?}");
    tip.iter()
        .map(|&v| mesh.positions()[v].y - x[v].y)
        .sum::<f64>()
        / tip.len() as f64
}

/// Euler-Bernoulli `P L^3 / (3 E I)`, `I = h^4 / 12`, on a refinement sequence of a
/// beam with `L/h = 10` (cells 5, 10, 20 through the height, 2 through the depth, nu = 0):
/// the error shrinks under refinement (about as 1/n^2: linear tets lock in bending, 10
/// through the height are still 6% off) and is below 2% on the finest mesh (24k tets,
/// about a second at opt-level 1). The shear (Timoshenko) correction,
/// `3 E I / (kappa G A L^2) = 0.6%` here, is part of the remaining error.
#[test]
fn cantilever_converges_to_euler_bernoulli() {
    let (length, height, youngs, p): (f64, f64, f64, f64) = (10.0, 1.0, 1e6, 1.0);
    let inertia = height.powi(4) / 12.0;
    let exact = p * length.powi(3) / (3.0 * youngs * inertia);
    let mut errors = Vec::new();
    for (along, across, deep) in [(25, 5, 2), (50, 10, 2), (100, 20, 2)] {
        let d = cantilever_tip_deflection(length, height, [along, across, deep], youngs, p);
        let error = (d - exact).abs() / exact;
        println!(
            "{along} x {across} x {deep}: tip deflection {d:.6e}, Euler-Bernoulli {exact:.6e}, error {:.2}%",
            100.0 * error
        );
        errors.push(error);
    }
    assert!(
        errors.windows(2).all(|w| w[1] < w[0]),
        "error does not shrink: {errors:?}"
    );
    assert!(
        *errors.last().unwrap() < 0.02,
        "finest error {:.2}%",
        100.0 * errors.last().unwrap()
    );
}

/// A box reflected through the plane y = 0 (every tet inverted, det F = -1) relaxes back
/// to its rest shape under Stable Neo-Hookean. The nodes on y = 0 are fixed at rest: they
/// are unchanged by the reflection, so the constraint is consistent with both states and
/// removes the rigid modes.
#[test]
fn stable_neo_hookean_recovers_a_reflected_mesh() {
    let mesh = generate::tet_box(DVec3::new(1.0, 1.0, 1.0), [3, 3, 3]).unwrap();
    let lame = Lame::from_young_poisson(1e4, 0.3).unwrap();
    let fixed: Vec<Fixed> = mesh
        .positions()
        .iter()
        .enumerate()
        .filter(|(_, x)| x.y <= 1e-9)
        .map(|(vertex, &position)| Fixed { vertex, position })
        .collect();
    let material = Material::new(Model::StableNeoHookean, lame).unwrap();
    let mut sys = FemSystem::new(&mesh, material, &FemParams::default(), &fixed).unwrap();
    let mut x: Vec<DVec3> = mesh
        .positions()
        .iter()
        .map(|p| DVec3::new(p.x, -p.y, p.z))
        .collect();
    let before = sys.strain_stats(&x).unwrap();
    assert_eq!(before.inverted, mesh.tet_count());
    let mut newton = Newton::new(
        &sys,
        NewtonOptions {
            max_iterations: 200,
            tolerance: 1e-10,
            ..NewtonOptions::default()
        },
    )
    .unwrap();
    let report = newton.minimize(&mut sys, &mut x, None).unwrap();
    println!("reflected box: {report:?}");
    assert!(report.converged, "{report:?}");
    let after = sys.strain_stats(&x).unwrap();
    assert_eq!(after.inverted, 0);
    let worst = x
        .iter()
        .zip(mesh.positions())
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "largest distance from rest {worst}");
}

/// Neo-Hookean on an inverted state: an error naming the element, not NaN.
#[test]
fn neo_hookean_reports_an_inverted_element() {
    let mesh = generate::tet_box(DVec3::ONE, [1, 1, 1]).unwrap();
    let lame = Lame::from_young_poisson(1e4, 0.3).unwrap();
    let mut sys = FemSystem::new(
        &mesh,
        Material::new(Model::NeoHookean, lame).unwrap(),
        &FemParams::default(),
        &[],
    )
    .unwrap();
    let mut x = mesh.positions().to_vec();
    x[0] = DVec3::new(2.0, 2.0, 2.0);
    let energy = sys.objective(&x, None).unwrap();
    assert_eq!(energy, f64::INFINITY);
    let mut g = vec![DVec3::ZERO; x.len()];
    match sys.gradient(&x, None, &mut g) {
        Err(e @ Error::InvertedElement { .. }) => assert!(e.to_string().contains("tetrahedron")),
        other => panic!("{other:?}"),
    }
}

fn jelly(integrator: FemIntegrator, tolerance: f64) -> FemSimulation {
    let mut mesh = generate::tet_box(DVec3::splat(0.2), [4, 4, 4]).unwrap();
    for p in mesh.positions_mut() {
        *p += DVec3::new(0.0, 0.05, 0.0);
    }
    let params = FemParams {
        density: 1000.0,
        gravity: DVec3::new(0.0, -9.81, 0.0),
        ground: Some(Ground {
            height: 0.0,
            stiffness: 1e4,
        }),
    };
    let options = FemStepOptions {
        dt: 1.0 / 100.0,
        ..FemStepOptions::default()
    };
    snh_simulation(&mesh, &params, 0.4, integrator, options, tolerance)
}

/// The largest distance between corresponding points.
fn largest_distance(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (*p - *q).length())
        .fold(0.0, f64::max)
}

/// A Stable Neo-Hookean body (E = 1e5, density from `params`) with both inner solvers
/// set to the absolute residual `tolerance` (no relative one).
fn snh_simulation(
    mesh: &sinew_geometry::TetMesh,
    params: &FemParams,
    poisson_ratio: f64,
    integrator: FemIntegrator,
    mut options: FemStepOptions,
    tolerance: f64,
) -> FemSimulation {
    let lame = Lame::from_young_poisson(1e5, poisson_ratio).unwrap();
    let material = Material::new(Model::StableNeoHookean, lame).unwrap();
    let sys = FemSystem::new(mesh, material, params, &[]).unwrap();
    options.newton.absolute_tolerance = tolerance;
    options.newton.tolerance = 0.0;
    options.lbfgs.absolute_tolerance = tolerance;
    options.lbfgs.tolerance = 0.0;
    options.lbfgs.max_iterations = 1000;
    FemSimulation::new(sys, integrator, options).unwrap()
}

/// The jelly dropped on the ground: L-BFGS converges to the same absolute residual as
/// Newton every frame, and both trajectories agree to the level that residual allows.
#[test]
fn lbfgs_reaches_the_newton_residual_on_the_jelly() {
    let tolerance = 1e-6;
    let mut newton = jelly(FemIntegrator::ImplicitEuler, tolerance);
    let mut lbfgs = jelly(FemIntegrator::ImplicitEulerLbfgs, tolerance);
    for frame in 0..15 {
        let a = newton.step().unwrap();
        let b = lbfgs.step().unwrap();
        println!(
            "frame {frame}: newton {} its {:.1e}, lbfgs {} its {:.1e}",
            a.iterations, a.residual, b.iterations, b.residual
        );
        assert!(
            a.converged && b.converged,
            "frame {frame}: newton {a:?}, lbfgs {b:?}"
        );
        assert!(b.residual <= tolerance);
    }
    let worst = largest_distance(newton.positions(), lbfgs.positions());
    assert!(worst < 1e-6, "trajectories differ by {worst}");
    // It fell and touched the ground, and nothing inverted.
    let lowest = newton
        .positions()
        .iter()
        .map(|p| p.y)
        .fold(f64::INFINITY, f64::min);
    assert!(lowest < 0.01, "lowest node at {lowest}");
    assert_eq!(
        newton
            .system()
            .strain_stats(newton.positions())
            .unwrap()
            .inverted,
        0
    );
}

/// Symplectic Euler of a free falling body (no ground, no elastic forces at rest):
/// after n steps v = n h g and x = x0 + h^2 g n (n + 1) / 2, exactly.
#[test]
fn symplectic_euler_free_fall() {
    let mesh = generate::tet_box(DVec3::ONE, [1, 1, 1]).unwrap();
    let lame = Lame::from_young_poisson(1e4, 0.3).unwrap();
    let params = FemParams {
        gravity: DVec3::new(0.0, -9.81, 0.0),
        ..FemParams::default()
    };
    let sys = FemSystem::new(
        &mesh,
        Material::new(Model::StableNeoHookean, lame).unwrap(),
        &params,
        &[],
    )
    .unwrap();
    let h = 1e-3;
    let mut sim = FemSimulation::new(
        sys,
        FemIntegrator::SymplecticEuler,
        FemStepOptions {
            dt: h,
            ..FemStepOptions::default()
        },
    )
    .unwrap();
    let n = 50;
    for _ in 0..n {
        sim.step().unwrap();
    }
    let drop = h * h * 9.81 * (n * (n + 1)) as f64 / 2.0;
    for (p, rest) in sim.positions().iter().zip(mesh.positions()) {
        assert!(
            (rest.y - p.y - drop).abs() < 1e-9,
            "{} vs {drop}",
            rest.y - p.y
        );
    }
}

/// A floating box released from a 5% stretch along x (no gravity, no ground), stepped
/// `steps` times with stiffness damping `beta`; returns the simulation.
fn released_box(integrator: FemIntegrator, beta: f64, steps: usize) -> FemSimulation {
    let mesh = generate::tet_box(DVec3::new(0.4, 0.1, 0.1), [8, 2, 2]).unwrap();
    let params = FemParams {
        density: 1000.0,
        gravity: DVec3::ZERO,
        ground: None,
    };
    let options = FemStepOptions {
        dt: 1e-3,
        stiffness_damping: beta,
        ..FemStepOptions::default()
    };
    let mut sim = snh_simulation(&mesh, &params, 0.3, integrator, options, 1e-9);
    for p in sim.positions_mut() {
        p.x *= 1.05;
    }
    for _ in 0..steps {
        let report = sim.step().unwrap();
        assert!(report.converged, "{report:?}");
    }
    sim
}

fn total_energy(sim: &FemSimulation) -> f64 {
    sim.kinetic_energy() + sim.potential_energy().unwrap()
}

/// Stiffness-proportional Rayleigh damping takes energy out of the oscillation beyond
/// implicit Euler's own numerical damping, the more the larger `beta`, for every
/// integrator; Newton and L-BFGS agree on the damped trajectory.
#[test]
fn stiffness_damping_dissipates_energy() {
    let steps = 40;
    let start = total_energy(&released_box(FemIntegrator::ImplicitEuler, 0.0, 0));
    let mut previous = f64::INFINITY;
    for beta in [0.0, 1e-4, 1e-3] {
        let newton = released_box(FemIntegrator::ImplicitEuler, beta, steps);
        let lbfgs = released_box(FemIntegrator::ImplicitEulerLbfgs, beta, steps);
        let (en, el) = (total_energy(&newton), total_energy(&lbfgs));
        println!("beta {beta:e}: energy {start:.6e} -> Newton {en:.6e}, L-BFGS {el:.6e}");
        assert!(
            en < start && en < previous,
            "beta {beta}: {en} after {previous}"
        );
        assert!(
            (en - el).abs() <= 1e-6 * start,
            "beta {beta}: {en} against {el}"
        );
        let worst = largest_distance(newton.positions(), lbfgs.positions());
        assert!(worst < 1e-8, "beta {beta}: trajectories differ by {worst}");
        previous = en;
    }
    // Symplectic Euler with the damping force taken at the step's start: the undamped
    // run keeps its energy within a few percent, the damped one loses some.
    // (dt = 1e-3 s is below the elements' wave transit time, about 5e-3 s here.)
    let explicit =
        |beta: f64| total_energy(&released_box(FemIntegrator::SymplecticEuler, beta, 200));
    let (undamped, damped) = (explicit(0.0), explicit(1e-4));
    println!("symplectic: {start:.6e} -> {undamped:.6e} undamped, {damped:.6e} damped");
    assert!(
        (undamped - start).abs() < 0.05 * start,
        "{undamped} against {start}"
    );
    assert!(damped < 0.9 * undamped, "{damped} against {undamped}");
}
