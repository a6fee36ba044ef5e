//! Unit tests of the energies, the element assembly and the 1D bar against closed forms
//! and central finite differences.

use glam::{DMat3, DQuat, DVec3};

use super::bar::{Bar, BarMaterial};
use super::energy::{Hyperelastic, Mat9};
use super::material::{Lame, Material, Model};
use super::system::{FemParams, FemSystem, Fixed, Ground, Inertia, StiffnessDamping};
use crate::error::Error;

/// A small deterministic generator (xorshift64*), uniform in [-1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11;
        v as f64 / (1u64 << 52) as f64 - 1.0
    }
    fn mat(&mut self, scale: f64) -> DMat3 {
        DMat3::from_cols_array(&std::array::from_fn(|_| scale * self.next()))
    }
    fn rotation(&mut self) -> DMat3 {
        let axis = DVec3::new(self.next(), self.next(), self.next()).normalize();
        DMat3::from_quat(DQuat::from_axis_angle(axis, 3.0 * self.next()))
    }
}

fn lame() -> Lame {
    Lame::new(10.0, 2.0).unwrap()
}

fn all_materials() -> Vec<Material> {
    Model::ALL
        .iter()
        .map(|&m| Material::new(m, lame()).unwrap())
        .collect()
}

fn norm(m: DMat3) -> f64 {
    super::energy::ddot(m, m).sqrt()
}

/// A deformation gradient with `det > 0` (a rotation times a stretch near identity).
fn random_f(rng: &mut Rng) -> DMat3 {
    rng.rotation() * (DMat3::IDENTITY + rng.mat(0.3))
}

/// A generic inverted deformation gradient.
fn inverted_f(rng: &mut Rng) -> DMat3 {
    let f = random_f(rng) * DMat3::from_diagonal(DVec3::new(1.0, 1.0, -0.6));
    assert!(f.determinant() < 0.0);
    f
}

fn basis(k: usize) -> DMat3 {
    let mut a = [0.0; 9];
    a[k] = 1.0;
    DMat3::from_cols_array(&a)
}

fn fd_stress(m: &Material, f: DMat3, h: f64) -> DMat3 {
    let mut p = [0.0; 9];
    for (k, pk) in p.iter_mut().enumerate() {
        *pk = (m.psi(f + basis(k) * h) - m.psi(f - basis(k) * h)) / (2.0 * h);
    }
    DMat3::from_cols_array(&p)
}

fn fd_tangent(m: &Material, f: DMat3, h: f64) -> Mat9 {
    let mut k = Mat9::zeros();
    for c in 0..9 {
        let plus = m.pk1(f + basis(c) * h).unwrap().to_cols_array();
        let minus = m.pk1(f - basis(c) * h).unwrap().to_cols_array();
        for r in 0..9 {
            k[(r, c)] = (plus[r] - minus[r]) / (2.0 * h);
        }
    }
    k
}

#[test]
fn stress_vanishes_at_rest() {
    for m in all_materials() {
        let p = m.pk1(DMat3::IDENTITY).unwrap();
        assert!(
            norm(p) <= 1e-14 * m.modulus_scale(),
            "{:?}: P(I) = {p}",
            m.model()
        );
    }
}

#[test]
fn energies_are_rotation_invariant() {
    let mut rng = Rng(7);
    for m in all_materials() {
        // Linear elasticity measures the small strain (F + F^T)/2 - I, which a rotation
        // changes: it is the one model that is not frame indifferent.
        if m.model() == Model::Linear {
            continue;
        }
        for _ in 0..20 {
            let f = if m.model() == Model::NeoHookean {
                random_f(&mut rng)
            } else {
                rng.mat(1.0)
            };
            let q = rng.rotation();
            let (a, b) = (m.psi(f), m.psi(q * f));
            assert!(
                (a - b).abs() <= 1e-12 * (1.0 + a.abs()),
                "{:?}: {a} vs {b}",
                m.model()
            );
        }
    }
}

/// Central differences of psi against P and of P against dP/dF, over a sweep of steps
/// (printed); the error must reach 1e-6 relative at the chosen step h = 1e-5 (the sweep
/// shows the truncation error falling as h^2 and rounding growing as 1/h below it).
#[test]
fn stress_and_tangent_match_finite_differences() {
    let mut rng = Rng(11);
    for m in all_materials() {
        let mut cases: Vec<DMat3> = (0..4).map(|_| random_f(&mut rng)).collect();
        if m.model() != Model::NeoHookean {
            cases.extend((0..3).map(|_| inverted_f(&mut rng)));
        }
        if matches!(
            m.model(),
            Model::StableNeoHookean | Model::StableNeoHookeanSimple
        ) {
            // A flat element (det F = 0).
            cases.push(DMat3::from_diagonal(DVec3::new(1.1, 0.9, 0.0)) * rng.rotation());
        }
        for (c, &f) in cases.iter().enumerate() {
            let p = m.pk1(f).unwrap();
            let k = m.dpdf(f).unwrap();
            let mut sweep = Vec::new();
            for e in 2..=8 {
                let h = 10f64.powi(-e);
                let ep = norm(fd_stress(&m, f, h) - p) / norm(p).max(1e-300);
                let ek = (fd_tangent(&m, f, h) - k).norm() / k.norm();
                sweep.push((h, ep, ek));
            }
            if c == 0 {
                println!("{:?}: h, rel. error of P, rel. error of dP/dF", m.model());
                for (h, ep, ek) in &sweep {
                    println!("  {h:.0e}  {ep:.2e}  {ek:.2e}");
                }
            }
            let (_, ep, ek) = sweep[3]; // h = 1e-5
            assert!(
                ep <= 1e-6,
                "{:?} case {c} (det {}): P error {ep:.2e}",
                m.model(),
                f.determinant()
            );
            assert!(
                ek <= 1e-6,
                "{:?} case {c} (det {}): dP/dF error {ek:.2e}",
                m.model(),
                f.determinant()
            );
        }
    }
}

#[test]
fn tangents_are_symmetric_and_projection_is_psd() {
    let mut rng = Rng(5);
    for m in all_materials() {
        for _ in 0..5 {
            let f = if m.model() == Model::NeoHookean {
                random_f(&mut rng) * 1.5
            } else {
                inverted_f(&mut rng)
            };
            let k = m.dpdf(f).unwrap();
            assert!((k - k.transpose()).norm() <= 1e-12 * k.norm());
            let projected = m.projected_dpdf(f).unwrap();
            let min = projected.symmetric_eigenvalues().min();
            assert!(
                min >= -1e-9 * m.modulus_scale(),
                "{:?}: min eigenvalue {min}",
                m.model()
            );
            // Where the tangent is already PSD, the projection leaves it alone.
            if k.symmetric_eigenvalues().min() > 1e-6 {
                assert!((projected - k).norm() <= 1e-12 * k.norm());
            }
        }
    }
    // SNH at an inverted F is indefinite: the projection must have changed it.
    let snh = Material::new(Model::StableNeoHookean, lame()).unwrap();
    let f = DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0));
    assert!(snh.dpdf(f).unwrap().symmetric_eigenvalues().min() < 0.0);
}

/// With the Stable Neo-Hookean reparametrizations every model linearizes to the same
/// linear elasticity: `P_model(I + eps G) - P_linear(I + eps G) = O(eps^2)`.
#[test]
fn materials_agree_to_first_order_at_rest() {
    let mut rng = Rng(3);
    let g = rng.mat(1.0);
    let linear = Material::new(Model::Linear, lame()).unwrap();
    for model in Model::ALL {
        let m = Material::linearizing_to(model, lame()).unwrap();
        let diff = |eps: f64| {
            let f = DMat3::IDENTITY + g * eps;
            norm(m.pk1(f).unwrap() - linear.pk1(f).unwrap())
        };
        let (d3, d4) = (diff(1e-3), diff(1e-4));
        let p_lin = norm(linear.pk1(DMat3::IDENTITY + g * 1e-3).unwrap());
        assert!(
            d3 <= 10.0 * 1e-3 * p_lin,
            "{model}: difference {d3} vs stress {p_lin}"
        );
        let ratio = d3 / d4;
        if model != Model::Linear {
            assert!(
                (70.0..140.0).contains(&ratio),
                "{model}: difference ratio {ratio} is not O(eps^2)"
            );
        }
    }
}

#[test]
fn neo_hookean_reports_inversion_and_snh_handles_it() {
    let nh = Material::new(Model::NeoHookean, lame()).unwrap();
    for f in [
        DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0)),
        DMat3::from_diagonal(DVec3::new(1.0, 1.0, 0.0)),
    ] {
        assert_eq!(nh.psi(f), f64::INFINITY);
        assert!(nh.pk1(f).is_err());
        assert!(nh.dpdf(f).is_err());
        for model in [Model::StableNeoHookean, Model::StableNeoHookeanSimple] {
            let snh = Material::new(model, lame()).unwrap();
            assert!(snh.psi(f).is_finite());
            assert!(norm(snh.pk1(f).unwrap()).is_finite());
            assert!(snh.dpdf(f).unwrap().iter().all(|v| v.is_finite()));
        }
    }
    assert!(matches!(
        Material::new(
            Model::StableNeoHookean,
            Lame {
                lambda: 0.0,
                mu: 1.0
            }
        ),
        Err(Error::InvalidParameter { name: "lambda", .. })
    ));
}

fn perturbed_box(seed: u64) -> (sinew_geometry::TetMesh, Vec<DVec3>) {
    let mesh = sinew_geometry::generate::tet_box(DVec3::new(1.0, 0.5, 0.5), [2, 1, 1]).unwrap();
    let mut rng = Rng(seed);
    let x = mesh
        .positions()
        .iter()
        .map(|p| *p * 1.1 + DVec3::new(rng.next(), rng.next(), rng.next()) * 0.05 - DVec3::Y * 0.1)
        .collect();
    (mesh, x)
}

/// The assembled gradient and Hessian (elastic + gravity + ground + inertia + stiffness
/// damping) against central differences of the assembled objective and gradient.
#[test]
fn assembled_gradient_and_hessian_match_finite_differences() {
    for model in Model::ALL {
        let (mesh, x) = perturbed_box(9);
        let material = Material::new(model, Lame::from_young_poisson(1e3, 0.3).unwrap()).unwrap();
        let params = FemParams {
            density: 10.0,
            gravity: DVec3::new(0.0, -9.81, 0.0),
            ground: Some(Ground {
                height: 0.0,
                stiffness: 500.0,
            }),
        };
        let mut sys = FemSystem::new(&mesh, material, &params, &[]).unwrap();
        let target: Vec<DVec3> = mesh.positions().to_vec();
        // Stiffness damping with `K` taken at another state than `x`.
        let start: Vec<DVec3> = x
            .iter()
            .zip(&target)
            .map(|(p, q)| 0.5 * (*p + *q))
            .collect();
        let mut stiffness = Vec::new();
        sys.stiffness_values(&start, &mut stiffness).unwrap();
        let inertia = Inertia {
            target: &target,
            weight: 100.0,
            damping: Some(StiffnessDamping {
                stiffness: &stiffness,
                start: &start,
                weight: 0.3,
            }),
        };
        let n = x.len();
        let mut g = vec![DVec3::ZERO; n];
        sys.gradient(&x, Some(&inertia), &mut g).unwrap();
        sys.hessian(&x, Some(&inertia), false).unwrap();
        let hess = sys.hessian_matrix().clone();
        let h = 1e-6;
        let mut gp = vec![DVec3::ZERO; n];
        let mut gm = vec![DVec3::ZERO; n];
        let mut max_g_err: f64 = 0.0;
        let mut max_h_err: f64 = 0.0;
        let g_scale = g.iter().map(|v| v.length()).fold(0.0, f64::max);
        let h_scale = hess.values().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for v in 0..n {
            for a in 0..3 {
                let mut xp = x.clone();
                let mut xm = x.clone();
                xp[v][a] += h;
                xm[v][a] -= h;
                let fd = (sys.objective(&xp, Some(&inertia)).unwrap()
                    - sys.objective(&xm, Some(&inertia)).unwrap())
                    / (2.0 * h);
                max_g_err = max_g_err.max((fd - g[v][a]).abs());
                sys.gradient(&xp, Some(&inertia), &mut gp).unwrap();
                sys.gradient(&xm, Some(&inertia), &mut gm).unwrap();
                let col = 3 * v + a;
                for w in 0..n {
                    for b in 0..3 {
                        let fd = (gp[w][b] - gm[w][b]) / (2.0 * h);
                        let row = 3 * w + b;
                        let entry = hess.get_entry(row, col).map_or(0.0, |e| e.into_value());
                        max_h_err = max_h_err.max((fd - entry).abs());
                    }
                }
            }
        }
        assert!(
            max_g_err <= 1e-6 * g_scale,
            "{model}: gradient error {max_g_err} (scale {g_scale})"
        );
        assert!(
            max_h_err <= 1e-6 * h_scale,
            "{model}: Hessian error {max_h_err} (scale {h_scale})"
        );
    }
}

#[test]
fn fixed_nodes_get_identity_rows_and_columns() {
    let (mesh, x) = perturbed_box(2);
    let material = Material::new(Model::StableNeoHookean, lame()).unwrap();
    let fixed = [Fixed {
        vertex: 0,
        position: DVec3::ZERO,
    }];
    let mut sys = FemSystem::new(&mesh, material, &FemParams::default(), &fixed).unwrap();
    sys.hessian(&x, None, true).unwrap();
    let h = sys.hessian_matrix();
    for a in 0..3 {
        for (row, col, v) in h.triplet_iter() {
            if row == a || col == a {
                assert_eq!(*v, if row == col { 1.0 } else { 0.0 }, "({row}, {col})");
            }
        }
    }
}

#[test]
fn bad_rest_elements_are_named() {
    let p = vec![
        DVec3::ZERO,
        DVec3::X,
        DVec3::Y,
        DVec3::Z,
        DVec3::new(1.0, 1.0, 0.0),
    ];
    let material = Material::new(Model::Linear, lame()).unwrap();
    let inverted =
        sinew_geometry::TetMesh::new(p.clone(), vec![[0, 1, 2, 3], [0, 2, 1, 3]]).unwrap();
    match FemSystem::new(&inverted, material, &FemParams::default(), &[]) {
        Err(e @ Error::InvertedRestElement { element: 1, .. }) => {
            assert!(e.to_string().contains("tetrahedron 1"))
        }
        other => panic!("{other:?}"),
    }
    let flat = sinew_geometry::TetMesh::new(p, vec![[0, 1, 2, 3], [0, 1, 2, 4]]).unwrap();
    assert!(matches!(
        FemSystem::new(&flat, material, &FemParams::default(), &[]),
        Err(Error::DegenerateRestElement { element: 1, .. })
    ));
}

#[test]
fn linear_bar_matches_the_exact_solution() {
    let e = 2.0e5;
    let t = 150.0;
    let graded: Vec<f64> = (0..=13)
        .map(|i| 2.0 * (i as f64 / 13.0).powf(1.7))
        .collect();
    for bar in [
        Bar::uniform(2.0, 10, BarMaterial::Linear { youngs_modulus: e }).unwrap(),
        Bar::with_nodes(graded, BarMaterial::Linear { youngs_modulus: e }).unwrap(),
    ] {
        let sol = bar.solve(t).unwrap();
        let u_max = t * 2.0 / e;
        for (u, x) in sol.displacements.iter().zip(bar.nodes()) {
            let exact = t * x / e;
            assert!(
                (u - exact).abs() <= 1e-10 * u_max,
                "u({x}) = {u}, exact {exact}"
            );
        }
    }
}

#[test]
fn linear_bar_under_a_body_force_is_nodally_exact() {
    // u(X) = (t X + b (L X - X^2 / 2)) / E, on a uniform and on a graded mesh.
    let (e, t, b, length) = (2.0e5, 150.0, 400.0, 2.0);
    let graded: Vec<f64> = (0..=13)
        .map(|i| length * (i as f64 / 13.0).powf(1.7))
        .collect();
    let exact = |x: f64| (t * x + b * (length * x - 0.5 * x * x)) / e;
    for bar in [
        Bar::uniform(length, 10, BarMaterial::Linear { youngs_modulus: e }).unwrap(),
        Bar::with_nodes(graded, BarMaterial::Linear { youngs_modulus: e }).unwrap(),
    ] {
        let sol = bar.solve_with_body_force(t, b).unwrap();
        let u_max = exact(length);
        for (u, &x) in sol.displacements.iter().zip(bar.nodes()) {
            assert!(
                (u - exact(x)).abs() <= 1e-10 * u_max,
                "u({x}) = {u}, exact {}",
                exact(x)
            );
        }
    }
    // Body force alone, pointing back towards the clamp: the bar shortens.
    let bar = Bar::uniform(length, 7, BarMaterial::Linear { youngs_modulus: e }).unwrap();
    let sol = bar.solve_with_body_force(0.0, -b).unwrap();
    let tip = -b * 0.5 * length * length / e;
    assert!((sol.displacements[7] - tip).abs() <= 1e-10 * tip.abs());
}

#[test]
fn nonlinear_bar_under_a_body_force_is_the_midpoint_rule_of_the_exact_stretch() {
    // Element e carries N(m_e) = t + b (L - m_e) exactly, so x_i = sum h_e s(m_e) with
    // s from the bisection of P(s) = N (independent of Newton).
    let lame = Lame::from_young_poisson(1e4, 0.3).unwrap();
    let (t, b, length, n) = (1.5e3, 2.0e3, 1.0, 9);
    for material in [
        BarMaterial::Stvk {
            youngs_modulus: 1e4,
        },
        BarMaterial::NeoHookean { lame },
    ] {
        let bar = Bar::uniform(length, n, material).unwrap();
        let sol = bar.solve_with_body_force(t, b).unwrap();
        let h = length / n as f64;
        let mut x = 0.0;
        for e in 0..n {
            let mid = (e as f64 + 0.5) * h;
            x += h * material.exact_stretch(t + b * (length - mid)).unwrap();
            assert!(
                (sol.positions[e + 1] - x).abs() <= 1e-10,
                "x_{} = {}, midpoint rule {x}",
                e + 1,
                sol.positions[e + 1]
            );
        }
    }
    let bar = Bar::uniform(
        1.0,
        3,
        BarMaterial::Linear {
            youngs_modulus: 1.0,
        },
    )
    .unwrap();
    assert!(matches!(
        bar.solve_with_body_force(0.0, f64::NAN),
        Err(Error::InvalidParameter {
            name: "body_force",
            ..
        })
    ));
    assert!(matches!(
        bar.solve_with_body_force(f64::INFINITY, 0.0),
        Err(Error::InvalidParameter {
            name: "traction",
            ..
        })
    ));
}

#[test]
fn a_stiff_nonlinear_bar_converges_past_the_energy_rounding_floor() {
    // With E = 1e7 the Newton decrement near the solution falls below the rounding of
    // the energy before the residual tolerance is met; Newton must still converge
    // (quadratically, in a few iterations) instead of stalling on noise-accepted steps.
    let lame = Lame::from_young_poisson(1e7, 0.3).unwrap();
    for (material, t, b) in [
        (
            BarMaterial::Stvk {
                youngs_modulus: 1e7,
            },
            5e5,
            0.0,
        ),
        (BarMaterial::NeoHookean { lame }, 5e5, 5e5),
    ] {
        for n in [1, 16, 128] {
            let bar = Bar::uniform(1.0, n, material).unwrap();
            let sol = bar.solve_with_body_force(t, b).unwrap();
            assert!(
                sol.iterations < 20,
                "{material:?}, n = {n}: {} iterations, residual {}",
                sol.iterations,
                sol.residual
            );
            let scale = t.abs() + b.abs() + material.tangent(1.0);
            assert!(sol.residual <= 1e-13 * scale, "residual {}", sol.residual);
            if b == 0.0 {
                let s = material.exact_stretch(t).unwrap();
                assert!(
                    (sol.positions[n] - s).abs() <= 1e-12,
                    "x(L) = {}, exact {s}",
                    sol.positions[n]
                );
            }
        }
    }
}

#[test]
fn nonlinear_bars_reach_the_closed_form_stretch() {
    let lame = Lame::from_young_poisson(1e4, 0.3).unwrap();
    for (material, t) in [
        (
            BarMaterial::Stvk {
                youngs_modulus: 1e4,
            },
            3e3,
        ),
        (BarMaterial::NeoHookean { lame }, 4e3),
        (BarMaterial::NeoHookean { lame }, -2e3),
    ] {
        let bar = Bar::uniform(1.0, 8, material).unwrap();
        let sol = bar.solve(t).unwrap();
        let s = material.exact_stretch(t).unwrap();
        assert!((material.stress(s) - t).abs() <= 1e-9 * t.abs());
        for (x, rest) in sol.positions.iter().zip(bar.nodes()) {
            assert!(
                (x - s * rest).abs() <= 1e-10,
                "x({rest}) = {x}, exact {}",
                s * rest
            );
        }
        for w in sol.positions.windows(2) {
            let se = (w[1] - w[0]) / 0.125;
            assert!((material.stress(se) - t).abs() <= 1e-9 * t.abs());
        }
        assert!(
            sol.iterations >= 2,
            "a nonlinear solve needs Newton iterations"
        );
    }
}

/// The singular-value-frame projection equals the eigenvalue clamp of the full 9x9.
#[test]
fn isotropic_projection_equals_the_full_clamp() {
    let mut rng = Rng(21);
    for m in all_materials() {
        if m.model() == Model::Linear {
            continue;
        }
        for _ in 0..10 {
            let f = if m.model() == Model::NeoHookean {
                random_f(&mut rng) * 1.6
            } else {
                inverted_f(&mut rng)
            };
            let fast = super::energy::project_isotropic(&m, f).unwrap();
            let mut full = m.dpdf(f).unwrap();
            super::energy::project_psd(&mut full, 0.0);
            let err = (fast - full).norm() / full.norm().max(1e-300);
            assert!(
                err <= 1e-9,
                "{:?} at det {}: {err:.1e}",
                m.model(),
                f.determinant()
            );
        }
    }
}

/// The structured element stiffness (ten 3x3 blocks from 3x9 contractions) equals the
/// dense `W B^T K B` with `B = dvec(F)/dx` written out, for the tangents of every
/// material on a perturbed box and for random symmetric `K`.
#[test]
fn element_stiffness_matches_the_dense_product() {
    let mut rng = Rng(33);
    let (mesh, x) = perturbed_box(4);
    let el = super::element::TetElements::new(&mesh).unwrap();
    for m in all_materials() {
        for e in 0..el.len() {
            let f = el.deformation_gradient(e, &x);
            let k = m.dpdf(f).unwrap();
            let mut fast = [0.0; 144];
            super::system::element_stiffness(&k, el.gradients(e), el.volumes()[e], &mut fast);
            let dense =
                super::system::element_stiffness_dense(&k, el.gradients(e), el.volumes()[e]);
            let scale = dense.norm();
            for r in 0..12 {
                for c in 0..12 {
                    let err = (fast[12 * r + c] - dense[(r, c)]).abs();
                    assert!(
                        err <= 1e-12 * scale,
                        "{:?} element {e} ({r}, {c}): {err:.1e}",
                        m.model()
                    );
                }
            }
        }
    }
    // A random symmetric K at random gradients (the rest data of a random tet).
    for _ in 0..5 {
        let a = Mat9::from_fn(|_, _| rng.next());
        let k = a + a.transpose();
        let g1 = DVec3::new(rng.next(), rng.next(), rng.next());
        let g2 = DVec3::new(rng.next(), rng.next(), rng.next());
        let g3 = DVec3::new(rng.next(), rng.next(), rng.next());
        let g = [-(g1 + g2 + g3), g1, g2, g3];
        let mut fast = [0.0; 144];
        super::system::element_stiffness(&k, &g, 0.7, &mut fast);
        let dense = super::system::element_stiffness_dense(&k, &g, 0.7);
        for r in 0..12 {
            for c in 0..12 {
                assert!((fast[12 * r + c] - dense[(r, c)]).abs() <= 1e-12 * dense.norm());
            }
        }
    }
}

/// Every material's element kernel (`Hyperelastic::element_terms`: energy, stress and
/// stiffness blocks in one call; closed form for the Stable Neo-Hookean energies) equals
/// the 9x9 route `evaluate` + `element_stiffness_upper`, exact and projected, at rest,
/// at random, compressed and inverted states.
#[test]
fn element_kernels_equal_the_tangent_route() {
    let mut rng = Rng(41);
    for m in all_materials() {
        for trial in 0..40 {
            let f = match trial % 4 {
                0 if trial == 0 => DMat3::IDENTITY,
                0 => random_f(&mut rng) * 0.9,
                1 | 2 => random_f(&mut rng),
                _ if m.model() == Model::NeoHookean => random_f(&mut rng) * 1.3,
                _ => inverted_f(&mut rng),
            };
            let g1 = DVec3::new(rng.next(), rng.next(), rng.next());
            let g2 = DVec3::new(rng.next(), rng.next(), rng.next());
            let g3 = DVec3::new(rng.next(), rng.next(), rng.next());
            let g = [-(g1 + g2 + g3), g1, g2, g3];
            for projected in [false, true] {
                let reference = m.evaluate(f, projected).unwrap();
                let mut expected = [0.0; super::system::UPPER_LEN];
                super::system::element_stiffness_upper(&reference.tangent, &g, 0.3, &mut expected);
                let mut got = [0.0; super::system::UPPER_LEN];
                let (psi, pk1) = m.element_terms(f, &g, 0.3, projected, &mut got).unwrap();
                let scale = expected.iter().map(|v| v * v).sum::<f64>().sqrt();
                let err = expected
                    .iter()
                    .zip(&got)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt();
                assert!(
                    err <= 1e-12 * scale,
                    "{:?} trial {trial} projected {projected}: {err:.1e} of {scale:.1e}",
                    m.model()
                );
                assert!((psi - reference.psi).abs() <= 1e-12 * reference.psi.abs().max(1.0));
                assert!(norm(pk1 - reference.pk1) <= 1e-12 * norm(reference.pk1).max(1.0));
                let (psi, pk1) = m.energy_and_stress(f).unwrap();
                assert!((psi - reference.psi).abs() <= 1e-12 * reference.psi.abs().max(1.0));
                assert!(norm(pk1 - reference.pk1) <= 1e-12 * norm(reference.pk1).max(1.0));
            }
        }
    }
}

/// The closed-form definiteness test of the Stable Neo-Hookean tangents never calls an
/// indefinite tangent definite, and confirms most clearly definite ones (checked against
/// the eigenvalues of the 9x9).
#[test]
fn closed_form_definiteness_test_is_conservative() {
    let mut rng = Rng(43);
    for model in [Model::StableNeoHookean, Model::StableNeoHookeanSimple] {
        let m = Material::new(model, lame()).unwrap();
        let (mut confirmed, mut definite) = (0, 0);
        for trial in 0..400 {
            let f = match trial % 3 {
                0 => random_f(&mut rng) * (0.8 + 0.5 * (rng.next() + 1.0)),
                1 => random_f(&mut rng),
                _ => inverted_f(&mut rng),
            };
            let k = m.dpdf(f).unwrap();
            let min = k.symmetric_eigenvalues().min();
            let says = super::energy::tangent_is_definite(&m, f);
            if says {
                assert!(
                    min > 0.0,
                    "{model:?} trial {trial}: called definite at {min}"
                );
                confirmed += 1;
            }
            if min > 1e-3 * m.modulus_scale() {
                definite += 1;
            }
        }
        assert!(
            confirmed >= definite * 9 / 10 && definite >= 20,
            "{model:?}: confirmed {confirmed} of {definite} clearly definite"
        );
    }
}

/// The owner-computes assembly gives the same bits as the element-parallel pass with the
/// gather, on 1, 2 and 3 threads, for `assemble`, `gradient` and `hessian`, with ground
/// contact, inertia and fixed nodes in the system.
#[test]
fn owner_computes_assembly_equals_the_gather() {
    let boxed = sinew_geometry::generate::tet_box(DVec3::new(1.0, 0.5, 0.5), [6, 3, 3]).unwrap();
    let mut rng = Rng(57);
    // Node numbering shuffled (as a mesher may leave it): the spatial split must not
    // depend on it.
    let n = boxed.vertex_count();
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = ((rng.next() + 1.0) * 0.5 * (i + 1) as f64) as usize % (i + 1);
        order.swap(i, j);
    }
    let mut new_index = vec![0u32; n];
    for (k, &v) in order.iter().enumerate() {
        new_index[v] = k as u32;
    }
    let positions = order.iter().map(|&v| boxed.positions()[v]).collect();
    let tets = boxed
        .tets()
        .iter()
        .map(|t| t.map(|v| new_index[v as usize]))
        .collect();
    let mesh = sinew_geometry::TetMesh::new(positions, tets).unwrap();
    let x: Vec<DVec3> = mesh
        .positions()
        .iter()
        .map(|p| {
            *p * 0.95 + DVec3::new(rng.next(), rng.next(), rng.next()) * 0.02 - DVec3::Y * 0.01
        })
        .collect();
    let target: Vec<DVec3> = x.iter().map(|p| *p + DVec3::X * 0.01).collect();
    let inertia = Inertia::new(&target, 1e4);
    let fixed = [Fixed {
        vertex: 0,
        position: x[0],
    }];
    for model in [
        Model::StableNeoHookean,
        Model::NeoHookean,
        Model::FixedCorotated,
    ] {
        let material = Material::new(model, Lame::from_young_poisson(1e4, 0.4).unwrap()).unwrap();
        let params = FemParams {
            density: 100.0,
            gravity: DVec3::new(0.0, -9.81, 0.0),
            ground: Some(Ground {
                height: 0.0,
                stiffness: 1e3,
            }),
        };
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut sys = FemSystem::new(&mesh, material, &params, &fixed).unwrap();
                let run = |sys: &mut FemSystem| {
                    let mut g = vec![DVec3::ZERO; x.len()];
                    let e = sys.assemble(&x, Some(&inertia), true, &mut g).unwrap();
                    let values = sys.hessian_matrix().values().to_vec();
                    let mut g2 = vec![DVec3::ZERO; x.len()];
                    let e2 = sys.gradient(&x, Some(&inertia), &mut g2).unwrap();
                    sys.hessian(&x, Some(&inertia), true).unwrap();
                    // One pass or two: the same values up to the rounding of the shared
                    // invariants (the kernels form psi and P from the same formulas).
                    assert!((e - e2).abs() <= 1e-13 * e.abs().max(1e-3));
                    let scale = g.iter().map(|v| v.length()).fold(0.0, f64::max);
                    for (a, b) in g.iter().zip(&g2) {
                        assert!((*a - *b).length() <= 1e-13 * scale);
                    }
                    assert_eq!(values, sys.hessian_matrix().values());
                    (e, g, values)
                };
                // One cut through the six cells: a sixth of the elements straddle it.
                let duplication = sys.owner_split_duplication();
                if threads == 2 {
                    assert!(duplication <= 1.25, "{threads} threads: {duplication}");
                }
                sys.force_split(true);
                let owner = run(&mut sys);
                sys.force_split(false);
                let gather = run(&mut sys);
                assert_eq!(owner.0.to_bits(), gather.0.to_bits(), "{model:?} {threads}");
                assert_eq!(owner.1, gather.1, "{model:?} {threads}");
                assert_eq!(owner.2, gather.2, "{model:?} {threads}");
            });
        }
    }
}

/// The element kernels stay finite and, projected, positive semi-definite at degenerate
/// states: zero, rank one, flat, inverted flat and isotropically crushed or stretched
/// deformation gradients.
#[test]
fn element_kernels_are_finite_and_psd_at_degenerate_states() {
    let mut rng = Rng(61);
    let r = rng.rotation();
    let states = [
        DMat3::ZERO,
        DMat3::from_cols(DVec3::new(1.0, 2.0, 0.5), DVec3::ZERO, DVec3::ZERO),
        r * DMat3::from_diagonal(DVec3::new(1.2, 0.9, 0.0)),
        r * DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1e-9)),
        r * 1e-3,
        r * 3.0,
        -DMat3::IDENTITY,
    ];
    let g = [DVec3::new(-1.0, -1.0, -1.0), DVec3::X, DVec3::Y, DVec3::Z];
    for m in all_materials() {
        for (n, &f) in states.iter().enumerate() {
            if m.model() == Model::NeoHookean && f.determinant() <= 0.0 {
                assert!(m.element_terms(f, &g, 1.0, true, &mut [0.0; 90]).is_err());
                continue;
            }
            let mut upper = [0.0; super::system::UPPER_LEN];
            let (psi, pk1) = m.element_terms(f, &g, 1.0, true, &mut upper).unwrap();
            assert!(
                psi.is_finite() && pk1.is_finite(),
                "{:?} state {n}",
                m.model()
            );
            assert!(
                upper.iter().all(|v| v.is_finite()),
                "{:?} state {n}",
                m.model()
            );
            let mut k = nalgebra::SMatrix::<f64, 12, 12>::zeros();
            for i in 0..4 {
                for j in i..4 {
                    let p = super::system::upper_block(i, j);
                    for a in 0..3 {
                        for b in 0..3 {
                            k[(3 * i + a, 3 * j + b)] = upper[9 * p + 3 * a + b];
                            k[(3 * j + b, 3 * i + a)] = upper[9 * p + 3 * a + b];
                        }
                    }
                }
            }
            let min = k.symmetric_eigenvalues().min();
            let scale = k.norm().max(m.modulus_scale());
            assert!(
                min >= -1e-9 * scale,
                "{:?} state {n}: min eigenvalue {min:e} of {scale:e}",
                m.model()
            );
        }
    }
}
