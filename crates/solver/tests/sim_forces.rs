//! Spring forces and Jacobians against finite differences, builders' topology, contact,
//! handles and parameter validation of the mass-spring module.

use glam::{DMat3, DVec3};
use sinew_solver::Error;
use sinew_solver::geometry::generate;
use sinew_solver::sim::{
    ClothParams, Collider, Environment, HandleTarget, MassSpringIntegrator, MassSpringSimulation,
    MassSpringStepOptions, MassSpringSystem, Particles, Shape, SpringKind, Springs,
    cloth_from_mesh, cloth_grid, grid_corner, rope,
};

/// A small deterministic generator (xorshift) for test configurations.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn vec(&mut self) -> DVec3 {
        DVec3::new(self.next(), self.next(), self.next())
    }
}

fn two_particle_spring(rest: f64, k: f64, c: f64) -> Springs {
    Springs::new(
        2,
        vec![[0, 1]],
        vec![rest],
        vec![k],
        vec![c],
        vec![SpringKind::Structural],
    )
    .unwrap()
}

#[test]
fn spring_force_is_hookes_law_and_minus_the_energy_gradient() {
    let mut rng = Rng(0x5eed);
    for _ in 0..20 {
        let pos = [rng.vec(), rng.vec()];
        let vel = [DVec3::ZERO; 2];
        let rest = 0.5 + 0.5 * rng.next().abs();
        let springs = two_particle_spring(rest, 37.0, 0.0);
        let f = springs.force(0, &pos, &vel);
        // F_i = -k (l - L) d.
        let d = pos[0] - pos[1];
        let l = d.length();
        let hooke = -37.0 * (l - rest) * d / l;
        assert!((f - hooke).length() < 1e-12);
        // F_i = -dE/dx_i by central differences.
        let eps = 1e-6;
        for axis in 0..3 {
            let mut plus = pos;
            let mut minus = pos;
            plus[0][axis] += eps;
            minus[0][axis] -= eps;
            let grad = (springs.energy(&plus) - springs.energy(&minus)) / (2.0 * eps);
            assert!((f[axis] + grad).abs() < 1e-6 * (1.0 + f.length()));
        }
    }
}

#[test]
fn jacobians_match_central_differences_over_an_epsilon_sweep() {
    let mut rng = Rng(42);
    for trial in 0..20 {
        let pos = [rng.vec(), rng.vec()];
        let vel = [rng.vec(), rng.vec()];
        // Both stretched and compressed springs.
        let rest = pos[0].distance(pos[1]) * if trial % 2 == 0 { 0.7 } else { 1.4 };
        // dF/dx with zero damping (the Jacobian leaves out the damping direction's
        // derivative); dF/dv with damping.
        let elastic = two_particle_spring(rest, 50.0, 0.0);
        let damped = two_particle_spring(rest, 50.0, 3.0);
        let k = elastic.stiffness_block(0, &pos);
        let c = damped.damping_block(0, &pos);
        let mut best_x: f64 = f64::MAX;
        let mut best_v: f64 = f64::MAX;
        for eps in [1e-3, 1e-4, 1e-5, 1e-6] {
            let mut fd_x = DMat3::ZERO;
            let mut fd_v = DMat3::ZERO;
            let mut fd_xj = DMat3::ZERO;
            for b in 0..3 {
                let (mut p1, mut p2) = (pos, pos);
                p1[0][b] += eps;
                p2[0][b] -= eps;
                let col = (elastic.force(0, &p1, &vel) - elastic.force(0, &p2, &vel)) / (2.0 * eps);
                *fd_x.col_mut(b) = col;
                let (mut p1, mut p2) = (pos, pos);
                p1[1][b] += eps;
                p2[1][b] -= eps;
                let col = (elastic.force(0, &p1, &vel) - elastic.force(0, &p2, &vel)) / (2.0 * eps);
                *fd_xj.col_mut(b) = col;
                let (mut v1, mut v2) = (vel, vel);
                v1[0][b] += eps;
                v2[0][b] -= eps;
                let col = (damped.force(0, &pos, &v1) - damped.force(0, &pos, &v2)) / (2.0 * eps);
                *fd_v.col_mut(b) = col;
            }
            let ex = (fd_x - k)
                .abs()
                .to_cols_array()
                .into_iter()
                .fold(0.0, f64::max)
                .max(
                    (fd_xj + k)
                        .abs()
                        .to_cols_array()
                        .into_iter()
                        .fold(0.0, f64::max),
                );
            let ev = (fd_v - c)
                .abs()
                .to_cols_array()
                .into_iter()
                .fold(0.0, f64::max);
            best_x = best_x.min(ex);
            best_v = best_v.min(ev);
        }
        assert!(best_x < 1e-6 * 50.0, "trial {trial}: dF/dx error {best_x}");
        assert!(best_v < 1e-6 * 3.0, "trial {trial}: dF/dv error {best_v}");
    }
}

#[test]
fn definite_block_clamps_compression_only() {
    let pos = [DVec3::ZERO, DVec3::new(0.5, 0.0, 0.0)];
    let compressed = two_particle_spring(1.0, 10.0, 0.0);
    let exact = compressed.stiffness_block(0, &pos);
    let clamped = compressed.stiffness_block_definite(0, &pos);
    // Exact: -k [d d^T + (1 - L/l)(I - d d^T)] with 1 - L/l = -1: +k on y and z.
    assert!((exact.y_axis.y - 10.0).abs() < 1e-12);
    assert!(clamped.y_axis.y.abs() < 1e-12);
    assert!((clamped.x_axis.x + 10.0).abs() < 1e-12);
    let stretched = [DVec3::ZERO, DVec3::new(2.0, 0.0, 0.0)];
    assert_eq!(
        compressed.stiffness_block(0, &stretched),
        compressed.stiffness_block_definite(0, &stretched)
    );
}

#[test]
fn system_forces_sum_gravity_drag_and_springs() {
    let positions = vec![DVec3::ZERO, DVec3::new(1.5, 0.0, 0.0)];
    let particles = Particles::with_masses(positions.clone(), &[2.0, 3.0]).unwrap();
    let springs = two_particle_spring(1.0, 10.0, 0.0);
    let mut system = MassSpringSystem::new(particles, springs).unwrap();
    system.environment = Environment {
        gravity: DVec3::new(0.0, -10.0, 0.0),
        drag: 0.5,
        wind: DVec3::new(1.0, 0.0, 0.0),
    };
    let vel = vec![DVec3::new(0.0, 2.0, 0.0), DVec3::ZERO];
    let mut f = vec![DVec3::ZERO; 2];
    system.forces(&positions, &vel, &mut f);
    // Spring: stretched by 0.5, pulls 0 toward +x with 5 N.
    let f0 = DVec3::new(5.0, -20.0, 0.0) - 0.5 * (vel[0] - DVec3::X);
    let f1 = DVec3::new(-5.0, -30.0, 0.0) - 0.5 * (vel[1] - DVec3::X);
    assert!((f[0] - f0).length() < 1e-12 && (f[1] - f1).length() < 1e-12);
    // Energies: kinetic 1/2 2 4 = 4, gravity 10 (2 * 0 + 3 * 0) = 0, spring 1/2 10 0.25.
    let e = system.energy_at(&positions, &vel);
    assert!((e.kinetic - 4.0).abs() < 1e-12 && (e.potential - 1.25).abs() < 1e-12);
    // Pinned particles feel nothing.
    system.particles.pin(1).unwrap();
    system.forces(&positions, &vel, &mut f);
    assert_eq!(f[1], DVec3::ZERO);
}

#[test]
fn grid_cloth_has_provot_springs_and_named_corners() {
    let (c, r) = (5, 4);
    let cloth = cloth_grid(c, r, 2.0, 1.5, &ClothParams::default()).unwrap();
    let count = |kind| cloth.springs.kind.iter().filter(|&&k| k == kind).count();
    assert_eq!(count(SpringKind::Structural), (c - 1) * r + c * (r - 1));
    assert_eq!(count(SpringKind::Shear), 2 * (c - 1) * (r - 1));
    assert_eq!(count(SpringKind::Bend), (c - 2) * r + c * (r - 2));
    assert_eq!(grid_corner("top-left", c, r), Some(0));
    assert_eq!(grid_corner("top-right", c, r), Some(4));
    assert_eq!(grid_corner("bottom-left", c, r), Some(15));
    assert_eq!(grid_corner("bottom-right", c, r), Some(19));
    assert_eq!(grid_corner("middle", c, r), None);
    let p = &cloth.particles.pos;
    assert_eq!(p[0], DVec3::ZERO);
    assert!((p[19] - DVec3::new(2.0, -1.5, 0.0)).length() < 1e-12);
    // Starts at rest.
    assert!(cloth.springs.energy(p) < 1e-24);
    // Each particle's incident list covers its springs exactly.
    let total: usize = (0..cloth.len())
        .map(|i| cloth.springs.incident(i).len())
        .sum();
    assert_eq!(total, 2 * cloth.springs.len());
}

#[test]
fn mesh_cloth_has_edge_and_hinge_springs() {
    let mesh = generate::grid(3, 3, 1.0, 1.0).unwrap();
    let cloth = cloth_from_mesh(&mesh, &ClothParams::default()).unwrap();
    let structural = cloth
        .springs
        .kind
        .iter()
        .filter(|&&k| k == SpringKind::Structural)
        .count();
    // 3x3 grid: 12 axis edges + 4 diagonals; 8 triangles, 16 edges, 8 interior ones.
    assert_eq!(structural, 16);
    let bend = cloth.springs.len() - structural;
    assert!(bend > 0 && bend <= 8);
}

#[test]
fn contact_projects_bounces_and_rubs() {
    let plane = Collider::new(Shape::Plane {
        point: DVec3::ZERO,
        normal: DVec3::new(0.0, 2.0, 0.0),
    })
    .unwrap()
    .with_material(0.5, 0.0)
    .unwrap();
    let mut x = DVec3::new(0.0, -0.1, 0.0);
    let mut v = DVec3::new(1.0, -2.0, 0.0);
    assert!(plane.resolve(&mut x, &mut v));
    assert!(x.y.abs() < 1e-15);
    assert!((v - DVec3::new(1.0, 1.0, 0.0)).length() < 1e-12, "{v}");
    // Friction: the tangential speed drops by mu (1 + e) |v_n|, or to zero.
    let rough = plane.with_material(0.0, 0.25).unwrap();
    let (mut x, mut v) = (DVec3::new(0.0, -0.1, 0.0), DVec3::new(1.0, -2.0, 0.0));
    rough.resolve(&mut x, &mut v);
    assert!((v - DVec3::new(0.5, 0.0, 0.0)).length() < 1e-12, "{v}");
    let sticky = plane.with_material(0.0, 1.0).unwrap();
    let (mut x, mut v) = (DVec3::new(0.0, -0.1, 0.0), DVec3::new(1.0, -2.0, 0.0));
    sticky.resolve(&mut x, &mut v);
    assert_eq!(v, DVec3::ZERO);

    let sphere = Collider::new(Shape::Sphere {
        center: DVec3::new(0.0, 1.0, 0.0),
        radius: 0.5,
    })
    .unwrap();
    let (mut x, mut v) = (DVec3::new(0.0, 1.2, 0.0), DVec3::new(0.0, -1.0, 0.0));
    assert!(sphere.resolve(&mut x, &mut v));
    assert!((x - DVec3::new(0.0, 1.5, 0.0)).length() < 1e-12);
    let capsule = Collider::new(Shape::Capsule {
        a: DVec3::ZERO,
        b: DVec3::new(2.0, 0.0, 0.0),
        radius: 0.3,
    })
    .unwrap();
    let (d, n) = capsule.signed_distance(DVec3::new(1.0, 0.1, 0.0));
    assert!((d + 0.2).abs() < 1e-12 && (n - DVec3::Y).length() < 1e-12);
    let (d, _) = capsule.signed_distance(DVec3::new(3.0, 0.0, 0.0));
    assert!((d - 0.7).abs() < 1e-12);
    assert!(
        Collider::new(Shape::Sphere {
            center: DVec3::ZERO,
            radius: -1.0
        })
        .is_err()
    );
    assert!(plane.with_material(1.5, 0.0).is_err());
}

#[test]
fn cloth_falling_on_a_sphere_and_ground_stays_outside() {
    let params = ClothParams {
        mass: 0.005,
        ..Default::default()
    };
    let mut cloth = cloth_grid(12, 12, 1.0, 1.0, &params).unwrap();
    // Lay it horizontally above a sphere.
    for p in cloth.particles.pos.iter_mut() {
        *p = DVec3::new(p.x - 0.5, 0.5, p.y + 0.5);
    }
    cloth.colliders.push(
        Collider::new(Shape::Sphere {
            center: DVec3::ZERO,
            radius: 0.3,
        })
        .unwrap(),
    );
    cloth.colliders.push(
        Collider::new(Shape::Plane {
            point: DVec3::new(0.0, -0.5, 0.0),
            normal: DVec3::Y,
        })
        .unwrap(),
    );
    let settings = MassSpringStepOptions {
        dt: 1.0 / 60.0,
        ..Default::default()
    };
    let mut sim =
        MassSpringSimulation::new(cloth, MassSpringIntegrator::ImplicitEuler, settings).unwrap();
    for _ in 0..120 {
        sim.step().unwrap();
        for c in &sim.system.colliders {
            for &x in &sim.system.particles.pos {
                assert!(c.signed_distance(x).0 > -1e-9);
            }
        }
    }
    // Something rests on the sphere's top.
    let top = sim
        .system
        .particles
        .pos
        .iter()
        .map(|p| p.y)
        .fold(f64::MIN, f64::max);
    assert!(top > 0.25 && top < 0.35, "top {top}");
}

#[test]
fn keyframed_handle_drags_its_particle_exactly() {
    let mut r = rope(4, 1.0, &ClothParams::default()).unwrap();
    let start = r.particles.pos[0];
    r.add_handle(
        0,
        HandleTarget::Keyframes(vec![(0.0, start), (1.0, start + DVec3::new(0.0, 1.0, 0.0))]),
    )
    .unwrap();
    r.add_handle(
        4,
        HandleTarget::Function(Box::new(|t| DVec3::new(1.0, 0.0, -t))),
    )
    .unwrap();
    for integrator in MassSpringIntegrator::ALL {
        let r2 = {
            let mut r2 = rope(4, 1.0, &ClothParams::default()).unwrap();
            r2.add_handle(
                0,
                HandleTarget::Keyframes(vec![(0.0, start), (1.0, start + DVec3::Y)]),
            )
            .unwrap();
            r2.add_handle(
                4,
                HandleTarget::Function(Box::new(|t| DVec3::new(1.0, 0.0, -t))),
            )
            .unwrap();
            r2
        };
        let settings = MassSpringStepOptions {
            dt: 0.01,
            ..Default::default()
        };
        let mut sim = MassSpringSimulation::new(r2, integrator, settings).unwrap();
        for _ in 0..50 {
            sim.step().unwrap();
        }
        let p = &sim.system.particles.pos;
        assert!(
            (p[0] - DVec3::new(0.0, 0.5, 0.0)).length() < 1e-9,
            "{}",
            integrator.name()
        );
        assert!(
            (p[4] - DVec3::new(1.0, 0.0, -0.5)).length() < 1e-9,
            "{}",
            integrator.name()
        );
    }
    assert_eq!(r.handles().len(), 2);
}

#[test]
fn bad_parameters_name_their_field() {
    let name = |e: Error| match e {
        Error::InvalidParameter { name, .. } => name.to_string(),
        Error::ParticleIndex { what, .. } => what,
        other => format!("{other}"),
    };
    let bad = |params: ClothParams| name(cloth_grid(3, 3, 1.0, 1.0, &params).unwrap_err());
    assert_eq!(
        bad(ClothParams {
            mass: 0.0,
            ..Default::default()
        }),
        "mass"
    );
    assert_eq!(
        bad(ClothParams {
            mass: -1.0,
            ..Default::default()
        }),
        "mass"
    );
    assert_eq!(
        bad(ClothParams {
            stretch: -1.0,
            ..Default::default()
        }),
        "stretch"
    );
    assert_eq!(
        bad(ClothParams {
            shear: f64::NAN,
            ..Default::default()
        }),
        "shear"
    );
    assert_eq!(
        bad(ClothParams {
            bend: -2.0,
            ..Default::default()
        }),
        "bend"
    );
    assert_eq!(
        bad(ClothParams {
            damping: -0.1,
            ..Default::default()
        }),
        "damping"
    );
    let cloth = || cloth_grid(3, 3, 1.0, 1.0, &ClothParams::default()).unwrap();
    for dt in [0.0, -1.0, f64::NAN] {
        let settings = MassSpringStepOptions {
            dt,
            ..Default::default()
        };
        let e =
            MassSpringSimulation::new(cloth(), MassSpringIntegrator::Verlet, settings).unwrap_err();
        assert_eq!(name(e), "dt");
    }
    let mut c = cloth();
    assert_eq!(name(c.particles.pin(9).unwrap_err()), "pin");
    assert!(MassSpringIntegrator::from_name("leapfrog").is_none());
    for i in MassSpringIntegrator::ALL {
        assert_eq!(MassSpringIntegrator::from_name(i.name()), Some(i));
    }
}

#[test]
fn tet_spring_body_has_one_spring_per_edge_and_lands_on_the_ground() {
    let mesh = generate::tet_box(DVec3::splat(0.2), [2, 2, 2]).unwrap();
    let params = ClothParams {
        stretch: 2000.0,
        damping: 0.5,
        mass: 0.01,
        ..Default::default()
    };
    let mut body = sinew_solver::sim::tet_springs(&mesh, &params).unwrap();
    // Unique tet edges, counted independently.
    let mut edges = std::collections::HashSet::new();
    for t in mesh.tets() {
        for a in 0..4 {
            for b in a + 1..4 {
                edges.insert((t[a].min(t[b]), t[a].max(t[b])));
            }
        }
    }
    assert_eq!(body.springs.len(), edges.len());
    assert!(body.springs.energy(&body.particles.pos) < 1e-24);
    let lowest0 = body
        .particles
        .pos
        .iter()
        .map(|p| p.y)
        .fold(f64::MAX, f64::min);
    body.colliders.push(
        Collider::new(Shape::Plane {
            point: DVec3::new(0.0, lowest0 - 0.3, 0.0),
            normal: DVec3::Y,
        })
        .unwrap(),
    );
    let settings = MassSpringStepOptions {
        dt: 1.0 / 60.0,
        substeps: 10,
        iterations: 1,
        ..Default::default()
    };
    let mut sim = MassSpringSimulation::new(body, MassSpringIntegrator::Xpbd, settings).unwrap();
    for _ in 0..120 {
        assert!(sim.step().unwrap().finite);
    }
    let lowest = sim
        .system
        .particles
        .pos
        .iter()
        .map(|p| p.y)
        .fold(f64::MAX, f64::min);
    // It fell 0.3 m onto the plane and kept its shape (springs near rest length).
    assert!((lowest - (lowest0 - 0.3)).abs() < 1e-3, "lowest {lowest}");
    assert!(sim.system.max_strain() < 0.1);
}
