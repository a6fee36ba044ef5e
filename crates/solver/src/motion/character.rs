//! A clip onto a character in one call: retargeting ([`super::retarget`]), then, when
//! asked, the feet held during the source's contacts ([`super::foot_lock`]), then the
//! clip the character plays ([`Retargeter::clip_from_frames`]). This is what
//! `sinew retarget` and the app's character lab run.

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
    pub dt: f32,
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
}

/// Retargets `source` onto `target` with `options`, holds the feet with `foot_lock`
/// (contacts detected on the source's ankles, along the source's up axis) when given,
/// and makes the clip `name`.
///
/// Errors: fewer than two frames, frames of another joint count than the source, a
/// non-positive `dt`; the errors of [`Retargeter::new`]; with the foot lock, a source or
/// target without two recognisable legs ([`Error::NoLegs`]).
pub fn retarget_clip(
    source: SourceFrames<'_>,
    target: &Skeleton,
    options: &RetargetOptions,
    foot_lock: Option<&ContactOptions>,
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
            source.dt,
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
    let times: Vec<f32> = (0..n).map(|k| k as f32 * source.dt).collect();
    let clip = retargeter.clip_from_frames(name, &times, &frames)?;
    Ok(RetargetedClip {
        clip,
        frames,
        report,
        locks,
    })
}
