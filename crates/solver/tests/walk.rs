//! The procedural walk: planted feet (heel, flat foot, toe) at footprints computed here
//! from the gait parameters, checked through the skeleton's own forward kinematics;
//! ground clearance, pelvis motion, periodicity, left-right symmetry, smoothness, knee
//! direction, typed errors and allocation-free frames.

use sinew_testsupport::allocations;
sinew_testsupport::count_allocations!();

use allocations::allocations_during;

use glam::{DVec3, Vec3};
use sinew_geometry::Transform;
use sinew_solver::Error;
use sinew_solver::ik::walk::{Biped, BipedParams, FootContact, WalkCycle, WalkParams};

/// One sampled frame: world positions of every joint plus each foot's heel, and the
/// walk's report.
struct Sample {
    time: f64,
    joints: Vec<DVec3>,
    heel: [DVec3; 2],
    local: Vec<Transform>,
    frame: sinew_solver::ik::walk::WalkFrame,
}

fn run(params: WalkParams, cycles: usize, per_cycle: usize) -> (WalkCycle, Vec<Sample>) {
    let biped = Biped::new(BipedParams::default()).unwrap();
    let mut walk = WalkCycle::new(biped.clone(), params).unwrap();
    let skeleton = &biped.skeleton;
    let mut local = vec![Transform::IDENTITY; skeleton.joint_count()];
    let mut world = vec![Transform::IDENTITY; skeleton.joint_count()];
    let dt = walk.period() / per_cycle as f64;
    let ankle_height = biped.params.ankle_height as f32;
    let samples = (0..cycles * per_cycle + 1)
        .map(|i| {
            let time = i as f64 * dt;
            let frame = walk.pose(time, &mut local).unwrap();
            skeleton
                .forward_kinematics_transforms(&local, &mut world)
                .unwrap();
            let heel = [0, 1].map(|leg| {
                let a = world[biped.legs[leg].ankle];
                (a.translation + a.rotation * Vec3::new(0.0, -ankle_height, 0.0)).as_dvec3()
            });
            Sample {
                time,
                joints: world.iter().map(|w| w.translation.as_dvec3()).collect(),
                heel,
                local: local.clone(),
                frame,
            }
        })
        .collect();
    (walk, samples)
}

/// Footprint of `leg` in stride `k` from the parameters and the fitted footprint phase
/// `c`: the flat ankle position under the hip at phase `c`, `z = (k + offset + c) L`,
/// beside the hip, at ankle height.
fn footprint(params: &WalkParams, biped: &BipedParams, c: f64, leg: usize, k: f64) -> DVec3 {
    let offset = if leg == 0 { 0.0 } else { 0.5 };
    let x = if leg == 0 { 0.5 } else { -0.5 } * biped.hip_width;
    DVec3::new(
        x,
        biped.ankle_height,
        (k + offset + c) * params.stride_length,
    )
}

fn check_planted(params: WalkParams) {
    let bp = BipedParams::default();
    let (walk, samples) = run(params, 3, 480);
    let legs = walk.biped().legs;
    let c = walk.footprint_phase();
    assert!(
        (0.0..=params.stance_fraction).contains(&c),
        "footprint phase {c}"
    );
    let mut seen = [0usize; 3];
    for s in &samples {
        for (leg, joints) in legs.iter().enumerate() {
            let foot = s.frame.feet[leg];
            let stride = (s.time / walk.period() - if leg == 0 { 0.0 } else { 0.5 }).floor();
            let print = footprint(&params, &bp, c, leg, stride);
            let heel_print = print - DVec3::Y * bp.ankle_height;
            let toe_print = heel_print + DVec3::Z * bp.foot_length;
            let ankle = s.joints[joints.ankle];
            let toe = s.joints[joints.toe];
            let heel = s.heel[leg];
            // f32 forward kinematics at a few metres from the origin.
            let tol = 1e-5;
            match foot.contact {
                FootContact::Heel => {
                    assert!(
                        (heel - heel_print).length() < tol,
                        "t {}: heel slid",
                        s.time
                    );
                    seen[0] += 1;
                }
                FootContact::Flat => {
                    assert!((ankle - print).length() < tol, "t {}: ankle slid", s.time);
                    assert!((heel - heel_print).length() < tol);
                    assert!((toe - toe_print).length() < tol, "t {}: toe slid", s.time);
                    seen[1] += 1;
                }
                FootContact::Toe => {
                    assert!((toe - toe_print).length() < tol, "t {}: toe slid", s.time);
                    seen[2] += 1;
                }
                FootContact::Swing => {}
            }
            if foot.contact != FootContact::Swing {
                assert!(
                    foot.status.is_converged() && foot.status.residual() <= 1e-6,
                    "t {}: stance IK {:?}",
                    s.time,
                    foot.status
                );
            }
            // Nothing goes through the floor.
            assert!(
                heel.y > -tol && toe.y > -tol,
                "t {}, leg {leg}, {:?} at phase {}: heel {} toe {} below the ground",
                s.time,
                foot.contact,
                foot.phase,
                heel.y,
                toe.y
            );
        }
    }
    assert!(seen.iter().all(|&n| n > 0), "contact phases seen: {seen:?}");
}

#[test]
fn stance_feet_stay_planted_on_heel_sole_and_toe() {
    check_planted(WalkParams::default());
    for params in [
        WalkParams {
            stride_length: 1.0,
            cadence: 90.0,
            foot_lift: 0.06,
            ..WalkParams::default()
        },
        WalkParams {
            stride_length: 1.5,
            cadence: 125.0,
            foot_lift: 0.0,
            stance_fraction: 0.62,
            ..WalkParams::default()
        },
    ] {
        check_planted(params);
    }
}

#[test]
fn swing_clears_the_ground_and_the_ik_converges_throughout() {
    let params = WalkParams::default();
    let bp = BipedParams::default();
    let (walk, samples) = run(params, 2, 480);
    let legs = walk.biped().legs;
    let mut peak = [0.0f64; 2];
    for s in &samples {
        for leg in 0..2 {
            let foot = s.frame.feet[leg];
            assert!(
                foot.status.is_converged(),
                "t {}: {:?}",
                s.time,
                foot.status
            );
            if foot.contact != FootContact::Swing {
                continue;
            }
            let u = (foot.phase - params.stance_fraction) / (1.0 - params.stance_fraction);
            let ankle = s.joints[legs[leg].ankle];
            peak[leg] = peak[leg].max(ankle.y - bp.ankle_height);
            if (0.1..=0.9).contains(&u) {
                let lowest = s.heel[leg].y.min(s.joints[legs[leg].toe].y);
                assert!(lowest > 0.0, "t {}: swing foot touches the ground", s.time);
            }
        }
    }
    println!("peak ankle clearance in swing: {peak:?} m");
    for p in peak {
        assert!(p >= params.foot_lift, "clearance {p} below foot_lift");
    }
    // foot_lift adds exactly its value to the ankle at mid-swing (u = 1/2, where the
    // sin^2 window is 1), through IK and the skeleton's forward kinematics.
    let higher = WalkParams {
        foot_lift: params.foot_lift + 0.05,
        ..params
    };
    let biped = Biped::new(bp).unwrap();
    let mut a = WalkCycle::new(biped.clone(), params).unwrap();
    let mut b = WalkCycle::new(biped.clone(), higher).unwrap();
    assert_eq!((a.base_lift(), b.base_lift()), (0.0, 0.0));
    let mid_swing = (params.stance_fraction + 0.5 * (1.0 - params.stance_fraction)) * a.period();
    let ankle_y = |walk: &mut WalkCycle| {
        let mut local = vec![Transform::IDENTITY; biped.skeleton.joint_count()];
        let mut world = local.clone();
        walk.pose(mid_swing, &mut local).unwrap();
        biped
            .skeleton
            .forward_kinematics_transforms(&local, &mut world)
            .unwrap();
        world[biped.legs[0].ankle].translation.y as f64
    };
    let rise = ankle_y(&mut b) - ankle_y(&mut a);
    assert!((rise - 0.05).abs() < 1e-5, "mid-swing rise {rise}");
}

#[test]
fn pelvis_moves_at_stride_over_period_and_bobs_by_the_parameter() {
    let params = WalkParams::default();
    let (walk, samples) = run(params, 2, 480);
    assert!((walk.period() - 120.0 / params.cadence).abs() < 1e-15);
    assert!((walk.speed() - params.stride_length / walk.period()).abs() < 1e-15);
    let pelvis = walk.biped().pelvis;
    let (lo, hi) = walk.pelvis_range();
    assert!((hi - lo - params.pelvis_bob).abs() < 1e-12);
    let (mut min, mut max) = (f64::MAX, f64::MIN);
    for s in &samples {
        let p = s.joints[pelvis];
        assert!((p.z - walk.speed() * s.time).abs() < 1e-5);
        min = min.min(p.y);
        max = max.max(p.y);
    }
    assert!(
        (max - min - params.pelvis_bob).abs() < 1e-5,
        "bob {}",
        max - min
    );
}

#[test]
fn gait_is_periodic_and_left_right_symmetric() {
    let per_cycle = 240;
    let (walk, samples) = run(WalkParams::default(), 2, per_cycle);
    let legs = walk.biped().legs;
    let stride = walk.params().stride_length;
    // Unit quaternions equal up to sign, to f32 precision.
    let close = |a: glam::Quat, b: glam::Quat| {
        let b = if a.dot(b) < 0.0 { -b } else { b };
        (a - b).length() < 1e-5
    };
    for i in 0..per_cycle {
        let (a, b) = (&samples[i], &samples[i + per_cycle]);
        for j in 0..a.joints.len() {
            assert!((b.joints[j] - a.joints[j] - DVec3::Z * stride).length() < 1e-5);
            assert!(close(a.local[j].rotation, b.local[j].rotation), "joint {j}");
        }
        // The right leg half a cycle later does what the left leg does now.
        let c = &samples[i + per_cycle / 2];
        for (l, r) in [
            (legs[0].hip, legs[1].hip),
            (legs[0].knee, legs[1].knee),
            (legs[0].ankle, legs[1].ankle),
        ] {
            assert!(close(a.local[l].rotation, c.local[r].rotation), "frame {i}");
        }
    }
}

/// Largest second difference `|p(t + dt) - 2 p(t) + p(t - dt)| / dt^2` over every joint
/// of two cycles, with its joint and time.
fn largest_acceleration(per_cycle: usize) -> (f64, usize, f64) {
    let (walk, samples) = run(WalkParams::default(), 2, per_cycle);
    let dt = walk.period() / per_cycle as f64;
    let mut worst = (0.0, 0, 0.0);
    for w in samples.windows(3) {
        for j in 0..w[0].joints.len() {
            let a = (w[2].joints[j] - 2.0 * w[1].joints[j] + w[0].joints[j]).length() / (dt * dt);
            if a > worst.0 {
                worst = (a, j, w[1].time);
            }
        }
    }
    worst
}

#[test]
fn motion_is_smooth_and_knees_bend_forward() {
    // Second differences estimate accelerations. Where the motion is C1 they converge as
    // the step halves; a velocity jump of size dv shows as dv / dt (doubling when dt
    // halves) and a position jump as dx / dt^2 (quadrupling), at heel strike, toe-off, a
    // stride boundary or anywhere else.
    let coarse = largest_acceleration(480);
    let fine = largest_acceleration(960);
    println!(
        "largest joint acceleration: {coarse:?} at dt = T/480, {fine:?} at T/960 (m/s^2, joint, time)"
    );
    assert!(
        fine.0 < 1.3 * coarse.0,
        "accelerations grow as the step shrinks: {coarse:?} -> {fine:?}"
    );
    let (walk, samples) = run(WalkParams::default(), 2, 480);
    let legs = walk.biped().legs;
    for s in &samples {
        for leg in legs {
            let (hip, knee, ankle) = (s.joints[leg.hip], s.joints[leg.knee], s.joints[leg.ankle]);
            let d = (ankle - hip).normalize();
            let m = knee - hip - (knee - hip).dot(d) * d;
            assert!(m.z >= -1e-6, "t {}: knee bends backwards", s.time);
            assert!(
                m.x.abs() < 1e-5,
                "t {}: knee leaves the sagittal plane",
                s.time
            );
        }
    }
}

#[test]
fn bad_walk_parameters_give_typed_errors() {
    let biped = Biped::new(BipedParams::default()).unwrap();
    let bad = [
        (
            "stride_length",
            WalkParams {
                stride_length: 0.0,
                ..WalkParams::default()
            },
        ),
        (
            "stride_length",
            WalkParams {
                stride_length: 4.0,
                ..WalkParams::default()
            },
        ),
        (
            "cadence",
            WalkParams {
                cadence: -1.0,
                ..WalkParams::default()
            },
        ),
        (
            "foot_lift",
            WalkParams {
                foot_lift: f64::NAN,
                ..WalkParams::default()
            },
        ),
        (
            "pelvis_bob",
            WalkParams {
                pelvis_bob: -0.1,
                ..WalkParams::default()
            },
        ),
        (
            "stance_fraction",
            WalkParams {
                stance_fraction: 0.45,
                ..WalkParams::default()
            },
        ),
    ];
    for (name, params) in bad {
        match WalkCycle::new(biped.clone(), params) {
            Err(Error::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{name}: expected an error, got {:?}", other.map(|_| ())),
        }
    }
    assert!(matches!(
        Biped::new(BipedParams {
            thigh: -0.4,
            ..BipedParams::default()
        }),
        Err(Error::InvalidParameter { name: "thigh", .. })
    ));
    let mut walk = WalkCycle::new(biped.clone(), WalkParams::default()).unwrap();
    let mut local = vec![Transform::IDENTITY; biped.skeleton.joint_count()];
    assert!(matches!(
        walk.pose(f64::NAN, &mut local),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        walk.pose(0.0, &mut local[1..]),
        Err(Error::DimensionMismatch { .. })
    ));
}

#[test]
fn walk_frames_do_not_allocate() {
    let biped = Biped::new(BipedParams::default()).unwrap();
    let mut walk = WalkCycle::new(biped.clone(), WalkParams::default()).unwrap();
    let mut local = vec![Transform::IDENTITY; biped.skeleton.joint_count()];
    let count = allocations_during(|| {
        for i in 0..200 {
            walk.pose(i as f64 / 60.0, &mut local).unwrap();
        }
    });
    assert_eq!(count, 0, "200 walk frames allocated {count} times");
}
