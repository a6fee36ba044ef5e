//! A clip onto a character in one call: retargeting ([`super::retarget`]), then, when
//! asked, the feet held during the source's contacts ([`super::foot_lock`]) and the
//! user's hand or foot targets ([`reach`]), then the clip the character plays
//! ([`Retargeter::clip_from_frames`]). This is what `sinew retarget` and the app's
//! character lab run.

use glam::Vec3;
use sinew_geometry::clip::Clip;
use sinew_geometry::{Skeleton, Transform};

use super::foot_lock::{ContactOptions, Leg, LegLock, leg_contacts, lock_feet};
use super::retarget::{RetargetOptions, RetargetReport, Retargeter};
use crate::error::{Error, Result};

/// A source motion as local poses: `frames[k]` (one transform per joint of `skeleton`)
/// at time `k * dt`.
#[derive(Clone, Copy, Debug)]
pub struct SourceFrames<'a> {
    /// The source's joints.
    pub skeleton: &'a Skeleton,
    /// Its local poses, one per frame.
    pub frames: &'a [Vec<Transform>],
    /// Time between frames (s).
    pub dt: f64,
}

/// What [`retarget_clip`] made.
#[derive(Clone, Debug)]
pub struct RetargetedClip {
    /// The clip on the target's joints, LINEAR, one key per source frame.
    pub clip: Clip,
    /// The target's local poses, one per frame (feet locked when asked).
    pub frames: Vec<Vec<Transform>>,
    /// How the joints were paired, the up axes and the leg ratio.
    pub report: RetargetReport,
    /// What the foot lock did, per leg (left, right); empty without it.
    pub locks: Vec<LegLock>,
    /// What each reach goal did, in order.
    pub reaches: Vec<ReachReport>,
}

/// Retargets `source` onto `target` with `options`, holds the feet with `foot_lock`
/// (contacts detected on the source's ankles, along the source's up axis) when given,
/// then applies the `reaches` in order ([`reach`], every chain joint a free ball joint
/// but the effector), and makes the clip `name`.
///
/// Errors: fewer than two frames, frames of another joint count than the source, a
/// non-positive `dt`; the errors of [`Retargeter::new`]; with the foot lock, a source or
/// target without two recognisable legs ([`Error::NoLegs`]).
pub fn retarget_clip(
    source: SourceFrames<'_>,
    target: &Skeleton,
    options: &RetargetOptions,
    foot_lock: Option<&ContactOptions>,
    reaches: &[ReachGoal],
    name: &str,
) -> Result<RetargetedClip> {
    let n = source.frames.len();
    if n < 2 {
        return Err(Error::invalid_parameter(
            "frames",
            format!("a clip needs two frames or more, the motion has {n}"),
        ));
    }
    if !(source.dt.is_finite() && source.dt > 0.0) {
        return Err(Error::invalid_parameter(
            "dt",
            format!("the frame time must be positive, got {}", source.dt),
        ));
    }
    let joints = source.skeleton.joint_count();
    if let Some(k) = source.frames.iter().position(|f| f.len() != joints) {
        return Err(Error::DimensionMismatch {
            what: "source frame joints",
            expected: joints,
            got: source.frames[k].len(),
        });
    }
    let mut retargeter = Retargeter::new(source.skeleton, target, options)?;
    let report = retargeter.report().clone();
    let pose = |k: usize, local: &mut [Transform]| {
        local.copy_from_slice(&source.frames[k]);
        Ok(())
    };
    let mut frames = retargeter.retarget_frames(n, pose)?;
    let mut locks = Vec::new();
    if let Some(contact_options) = foot_lock {
        let source_legs = Leg::both(source.skeleton)?;
        let target_legs = Leg::both(target)?;
        let up: Vec3 = report.source_up.0.vector();
        let contacts = leg_contacts(
            source.skeleton,
            &source_legs,
            n,
            source.dt as f32,
            up,
            contact_options,
            pose,
        )?;
        locks = lock_feet(
            target,
            &target_legs,
            &contacts,
            &mut frames,
            contact_options,
        )?;
    }
    let mut reach_reports = Vec::with_capacity(reaches.len());
    for goal in reaches {
        let effector = goal.effector;
        reach_reports.push(reach(target, &mut frames, goal, |j, _| {
            if j == effector {
                crate::ik::JointKind::Fixed
            } else {
                crate::ik::JointKind::ball()
            }
        })?);
    }
    let times: Vec<f32> = (0..n).map(|k| (k as f64 * source.dt) as f32).collect();
    let clip = retargeter.clip_from_frames(name, &times, &frames)?;
    Ok(RetargetedClip {
        clip,
        frames,
        report,
        locks,
        reaches: reach_reports,
    })
}

/// A user's target for one joint of a retargeted clip: during `frames`, the joint
/// (a hand, a foot) is brought to `position` (world, the target's units) by the Jacobian
/// IK of the chain from `root` down to it ([`crate::ik::DlsSolver`]: damped least squares with
/// joint limits, Newton near the reach limit), blending in and out over `blend_frames`
/// frames as the foot lock does (`goal = lerp(clip, position, w)`, `w` a smoothstep).
#[derive(Clone, Debug, PartialEq)]
pub struct ReachGoal {
    /// The joint to move (an index into the skeleton).
    pub effector: usize,
    /// The first joint of the chain that moves (an ancestor of `effector`); joints above
    /// it keep the clip's rotations, so choose the spine for a hand and the thigh for a
    /// foot to leave the feet and the hips alone.
    pub root: usize,
    /// Where the effector goes.
    pub position: Vec3,
    /// The frames it is held there.
    pub frames: std::ops::Range<usize>,
    /// Frames of blending before and after.
    pub blend_frames: usize,
}

/// What [`reach`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReachReport {
    /// Frames the IK ran on (the held ones and the blends).
    pub frames: usize,
    /// The farthest the effector stayed from its goal over the held frames (0 when the
    /// target is reachable; the distance left when it is not).
    pub worst_distance: f32,
}

/// Brings `goal.effector` to `goal.position` in `frames` (local poses of `skeleton`)
/// as [`ReachGoal`] says; `kind(joint, name)` gives each chain joint's degrees of
/// freedom and limits (the effector's own rotation does not move it: give it
/// [`crate::ik::JointKind::Fixed`]). Frames outside the goal's frames and blends are left
/// as they were; so are the joints outside the chain.
///
/// Errors: `root` not an ancestor of `effector`, an empty or out-of-range frame range, a
/// non-finite position, and the IK's errors.
pub fn reach(
    skeleton: &Skeleton,
    frames: &mut [Vec<Transform>],
    goal: &ReachGoal,
    kind: impl FnMut(usize, &str) -> crate::ik::JointKind,
) -> Result<ReachReport> {
    use crate::ik::{Chain, DlsParams, DlsSolver, Target};
    if goal.frames.is_empty() || goal.frames.end > frames.len() {
        return Err(Error::invalid_parameter(
            "frames",
            format!(
                "the reach holds frames {:?}, the clip has {}",
                goal.frames,
                frames.len()
            ),
        ));
    }
    if !goal.position.is_finite() {
        return Err(Error::invalid_parameter("position", "is not finite"));
    }
    let mut chain = Chain::from_skeleton(skeleton, goal.root, goal.effector, kind)?;
    let mut solver = DlsSolver::new(&chain, DlsParams::default())?;
    let held: Vec<bool> = (0..frames.len())
        .map(|k| goal.frames.contains(&k))
        .collect();
    let weights = super::foot_lock::lock_weights(&held, goal.blend_frames);
    let target = goal.position.as_dvec3();
    let mut report = ReachReport::default();
    for (k, local) in frames.iter_mut().enumerate() {
        let w = f64::from(weights[k]);
        if w <= 0.0 {
            continue;
        }
        chain.read_skeleton_pose(skeleton, local)?;
        let now = chain.effector_position(0);
        solver.reset();
        solver.solve(&mut chain, &[Target::new(now.lerp(target, w))])?;
        chain.write_skeleton_pose(skeleton, local)?;
        report.frames += 1;
        if held[k] {
            let d = chain.effector_position(0).distance(target) as f32;
            report.worst_distance = report.worst_distance.max(d);
        }
    }
    Ok(report)
}
