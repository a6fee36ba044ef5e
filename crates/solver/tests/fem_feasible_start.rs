//! Hyperelastic solves whose Dirichlet targets invert elements the moment they are
//! applied: a band of top nodes moved up by 15% of the height in one frame while the
//! bottom band is held, on a generated column with a sliver beside the band and on the
//! armadillo tet mesh. The solves start from the elastic extension of the prescribed
//! displacement and step the load where that guess still inverts an element.
//!
//! Tolerances (none of them loosened from an existing test). A load step's relative
//! tolerance is against the larger of its initial residual and the linearized reaction of
//! the whole load (see `sinew_solver::fem::continuation`).
//! - static Newton: relative residual `1e-11` per load step; the final free residual must
//!   be at most `1e-10` of the first load step's initial residual and of the reaction
//!   force at the moved band;
//! - implicit Euler (Newton): relative residual `1e-10` per load step;
//! - L-BFGS (static and implicit Euler): relative residual `1e-8` per load step (its
//!   default), at most 5000 iterations per step;
//! - every solve: `det F > 0` in every element at the end, fixed nodes at their targets to
//!   `1e-12` relative;
//! - Castigliano: the derivative of the equilibrium energy with respect to the band's
//!   displacement equals the band's reaction force to `1e-5` relative (central difference
//!   over `1e-3` of the displacement).

use sinew_testsupport::testdata;

use glam::DVec3;
use sinew_geometry::{TetMesh, generate, io};
use sinew_solver::Error;
use sinew_solver::fem::{
    ElasticExtension, FemIntegrator, FemParams, FemSimulation, FemStepOptions, FemSystem, Fixed,
    Lame, Lbfgs, LbfgsOptions, LoadPathOptions, Material, Model, Newton, NewtonOptions,
    SolveReport,
};

/// The prescribed stretch: the top band moves up by this fraction of the height.
const STRETCH: f64 = 0.15;

/// A tet mesh with a moved band and a held band, selected by height as on a real mesh.
struct Scenario {
    name: &'static str,
    mesh: TetMesh,
    band: Vec<usize>,
    bottom: Vec<usize>,
    height: f64,
}

/// A column `0.1 x 0.3 x 0.1` m of 2 x 6 x 2 cubes (Kuhn tets). Node 58, the middle node
/// of the `z = 0.1` face in the layer below the top, is raised by `0.54 h` and shifted by
/// `-0.45 h` in x (`h` the cell size): it joins the band (nodes above `0.3 - h/2`), and
/// tetrahedron 136 (nodes 36, 57, 58, 61: two free, two in the band) becomes a sliver of
/// 1% of a regular tet's volume, which inverts once the band rises by 0.4% of the height
/// with the free nodes left at rest.
fn sliver_column() -> Scenario {
    let (height, h) = (0.3, 0.05);
    let mut mesh = generate::tet_box(DVec3::new(0.1, height, 0.1), [2, 6, 2]).unwrap();
    assert_eq!(mesh.positions()[58], DVec3::new(0.05, 0.25, 0.1));
    mesh.positions_mut()[58] += DVec3::new(-0.45 * h, 0.54 * h, 0.0);
    let band = (0..mesh.vertex_count())
        .filter(|&v| mesh.positions()[v].y > height - 0.5 * h)
        .collect();
    let bottom = (0..mesh.vertex_count())
        .filter(|&v| mesh.positions()[v].y < 1e-9)
        .collect();
    Scenario {
        name: "sliver column",
        mesh,
        band,
        bottom,
        height,
    }
}

/// The armadillo (1,180 nodes, 3,717 tets): the top 10% of its height is the moved band,
/// the bottom 10% is held.
fn armadillo() -> Option<Scenario> {
    let path = testdata::file("assets/tet/armadillo_4k.node")?;
    let mesh = io::read_tet_mesh(&path).unwrap();
    let (lo, hi) = mesh
        .positions()
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    let height = hi - lo;
    let band = (0..mesh.vertex_count())
        .filter(|&v| mesh.positions()[v].y > hi - 0.1 * height)
        .collect();
    let bottom = (0..mesh.vertex_count())
        .filter(|&v| mesh.positions()[v].y < lo + 0.1 * height)
        .collect();
    Some(Scenario {
        name: "armadillo",
        mesh,
        band,
        bottom,
        height,
    })
}

fn scenarios() -> Vec<Scenario> {
    let mut all = vec![sliver_column()];
    all.extend(armadillo());
    all
}

impl Scenario {
    /// The band at rest + `lift` (m, upwards), the bottom at rest.
    fn fixed(&self, lift: f64) -> Vec<Fixed> {
        let rest = self.mesh.positions();
        let up = self.band.iter().map(|&vertex| Fixed {
            vertex,
            position: rest[vertex] + DVec3::new(0.0, lift, 0.0),
        });
        let held = self.bottom.iter().map(|&vertex| Fixed {
            vertex,
            position: rest[vertex],
        });
        up.chain(held).collect()
    }

    fn system(&self, model: Model, lift: f64) -> FemSystem {
        let lame = Lame::from_young_poisson(1e5, 0.3).unwrap();
        FemSystem::new(
            &self.mesh,
            Material::new(model, lame).unwrap(),
            &FemParams::default(),
            &self.fixed(lift),
        )
        .unwrap()
    }
}

/// The old starting point: the targets applied to the rest shape, free nodes at rest.
fn targets_on_rest(system: &FemSystem) -> Vec<DVec3> {
    let mut x = system.rest_positions().to_vec();
    system.apply_fixed(&mut x);
    x
}

/// `||g_free||` at `x` (no inertia).
fn free_residual(system: &mut FemSystem, x: &[DVec3]) -> f64 {
    let mut g = vec![DVec3::ZERO; x.len()];
    system.gradient(x, None, &mut g).unwrap();
    system.zero_fixed(&mut g);
    g.iter().map(|v| v.length_squared()).sum::<f64>().sqrt()
}

/// The reaction that holds the nodes `band` at their targets, summed: the external force
/// that balances their internal forces, `sum_band dW/dx` (the elastic energy's gradient).
fn reaction_on(system: &mut FemSystem, x: &[DVec3], band: &[usize]) -> DVec3 {
    let mut g = vec![DVec3::ZERO; x.len()];
    system.gradient(x, None, &mut g).unwrap();
    band.iter().map(|&v| g[v]).sum()
}

/// Every element keeps `det F > 0` and every fixed node sits at its target to 1e-12
/// relative; returns the smallest `det F`.
fn assert_feasible_and_on_target(system: &FemSystem, x: &[DVec3], what: &str) -> f64 {
    let stats = system.strain_stats(x).unwrap();
    assert_eq!(stats.inverted, 0, "{what}: inverted elements at the end");
    assert!(stats.min_det > 0.0, "{what}: min det F {}", stats.min_det);
    for f in system.fixed() {
        let error = (x[f.vertex] - f.position).length();
        assert!(
            error <= 1e-12 * f.position.length().max(1e-300),
            "{what}: fixed node {} is {error:e} off its target",
            f.vertex
        );
    }
    stats.min_det
}

fn newton_options(tolerance: f64) -> NewtonOptions {
    NewtonOptions {
        tolerance,
        ..NewtonOptions::default()
    }
}

/// The load path switched off: the whole displacement at once, free nodes at rest.
const OLD_PATH: LoadPathOptions = LoadPathOptions {
    extension: false,
    max_halvings: 0,
};

fn print_report(what: &str, r: &SolveReport, min_det: f64) {
    println!(
        "{what}: load steps {} (rejected {}), extension {}, iterations {}, residual {:.3e} \
         (initial {:.3e}, ratio {:.2e}), converged {}, min det F {min_det:.4}",
        r.load_steps,
        r.rejected_load_steps,
        r.extended,
        r.iterations,
        r.residual,
        r.initial_residual,
        r.residual / r.initial_residual,
        r.converged
    );
}

/// Neo-Hookean, 15% of the height in one static Newton solve. The old start (targets on
/// the rest shape) has an inverted element, and the old solve fails on it; the new one
/// reaches a residual of 1e-10 of the initial one and of the band's reaction, with every
/// `det F > 0` and the boundary met exactly.
#[test]
fn neo_hookean_stretch_in_one_static_frame() {
    for s in scenarios() {
        let lift = STRETCH * s.height;
        let mut system = s.system(Model::NeoHookean, lift);
        // The old failure mode: the band jumps, the free nodes stay.
        let old = targets_on_rest(&system);
        let stats = system.strain_stats(&old).unwrap();
        println!(
            "{}: {} nodes, {} tets, band {}, bottom {}; targets on the rest shape: {} inverted, min det F {:.4}",
            s.name,
            s.mesh.vertex_count(),
            s.mesh.tet_count(),
            s.band.len(),
            s.bottom.len(),
            stats.inverted,
            stats.min_det
        );
        assert!(stats.inverted > 0, "{}: the old start must invert", s.name);
        let mut g = vec![DVec3::ZERO; old.len()];
        assert!(matches!(
            system.gradient(&old, None, &mut g),
            Err(Error::InvertedElement { .. })
        ));
        let mut newton = Newton::new(
            &system,
            NewtonOptions {
                load_path: OLD_PATH,
                ..newton_options(1e-11)
            },
        )
        .unwrap();
        let mut x = s.mesh.positions().to_vec();
        match newton.minimize(&mut system, &mut x, None) {
            Err(Error::InfeasibleLoad { fraction, .. }) => assert_eq!(fraction, 0.0),
            other => panic!("{}: the old path gave {other:?}", s.name),
        }

        // Load steps alone (no extension: the free nodes start at rest at every step's
        // start), bisecting the load where a step's start inverts an element.
        newton.options = NewtonOptions {
            load_path: LoadPathOptions {
                extension: false,
                ..LoadPathOptions::default()
            },
            ..newton_options(1e-11)
        };
        let mut stepped = s.mesh.positions().to_vec();
        let report = newton.minimize(&mut system, &mut stepped, None).unwrap();
        let min_det = assert_feasible_and_on_target(&system, &stepped, s.name);
        print_report(
            &format!("{} static Newton, load steps only", s.name),
            &report,
            min_det,
        );
        assert!(report.converged && !report.extended);
        assert!(report.load_steps > 1 && report.rejected_load_steps > 0);

        // The new path.
        newton.options = newton_options(1e-11);
        let mut x = s.mesh.positions().to_vec();
        let report = newton.minimize(&mut system, &mut x, None).unwrap();
        let min_det = assert_feasible_and_on_target(&system, &x, s.name);
        print_report(&format!("{} static Newton", s.name), &report, min_det);
        assert!(report.converged && report.extended && report.load_steps >= 1);
        let residual = free_residual(&mut system, &x);
        let reaction = reaction_on(&mut system, &x, &s.band);
        println!(
            "{}: recomputed residual {residual:.3e}, band reaction {:.6e} N (y)",
            s.name, reaction.y
        );
        assert!(residual <= 1e-10 * report.initial_residual, "{residual:e}");
        assert!(residual <= 1e-10 * reaction.length(), "{residual:e}");
        // Both paths end at the same equilibrium.
        let apart = x
            .iter()
            .zip(&stepped)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max);
        println!("{}: the two paths end {apart:.2e} m apart", s.name);
        assert!(apart <= 1e-9 * s.height, "{apart:e}");
        // The body pulls the raised band down: the reaction that holds it points up.
        assert!(reaction.y > 0.0);
        // Force balance: the band's and the bottom's reactions cancel up to the free
        // residual (no external loads).
        let bottom = reaction_on(&mut system, &x, &s.bottom);
        let imbalance = (reaction + bottom).length();
        assert!(
            imbalance <= residual * 10.0 + 1e-12 * reaction.length(),
            "{}: reactions {reaction} and {bottom}",
            s.name
        );
    }
}

/// The band's reaction is the derivative of the equilibrium energy with respect to its
/// displacement (Castigliano's theorem, `dW/dlift = -sum_band dW/dx_y`): an independent
/// check that the solve found the equilibrium, not just some state that meets the
/// boundary. Central difference over 1e-3 of the lift, 1e-5 relative.
#[test]
fn band_reaction_matches_the_energy_derivative() {
    let s = sliver_column();
    let lift = STRETCH * s.height;
    let solve = |lift: f64| {
        let mut system = s.system(Model::NeoHookean, lift);
        let mut newton = Newton::new(&system, newton_options(1e-12)).unwrap();
        let mut x = s.mesh.positions().to_vec();
        let report = newton.minimize(&mut system, &mut x, None).unwrap();
        assert!(report.converged, "{report:?}");
        let energy = system.elastic_energy(&x).unwrap();
        let reaction = reaction_on(&mut system, &x, &s.band).y;
        (energy, reaction)
    };
    let eps = 1e-3 * lift;
    let (plus, _) = solve(lift + eps);
    let (minus, _) = solve(lift - eps);
    let (_, reaction) = solve(lift);
    let derivative = (plus - minus) / (2.0 * eps);
    let error = (derivative - reaction).abs() / reaction.abs();
    println!("dW/dlift {derivative:.9e} N, reaction {reaction:.9e} N, relative {error:.2e}");
    assert!(error <= 1e-5, "{derivative} vs {reaction}");
}

/// The same stretch by static L-BFGS, by implicit Euler (Newton on the incremental
/// potential) and by implicit Euler with L-BFGS, each in one frame from the rest shape.
#[test]
fn implicit_euler_and_lbfgs_take_the_same_stretch() {
    for s in scenarios() {
        let lift = STRETCH * s.height;
        // Static L-BFGS.
        let mut system = s.system(Model::NeoHookean, lift);
        let options = LbfgsOptions {
            max_iterations: 5000,
            ..LbfgsOptions::default()
        };
        let mut lbfgs = Lbfgs::new(&mut system, None, options).unwrap();
        let mut x = s.mesh.positions().to_vec();
        let report = lbfgs.minimize(&mut system, &mut x, None).unwrap();
        let min_det = assert_feasible_and_on_target(&system, &x, s.name);
        print_report(&format!("{} static L-BFGS", s.name), &report, min_det);
        assert!(report.converged && report.extended);

        // Implicit Euler, one frame of 10 ms, Newton and L-BFGS.
        for integrator in [
            FemIntegrator::ImplicitEuler,
            FemIntegrator::ImplicitEulerLbfgs,
        ] {
            let mut options = FemStepOptions {
                dt: 0.01,
                ..FemStepOptions::default()
            };
            options.newton.tolerance = 1e-10;
            options.lbfgs.max_iterations = 5000;
            let system = s.system(Model::NeoHookean, lift);
            let mut sim = FemSimulation::new(system, integrator, options).unwrap();
            // The simulation starts in the rest shape, fixed nodes included.
            assert_eq!(sim.positions(), s.mesh.positions());
            let report = sim.step().unwrap();
            let min_det = assert_feasible_and_on_target(sim.system(), sim.positions(), s.name);
            print_report(&format!("{} {integrator:?}", s.name), &report, min_det);
            assert!(report.converged && report.extended);
            // Fixed nodes carry no velocity; the next frame, with the targets still, is
            // one plain solve.
            for f in sim.system().fixed() {
                assert_eq!(sim.velocities()[f.vertex], DVec3::ZERO);
            }
            let next = sim.step().unwrap();
            assert!(next.converged && !next.extended && next.load_steps == 1);
            assert_feasible_and_on_target(sim.system(), sim.positions(), s.name);
        }
    }
}

/// Targets that move within a dynamic run: the band rises by 15% of the height between
/// two frames (after settling at rest); the frame that takes the jump stays feasible.
#[test]
fn targets_moved_between_frames_stay_feasible() {
    let s = sliver_column();
    let lift = STRETCH * s.height;
    let system = s.system(Model::NeoHookean, 0.0);
    let mut options = FemStepOptions {
        dt: 0.01,
        ..FemStepOptions::default()
    };
    // At rest the residual is rounding (2e-13 N), which no relative tolerance reduces.
    options.newton.absolute_tolerance = 1e-9;
    let mut sim = FemSimulation::new(system, FemIntegrator::ImplicitEuler, options).unwrap();
    let first = sim.step().unwrap();
    assert!(first.converged && !first.extended, "{first:?}");
    let targets = s.fixed(lift);
    for (k, f) in targets.iter().enumerate() {
        sim.system_mut().set_fixed_position(k, f.position).unwrap();
    }
    let report = sim.step().unwrap();
    let min_det = assert_feasible_and_on_target(sim.system(), sim.positions(), s.name);
    print_report("sliver column, targets moved mid-run", &report, min_det);
    assert!(report.converged && report.extended);
}

/// Fixed corotated and StVK on the same stretch: they are defined under inversion, so
/// nothing rejects a state, but they too start from the extension and converge; fixed
/// corotated ends with every `det F > 0`. StVK may settle elsewhere under compression,
/// so for it only convergence and the boundary are required (its `det F` is printed).
#[test]
fn corotated_and_stvk_take_the_same_stretch() {
    for s in scenarios() {
        let lift = STRETCH * s.height;
        for model in [Model::FixedCorotated, Model::Stvk] {
            let mut system = s.system(model, lift);
            let mut newton = Newton::new(&system, newton_options(1e-10)).unwrap();
            let mut x = s.mesh.positions().to_vec();
            let report = newton.minimize(&mut system, &mut x, None).unwrap();
            assert!(report.converged && report.extended, "{model}: {report:?}");
            let stats = system.strain_stats(&x).unwrap();
            print_report(&format!("{} {model}", s.name), &report, stats.min_det);
            for f in system.fixed() {
                assert!((x[f.vertex] - f.position).length() <= 1e-12 * f.position.length());
            }
            if model == Model::FixedCorotated {
                assert_feasible_and_on_target(&system, &x, s.name);
            }
        }
    }
}

/// A load no path reaches: two fixed corners of a cube swapped through each other (the
/// tets on their edge are flat half way and inside out beyond). The error names one of
/// those tets and the fraction reached: just short of one half.
#[test]
fn swapped_fixed_nodes_are_an_infeasible_load() {
    let mesh = generate::tet_box(DVec3::ONE, [1, 1, 1]).unwrap();
    let rest = mesh.positions().to_vec();
    // Nodes 0 = (0,0,0) and 1 = (1,0,0) swap; node 2 = (0,1,0) holds the rest.
    let fixed = [
        Fixed {
            vertex: 0,
            position: rest[1],
        },
        Fixed {
            vertex: 1,
            position: rest[0],
        },
        Fixed {
            vertex: 2,
            position: rest[2],
        },
    ];
    let lame = Lame::from_young_poisson(1e4, 0.3).unwrap();
    let mut system = FemSystem::new(
        &mesh,
        Material::new(Model::NeoHookean, lame).unwrap(),
        &FemParams::default(),
        &fixed,
    )
    .unwrap();
    let mut newton = Newton::new(&system, newton_options(1e-10)).unwrap();
    let mut x = rest.clone();
    let halvings = LoadPathOptions::default().max_halvings;
    match newton.minimize(&mut system, &mut x, None) {
        Err(e @ Error::InfeasibleLoad { .. }) => {
            let Error::InfeasibleLoad {
                element,
                det,
                fraction,
            } = e
            else {
                unreachable!()
            };
            println!("{e}");
            let tet = mesh.tets()[element];
            assert!(
                tet.contains(&0) && tet.contains(&1),
                "tet {element}: {tet:?}"
            );
            assert!(det <= 0.0, "{det}");
            let smallest = 0.5f64.powi(halvings as i32);
            assert!(
                fraction < 0.5 && fraction >= 0.5 - 2.0 * smallest,
                "fraction {fraction}"
            );
            assert!(e.to_string().contains(&format!("tetrahedron {element}")));
            // The state returned is the one at the fraction reached: feasible, the
            // targets restored.
            assert_eq!(system.strain_stats(&x).unwrap().inverted, 0);
            assert_eq!(system.fixed()[0].position, rest[1]);
        }
        other => panic!("{other:?}"),
    }
}

/// The elastic extension reproduces an affine boundary displacement exactly (the patch
/// test of linear elements): every boundary node of a box prescribed by `u = A X + c`
/// gives `u = A X + c` at the interior nodes too, to 1e-12.
#[test]
fn the_extension_of_an_affine_displacement_is_affine() {
    let mesh = generate::tet_box(DVec3::new(1.0, 0.5, 0.7), [4, 3, 3]).unwrap();
    let rest = mesh.positions().to_vec();
    let boundary: Vec<usize> = (0..rest.len())
        .filter(|&v| {
            let p = rest[v];
            p.x < 1e-9
                || p.y < 1e-9
                || p.z < 1e-9
                || p.x > 1.0 - 1e-9
                || p.y > 0.5 - 1e-9
                || p.z > 0.7 - 1e-9
        })
        .collect();
    assert!(boundary.len() < rest.len(), "the box has interior nodes");
    let affine = |p: DVec3| {
        DVec3::new(
            0.1 * p.x + 0.05 * p.y - 0.02 * p.z + 0.3,
            -0.04 * p.x + 0.15 * p.y + 0.01 * p.z,
            0.02 * p.x - 0.03 * p.y + 0.08 * p.z - 0.1,
        )
    };
    let fixed: Vec<Fixed> = boundary
        .iter()
        .map(|&vertex| Fixed {
            vertex,
            position: rest[vertex],
        })
        .collect();
    for model in [Model::NeoHookean, Model::Stvk, Model::StableNeoHookean] {
        let lame = Lame::from_young_poisson(1e5, 0.4).unwrap();
        let mut system = FemSystem::new(
            &mesh,
            Material::new(model, lame).unwrap(),
            &FemParams::default(),
            &fixed,
        )
        .unwrap();
        let mut extension = ElasticExtension::new(&mut system).unwrap();
        assert!(extension.fits(&system));
        let jump: Vec<DVec3> = rest
            .iter()
            .enumerate()
            .map(|(v, p)| {
                if system.is_fixed(v) {
                    affine(*p)
                } else {
                    DVec3::splat(f64::NAN)
                }
            })
            .collect();
        let mut u = vec![DVec3::ZERO; rest.len()];
        extension.extend(&jump, &mut u).unwrap();
        let worst = rest
            .iter()
            .zip(&u)
            .map(|(p, u)| (*u - affine(*p)).length())
            .fold(0.0, f64::max);
        println!("{model}: affine extension error {worst:.2e}");
        assert!(worst <= 1e-12, "{model}: {worst:e}");
    }
}

/// An iteration limit too small for any load step to converge (two Newton iterations a
/// step): the increments are halved to the smallest, then the rest of the load is
/// stepped for feasibility only. The solve ends at the targets with every `det F > 0`,
/// and reports that it did not converge rather than failing.
#[test]
fn an_iteration_limited_solve_ends_feasible_at_the_targets() {
    let s = sliver_column();
    let mut system = s.system(Model::NeoHookean, STRETCH * s.height);
    let options = NewtonOptions {
        max_iterations: 2,
        ..newton_options(1e-11)
    };
    let mut newton = Newton::new(&system, options).unwrap();
    let mut x = s.mesh.positions().to_vec();
    let report = newton.minimize(&mut system, &mut x, None).unwrap();
    let min_det = assert_feasible_and_on_target(&system, &x, s.name);
    print_report("sliver column, two iterations a step", &report, min_det);
    assert!(!report.converged);
    assert!(report.load_steps >= 1);
    assert!(report.iterations <= 2 * (report.load_steps + report.rejected_load_steps));
}

/// The stretch swept from 1% to 15% of the height (and past it, to 50%), one static
/// Newton solve each from the rest shape: every one ends feasible at the targets.
#[test]
fn stretches_from_one_to_fifty_percent() {
    for s in scenarios() {
        for stretch in [0.01, 0.05, 0.1, 0.15, 0.3, 0.5] {
            let mut system = s.system(Model::NeoHookean, stretch * s.height);
            let old = system
                .strain_stats(&targets_on_rest(&system))
                .unwrap()
                .inverted;
            let mut newton = Newton::new(&system, newton_options(1e-11)).unwrap();
            let mut x = s.mesh.positions().to_vec();
            let report = newton.minimize(&mut system, &mut x, None).unwrap();
            let min_det = assert_feasible_and_on_target(&system, &x, s.name);
            print_report(
                &format!("{} {stretch}: old start {old} inverted", s.name),
                &report,
                min_det,
            );
            assert!(report.converged);
            if s.name == "sliver column" && stretch == 0.5 {
                // Here the extension itself inverts the sliver: the load is stepped from
                // it (the whole load rejected, then halves).
                assert!(report.extended && report.load_steps > 1 && report.rejected_load_steps > 0);
            }
        }
    }
}
