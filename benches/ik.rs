//! Inverse kinematics benchmarks: one damped least-squares (Levenberg-Marquardt)
//! iteration on 20-joint chains (20 ball joints = 60 angles; 20 hinges = 20 angles; and
//! the ball chain with two effectors), and whole solves from the rest pose to a
//! reachable target: analytic two-bone, CCD and FABRIK (8 ball joints, tolerance 1e-4),
//! DLS (10 joints with limits, tolerance 1e-6), and a walk-cycle frame (two legs).
//!
//! `cargo bench --bench ik`

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use sinew::geometry::Transform;
use sinew::geometry::glam::{DQuat, DVec3, EulerRot};
use sinew::solver::ik::walk::{Biped, BipedParams, WalkCycle, WalkParams};
use sinew::solver::ik::{
    CcdSolver, Chain, DlsParams, DlsSolver, Effector, FabrikSolver, Frame, IkParams, JointKind,
    JointSpec, Limit, Target, TwoBoneIk,
};

fn serial(n: usize, length: f64, kind: impl Fn(usize) -> JointKind) -> Chain {
    let bone = length / n as f64;
    let joints = (0..n)
        .map(|i| {
            JointSpec::new(
                format!("j{i}"),
                i.checked_sub(1),
                if i == 0 { DVec3::ZERO } else { DVec3::Y * bone },
                kind(i),
            )
        })
        .collect();
    let tip = Effector {
        joint: n - 1,
        offset: DVec3::Y * bone,
    };
    Chain::new(Frame::IDENTITY, joints, vec![tip]).expect("valid chain")
}

/// A reachable target: forward kinematics of fixed, moderate angles.
fn reachable(chain: &Chain) -> DVec3 {
    let mut posed = chain.clone();
    let angles: Vec<f64> = (0..chain.dof_count())
        .map(|d| 0.3 * ((d as f64) * 1.7).sin())
        .collect();
    posed.set_angles(&angles).expect("angles");
    posed.effector_position(0)
}

fn bench_dls_iteration(c: &mut Criterion) {
    let mut group = c.benchmark_group("dls_iteration");
    let cases = [
        (
            "20_ball_joints_60_angles",
            serial(20, 1.0, |_| JointKind::ball()),
        ),
        (
            "20_hinges_20_angles",
            serial(20, 1.0, |i| {
                JointKind::hinge(if i % 2 == 0 { DVec3::X } else { DVec3::Z })
            }),
        ),
    ];
    for (name, chain) in cases {
        let target = [Target::new(reachable(&chain))];
        let solver = DlsSolver::new(&chain, DlsParams::default()).expect("solver");
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || (chain.clone(), solver.clone()),
                |(chain, solver)| black_box(solver.iterate(chain, &target).expect("step")),
                BatchSize::SmallInput,
            )
        });
    }
    // Two effectors (mid-chain and tip), 60 angles.
    let joints: Vec<JointSpec> = (0..20usize)
        .map(|i| {
            JointSpec::new(
                format!("j{i}"),
                i.checked_sub(1),
                if i == 0 { DVec3::ZERO } else { DVec3::Y * 0.05 },
                JointKind::ball(),
            )
        })
        .collect();
    let two = Chain::new(
        Frame::IDENTITY,
        joints,
        vec![
            Effector {
                joint: 9,
                offset: DVec3::ZERO,
            },
            Effector {
                joint: 19,
                offset: DVec3::Y * 0.05,
            },
        ],
    )
    .expect("chain");
    let mut posed = two.clone();
    posed
        .set_angles(&vec![0.2; two.dof_count()])
        .expect("angles");
    let targets = [
        Target::new(posed.effector_position(0)),
        Target::new(posed.effector_position(1)),
    ];
    let solver = DlsSolver::new(&two, DlsParams::default()).expect("solver");
    group.bench_function("20_ball_joints_two_effectors", |b| {
        b.iter_batched_ref(
            || (two.clone(), solver.clone()),
            |(chain, solver)| black_box(solver.iterate(chain, &targets).expect("step")),
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

fn bench_solves(c: &mut Criterion) {
    let mut group = c.benchmark_group("ik_solve");
    // Two-bone: a hip ball joint and a knee hinge.
    let leg = Chain::new(
        Frame::new(DVec3::Y, DQuat::IDENTITY),
        vec![
            JointSpec::new("hip", None, DVec3::ZERO, JointKind::ball()),
            JointSpec::new(
                "knee",
                Some(0),
                DVec3::new(0.0, -0.45, 0.0),
                JointKind::hinge(DVec3::X),
            ),
        ],
        vec![Effector {
            joint: 1,
            offset: DVec3::new(0.0, -0.42, 0.0),
        }],
    )
    .expect("leg");
    let two_bone = TwoBoneIk::new(&leg, 0, 1, 0, IkParams::default()).expect("two-bone");
    let mut state = leg.clone();
    let targets = [
        DVec3::new(0.1, 0.3, 0.2),
        DVec3::new(-0.1, 0.4, -0.1),
        DVec3::new(0.0, 0.2, 0.4),
    ];
    let mut k = 0;
    group.bench_function("two_bone", |b| {
        b.iter(|| {
            k = (k + 1) % targets.len();
            black_box(
                two_bone
                    .solve(&mut state, targets[k], DVec3::new(0.0, 0.6, 1.0))
                    .expect("solve"),
            )
        })
    });

    let balls = serial(8, 1.0, |_| JointKind::ball());
    let target = reachable(&balls);
    let params = IkParams {
        tolerance: 1e-4,
        max_iterations: 500,
    };
    let ccd = CcdSolver::new(&balls, 0, params).expect("ccd");
    group.bench_function("ccd_8_ball_joints", |b| {
        b.iter_batched_ref(
            || balls.clone(),
            |chain| black_box(ccd.solve(chain, target).expect("solve")),
            BatchSize::SmallInput,
        )
    });
    let fabrik = FabrikSolver::new(&balls, 0, params).expect("fabrik");
    group.bench_function("fabrik_8_ball_joints", |b| {
        b.iter_batched_ref(
            || (balls.clone(), fabrik.clone()),
            |(chain, solver)| black_box(solver.solve(chain, target).expect("solve")),
            BatchSize::SmallInput,
        )
    });

    let limited = serial(10, 1.0, |i| {
        if i % 2 == 0 {
            JointKind::Ball {
                order: EulerRot::XYZ,
                limits: [
                    Limit::degrees(-50.0, 50.0).expect("limit"),
                    Limit::degrees(-30.0, 30.0).expect("limit"),
                    Limit::degrees(-40.0, 60.0).expect("limit"),
                ],
            }
        } else {
            JointKind::Hinge {
                axis: DVec3::X,
                limit: Limit::degrees(-10.0, 90.0).expect("limit"),
            }
        }
    });
    let target = [Target::new(reachable(&limited))];
    let dls = DlsSolver::new(&limited, DlsParams::default()).expect("dls");
    group.bench_function("dls_10_limited_joints", |b| {
        b.iter_batched_ref(
            || (limited.clone(), dls.clone()),
            |(chain, solver)| black_box(solver.solve(chain, &target).expect("solve")),
            BatchSize::SmallInput,
        )
    });

    let biped = Biped::new(BipedParams::default()).expect("biped");
    let mut walk = WalkCycle::new(biped.clone(), WalkParams::default()).expect("walk");
    let mut local = vec![Transform::IDENTITY; biped.skeleton.joint_count()];
    let mut time = 0.0;
    group.bench_function("walk_frame", |b| {
        b.iter(|| {
            time += 1.0 / 60.0;
            black_box(walk.pose(time, &mut local).expect("pose"))
        })
    });
    group.finish();
}

criterion_group!(benches, bench_dls_iteration, bench_solves);
criterion_main!(benches);
