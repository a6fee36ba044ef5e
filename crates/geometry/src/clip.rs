//! Animation clips, poses and blending.
//!
//! A [`Clip`] binds [`Track`]s to the joints of a skeleton (translation, rotation and
//! scale of each joint's local transform) and to morph-target weights. Sampling a clip at
//! time `t` ([`Clip::sample`]) writes the animated channels of a [`Pose`]; channels
//! without a track keep what the pose held (start from [`Pose::rest`]).
//!
//! # Blending
//!
//! With per-joint weights `w_i = w m_i` (`m_i` from a [`JointMask`], 1 without one):
//!
//! - crossfade ([`Pose::blend`]): `t = lerp(t_a, t_b, w_i)`, `r = slerp(r_a, r_b, w_i)`
//!   (short arc, Shoemake 1985), `s = lerp(s_a, s_b, w_i)`, morph weights
//!   `lerp(m_a, m_b, w)`; [`crossfade_weight`] gives an eased weight ramp over time.
//! - additive layers: a difference pose against a reference ([`Pose::difference`]):
//!   `dt = t - t_ref`, `dr = r_ref^-1 r`, `ds = s / s_ref`, applied to a base with
//!   [`Pose::add_layer`]: `t += w_i dt`, `r = r slerp(1, dr, w_i)`,
//!   `s *= lerp(1, ds, w_i)`, morph weights `+= w dm`. Adding the full difference
//!   (`w = 1`) to the reference gives the original pose back.
//!
//! # Root motion
//!
//! [`Clip::extract_root_motion`] splits the ground-plane (XZ, Y up) travel and,
//! optionally, the heading (rotation about Y) off a root joint, so that the clip plays in
//! place and the travel can be applied to the character's placement. With the root's
//! translation `p(t) = (x, y, z)`, its first key `p_0`, the ground pivot
//! `g = (x_0, 0, z_0)`, the travel `d(t) = (x - x_0, 0, z - z_0)` and the heading change
//! `psi(t) = twist_Y(r(t)) twist_Y(r_0)^-1` (the swing-twist decomposition's twist about
//! Y, `twist_Y(q) = normalize(0, q_y, 0, q_w)`), the motion transform is
//!
//! ```text
//! M(t) = T(g + d(t)) R(psi(t)) T(-g)
//! ```
//!
//! and the in-place root keeps `T(x_0, y, z_0) R(psi^-1 r)`, so that
//! `M(t) * in_place(t)` is the original root transform at every key (between keys too
//! for the translation; the heading-free rotation keys of a cubic rotation track get
//! Catmull-Rom tangents). The travel is in the joint's parent space: the world when the
//! joint is a root.

use glam::{Quat, Vec3};

use crate::curve::{Animatable, Easing, Interpolation, Track, slerp};
use crate::error::{Error, Result};
use crate::skeleton::Skeleton;
use crate::transform::Transform;

/// Local transforms of every joint and the morph-target weights: what a clip samples
/// into and what forward kinematics takes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Pose {
    /// One local transform per joint.
    pub local: Vec<Transform>,
    /// Morph-target weights.
    pub weights: Vec<f32>,
}

impl Pose {
    /// The skeleton's rest pose with `weight_count` zero morph weights.
    pub fn rest(skeleton: &Skeleton, weight_count: usize) -> Pose {
        Pose {
            local: skeleton.rest_local().to_vec(),
            weights: vec![0.0; weight_count],
        }
    }

    /// Number of joints.
    pub fn joint_count(&self) -> usize {
        self.local.len()
    }

    fn check_like(&self, other: &Pose, what: &'static str) -> Result<()> {
        if self.local.len() != other.local.len() || self.weights.len() != other.weights.len() {
            return Err(Error::invalid_parameter(
                what,
                format!(
                    "poses differ in size: {} joints and {} weights against {} joints and {} weights",
                    self.local.len(),
                    self.weights.len(),
                    other.local.len(),
                    other.weights.len()
                ),
            ));
        }
        Ok(())
    }

    /// `out = blend(a, b, weight)` (see the module documentation); `mask` scales the
    /// weight per joint. All poses must have the same size. Allocation-free.
    pub fn blend(
        a: &Pose,
        b: &Pose,
        weight: f32,
        mask: Option<&JointMask>,
        out: &mut Pose,
    ) -> Result<()> {
        a.check_like(b, "b")?;
        a.check_like(out, "out")?;
        check_mask(mask, a.local.len())?;
        for i in 0..a.local.len() {
            let w = weight * mask.map_or(1.0, |m| m.weights[i]);
            let (x, y) = (&a.local[i], &b.local[i]);
            out.local[i] = Transform {
                translation: x.translation.lerp(y.translation, w),
                rotation: slerp(x.rotation, y.rotation, w),
                scale: x.scale.lerp(y.scale, w),
            };
        }
        for k in 0..a.weights.len() {
            out.weights[k] = a.weights[k] + (b.weights[k] - a.weights[k]) * weight;
        }
        Ok(())
    }

    /// The additive difference `out = pose - reference` (see the module documentation).
    /// Rotation differences are put on the `w >= 0` hemisphere. Allocation-free.
    pub fn difference(pose: &Pose, reference: &Pose, out: &mut Pose) -> Result<()> {
        pose.check_like(reference, "reference")?;
        pose.check_like(out, "out")?;
        for i in 0..pose.local.len() {
            let (p, r) = (&pose.local[i], &reference.local[i]);
            let mut dr = r.rotation.conjugate() * p.rotation;
            if dr.w < 0.0 {
                dr = -dr;
            }
            out.local[i] = Transform {
                translation: p.translation - r.translation,
                rotation: dr.normalize(),
                scale: p.scale / r.scale,
            };
        }
        for k in 0..pose.weights.len() {
            out.weights[k] = pose.weights[k] - reference.weights[k];
        }
        Ok(())
    }

    /// Adds an additive layer `delta` (from [`Pose::difference`]) with `weight`, scaled
    /// per joint by `mask`. Allocation-free.
    pub fn add_layer(&mut self, delta: &Pose, weight: f32, mask: Option<&JointMask>) -> Result<()> {
        self.check_like(delta, "delta")?;
        check_mask(mask, self.local.len())?;
        for i in 0..self.local.len() {
            let w = weight * mask.map_or(1.0, |m| m.weights[i]);
            let d = &delta.local[i];
            let base = &mut self.local[i];
            base.translation += d.translation * w;
            base.rotation = (base.rotation * slerp(Quat::IDENTITY, d.rotation, w)).normalize();
            base.scale *= Vec3::ONE.lerp(d.scale, w);
        }
        for k in 0..self.weights.len() {
            self.weights[k] += delta.weights[k] * weight;
        }
        Ok(())
    }
}

/// Per-joint blend weights in `[0, 1]`, e.g. 1 on the upper body and 0 elsewhere.
#[derive(Clone, Debug, PartialEq)]
pub struct JointMask {
    weights: Vec<f32>,
}

fn check_mask(mask: Option<&JointMask>, joints: usize) -> Result<()> {
    match mask {
        Some(m) if m.weights.len() != joints => Err(Error::invalid_parameter(
            "mask",
            format!(
                "the mask has {} weights but the pose has {joints} joints",
                m.weights.len()
            ),
        )),
        _ => Ok(()),
    }
}

impl JointMask {
    /// A mask from one weight per joint, each in `[0, 1]`.
    pub fn new(weights: Vec<f32>) -> Result<Self> {
        if let Some(i) = weights.iter().position(|w| !(0.0..=1.0).contains(w)) {
            return Err(Error::invalid_parameter(
                "weights",
                format!("the weight of joint {i} is {}, outside [0, 1]", weights[i]),
            ));
        }
        Ok(JointMask { weights })
    }

    /// The same weight on every joint (clamped to `[0, 1]`).
    pub fn uniform(joint_count: usize, weight: f32) -> Self {
        JointMask {
            weights: vec![weight.clamp(0.0, 1.0); joint_count],
        }
    }

    /// 1 on `joint` and its descendants, 0 elsewhere.
    pub fn subtree(skeleton: &Skeleton, joint: usize) -> Self {
        let mut weights = vec![0.0; skeleton.joint_count()];
        for j in skeleton.subtree(joint) {
            weights[j] = 1.0;
        }
        JointMask { weights }
    }

    /// The weights, one per joint.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }
}

/// The eased weight of a crossfade that starts at `start` and lasts `duration` seconds:
/// `e(clamp((t - start) / duration, 0, 1))`; a step at `start` when `duration <= 0`.
pub fn crossfade_weight(t: f32, start: f32, duration: f32, easing: Easing) -> f32 {
    if duration <= 0.0 {
        return if t >= start { 1.0 } else { 0.0 };
    }
    easing.apply(((t - start) / duration).clamp(0.0, 1.0))
}

/// The tracks of one joint; `None` leaves the channel as the pose holds it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointTracks {
    /// Local translation.
    pub translation: Option<Track<Vec3>>,
    /// Local rotation.
    pub rotation: Option<Track<Quat>>,
    /// Local scale.
    pub scale: Option<Track<Vec3>>,
}

/// Tracks bound to the joints of a skeleton and to morph weights (see the module
/// documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    /// The clip's name.
    pub name: String,
    joints: Vec<JointTracks>,
    weights: Vec<Option<Track<f32>>>,
}

fn joint_error(joint: usize, count: usize) -> Error {
    Error::invalid_parameter(
        "joint",
        format!("joint {joint} does not exist (the clip binds {count} joints)"),
    )
}

impl Clip {
    /// An empty clip for `joint_count` joints and `weight_count` morph weights.
    pub fn new(name: impl Into<String>, joint_count: usize, weight_count: usize) -> Self {
        Clip {
            name: name.into(),
            joints: vec![JointTracks::default(); joint_count],
            weights: vec![None; weight_count],
        }
    }

    /// A clip that plays back sampled poses: `poses[k]` at `times[k]` (strictly
    /// increasing), LINEAR between keys. A joint gets a translation, rotation or scale
    /// track only where that part of its transform changes between the poses (rotations
    /// kept on one hemisphere from key to key); a morph weight likewise. The joint and
    /// weight counts are the first pose's.
    ///
    /// Errors: no pose, a count of times other than of poses, poses of different
    /// sizes, times not strictly increasing.
    pub fn from_poses(name: impl Into<String>, times: &[f32], poses: &[Pose]) -> Result<Self> {
        let first = poses
            .first()
            .ok_or_else(|| Error::invalid_parameter("poses", "a clip needs at least one pose"))?;
        if times.len() != poses.len() {
            return Err(Error::invalid_parameter(
                "times",
                format!("{} times for {} poses", times.len(), poses.len()),
            ));
        }
        let (joints, weights) = (first.local.len(), first.weights.len());
        if let Some(k) = poses
            .iter()
            .position(|p| p.local.len() != joints || p.weights.len() != weights)
        {
            return Err(Error::invalid_parameter(
                "poses",
                format!("pose {k} has another joint or weight count than pose 0"),
            ));
        }
        let mut clip = Clip::new(name, joints, weights);
        for j in 0..joints {
            let at = |k: usize| poses[k].local[j];
            let t0 = at(0);
            if poses
                .iter()
                .any(|p| p.local[j].translation != t0.translation)
            {
                let values = (0..poses.len()).map(|k| at(k).translation).collect();
                clip.joints[j].translation =
                    Some(Track::new(times.to_vec(), values, Interpolation::Linear)?);
            }
            if poses.iter().any(|p| p.local[j].rotation != t0.rotation) {
                let mut values: Vec<Quat> = Vec::with_capacity(poses.len());
                for k in 0..poses.len() {
                    let mut q = at(k).rotation;
                    if values.last().is_some_and(|p| p.dot(q) < 0.0) {
                        q = -q;
                    }
                    values.push(q);
                }
                clip.joints[j].rotation =
                    Some(Track::new(times.to_vec(), values, Interpolation::Linear)?);
            }
            if poses.iter().any(|p| p.local[j].scale != t0.scale) {
                let values = (0..poses.len()).map(|k| at(k).scale).collect();
                clip.joints[j].scale =
                    Some(Track::new(times.to_vec(), values, Interpolation::Linear)?);
            }
        }
        for w in 0..weights {
            if poses.iter().any(|p| p.weights[w] != first.weights[w]) {
                let values = poses.iter().map(|p| p.weights[w]).collect();
                clip.weights[w] = Some(Track::new(times.to_vec(), values, Interpolation::Linear)?);
            }
        }
        Ok(clip)
    }

    /// Number of joints the clip binds.
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// Number of morph weights the clip binds.
    pub fn weight_count(&self) -> usize {
        self.weights.len()
    }

    /// The tracks of `joint`.
    pub fn joint(&self, joint: usize) -> Option<&JointTracks> {
        self.joints.get(joint)
    }

    /// The tracks of `joint`, to set or replace.
    pub fn joint_mut(&mut self, joint: usize) -> Result<&mut JointTracks> {
        let count = self.joints.len();
        self.joints
            .get_mut(joint)
            .ok_or_else(|| joint_error(joint, count))
    }

    /// The track of morph weight `index`.
    pub fn weight(&self, index: usize) -> Option<&Track<f32>> {
        self.weights.get(index).and_then(Option::as_ref)
    }

    /// Sets the track of morph weight `index`.
    pub fn set_weight(&mut self, index: usize, track: Track<f32>) -> Result<()> {
        let count = self.weights.len();
        let slot = self.weights.get_mut(index).ok_or_else(|| {
            Error::invalid_parameter(
                "index",
                format!("morph weight {index} does not exist (the clip binds {count})"),
            )
        })?;
        *slot = Some(track);
        Ok(())
    }

    /// `(first key time, last key time)` over all tracks; `None` without tracks.
    pub fn time_range(&self) -> Option<(f32, f32)> {
        let mut range: Option<(f32, f32)> = None;
        let mut add = |a: f32, b: f32| {
            range = Some(range.map_or((a, b), |(lo, hi)| (lo.min(a), hi.max(b))));
        };
        for j in &self.joints {
            if let Some(t) = &j.translation {
                add(t.start(), t.end());
            }
            if let Some(t) = &j.rotation {
                add(t.start(), t.end());
            }
            if let Some(t) = &j.scale {
                add(t.start(), t.end());
            }
        }
        for t in self.weights.iter().flatten() {
            add(t.start(), t.end());
        }
        range
    }

    /// The last key time minus the first (0 without tracks).
    pub fn duration(&self) -> f32 {
        self.time_range().map_or(0.0, |(a, b)| b - a)
    }

    /// `t` wrapped into the clip's time range, for looping playback.
    pub fn wrap_time(&self, t: f32) -> f32 {
        match self.time_range() {
            Some((a, b)) if b > a && t.is_finite() => a + (t - a).rem_euclid(b - a),
            _ => t,
        }
    }

    /// Writes the animated channels at time `t` into `pose` (other channels are left as
    /// they are). The pose must have the clip's joint and weight counts. Allocation-free.
    pub fn sample(&self, t: f32, pose: &mut Pose) -> Result<()> {
        if pose.local.len() != self.joints.len() || pose.weights.len() != self.weights.len() {
            return Err(Error::invalid_parameter(
                "pose",
                format!(
                    "the pose has {} joints and {} weights, the clip {} and {}",
                    pose.local.len(),
                    pose.weights.len(),
                    self.joints.len(),
                    self.weights.len()
                ),
            ));
        }
        for (j, local) in self.joints.iter().zip(pose.local.iter_mut()) {
            if let Some(track) = &j.translation {
                local.translation = track.sample(t);
            }
            if let Some(track) = &j.rotation {
                local.rotation = track.sample(t);
            }
            if let Some(track) = &j.scale {
                local.scale = track.sample(t);
            }
        }
        for (track, w) in self.weights.iter().zip(pose.weights.iter_mut()) {
            if let Some(track) = track {
                *w = track.sample(t);
            }
        }
        Ok(())
    }

    /// Removes the ground-plane travel (and, with `heading`, the rotation about Y) from
    /// `joint`'s tracks and returns it (see the module documentation). `rest` is the
    /// joint's rest transform, used for the pivot when the joint has no translation track.
    pub fn extract_root_motion(
        &mut self,
        joint: usize,
        rest: &Transform,
        heading: bool,
    ) -> Result<RootMotion> {
        let count = self.joints.len();
        let tracks = self
            .joints
            .get_mut(joint)
            .ok_or_else(|| joint_error(joint, count))?;
        let mut pivot = Vec3::new(rest.translation.x, 0.0, rest.translation.z);
        let mut travel = None;
        if let Some(track) = &tracks.translation {
            let p0 = track.values()[0];
            pivot = Vec3::new(p0.x, 0.0, p0.z);
            let d: Vec<Vec3> = track
                .values()
                .iter()
                .map(|p| Vec3::new(p.x - p0.x, 0.0, p.z - p0.z))
                .collect();
            let in_place: Vec<Vec3> = track
                .values()
                .iter()
                .map(|p| Vec3::new(p0.x, p.y, p0.z))
                .collect();
            let ground = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
            let vertical = |v: Vec3| Vec3::new(0.0, v.y, 0.0);
            travel = Some(rebuild(track, d, Some(&ground))?);
            tracks.translation = Some(rebuild(track, in_place, Some(&vertical))?);
        }
        let mut yaw = None;
        if heading && let Some(track) = &tracks.rotation {
            let inverse0 = twist_y(track.values()[0]).conjugate();
            let psi: Vec<Quat> = track
                .values()
                .iter()
                .map(|&q| (twist_y(q) * inverse0).normalize())
                .collect();
            let in_place: Vec<Quat> = track
                .values()
                .iter()
                .zip(&psi)
                .map(|(&q, &p)| (p.conjugate() * q).normalize())
                .collect();
            yaw = Some(rebuild(track, psi, None)?);
            tracks.rotation = Some(rebuild(track, in_place, None)?);
        }
        Ok(RootMotion { pivot, travel, yaw })
    }
}

/// The twist about +Y of a rotation (swing-twist decomposition): `normalize(0, q_y, 0,
/// q_w)`, the identity when that is zero (a half-turn swing).
pub fn twist_y(q: Quat) -> Quat {
    let t = Quat::from_xyzw(0.0, q.y, 0.0, q.w);
    let len = t.length();
    if len > 1e-9 { t / len } else { Quat::IDENTITY }
}

/// A track with the same times, interpolation and extrapolation and new values, each
/// key's value and tangents mapped by `map`. `map` must be linear for the tangents to
/// stay exact; with `None` a cubic track's new values get Catmull-Rom tangents.
fn rebuild<T: Animatable>(
    track: &Track<T>,
    values: Vec<T>,
    map_tangent: Option<&dyn Fn(T) -> T>,
) -> Result<Track<T>> {
    let cubic = track.interpolation() == Interpolation::CubicHermite;
    let built = match map_tangent {
        Some(f) if cubic => Track::hermite(
            track.times().to_vec(),
            values,
            track.in_tangents().iter().map(|&a| f(a)).collect(),
            track.out_tangents().iter().map(|&b| f(b)).collect(),
        )?,
        _ if cubic => Track::new(track.times().to_vec(), values, Interpolation::CatmullRom)?,
        _ => Track::new(track.times().to_vec(), values, track.interpolation())?,
    };
    Ok(built.with_extrapolation(track.pre, track.post))
}

/// The travel and heading taken off a root joint by [`Clip::extract_root_motion`].
#[derive(Clone, Debug, PartialEq)]
pub struct RootMotion {
    /// The ground pivot `g = (x_0, 0, z_0)`.
    pub pivot: Vec3,
    /// The ground-plane travel `d(t)` (`None`: the joint had no translation track).
    pub travel: Option<Track<Vec3>>,
    /// The heading change `psi(t)` (`None`: not extracted, or no rotation track).
    pub yaw: Option<Track<Quat>>,
}

impl RootMotion {
    /// `M(t) = T(g + d(t)) R(psi(t)) T(-g)`.
    pub fn transform(&self, t: f32) -> Transform {
        let d = self.travel.as_ref().map_or(Vec3::ZERO, |tr| tr.sample(t));
        let psi = self.yaw.as_ref().map_or(Quat::IDENTITY, |tr| tr.sample(t));
        Transform::from_translation(self.pivot + d)
            * Transform::from_rotation(psi)
            * Transform::from_translation(-self.pivot)
    }

    /// The motion from `t0` to `t1` in the frame at `t0`: `M(t0)^-1 M(t1)`.
    pub fn delta(&self, t0: f32, t1: f32) -> Transform {
        self.transform(t0).inverse() * self.transform(t1)
    }
}

/// Samples `a` at `time_a` and `b` at `time_b` over `base` (for untracked channels) and
/// blends them with `weight` (see [`Pose::blend`]); `scratch` holds `b`'s pose.
/// Allocation-free.
#[allow(clippy::too_many_arguments)]
pub fn crossfade(
    (a, time_a): (&Clip, f32),
    (b, time_b): (&Clip, f32),
    weight: f32,
    mask: Option<&JointMask>,
    base: &Pose,
    scratch: &mut Pose,
    out: &mut Pose,
) -> Result<()> {
    base.check_like(out, "out")?;
    base.check_like(scratch, "scratch")?;
    check_mask(mask, base.local.len())?;
    out.local.copy_from_slice(&base.local);
    out.weights.copy_from_slice(&base.weights);
    scratch.local.copy_from_slice(&base.local);
    scratch.weights.copy_from_slice(&base.weights);
    a.sample(time_a, out)?;
    b.sample(time_b, scratch)?;
    for i in 0..out.local.len() {
        let w = weight * mask.map_or(1.0, |m| m.weights[i]);
        let (x, y) = (out.local[i], scratch.local[i]);
        out.local[i] = Transform {
            translation: x.translation.lerp(y.translation, w),
            rotation: slerp(x.rotation, y.rotation, w),
            scale: x.scale.lerp(y.scale, w),
        };
    }
    for k in 0..out.weights.len() {
        out.weights[k] += (scratch.weights[k] - out.weights[k]) * weight;
    }
    Ok(())
}
