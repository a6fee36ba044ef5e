//! Inverse kinematics: two-bone against the law of cosines and the pole plane, CCD and
//! FABRIK against reachable targets made by forward kinematics, DLS monotone convergence
//! under limits and stillness at unreachable targets, the Jacobian against central finite
//! differences, the skeleton adapter against the skeleton's own forward kinematics, typed
//! errors, and allocation-free per-frame calls.

use sinew_testsupport::allocations;
sinew_testsupport::count_allocations!();

use allocations::allocations_during;

use glam::{DQuat, DVec3, EulerRot, Quat, Vec3};
use sinew_geometry::{Skeleton, Transform};
use sinew_solver::Error;
use sinew_solver::ik::{
    CcdSolver, Chain, DlsParams, DlsSolver, Effector, FabrikSolver, Frame, IkParams, IkStatus,
    JointKind, JointSpec, Limit, Target, TwoBoneIk, two_bone_positions,
};

// ---------------------------------------------------------------------------------------
// Deterministic random numbers (SplitMix64).

struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn unit(&mut self) -> DVec3 {
        loop {
            let v = DVec3::new(
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
            );
            let l = v.length();
            if l > 0.1 && l <= 1.0 {
                return v / l;
            }
        }
    }
}

/// Random angles inside each limit (finite limits: uniform in the box; free: [-1, 1]).
fn random_angles(chain: &Chain, rng: &mut Rng, shrink: f64) -> Vec<f64> {
    chain
        .limits()
        .iter()
        .map(|l| {
            if l.is_free() {
                rng.uniform(-1.0, 1.0)
            } else {
                let mid = 0.5 * (l.min + l.max);
                let half = 0.5 * (l.max - l.min) * shrink;
                rng.uniform(mid - half, mid + half)
            }
        })
        .collect()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

fn assert_within_limits(chain: &Chain) {
    for (d, (&a, l)) in chain.angles().iter().zip(chain.limits()).enumerate() {
        assert!(
            l.contains(a),
            "angle {d} = {a} outside [{}, {}]",
            l.min,
            l.max
        );
    }
}

/// A serial chain of `n` bones of length `bone` along +y; even joints are ball joints and
/// odd joints hinges about x, with limits when `limited`.
fn mixed_chain(n: usize, bone: f64, limited: bool) -> Chain {
    let offsets: Vec<DVec3> = (0..n)
        .map(|i| if i == 0 { DVec3::ZERO } else { DVec3::Y * bone })
        .collect();
    let kinds: Vec<JointKind> = (0..n)
        .map(|i| {
            if i % 2 == 0 {
                JointKind::Ball {
                    order: EulerRot::XYZ,
                    limits: if limited {
                        [
                            Limit::degrees(-50.0, 50.0).unwrap(),
                            Limit::degrees(-30.0, 30.0).unwrap(),
                            Limit::degrees(-40.0, 60.0).unwrap(),
                        ]
                    } else {
                        [Limit::FREE; 3]
                    },
                }
            } else {
                JointKind::Hinge {
                    axis: DVec3::X,
                    limit: if limited {
                        Limit::degrees(-10.0, 90.0).unwrap()
                    } else {
                        Limit::FREE
                    },
                }
            }
        })
        .collect();
    Chain::serial(Frame::IDENTITY, &offsets, &kinds, DVec3::Y * bone).unwrap()
}

fn ball_chain(n: usize, bone: f64) -> Chain {
    let offsets: Vec<DVec3> = (0..n)
        .map(|i| if i == 0 { DVec3::ZERO } else { DVec3::Y * bone })
        .collect();
    Chain::serial(
        Frame::new(DVec3::new(0.3, -0.2, 0.1), DQuat::from_rotation_z(0.4)),
        &offsets,
        &vec![JointKind::ball(); n],
        DVec3::Y * bone,
    )
    .unwrap()
}

// ---------------------------------------------------------------------------------------
// Jacobian.

#[test]
fn jacobian_matches_central_differences() {
    // A tree: a spine of three joints and two arms of two, two effectors at the hands and
    // one on the spine; mixed kinds, rest rotations and non-axis-aligned offsets.
    let joints = vec![
        JointSpec::new("spine", None, DVec3::new(0.0, 0.1, 0.0), JointKind::ball()),
        JointSpec {
            rest_rotation: DQuat::from_rotation_y(0.3),
            ..JointSpec::new(
                "chest",
                Some(0),
                DVec3::new(0.0, 0.3, 0.05),
                JointKind::ball(),
            )
        },
        JointSpec::new(
            "l_shoulder",
            Some(1),
            DVec3::new(0.2, 0.2, 0.0),
            JointKind::Ball {
                order: EulerRot::ZXY,
                limits: [Limit::FREE; 3],
            },
        ),
        JointSpec::new(
            "l_elbow",
            Some(2),
            DVec3::new(0.3, 0.0, 0.02),
            JointKind::hinge(DVec3::new(0.0, 1.0, 0.3)),
        ),
        JointSpec::new(
            "r_shoulder",
            Some(1),
            DVec3::new(-0.2, 0.2, 0.0),
            JointKind::ball(),
        ),
        JointSpec::new(
            "r_elbow",
            Some(4),
            DVec3::new(-0.3, 0.0, 0.0),
            JointKind::hinge(DVec3::Z),
        ),
    ];
    let effectors = vec![
        Effector {
            joint: 3,
            offset: DVec3::new(0.25, 0.01, 0.0),
        },
        Effector {
            joint: 5,
            offset: DVec3::new(-0.25, 0.0, 0.03),
        },
        Effector {
            joint: 1,
            offset: DVec3::new(0.0, 0.15, 0.0),
        },
    ];
    let base = Frame::new(DVec3::new(1.0, 0.5, -0.2), DQuat::from_rotation_x(0.2));
    let mut chain = Chain::new(base, joints, effectors).unwrap();
    let mut rng = Rng(7);
    let angles = random_angles(&chain, &mut rng, 1.0);
    chain.set_angles(&angles).unwrap();
    let (rows, cols) = (3 * chain.effector_count(), chain.dof_count());
    let mut jac = vec![0.0; rows * cols];
    chain.jacobian(&mut jac).unwrap();

    // Central differences over an epsilon sweep: the error must fall like h^2.
    let mut errors = Vec::new();
    for h in [1e-2, 1e-3, 1e-4] {
        let mut worst: f64 = 0.0;
        for d in 0..cols {
            let mut plus = angles.clone();
            plus[d] += h;
            let mut minus = angles.clone();
            minus[d] -= h;
            let mut probe = chain.clone();
            probe.set_angles(&plus).unwrap();
            let p: Vec<DVec3> = probe.effector_positions().to_vec();
            probe.set_angles(&minus).unwrap();
            let q: Vec<DVec3> = probe.effector_positions().to_vec();
            for e in 0..chain.effector_count() {
                let fd = (p[e] - q[e]) / (2.0 * h);
                let col = DVec3::new(
                    jac[(3 * e) * cols + d],
                    jac[(3 * e + 1) * cols + d],
                    jac[(3 * e + 2) * cols + d],
                );
                worst = worst.max((fd - col).length());
            }
        }
        errors.push(worst);
    }
    println!("central-difference error for h = 1e-2, 1e-3, 1e-4: {errors:?}");
    assert!(
        errors[2] < 1e-8,
        "Jacobian differs from central differences: {errors:?}"
    );
    assert!(
        errors[0] / errors[1] > 50.0,
        "error does not fall like h^2: {errors:?}"
    );
    // Joints off an effector's path give zero columns: the right elbow does not move the
    // left hand.
    let elbow = chain.dof_range(5).start;
    for k in 0..3 {
        assert_eq!(jac[k * cols + elbow], 0.0);
    }
}

// ---------------------------------------------------------------------------------------
// Two-bone IK.

#[test]
fn two_bone_reaches_targets_in_the_annulus_with_the_knee_in_the_pole_plane() {
    let mut rng = Rng(11);
    let (l1, l2) = (0.45, 0.38);
    for _ in 0..2000 {
        let root = DVec3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        );
        let r = rng.uniform((l1 - l2) * 1.0001, (l1 + l2) * 0.9999);
        let target = root + rng.unit() * r;
        let pole = root + rng.unit() * rng.uniform(0.1, 2.0);
        let s = two_bone_positions(root, l1, l2, target, pole, DVec3::X, DVec3::Z).unwrap();
        assert!(s.reachable);
        assert!((s.tip - target).length() < 1e-12);
        assert!(((s.mid - root).length() - l1).abs() < 1e-12);
        assert!(((s.tip - s.mid).length() - l2).abs() < 1e-12);
        // Knee in the plane of root, target and pole, on the pole's side of the
        // root-target line.
        let d = (target - root).normalize();
        let plane = d.cross(pole - root).normalize();
        assert!((s.mid - root).dot(plane).abs() < 1e-12);
        let m = pole - root - (pole - root).dot(d) * d;
        assert!((s.mid - root).dot(m) >= 0.0);
        // The knee's interior angle against acos of the law of cosines (independent of
        // the Kahan evaluation; well-conditioned away from the annulus edges).
        let knee = (root - s.mid).angle_between(s.tip - s.mid);
        let cos = (l1 * l1 + l2 * l2 - r * r) / (2.0 * l1 * l2);
        assert!((knee - cos.acos()).abs() < 1e-6);
    }
}

/// Hip (ball) - knee (hinge about x) - ankle: a leg along -y of bones 0.45 and 0.42.
fn leg(knee: JointKind) -> Chain {
    let joints = vec![
        JointSpec::new("hip", None, DVec3::ZERO, JointKind::ball()),
        JointSpec::new("knee", Some(0), DVec3::new(0.0, -0.45, 0.0), knee),
    ];
    let effectors = vec![Effector {
        joint: 1,
        offset: DVec3::new(0.0, -0.42, 0.0),
    }];
    Chain::new(
        Frame::new(DVec3::new(0.1, 1.0, 0.0), DQuat::IDENTITY),
        joints,
        effectors,
    )
    .unwrap()
}

#[test]
fn two_bone_on_a_chain_reaches_reachable_targets_to_1e6_with_the_pole_respected() {
    let mut rng = Rng(3);
    for knee in [JointKind::hinge(DVec3::X), JointKind::ball()] {
        let mut chain = leg(knee);
        let ik = TwoBoneIk::new(&chain, 0, 1, 0, IkParams::default()).unwrap();
        let root = chain.joint_position(0);
        for _ in 0..500 {
            let r = rng.uniform(0.03 * 1.001, 0.87 * 0.999);
            let target = root + rng.unit() * r;
            let pole = root + rng.unit() * rng.uniform(0.2, 1.5);
            let status = ik.solve(&mut chain, target, pole).unwrap();
            assert!(status.is_converged(), "{status:?}");
            let tip = chain.effector_position(0);
            let knee = chain.joint_position(1);
            assert!(
                (tip - target).length() < 1e-6,
                "{}",
                (tip - target).length()
            );
            let plane = (target - root).cross(pole - root).normalize();
            assert!((knee - root).dot(plane).abs() < 1e-9);
            let d = (target - root).normalize();
            assert!((knee - root).dot(pole - root - (pole - root).dot(d) * d) >= 0.0);
            assert!(((knee - root).length() - 0.45).abs() < 1e-12);
        }
    }
}

#[test]
fn two_bone_gives_the_extended_chain_aimed_at_unreachable_targets() {
    let (l1, l2) = (0.45, 0.42);
    let mut chain = leg(JointKind::hinge(DVec3::X));
    let ik = TwoBoneIk::new(&chain, 0, 1, 0, IkParams::default()).unwrap();
    let root = chain.joint_position(0);
    let mut rng = Rng(5);
    for _ in 0..200 {
        let dir = rng.unit();
        let dist = rng.uniform(l1 + l2 + 1e-3, 3.0);
        let target = root + dir * dist;
        let status = ik.solve(&mut chain, target, root + rng.unit()).unwrap();
        let IkStatus::Unreachable { residual, .. } = status else {
            panic!("expected unreachable, got {status:?}");
        };
        assert!((residual - (dist - l1 - l2)).abs() < 1e-9);
        let tip = chain.effector_position(0);
        let knee = chain.joint_position(1);
        assert!((tip - (root + dir * (l1 + l2))).length() < 1e-9);
        assert!(
            (knee - root).cross(dir).length() < 1e-9,
            "knee off the line"
        );
        assert!((knee - root).dot(dir) > 0.0);
    }
    // Inside the inner radius: folded towards the target, residual = inner - distance.
    let s = two_bone_positions(
        root,
        l1,
        l2,
        root + DVec3::Z * 0.01,
        root + DVec3::Y,
        DVec3::X,
        DVec3::X,
    )
    .unwrap();
    assert!(!s.reachable);
    assert!(((s.tip - root).length() - (l1 - l2)).abs() < 1e-12);
}

#[test]
fn two_bone_degenerate_targets_give_no_nan() {
    let (l1, l2) = (0.45, 0.42);
    let cases: Vec<(&str, DVec3, DVec3)> = vec![
        ("target at the root", DVec3::ZERO, DVec3::Z),
        (
            "target on the pole axis",
            DVec3::new(0.0, -0.6, 0.0),
            DVec3::new(0.0, -2.0, 0.0),
        ),
        ("pole at the root", DVec3::new(0.0, -0.6, 0.2), DVec3::ZERO),
        ("full extension", DVec3::new(0.0, -(l1 + l2), 0.0), DVec3::Z),
        (
            "full extension on the pole axis",
            DVec3::new(0.0, -(l1 + l2), 0.0),
            DVec3::new(0.0, -1.0, 0.0),
        ),
        (
            "just inside full extension",
            DVec3::new(0.0, -(l1 + l2) * (1.0 - 1e-13), 0.0),
            DVec3::Z,
        ),
    ];
    for knee in [JointKind::hinge(DVec3::X), JointKind::ball()] {
        for (name, t, p) in &cases {
            for start in [0.0, 0.7] {
                let mut chain = leg(knee);
                let mut angles = vec![0.0; chain.dof_count()];
                angles[3] = start; // bent or straight knee to start from
                chain.set_angles(&angles).unwrap();
                let ik = TwoBoneIk::new(&chain, 0, 1, 0, IkParams::default()).unwrap();
                let root = chain.joint_position(0);
                let status = ik.solve(&mut chain, root + *t, root + *p).unwrap();
                assert!(
                    chain.angles().iter().all(|a| a.is_finite()),
                    "{name}: NaN angles"
                );
                assert!(status.residual().is_finite(), "{name}");
                let tip = chain.effector_position(0);
                let knee_pos = chain.joint_position(1);
                assert!(tip.is_finite() && knee_pos.is_finite(), "{name}");
                assert!(((knee_pos - root).length() - l1).abs() < 1e-12, "{name}");
                let expected = (t.length().clamp(l1 - l2, l1 + l2) - t.length()).abs();
                assert!(
                    (status.residual() - expected).abs() < 1e-9,
                    "{name}: residual {} expected {expected}",
                    status.residual()
                );
            }
        }
    }
    // The pure solver near full extension keeps the bone lengths (Kahan's angle formula).
    let root = DVec3::new(0.2, 0.3, 0.4);
    for k in 6..16 {
        let eps = 10f64.powi(-k);
        let target = root + DVec3::new(0.3, -0.8, 0.1).normalize() * (l1 + l2) * (1.0 - eps);
        let s =
            two_bone_positions(root, l1, l2, target, root + DVec3::Z, DVec3::X, DVec3::X).unwrap();
        assert!(((s.mid - root).length() - l1).abs() < 1e-13);
        assert!(((s.tip - s.mid).length() - l2).abs() < 1e-13, "eps {eps}");
        assert!((s.tip - target).length() < 1e-13);
    }
}

// ---------------------------------------------------------------------------------------
// DLS.

/// Whether the chain's pose satisfies the first-order (KKT) conditions of
/// `min 1/2 |t - p|^2` inside the angle box, by central differences: every angle's
/// derivative is below `tol`, unless the angle sits on a bound and descent points out.
fn is_box_local_minimum(chain: &Chain, target: DVec3, tol: f64) -> bool {
    let angles = chain.angles().to_vec();
    let f = |a: &[f64]| {
        let mut probe = chain.clone();
        probe.set_angles(a).unwrap();
        0.5 * (probe.effector_position(0) - target).length_squared()
    };
    (0..angles.len()).all(|d| {
        let l = chain.limits()[d];
        let h = 1e-6;
        let (mut p, mut m) = (angles.clone(), angles.clone());
        p[d] += h;
        m[d] -= h;
        let g = (f(&p) - f(&m)) / (2.0 * h);
        // Descent increases angle d when g < 0 (allowed to stop only at the max).
        g.abs() <= tol || (g < 0.0 && angles[d] >= l.max) || (g > 0.0 && angles[d] <= l.min)
    })
}

#[test]
fn dls_converges_monotonically_on_a_limited_10_joint_chain() {
    // Targets made by forward kinematics of random angles inside the limits, solved from
    // the rest pose. DLS is a local method: under limits a few targets end in a local
    // minimum of the distance, which must be reported as unreachable and verified as one.
    for second_order in [true, false] {
        converges_monotonically(second_order);
    }
}

fn converges_monotonically(second_order: bool) {
    let mut rng = Rng(21);
    let reference = mixed_chain(10, 0.1, true);
    let params = DlsParams {
        max_iterations: 500,
        second_order,
        ..DlsParams::default()
    };
    let cases = 50;
    let mut converged = 0;
    let mut worst_iterations = 0;
    for case in 0..cases {
        let mut target_chain = reference.clone();
        target_chain
            .set_angles(&random_angles(&reference, &mut rng, 0.9))
            .unwrap();
        let target = [Target::new(target_chain.effector_position(0))];
        // Step by step, checking the limits and the residual after every step.
        let mut chain = reference.clone();
        let mut solver = DlsSolver::new(&chain, params).unwrap();
        let mut previous = (chain.effector_position(0) - target[0].position).length();
        for it in 0..100 {
            let step = solver.iterate(&mut chain, &target).unwrap();
            assert_within_limits(&chain);
            assert!(
                step.residual <= previous,
                "case {case}: residual rose at step {it}: {previous} -> {}",
                step.residual
            );
            previous = step.residual;
        }
        // The same through solve_with: the status, the trace, the limits.
        let mut chain = reference.clone();
        let mut solver = DlsSolver::new(&chain, params).unwrap();
        let mut trace = Vec::new();
        let status = solver
            .solve_with(&mut chain, &target, |s| trace.push(s.residual))
            .unwrap();
        assert!(
            trace.windows(2).all(|w| w[1] <= w[0]),
            "case {case}: {trace:?}"
        );
        assert_within_limits(&chain);
        let distance = (chain.effector_position(0) - target[0].position).length();
        match status {
            IkStatus::Converged { iterations, .. } => {
                assert!(distance <= 1e-6);
                converged += 1;
                worst_iterations = worst_iterations.max(iterations);
            }
            IkStatus::Unreachable { .. } => {
                assert!(distance > 1e-6);
                assert!(
                    is_box_local_minimum(&chain, target[0].position, 1e-8),
                    "case {case}: stopped at {distance} away, not at a local minimum"
                );
            }
        }
    }
    println!(
        "DLS (second_order {second_order}), 10 joints with limits: {converged}/{cases} converged to 1e-6 (worst {worst_iterations} steps), the rest at verified local minima"
    );
    assert!(
        converged * 10 >= cases * 9,
        "only {converged}/{cases} converged"
    );
}

#[test]
fn dls_stays_still_at_an_unreachable_target() {
    for limited in [false, true] {
        let mut chain = mixed_chain(10, 0.1, limited);
        let base = chain.joint_position(0);
        // The limited chain cannot aim below its base: the limits bind at the optimum.
        let offset = if limited {
            DVec3::new(0.3, -1.4, 0.5)
        } else {
            DVec3::new(0.6, 1.2, -0.9)
        };
        let target = [Target::new(base + offset)];
        let distance = (target[0].position - base).length();
        // Default parameters: a budget of 100 steps per frame.
        let mut solver = DlsSolver::new(&chain, DlsParams::default()).unwrap();
        let first = solver.solve(&mut chain, &target).unwrap();
        println!("unreachable, limits {limited}: first frame {first:?}");
        assert!(!first.is_converged(), "{first:?}");
        assert_within_limits(&chain);
        let after_first = chain.angles().to_vec();
        for frame in 0..3 {
            let status = solver.solve(&mut chain, &target).unwrap();
            assert!(!status.is_converged());
            println!("  frame {}: {status:?}", frame + 2);
            let change = max_abs_diff(&after_first, chain.angles());
            assert!(
                change < 1e-6,
                "limited {limited}, frame {frame}: angles moved by {change}"
            );
            assert_within_limits(&chain);
        }
        let residual = first.residual();
        assert!(residual >= distance - chain.reach(0) - 1e-12);
        if !limited {
            // Free chain: the closest pose is the chain stretched towards the target.
            assert!(
                residual - (distance - chain.reach(0)) < 1e-6,
                "residual {residual}, best {}",
                distance - chain.reach(0)
            );
        } else {
            // Limited chain: a local minimum inside the box (first-order conditions by
            // central differences: no feasible direction lowers the distance).
            let angles = chain.angles().to_vec();
            let f = |a: &[f64]| {
                let mut probe = chain.clone();
                probe.set_angles(a).unwrap();
                0.5 * (probe.effector_position(0) - target[0].position).length_squared()
            };
            for d in 0..angles.len() {
                let l = chain.limits()[d];
                let h = 1e-6;
                let (mut p, mut m) = (angles.clone(), angles.clone());
                p[d] += h;
                m[d] -= h;
                let g = (f(&p) - f(&m)) / (2.0 * h);
                let at_max = angles[d] >= l.max;
                let at_min = angles[d] <= l.min;
                // Descent would increase angle d when g < 0: allowed only at the max.
                if g < -1e-6 {
                    assert!(at_max, "angle {d}: gradient {g} inside the box");
                } else if g > 1e-6 {
                    assert!(at_min, "angle {d}: gradient {g} inside the box");
                }
            }
        }
    }
}

#[test]
fn dls_leaves_the_straight_limb_saddle() {
    // A straight leg pulled straight up towards its hip: the gradient vanishes exactly
    // (every Jacobian column is perpendicular to the error), and the knee sits on its
    // lower limit. First-order methods stop there; the solver must bend the knee.
    let mut chain = leg(JointKind::Hinge {
        axis: DVec3::X,
        limit: Limit::degrees(0.0, 150.0).unwrap(),
    });
    let root = chain.joint_position(0);
    let target = [Target::new(root + DVec3::new(0.0, -0.6, 0.0))];
    let mut solver = DlsSolver::new(&chain, DlsParams::default()).unwrap();
    let status = solver.solve(&mut chain, &target).unwrap();
    assert!(status.is_converged(), "{status:?}");
    assert_within_limits(&chain);
    assert!(chain.angles()[3] > 0.1, "knee {}", chain.angles()[3]);
    // The same chain without limits, target on the line: a saddle as well.
    let mut free = leg(JointKind::hinge(DVec3::X));
    let status = solver.solve(&mut free, &target).unwrap();
    assert!(status.is_converged(), "{status:?}");
}

#[test]
fn dls_weights_several_effectors() {
    // Two effectors at the same tip point, pulled to two targets with weights 3 and 1:
    // the least-squares optimum puts the tip at the weighted mean.
    let chain0 = ball_chain(6, 0.15);
    let joints: Vec<JointSpec> = (0..6)
        .map(|i: usize| {
            JointSpec::new(
                format!("j{i}"),
                i.checked_sub(1),
                if i == 0 { DVec3::ZERO } else { DVec3::Y * 0.15 },
                JointKind::ball(),
            )
        })
        .collect();
    let tip = Effector {
        joint: 5,
        offset: DVec3::Y * 0.15,
    };
    let mut chain = Chain::new(chain0.base(), joints.clone(), vec![tip, tip]).unwrap();
    let base = chain.joint_position(0);
    let (a, b) = (
        base + DVec3::new(0.4, 0.3, 0.1),
        base + DVec3::new(0.0, 0.5, -0.3),
    );
    let targets = [Target::weighted(a, 3.0), Target::weighted(b, 1.0)];
    let mut solver = DlsSolver::new(
        &chain,
        DlsParams {
            max_iterations: 300,
            ..DlsParams::default()
        },
    )
    .unwrap();
    let status = solver.solve(&mut chain, &targets).unwrap();
    let mean = (a * 3.0 + b) / 4.0;
    assert!(
        (chain.effector_position(0) - mean).length() < 1e-6,
        "{status:?}: tip {:?}, weighted mean {mean:?}",
        chain.effector_position(0)
    );
    // Two effectors on different joints with reachable targets (from a reference pose).
    let mid = Effector {
        joint: 3,
        offset: DVec3::ZERO,
    };
    let mut chain = Chain::new(chain0.base(), joints, vec![mid, tip]).unwrap();
    let mut reference = chain.clone();
    reference
        .set_angles(&random_angles(&chain, &mut Rng(9), 1.0))
        .unwrap();
    let targets = [
        Target::weighted(reference.effector_position(0), 2.0),
        Target::new(reference.effector_position(1)),
    ];
    let mut solver = DlsSolver::new(
        &chain,
        DlsParams {
            max_iterations: 300,
            ..DlsParams::default()
        },
    )
    .unwrap();
    let status = solver.solve(&mut chain, &targets).unwrap();
    assert!(status.is_converged(), "{status:?}");
    // Converged means a weighted RMS distance <= 1e-6 with weights 2 and 1, so each
    // effector is within sqrt(3) * 1e-6 of its target.
    for (e, t) in targets.iter().enumerate() {
        assert!((chain.effector_position(e) - t.position).length() <= 3f64.sqrt() * 1e-6);
    }
}

#[test]
fn dls_warm_start_tracks_a_moving_target_in_few_steps() {
    // The target follows forward kinematics of a smooth trajectory inside the limits
    // (each angle oscillates about the middle of its range), 60 frames per second.
    let mut chain = mixed_chain(10, 0.1, true);
    let mut reference = chain.clone();
    let params = DlsParams {
        max_iterations: 500,
        ..DlsParams::default()
    };
    let mut solver = DlsSolver::new(&chain, params).unwrap();
    let mut rng = Rng(33);
    let phases: Vec<f64> = (0..chain.dof_count())
        .map(|_| rng.uniform(0.0, 6.3))
        .collect();
    let limits = reference.limits().to_vec();
    let trajectory = |frame: usize| -> Vec<f64> {
        let t = frame as f64 / 60.0;
        limits
            .iter()
            .zip(&phases)
            .map(|(l, p)| {
                let (mid, half) = (0.5 * (l.min + l.max), 0.4 * (l.max - l.min));
                mid + half * (2.0 * t + p).sin()
            })
            .collect()
    };
    chain.set_angles(&trajectory(0)).unwrap();
    let mut later = Vec::new();
    for frame in 0..120 {
        let angles = trajectory(frame);
        reference.set_angles(&angles).unwrap();
        let target = [Target::new(reference.effector_position(0))];
        let status = solver.solve(&mut chain, &target).unwrap();
        assert!(status.is_converged(), "frame {frame}: {status:?}");
        later.push(status.iterations());
    }
    let mean = later.iter().sum::<usize>() as f64 / later.len() as f64;
    let worst = later.iter().max().copied().unwrap_or(0);
    println!("DLS warm start: mean {mean:.1}, worst {worst} steps per frame");
    // A cold start from the rest pose needs tens of steps (see the convergence test).
    assert!(
        mean < 8.0,
        "warm-started frames took {mean} steps on average"
    );
}

// ---------------------------------------------------------------------------------------
// CCD and FABRIK.

#[test]
fn ccd_and_fabrik_reach_1e4_within_their_budgets() {
    // Budgets: 500 sweeps for CCD (slow on nearly stretched targets: the chain has to
    // uncurl one joint at a time), 100 iterations for FABRIK.
    let ccd_params = IkParams {
        tolerance: 1e-4,
        max_iterations: 500,
    };
    let params = IkParams {
        tolerance: 1e-4,
        max_iterations: 100,
    };
    let mut rng = Rng(41);
    let mut worst = (0, 0);
    for n in [3, 6, 12] {
        let reference = ball_chain(n, 0.8 / n as f64);
        for case in 0..40 {
            let mut target_chain = reference.clone();
            target_chain
                .set_angles(&random_angles(&reference, &mut rng, 1.0))
                .unwrap();
            let target = target_chain.effector_position(0);

            let mut chain = reference.clone();
            let ccd = CcdSolver::new(&chain, 0, ccd_params).unwrap();
            let status = ccd.solve(&mut chain, target).unwrap();
            assert!(
                status.is_converged(),
                "CCD, {n} joints, case {case}: {status:?}"
            );
            assert!((chain.effector_position(0) - target).length() <= 1e-4);
            worst.0 = worst.0.max(status.iterations());

            let mut chain = reference.clone();
            let mut fabrik = FabrikSolver::new(&chain, 0, params).unwrap();
            let status = fabrik.solve(&mut chain, target).unwrap();
            assert!(
                status.is_converged(),
                "FABRIK, {n} joints, case {case}: {status:?}"
            );
            assert!((chain.effector_position(0) - target).length() <= 1e-4);
            worst.1 = worst.1.max(status.iterations());
            // Bone lengths are preserved by construction of the write-back.
            let p = chain.joint_positions();
            for i in 1..n {
                assert!(((p[i] - p[i - 1]).length() - 0.8 / n as f64).abs() < 1e-12);
            }
        }
    }
    println!(
        "worst iterations to 1e-4: CCD {}, FABRIK {}",
        worst.0, worst.1
    );
}

#[test]
fn ccd_respects_limits_and_never_moves_away() {
    // Hinge and per-axis Euler limits: each sweep (one call with a budget of 1,
    // warm-started) keeps every angle in its box and never increases the distance. Like
    // any local method CCD can stall against the limits; such runs must say unreachable.
    let one_sweep = IkParams {
        tolerance: 1e-4,
        max_iterations: 1,
    };
    let reference = mixed_chain(8, 0.1, true);
    let mut rng = Rng(43);
    let cases = 20;
    let mut converged = 0;
    for case in 0..cases {
        let mut target_chain = reference.clone();
        target_chain
            .set_angles(&random_angles(&reference, &mut rng, 0.8))
            .unwrap();
        let target = target_chain.effector_position(0);
        let mut chain = reference.clone();
        let ccd = CcdSolver::new(&chain, 0, one_sweep).unwrap();
        let mut previous = (chain.effector_position(0) - target).length();
        let mut status = IkStatus::Unreachable {
            iterations: 0,
            residual: previous,
        };
        for _ in 0..500 {
            status = ccd.solve(&mut chain, target).unwrap();
            assert_within_limits(&chain);
            assert!(
                status.residual() <= previous + 1e-15,
                "case {case}: distance rose"
            );
            previous = status.residual();
            if status.is_converged() {
                break;
            }
        }
        assert_eq!(status.is_converged(), status.residual() <= 1e-4);
        converged += usize::from(status.is_converged());
    }
    println!("CCD, 8 joints with limits: {converged}/{cases} reached 1e-4 within 500 sweeps");
    assert!(
        converged * 4 >= cases * 3,
        "only {converged}/{cases} converged"
    );
}

#[test]
fn ccd_and_fabrik_report_unreachable_targets() {
    let params = IkParams {
        tolerance: 1e-4,
        max_iterations: 200,
    };
    let reference = ball_chain(6, 0.1);
    let base = reference.joint_position(0);
    let target = base + DVec3::new(0.5, 0.7, 0.2);
    let best = (target - base).length() - reference.reach(0);
    let mut chain = reference.clone();
    let status = CcdSolver::new(&chain, 0, params)
        .unwrap()
        .solve(&mut chain, target)
        .unwrap();
    assert!(matches!(status, IkStatus::Unreachable { .. }), "{status:?}");
    assert!(
        (status.residual() - best).abs() < 1e-4,
        "CCD {status:?}, best {best}"
    );
    let mut chain = reference.clone();
    let status = FabrikSolver::new(&chain, 0, params)
        .unwrap()
        .solve(&mut chain, target)
        .unwrap();
    assert!(matches!(status, IkStatus::Unreachable { .. }), "{status:?}");
    assert!(
        (status.residual() - best).abs() < 1e-9,
        "FABRIK {status:?}, best {best}"
    );
    // FABRIK's stretched chain lies on the root-target line.
    let dir = (target - base).normalize();
    for p in chain.joint_positions() {
        assert!((*p - base).cross(dir).length() < 1e-9);
    }
}

// ---------------------------------------------------------------------------------------
// Skeleton adapter.

fn test_skeleton() -> Skeleton {
    let names = ["root", "spine", "shoulder", "elbow", "wrist", "other"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let parents = vec![None, Some(0), Some(1), Some(2), Some(3), Some(0)];
    let rest = vec![
        Transform::new(
            Vec3::new(0.0, 1.0, 0.0),
            Quat::from_rotation_y(0.5),
            Vec3::splat(2.0),
        ),
        Transform::from_translation_rotation(Vec3::new(0.0, 0.2, 0.0), Quat::from_rotation_x(0.1)),
        Transform::from_translation_rotation(
            Vec3::new(0.15, 0.1, 0.0),
            Quat::from_rotation_z(-0.3),
        ),
        Transform::from_translation_rotation(Vec3::new(0.25, 0.0, 0.0), Quat::IDENTITY),
        Transform::from_translation(Vec3::new(0.22, 0.0, 0.0)),
        Transform::from_translation(Vec3::new(0.0, -0.1, 0.0)),
    ];
    Skeleton::new(names, parents, rest).unwrap()
}

#[test]
fn chain_from_skeleton_agrees_with_skeleton_forward_kinematics() {
    let skeleton = test_skeleton();
    let mut chain = Chain::from_skeleton(&skeleton, 2, 4, |j, _| match j {
        3 => JointKind::hinge(DVec3::Z),
        4 => JointKind::Fixed,
        _ => JointKind::ball(),
    })
    .unwrap();
    let mut world = vec![Transform::IDENTITY; skeleton.joint_count()];
    skeleton
        .forward_kinematics_transforms(skeleton.rest_local(), &mut world)
        .unwrap();
    for (i, &j) in chain.skeleton_joints().iter().enumerate() {
        let p = world[j].translation.as_dvec3();
        assert!((chain.joint_position(i) - p).length() < 1e-5, "joint {j}");
    }
    // A random pose read from the skeleton, solved, written back: the skeleton's own
    // forward kinematics puts the wrist on the target.
    let mut pose = skeleton.rest_local().to_vec();
    pose[2].rotation = Quat::from_euler(EulerRot::XYZ, 0.2, -0.4, 0.3);
    pose[3].rotation = Quat::from_rotation_z(0.6);
    pose[1].rotation = Quat::from_rotation_x(0.4);
    chain.read_skeleton_pose(&skeleton, &pose).unwrap();
    skeleton
        .forward_kinematics_transforms(&pose, &mut world)
        .unwrap();
    for (i, &j) in chain.skeleton_joints().iter().enumerate() {
        let p = world[j].translation.as_dvec3();
        assert!(
            (chain.joint_position(i) - p).length() < 1e-5,
            "posed joint {j}"
        );
    }
    let shoulder = chain.joint_position(0);
    let target = shoulder + DVec3::new(0.3, 0.4, 0.5);
    let mut solver = DlsSolver::new(&chain, DlsParams::default()).unwrap();
    let status = solver.solve(&mut chain, &[Target::new(target)]).unwrap();
    assert!(status.is_converged(), "{status:?}");
    chain.write_skeleton_pose(&skeleton, &mut pose).unwrap();
    skeleton
        .forward_kinematics_transforms(&pose, &mut world)
        .unwrap();
    assert!((world[4].translation.as_dvec3() - target).length() < 1e-5);
    // A path that is not a chain.
    assert!(Chain::from_skeleton(&skeleton, 5, 4, |_, _| JointKind::ball()).is_err());
}

// ---------------------------------------------------------------------------------------
// Errors.

#[test]
fn bad_input_gives_typed_errors() {
    let chain = ball_chain(4, 0.2);
    let nan = DVec3::new(f64::NAN, 0.0, 0.0);
    let mut c = chain.clone();
    let ccd = CcdSolver::new(&c, 0, IkParams::default()).unwrap();
    assert!(matches!(
        ccd.solve(&mut c, nan),
        Err(Error::NonFinite { what: "target", .. })
    ));
    let mut fabrik = FabrikSolver::new(&c, 0, IkParams::default()).unwrap();
    assert!(matches!(
        fabrik.solve(&mut c, nan),
        Err(Error::NonFinite { .. })
    ));
    let mut dls = DlsSolver::new(&c, DlsParams::default()).unwrap();
    assert!(matches!(
        dls.solve(&mut c, &[Target::new(nan)]),
        Err(Error::NonFinite {
            what: "target",
            index: 0
        })
    ));
    assert!(matches!(
        dls.solve(&mut c, &[Target::weighted(DVec3::ONE, f64::NAN)]),
        Err(Error::InvalidParameter { name: "weight", .. })
    ));
    assert!(matches!(
        dls.solve(&mut c, &[Target::weighted(DVec3::ONE, 0.0)]),
        Err(Error::InvalidParameter { name: "weight", .. })
    ));
    assert!(matches!(
        dls.solve(&mut c, &[]),
        Err(Error::DimensionMismatch {
            what: "targets",
            ..
        })
    ));
    let mut l = leg(JointKind::hinge(DVec3::X));
    let two = TwoBoneIk::new(&l, 0, 1, 0, IkParams::default()).unwrap();
    assert!(matches!(
        two.solve(&mut l, nan, DVec3::Z),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        two.solve(&mut l, DVec3::Z, nan),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        two_bone_positions(
            DVec3::ZERO,
            0.0,
            1.0,
            DVec3::X,
            DVec3::Z,
            DVec3::X,
            DVec3::X
        ),
        Err(Error::InvalidParameter { .. })
    ));

    // Tolerance <= 0 and an empty budget.
    for tolerance in [0.0, -1.0, f64::NAN] {
        let p = IkParams {
            tolerance,
            max_iterations: 10,
        };
        assert!(matches!(
            CcdSolver::new(&c, 0, p),
            Err(Error::InvalidParameter {
                name: "tolerance",
                ..
            })
        ));
        assert!(matches!(
            FabrikSolver::new(&c, 0, p),
            Err(Error::InvalidParameter {
                name: "tolerance",
                ..
            })
        ));
        assert!(matches!(
            TwoBoneIk::new(&l, 0, 1, 0, p),
            Err(Error::InvalidParameter {
                name: "tolerance",
                ..
            })
        ));
        let d = DlsParams {
            tolerance,
            ..DlsParams::default()
        };
        assert!(matches!(
            DlsSolver::new(&c, d),
            Err(Error::InvalidParameter {
                name: "tolerance",
                ..
            })
        ));
    }
    let p = IkParams {
        tolerance: 1e-4,
        max_iterations: 0,
    };
    assert!(matches!(
        CcdSolver::new(&c, 0, p),
        Err(Error::InvalidParameter {
            name: "max_iterations",
            ..
        })
    ));
    assert!(matches!(
        DlsSolver::new(
            &c,
            DlsParams {
                damping: 0.0,
                ..DlsParams::default()
            }
        ),
        Err(Error::InvalidParameter {
            name: "damping",
            ..
        })
    ));

    // Empty chain, zero-length chain, all joints fixed, bad structure.
    assert!(matches!(
        Chain::new(Frame::IDENTITY, vec![], vec![]),
        Err(Error::InvalidParameter { name: "joints", .. })
    ));
    assert!(matches!(
        Chain::serial(
            Frame::IDENTITY,
            &[DVec3::ZERO; 3],
            &[JointKind::ball(); 3],
            DVec3::ZERO
        ),
        Err(Error::InvalidParameter { name: "joints", .. })
    ));
    assert!(matches!(
        Chain::serial(
            Frame::IDENTITY,
            &[DVec3::ZERO, DVec3::Y],
            &[JointKind::Fixed; 2],
            DVec3::Y
        ),
        Err(Error::InvalidParameter { name: "joints", .. })
    ));
    assert!(matches!(
        Chain::new(
            Frame::IDENTITY,
            vec![JointSpec::new("a", Some(0), DVec3::Y, JointKind::ball())],
            vec![Effector {
                joint: 0,
                offset: DVec3::Y
            }],
        ),
        Err(Error::InvalidParameter { name: "joints", .. })
    ));
    assert!(matches!(
        Chain::serial(
            Frame::IDENTITY,
            &[DVec3::ZERO],
            &[JointKind::hinge(DVec3::ZERO)],
            DVec3::Y
        ),
        Err(Error::InvalidParameter { name: "axis", .. })
    ));
    assert!(matches!(
        Chain::serial(Frame::IDENTITY, &[nan], &[JointKind::ball()], DVec3::Y),
        Err(Error::NonFinite { .. })
    ));
    assert!(Limit::new(1.0, -1.0).is_err());
    assert!(matches!(
        Chain::serial(
            Frame::IDENTITY,
            &[DVec3::ZERO],
            &[JointKind::Ball {
                order: EulerRot::XYX,
                limits: [Limit::FREE; 3]
            }],
            DVec3::Y
        ),
        Err(Error::InvalidParameter { name: "order", .. })
    ));
    // Two-bone on the wrong joints, a solver on a different chain shape.
    assert!(TwoBoneIk::new(&l, 1, 0, 0, IkParams::default()).is_err());
    assert!(TwoBoneIk::new(&c, 0, 1, 5, IkParams::default()).is_err());
    let mut other = ball_chain(5, 0.2);
    assert!(matches!(
        dls.solve(&mut other, &[Target::new(DVec3::ONE)]),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        c.set_angles(&[0.0; 3]),
        Err(Error::DimensionMismatch { .. })
    ));
}

// ---------------------------------------------------------------------------------------
// Allocation-free per-frame calls.

#[test]
fn per_frame_solves_do_not_allocate() {
    let mut chain = mixed_chain(10, 0.1, true);
    let mut reference = chain.clone();
    reference
        .set_angles(&random_angles(&chain, &mut Rng(2), 0.8))
        .unwrap();
    let reachable = reference.effector_position(0);
    let far = chain.joint_position(0) + DVec3::new(3.0, 1.0, 0.0);
    let mut dls = DlsSolver::new(&chain, DlsParams::default()).unwrap();
    let ccd = CcdSolver::new(&chain, 0, IkParams::default()).unwrap();
    let mut fabrik = FabrikSolver::new(&ball_chain(5, 0.1), 0, IkParams::default()).unwrap();
    let mut balls = ball_chain(5, 0.1);
    let mut l = leg(JointKind::hinge(DVec3::X));
    let two = TwoBoneIk::new(&l, 0, 1, 0, IkParams::default()).unwrap();
    let targets = [Target::new(reachable)];
    let far_targets = [Target::new(far)];
    let count = allocations_during(|| {
        dls.solve(&mut chain, &targets).unwrap();
        dls.solve(&mut chain, &far_targets).unwrap();
        dls.iterate(&mut chain, &targets).unwrap();
        ccd.solve(&mut chain, reachable).unwrap();
        fabrik.solve(&mut balls, reachable).unwrap();
        fabrik.solve(&mut balls, far).unwrap();
        two.solve(&mut l, DVec3::new(0.1, 0.4, 0.2), DVec3::Z)
            .unwrap();
        chain.update();
    });
    assert_eq!(count, 0, "per-frame IK calls allocated {count} times");
}
