//! Retargeting identities on the CMU clip 01_01: onto itself, onto renamed copies, and
//! onto a copy 1.7 times larger, with its legs and arms at other rest angles and Z up.

use glam::{Mat4, Quat, Vec3};
use sinew_geometry::io::bvh::{self, Bvh, BvhReadOptions};
use sinew_geometry::{Skeleton, Transform};
use sinew_solver::Error;
use sinew_solver::motion::{Axis, JointMap, NamingScheme, RetargetOptions, Retargeter};
use sinew_testsupport::testdata;

fn clip() -> Option<Bvh> {
    let path = testdata::file("assets/bvh/01_01.bvh")?;
    Some(bvh::read(&path, &BvhReadOptions::default()).unwrap())
}

/// World joint positions of every `step`-th frame of the source, and of the target posed
/// by the retargeter.
fn positions(
    motion: &Bvh,
    retargeter: &mut Retargeter,
    step: usize,
) -> Vec<(Vec<Vec3>, Vec<Vec3>)> {
    let source = retargeter.source().clone();
    let target = retargeter.target().clone();
    let mut local = source.rest_local().to_vec();
    let mut target_local = target.rest_local().to_vec();
    let mut world = vec![Mat4::IDENTITY; source.joint_count()];
    let mut target_world = vec![Mat4::IDENTITY; target.joint_count()];
    let mut out = Vec::new();
    for f in (0..motion.frame_count()).step_by(step) {
        motion.local_pose(f, &mut local).unwrap();
        retargeter.retarget_pose(&local, &mut target_local).unwrap();
        source.forward_kinematics(&local, &mut world).unwrap();
        target
            .forward_kinematics(&target_local, &mut target_world)
            .unwrap();
        out.push((
            Skeleton::positions(&world).collect(),
            Skeleton::positions(&target_world).collect(),
        ));
    }
    out
}

/// The rest height of a skeleton: the extent of its rest joints along `up`.
fn height(skeleton: &Skeleton, up: Vec3) -> f32 {
    let heights: Vec<f32> = Skeleton::positions(&skeleton.rest_world())
        .map(|p| p.dot(up))
        .collect();
    heights.iter().fold(f32::MIN, |a, &b| a.max(b))
        - heights.iter().fold(f32::MAX, |a, &b| a.min(b))
}

fn renamed(skeleton: &Skeleton, rename: impl Fn(usize, &str) -> String) -> Skeleton {
    Skeleton::new(
        skeleton
            .names()
            .iter()
            .enumerate()
            .map(|(j, n)| rename(j, n))
            .collect(),
        skeleton.parents().to_vec(),
        skeleton.rest_local().to_vec(),
    )
    .unwrap()
}

#[test]
fn a_clip_onto_its_own_skeleton_and_renamed_copies_is_unchanged() {
    let Some(motion) = clip() else {
        return;
    };
    let source = motion.skeleton().unwrap();
    let scale = height(&source, Vec3::Y);
    let prefixed = renamed(&source, |_, n| format!("mixamorig:{n}"));
    let scrambled = renamed(&source, |j, _| format!("bone{}", 1000 - j));
    let map = JointMap {
        pairs: source
            .names()
            .iter()
            .zip(scrambled.names())
            .map(|(s, t)| (s.clone(), t.clone()))
            .collect(),
    };
    for (what, target, options) in [
        ("itself", source.clone(), RetargetOptions::default()),
        ("a mixamorig: copy", prefixed, RetargetOptions::default()),
        (
            "a renamed copy with a map",
            scrambled,
            RetargetOptions {
                map: Some(map.clone()),
                ..Default::default()
            },
        ),
    ] {
        let mut retargeter = Retargeter::new(&source, &target, &options).unwrap();
        let report = retargeter.report().clone();
        assert!(report.unmapped_target.is_empty(), "{what}: {report:?}");
        assert_eq!(report.leg_ratio, 1.0, "{what}");
        let mut worst = 0.0f32;
        for (s, t) in positions(&motion, &mut retargeter, 7) {
            for (a, b) in s.iter().zip(&t) {
                worst = worst.max(a.distance(*b));
            }
        }
        eprintln!("01_01 onto {what}: worst joint distance {worst:.2e} (height {scale:.2})");
        assert!(worst <= 1e-6 * scale, "{what}: {worst}");
    }
}

#[test]
fn a_larger_z_up_copy_with_other_rest_angles_moves_the_same_way_scaled_and_turned() {
    let Some(motion) = clip() else {
        return;
    };
    let source = motion.skeleton().unwrap();
    let find = |name: &str| source.find(name).unwrap();
    let world = source.rest_world();
    let at = |name: &str| world[find(name)].w_axis.truncate();
    // The target: 1.7 times larger, Y up turned to Z up (the smallest rotation taking +Y
    // to +Z, as the retargeter carries frames), and at other rest angles: the arms 40
    // degrees lower (an A-pose against the source's T-pose) and the legs spread. Each
    // limb turns about an axis normal to its bones, so the rest directions differ by
    // exactly that rotation.
    let factor = 1.7;
    let turn = Quat::from_rotation_arc(Vec3::Y, Vec3::Z);
    let leg_axis =
        |up: &str, knee: &str, toe: &str| (at(knee) - at(up)).cross(at(toe) - at(knee)).normalize();
    let rest_changes = [
        ("LeftArm", Quat::from_rotation_z(-40f32.to_radians())),
        ("RightArm", Quat::from_rotation_z(40f32.to_radians())),
        (
            "LeftUpLeg",
            Quat::from_axis_angle(leg_axis("LeftLeg", "LeftFoot", "LeftToeBase"), 0.3),
        ),
        (
            "RightUpLeg",
            Quat::from_axis_angle(leg_axis("RightLeg", "RightFoot", "RightToeBase"), -0.2),
        ),
    ];
    let mut rest: Vec<Transform> = source
        .rest_local()
        .iter()
        .map(|t| Transform {
            translation: factor * t.translation,
            ..*t
        })
        .collect();
    let hips = find("Hips");
    rest[hips].rotation = turn * rest[hips].rotation;
    rest[hips].translation = turn * rest[hips].translation;
    for (name, q) in rest_changes {
        let j = find(name);
        rest[j].rotation = q * rest[j].rotation;
    }
    let target = Skeleton::new(source.names().to_vec(), source.parents().to_vec(), rest).unwrap();
    let options = RetargetOptions {
        source_up: Some(Axis::Y),
        target_up: Some(Axis::Z),
        ..Default::default()
    };
    let mut retargeter = Retargeter::new(&source, &target, &options).unwrap();
    let report = retargeter.report().clone();
    assert!((report.leg_ratio - factor).abs() < 1e-5, "{report:?}");
    assert_eq!(report.schemes.0, Some(NamingScheme::Cmu));
    let scale = factor * height(&source, Vec3::Y);
    let frames = positions(&motion, &mut retargeter, 5);
    let (s0, t0) = (&frames[0].0, &frames[0].1);
    let (mut worst_body, mut worst_root) = (0.0f32, 0.0f32);
    for (s, t) in &frames {
        for j in 0..s.len() {
            let expected = factor * (turn * (s[j] - s[hips]));
            worst_body = worst_body.max((t[j] - t[hips]).distance(expected));
        }
        let expected = factor * (turn * (s[hips] - s0[hips]));
        worst_root = worst_root.max((t[hips] - t0[hips]).distance(expected));
    }
    eprintln!(
        "01_01 onto the 1.7x Z-up copy at other rest angles: worst joint {worst_body:.2e}, \
         worst root path {worst_root:.2e} (height {scale:.2})"
    );
    assert!(worst_body <= 1e-6 * scale, "{worst_body}");
    assert!(worst_root <= 1e-6 * scale, "{worst_root}");
}

#[test]
fn the_up_axis_is_detected_from_the_hips_towards_the_head() {
    let Some(motion) = clip() else {
        return;
    };
    let source = motion.skeleton().unwrap();
    assert_eq!(sinew_solver::motion::detect_up(&source), Some(Axis::Y));
    let mut rest = source.rest_local().to_vec();
    let hips = source.find("Hips").unwrap();
    rest[hips].rotation = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2) * rest[hips].rotation;
    let turned = Skeleton::new(source.names().to_vec(), source.parents().to_vec(), rest).unwrap();
    assert_eq!(sinew_solver::motion::detect_up(&turned), Some(Axis::NegZ));
}

#[test]
fn bad_maps_and_unrelated_skeletons_are_errors_naming_the_problem() {
    let Some(motion) = clip() else {
        return;
    };
    let source = motion.skeleton().unwrap();
    let map = JointMap::from_json(r#"{"Hips": "Pelvis", "Nose": "Hips"}"#).unwrap();
    let options = RetargetOptions {
        map: Some(map),
        ..Default::default()
    };
    match Retargeter::new(&source, &source, &options) {
        Err(Error::UnknownJoint { side, name }) => {
            assert_eq!((side, name.as_str()), ("target", "Pelvis"));
        }
        other => panic!("expected an unknown joint, got {other:?}"),
    }
    let unrelated = renamed(&source, |j, _| format!("j{j}"));
    let options = RetargetOptions {
        source_up: Some(Axis::Y),
        target_up: Some(Axis::Y),
        ..Default::default()
    };
    let error = Retargeter::new(&source, &unrelated, &options).unwrap_err();
    assert!(matches!(error, Error::NoMappedJoints { .. }), "{error}");
    assert!(error.to_string().contains("joint map"), "{error}");
    for bad in ["[1, 2]", r#"{"Hips": 3}"#, "{"] {
        assert!(JointMap::from_json(bad).is_err(), "{bad}");
    }
}

#[test]
fn the_cmu_clip_drives_cesium_man_limb_for_limb() {
    let (Some(motion), Some(path)) = (clip(), testdata::file("assets/gltf/CesiumMan.glb")) else {
        return;
    };
    let scene = sinew_geometry::io::gltf_skin::read(&path).unwrap();
    let target = scene.animation.nodes().clone();
    // The figure faces where its toes point; with +Y up its left is up x forward.
    let rest = target.rest_world();
    let at = |name: &str| rest[target.find(name).unwrap()].w_axis.truncate();
    let forward = at("node_6") - at("node_5");
    let left = Vec3::Y.cross(forward).normalize();
    assert!(
        (at("node_9") - at("node_5")).dot(left) > 0.1,
        "left foot node_9, right node_5"
    );
    assert!(
        (at("node_18") - at("node_15")).dot(left) > 0.5,
        "left hand node_18, right node_15"
    );
    let source = motion.skeleton().unwrap();
    let options = RetargetOptions {
        source_up: Some(Axis::Y),
        target_up: Some(Axis::Y),
        ..Default::default()
    };
    let mut retargeter = Retargeter::new(&source, &target, &options).unwrap();
    let report = retargeter.report().clone();
    assert_eq!(
        report.schemes,
        (
            Some(NamingScheme::Cmu),
            Some(NamingScheme::GltfSampleFigure)
        )
    );
    assert_eq!(report.pairs.len(), 19, "{report:?}");
    eprintln!(
        "01_01 onto CesiumMan: leg lengths {:?}, ratio {:.4}",
        report.leg_lengths, report.leg_ratio
    );
    // Each limb points the way the source's does (limb root to end: the bones match
    // one by one, only the lengths along a limb differ), and the hips and shoulders face
    // the same way (left joint minus right joint).
    let segments = [
        (("LeftArm", "LeftHand"), ("node_16", "node_18")),
        (("RightArm", "RightHand"), ("node_13", "node_15")),
        (("LeftUpLeg", "LeftFoot"), ("node_7", "node_9")),
        (("RightUpLeg", "RightFoot"), ("node_3", "node_5")),
        (("RightUpLeg", "LeftUpLeg"), ("node_3", "node_7")),
        (("RightArm", "LeftArm"), ("node_13", "node_16")),
    ];
    let mut worst = 0.0f32;
    for (s, t) in positions(&motion, &mut retargeter, 10) {
        for ((sa, sb), (ta, tb)) in segments {
            let vs = s[source.find(sb).unwrap()] - s[source.find(sa).unwrap()];
            let vt = t[target.find(tb).unwrap()] - t[target.find(ta).unwrap()];
            let cos = vs.normalize().dot(vt.normalize()).clamp(-1.0, 1.0);
            worst = worst.max(cos.acos().to_degrees());
        }
    }
    eprintln!("01_01 onto CesiumMan: worst limb direction difference {worst:.1} degrees");
    assert!(worst < 15.0, "{worst}");
}

/// 01_01 retargeted onto the glTF figure at `path` (+Y up): the source and target
/// skeletons and the target's local poses, one per frame.
fn onto_figure(motion: &Bvh, path: &std::path::Path) -> (Skeleton, Skeleton, Vec<Vec<Transform>>) {
    let scene = sinew_geometry::io::gltf_skin::read(path).unwrap();
    let target = scene.animation.nodes().clone();
    let source = motion.skeleton().unwrap();
    let options = RetargetOptions {
        target_up: Some(Axis::Y),
        ..Default::default()
    };
    let mut retargeter = Retargeter::new(&source, &target, &options).unwrap();
    let frames = retargeter
        .retarget_frames(motion.frame_count(), |k, local| {
            motion.local_pose(k, local).map_err(Into::into)
        })
        .unwrap();
    (source, target, frames)
}

/// 01_01 onto CesiumMan and onto RiggedFigure with the feet locked during the contacts
/// detected in the source: the planted feet stop sliding (at most 0.5 mm a frame) and the
/// knees keep pointing forward.
#[test]
fn locked_feet_stay_planted_on_the_sample_figures() {
    for file in ["CesiumMan.glb", "RiggedFigure.glb"] {
        locked_feet_stay_planted(file);
    }
}

fn locked_feet_stay_planted(file: &str) {
    use sinew_solver::motion::{ContactOptions, Leg, leg_contacts, lock_feet};
    let (Some(motion), Some(path)) = (clip(), testdata::file(&format!("assets/gltf/{file}")))
    else {
        return;
    };
    let (source, target, mut frames) = onto_figure(&motion, &path);
    let n = motion.frame_count();
    let dt = motion.frame_time() as f32;
    // Contacts from the source's ankles.
    let contact_options = ContactOptions::default();
    let contacts = leg_contacts(
        &source,
        &Leg::both(&source).unwrap(),
        n,
        dt,
        Vec3::Y,
        &contact_options,
        |k, local| motion.local_pose(k, local).map_err(Into::into),
    )
    .unwrap();
    let target_legs = Leg::both(&target).unwrap();
    let locks = lock_feet(
        &target,
        &target_legs,
        &contacts,
        &mut frames,
        &contact_options,
    )
    .unwrap();
    for (side, lock) in ["left", "right"].iter().zip(&locks) {
        eprintln!(
            "01_01 onto {file}, {side} foot: {} contact frames; sliding mean {:.3} mm, worst {:.3} mm a frame without the lock, mean {:.4} mm, worst {:.4} mm with it; {} frames out of reach",
            lock.contact_frames,
            1e3 * lock.before.mean,
            1e3 * lock.before.worst,
            1e3 * lock.after.mean,
            1e3 * lock.after.worst,
            lock.unreachable
        );
        assert!(lock.contact_frames > 100, "{side}: the walk has steps");
        assert!(lock.before.worst > 1e-3, "{side}: unlocked, the feet slide");
        assert!(lock.after.worst <= 5e-4, "{side}: {:?}", lock.after);
    }
    // The knees keep pointing the way the body faces: the knee's offset from the
    // hip-ankle line has a positive component along the hips' forward direction.
    let mut world = vec![Transform::IDENTITY; target.joint_count()];
    let rest = target.rest_world();
    let rest_forward = {
        let at = |name: &str| rest[target.find(name).unwrap()].w_axis.truncate();
        (at("node_6") - at("node_5"))
            .reject_from(Vec3::Y)
            .normalize()
    };
    let hips = target.find("node_2").unwrap();
    let hips_rest = Quat::from_mat4(&rest[hips]).normalize();
    let mut flips = 0;
    for pose in &frames {
        target
            .forward_kinematics_transforms(pose, &mut world)
            .unwrap();
        let forward = world[hips].rotation * hips_rest.inverse() * rest_forward;
        for leg in &target_legs {
            let (h, k, a) = (
                world[leg.hip].translation,
                world[leg.knee].translation,
                world[leg.ankle].translation,
            );
            let line = (a - h).normalize();
            let out = (k - h).reject_from_normalized(line);
            if out.length() > 1e-3 && out.dot(forward) < 0.0 {
                flips += 1;
            }
        }
    }
    eprintln!("01_01 onto {file}, locked: {flips} leg frames with the knee behind");
    assert_eq!(flips, 0);
}

/// With a knee limit set, the lock keeps every held leg's bend inside it, checked on
/// every contact frame of 01_01 onto CesiumMan; the limit is the middle half of the
/// bends the unlocked clip has during the contacts, so it bites at both ends.
#[test]
fn the_foot_lock_keeps_the_knee_limit() {
    use sinew_solver::ik::Limit;
    use sinew_solver::motion::{ContactOptions, Leg, leg_contacts, lock_feet};
    let (Some(motion), Some(path)) = (clip(), testdata::file("assets/gltf/CesiumMan.glb")) else {
        return;
    };
    let (source, target, mut frames) = onto_figure(&motion, &path);
    let n = motion.frame_count();
    let dt = motion.frame_time() as f32;
    let mut contact_options = ContactOptions::default();
    let contacts = leg_contacts(
        &source,
        &Leg::both(&source).unwrap(),
        n,
        dt,
        Vec3::Y,
        &contact_options,
        |k, local| motion.local_pose(k, local).map_err(Into::into),
    )
    .unwrap();
    let legs = Leg::both(&target).unwrap();
    let bend = |frames: &[Vec<Transform>], leg: &Leg, k: usize| {
        let mut world = vec![Transform::IDENTITY; target.joint_count()];
        target
            .forward_kinematics_transforms(&frames[k], &mut world)
            .unwrap();
        let (h, kn, a) = (
            world[leg.hip].translation,
            world[leg.knee].translation,
            world[leg.ankle].translation,
        );
        f64::from((kn - h).angle_between(a - kn))
    };
    // The bends the unlocked clip has while the feet are down; the limit keeps the
    // middle half of that range, so it bites at both ends.
    let mut bends = Vec::new();
    for (l, leg) in legs.iter().enumerate() {
        for k in (0..n).filter(|&k| contacts[l][k]) {
            bends.push(bend(&frames, leg, k));
        }
    }
    bends.sort_by(f64::total_cmp);
    let (lo, hi) = (bends[0], bends[bends.len() - 1]);
    let limit = Limit::new(lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo)).unwrap();
    contact_options.knee_bend = limit;
    let outside_before = bends.iter().filter(|&&b| !limit.contains(b)).count();
    let locks = lock_feet(&target, &legs, &contacts, &mut frames, &contact_options).unwrap();
    let mut worst_outside: f64 = 0.0;
    for (l, leg) in legs.iter().enumerate() {
        for k in (0..n).filter(|&k| contacts[l][k]) {
            let theta = bend(&frames, leg, k);
            worst_outside = worst_outside.max(limit.min - theta).max(theta - limit.max);
        }
    }
    eprintln!(
        "stance knee bends {:.1}..{:.1} degrees; limit [{:.1}, {:.1}]: {outside_before} contact frames outside before the lock; frames held short: {} and {}; worst excess after {:.2e} rad",
        lo.to_degrees(),
        hi.to_degrees(),
        limit.min.to_degrees(),
        limit.max.to_degrees(),
        locks[0].limited,
        locks[1].limited,
        worst_outside
    );
    assert!(outside_before > 0, "the limit should bite on this clip");
    assert!(locks[0].limited > 0 && locks[1].limited > 0);
    // f32 joint transforms: the bend is recovered from world positions to about 1e-6 rad.
    assert!(worst_outside <= 1e-5, "{worst_outside}");
}

/// A user's hand target on 01_01 onto CesiumMan, solved by the IK module's Jacobian
/// solver on the chain from the spine to the right hand: the hand is on its target
/// (1 mm) through the held frames, the frames outside the hold and its blends are
/// untouched, and the legs (outside the chain) do not move at all.
#[test]
fn a_hand_target_is_reached_and_leaves_the_rest_alone() {
    use sinew_solver::ik::JointKind;
    use sinew_solver::motion::{ReachGoal, SourceFrames, reach, retarget_clip};
    let (Some(motion), Some(path)) = (clip(), testdata::file("assets/gltf/CesiumMan.glb")) else {
        return;
    };
    let scene = sinew_geometry::io::gltf_skin::read(&path).unwrap();
    let target = scene.animation.nodes().clone();
    let source = motion.skeleton().unwrap();
    let source_frames = motion.local_poses().unwrap();
    let options = RetargetOptions {
        target_up: Some(Axis::Y),
        ..Default::default()
    };
    let made = retarget_clip(
        SourceFrames {
            skeleton: &source,
            frames: &source_frames,
            dt: motion.frame_time(),
        },
        &target,
        &options,
        None,
        &[],
        "01_01",
    )
    .unwrap();
    let before = made.frames.clone();
    let mut frames = made.frames;
    let (hand, spine) = (
        target.find("node_15").unwrap(),
        target.find("node_11").unwrap(),
    );
    // A point in front of the chest at frame 300, within reach.
    let mut world = vec![Transform::IDENTITY; target.joint_count()];
    target
        .forward_kinematics_transforms(&frames[300], &mut world)
        .unwrap();
    let chest = world[target.find("node_12").unwrap()].translation;
    let goal_position = chest + Vec3::new(0.3, 0.05, 0.05);
    let goal = ReachGoal {
        effector: hand,
        root: spine,
        position: goal_position,
        frames: 300..400,
        blend_frames: 8,
    };
    let report = reach(&target, &mut frames, &goal, |j, _| {
        if j == hand {
            JointKind::Fixed
        } else {
            JointKind::ball()
        }
    })
    .unwrap();
    eprintln!(
        "reach: {} frames solved, worst distance {:.3e} m",
        report.frames, report.worst_distance
    );
    assert_eq!(report.frames, 100 + 2 * 8);
    assert!(report.worst_distance <= 1e-3, "{report:?}");
    let legs: Vec<usize> = ["node_3", "node_4", "node_5", "node_7", "node_8", "node_9"]
        .iter()
        .map(|n| target.find(n).unwrap())
        .collect();
    for (k, (a, b)) in before.iter().zip(&frames).enumerate() {
        if !(292..408).contains(&k) {
            assert_eq!(a, b, "frame {k} is outside the reach");
        }
        for &j in &legs {
            assert_eq!(a[j], b[j], "frame {k}: a leg joint moved");
        }
        if (300..400).contains(&k) {
            target.forward_kinematics_transforms(b, &mut world).unwrap();
            assert!(
                world[hand].translation.distance(goal_position) <= 1e-3,
                "frame {k}"
            );
        }
    }
}

/// A source that faces another way at rest, and has no arms: the walk cycle's biped
/// (facing +Z) onto CesiumMan (facing +X). The hips turn to face the biped's way, and
/// the spine, chest and the arms left at rest turn with them: CesiumMan's shoulder line
/// stays across the walking direction, as its hip line does.
#[test]
fn a_source_facing_another_way_turns_the_whole_body() {
    use sinew_solver::ik::walk::{Biped, BipedParams, WalkCycle, WalkParams};
    let Some(path) = testdata::file("assets/gltf/CesiumMan.glb") else {
        return;
    };
    let scene = sinew_geometry::io::gltf_skin::read(&path).unwrap();
    let target = scene.animation.nodes().clone();
    let biped = Biped::new(BipedParams::default()).unwrap();
    let source = biped.cmu_skeleton().unwrap();
    let mut walk = WalkCycle::new(biped, WalkParams::default()).unwrap();
    let options = RetargetOptions {
        source_up: Some(Axis::Y),
        target_up: Some(Axis::Y),
        ..Default::default()
    };
    let mut retargeter = Retargeter::new(&source, &target, &options).unwrap();
    let mut local = source.rest_local().to_vec();
    let mut target_local = target.rest_local().to_vec();
    let mut world = vec![Transform::IDENTITY; target.joint_count()];
    let at = |world: &[Transform], name: &str| world[target.find(name).unwrap()].translation;
    let mut worst: f32 = 0.0;
    for k in 0..30 {
        walk.pose(k as f64 / 30.0, &mut local).unwrap();
        retargeter.retarget_pose(&local, &mut target_local).unwrap();
        target
            .forward_kinematics_transforms(&target_local, &mut world)
            .unwrap();
        // Across the walk (+Z): the hip line and the shoulder line lie along X.
        for (a, b) in [("node_3", "node_7"), ("node_13", "node_16")] {
            let line = (at(&world, a) - at(&world, b))
                .reject_from(Vec3::Y)
                .normalize();
            worst = worst.max(line.dot(Vec3::Z).abs().asin().to_degrees());
        }
    }
    eprintln!(
        "biped onto CesiumMan: hip and shoulder lines at most {worst:.1} degrees off across the walk"
    );
    assert!(worst < 15.0, "{worst}");
}
