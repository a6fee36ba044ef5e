//! Foot contacts and foot locking: feet that stand on the ground in the source stay put on
//! the target, whatever its proportions make of the clip.
//!
//! # Contacts
//!
//! A foot (its ankle joint) is in contact at frame `k` when it is both
//!
//! - **low**: its height along the up axis is within `height_fraction * l` of the lowest
//!   height that foot reaches in the clip, and
//! - **slow**: its speed, the central difference `|p_{k+1} - p_{k-1}| / (2 dt)` (one-sided
//!   at the ends), is below `speed_fraction * l` per second,
//!
//! with `l` the leg length (the rest length of the chain from hip to ankle). The defaults
//! ([`ContactOptions::default`]), 4% of the leg for the height and 60% of a leg length
//! per second for the speed, separate stance from swing on walking motion capture, where a
//! planted ankle moves a few percent of a leg per second and a swinging one several legs
//! per second. Runs shorter than `min_frames` are dropped (a foot passing low and slow
//! for a frame is not a step).
//!
//! # Locking
//!
//! During a contact the ankle is held at the position it had on the target at the
//! contact's first frame. Over the `blend_frames` frames before a contact the goal moves
//! from where the clip puts the ankle to the locked position, and over those after it back
//! (`goal = lerp(clip, locked, w)`, `w` a smoothstep), so the foot lands on its spot and
//! leaves it without a jump, and during the contact itself it does not move at all.
//!
//! The leg reaches the goal with the analytic two-bone IK ([`two_bone_positions`]): hip
//! fixed, thigh and shin lengths kept, the knee in the plane of hip, goal and the pole
//! (the knee where the clip puts it, so the knee keeps pointing the way it pointed: it
//! cannot flip). The thigh turns by the rotation carrying its old frame (bone, bending
//! normal) onto the new one, the shin by the smallest rotation onto its new direction,
//! and the foot keeps its world rotation from the clip.
//!
//! A knee limit ([`ContactOptions::knee_bend`], an IK [`Limit`] on the bend angle
//! `theta`, 0 for a straight leg) is kept by the lock: the bend fixes the hip-to-ankle
//! distance, `d(theta)^2 = l_1^2 + l_2^2 + 2 l_1 l_2 cos theta`, so the goal's distance
//! from the hip is clamped to `[d(theta_max), d(theta_min)]` before solving, and the foot
//! gets as near its spot as the knee allows (such frames are counted in
//! [`LegLock::limited`]). Frames the lock does not touch keep the clip's knee.

use glam::{Quat, Vec3};
use sinew_geometry::{Skeleton, Transform};

use super::naming::{HumanJoint, NamingScheme};
use crate::error::{Error, Result};
use crate::ik::Limit;
use crate::ik::two_bone::two_bone_positions;

/// The three joints of a leg the lock moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Leg {
    /// The thigh (the hip joint).
    pub hip: usize,
    /// The shin (the knee).
    pub knee: usize,
    /// The foot (the ankle).
    pub ankle: usize,
}

impl Leg {
    /// The left and right legs of `skeleton`, found by naming scheme. An error names what
    /// is missing.
    pub fn both(skeleton: &Skeleton) -> Result<[Leg; 2]> {
        let scheme = NamingScheme::detect(skeleton).ok_or_else(|| Error::NoLegs {
            reason: "no known naming scheme names its joints (CMU, Mixamo, the glTF sample \
                     figures)"
                .into(),
        })?;
        let find = |joint: HumanJoint| {
            scheme.find(skeleton, joint).ok_or_else(|| Error::NoLegs {
                reason: format!("the {} skeleton has no {joint:?} joint", scheme.name()),
            })
        };
        Ok([
            Leg {
                hip: find(HumanJoint::LeftUpperLeg)?,
                knee: find(HumanJoint::LeftLowerLeg)?,
                ankle: find(HumanJoint::LeftFoot)?,
            },
            Leg {
                hip: find(HumanJoint::RightUpperLeg)?,
                knee: find(HumanJoint::RightLowerLeg)?,
                ankle: find(HumanJoint::RightFoot)?,
            },
        ])
    }

    /// The rest length of the leg, hip to knee to ankle.
    pub fn length(&self, skeleton: &Skeleton) -> f32 {
        let world = skeleton.rest_world();
        let at = |j: usize| world[j].w_axis.truncate();
        at(self.hip).distance(at(self.knee)) + at(self.knee).distance(at(self.ankle))
    }
}

/// Thresholds of the contact detection (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactOptions {
    /// Height above the foot's lowest point, as a share of the leg length.
    pub height_fraction: f32,
    /// Speed, as a share of the leg length per second.
    pub speed_fraction: f32,
    /// Shortest contact kept, in frames.
    pub min_frames: usize,
    /// Frames of blending before and after a contact.
    pub blend_frames: usize,
    /// The knee's bend (radians, 0 for a straight leg) the lock keeps within. Default
    /// free (only the anatomy of the two-bone solve: `[0, pi]`).
    pub knee_bend: Limit,
}

impl Default for ContactOptions {
    fn default() -> Self {
        ContactOptions {
            height_fraction: 0.04,
            speed_fraction: 0.6,
            min_frames: 3,
            blend_frames: 4,
            knee_bend: Limit::FREE,
        }
    }
}

/// Contact frames of a foot moving through `positions` (one per frame, `dt` apart), for a
/// leg of length `leg_length` standing along `up` (see the module documentation).
pub fn detect_contacts(
    positions: &[Vec3],
    dt: f32,
    up: Vec3,
    leg_length: f32,
    options: &ContactOptions,
) -> Vec<bool> {
    let n = positions.len();
    if n < 2 || dt.is_nan() || dt <= 0.0 {
        return vec![false; n];
    }
    let lowest = positions
        .iter()
        .map(|p| p.dot(up))
        .fold(f32::INFINITY, f32::min);
    let mut contact: Vec<bool> = (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            let speed = positions[b].distance(positions[a]) / ((b - a) as f32 * dt);
            positions[k].dot(up) - lowest <= options.height_fraction * leg_length
                && speed <= options.speed_fraction * leg_length
        })
        .collect();
    // Drop runs shorter than `min_frames`.
    let mut k = 0;
    while k < n {
        if !contact[k] {
            k += 1;
            continue;
        }
        let start = k;
        while k < n && contact[k] {
            k += 1;
        }
        if k - start < options.min_frames {
            contact[start..k].fill(false);
        }
    }
    contact
}

/// Contact frames of each of `legs` of `skeleton` over a clip of `frames` frames `dt`
/// apart, posed by `pose(k, local)` (the local pose of frame `k`), standing along `up`:
/// [`detect_contacts`] on each ankle's world path.
pub fn leg_contacts(
    skeleton: &Skeleton,
    legs: &[Leg],
    frames: usize,
    dt: f32,
    up: Vec3,
    options: &ContactOptions,
    mut pose: impl FnMut(usize, &mut [Transform]) -> Result<()>,
) -> Result<Vec<Vec<bool>>> {
    let mut local = skeleton.rest_local().to_vec();
    let mut world = vec![Transform::IDENTITY; skeleton.joint_count()];
    let mut paths: Vec<Vec<Vec3>> = legs.iter().map(|_| Vec::with_capacity(frames)).collect();
    for k in 0..frames {
        pose(k, &mut local)?;
        world_of(skeleton, &local, &mut world)?;
        for (leg, path) in legs.iter().zip(paths.iter_mut()) {
            path.push(world[leg.ankle].translation);
        }
    }
    Ok(legs
        .iter()
        .zip(&paths)
        .map(|(leg, path)| detect_contacts(path, dt, up, leg.length(skeleton), options))
        .collect())
}

/// How much a foot slid during its contacts: the mean and the worst distance the ankle
/// moves from one contact frame to the next, in the skeleton's units per frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sliding {
    /// Mean distance per frame.
    pub mean: f32,
    /// Worst distance per frame.
    pub worst: f32,
    /// Frame pairs measured (both frames in contact).
    pub pairs: usize,
}

/// The sliding of an ankle moving through `positions` during `contact`.
pub fn sliding(positions: &[Vec3], contact: &[bool]) -> Sliding {
    let mut total = 0.0;
    let mut worst = 0.0f32;
    let mut pairs = 0;
    for k in 1..positions.len().min(contact.len()) {
        if contact[k] && contact[k - 1] {
            let d = positions[k].distance(positions[k - 1]);
            total += d;
            worst = worst.max(d);
            pairs += 1;
        }
    }
    Sliding {
        mean: if pairs > 0 { total / pairs as f32 } else { 0.0 },
        worst,
        pairs,
    }
}

/// World transforms of a pose.
fn world_of(skeleton: &Skeleton, local: &[Transform], world: &mut [Transform]) -> Result<()> {
    skeleton.forward_kinematics_transforms(local, world)?;
    Ok(())
}

/// The weight of the lock at each frame: 1 during a contact, a smoothstep over
/// `blend` frames before and after it, 0 elsewhere.
pub(crate) fn lock_weights(contact: &[bool], blend: usize) -> Vec<f32> {
    let n = contact.len();
    let mut w: Vec<f32> = contact.iter().map(|&c| if c { 1.0 } else { 0.0 }).collect();
    let smooth = |x: f32| x * x * (3.0 - 2.0 * x);
    for k in 0..n {
        if contact[k] {
            continue;
        }
        // Distance in frames to the nearest contact frame.
        let mut best = usize::MAX;
        for d in 1..=blend {
            if (k >= d && contact[k - d]) || (k + d < n && contact[k + d]) {
                best = d;
                break;
            }
        }
        if best != usize::MAX {
            w[k] = smooth(1.0 - best as f32 / (blend + 1) as f32);
        }
    }
    w
}

/// For each frame, the contact this frame's lock belongs to: the first frame of the
/// nearest contact (before or after, within the blend), if any.
fn lock_anchor(contact: &[bool], blend: usize) -> Vec<Option<usize>> {
    let n = contact.len();
    let mut start_of = vec![None; n];
    let mut k = 0;
    while k < n {
        if contact[k] {
            let start = k;
            while k < n && contact[k] {
                start_of[k] = Some(start);
                k += 1;
            }
        } else {
            k += 1;
        }
    }
    (0..n)
        .map(|k| {
            start_of[k].or_else(|| {
                (1..=blend).find_map(|d| {
                    let after = (k + d < n).then(|| start_of[k + d]).flatten();
                    let before = (k >= d).then(|| start_of[k - d]).flatten();
                    after.or(before)
                })
            })
        })
        .collect()
}

/// What [`lock_feet`] did for one leg.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LegLock {
    /// Contact frames.
    pub contact_frames: usize,
    /// Sliding during the contacts before the lock.
    pub before: Sliding,
    /// Sliding during the contacts after the lock.
    pub after: Sliding,
    /// Frames where the goal was out of the leg's reach (the leg stretched towards it).
    pub unreachable: usize,
    /// Frames where the knee limit held the foot short of its goal.
    pub limited: usize,
}

/// Holds the feet of `skeleton` posed by `frames` (local poses, one per frame) at their
/// contact positions during `contacts[leg][frame]` (see the module documentation).
/// Returns what happened to each leg.
pub fn lock_feet(
    skeleton: &Skeleton,
    legs: &[Leg],
    contacts: &[Vec<bool>],
    frames: &mut [Vec<Transform>],
    options: &ContactOptions,
) -> Result<Vec<LegLock>> {
    if contacts.len() != legs.len() || contacts.iter().any(|c| c.len() != frames.len()) {
        return Err(Error::invalid_parameter(
            "contacts",
            "one contact flag per leg and frame is needed",
        ));
    }
    let n = skeleton.joint_count();
    let mut world = vec![Transform::IDENTITY; n];
    let ankle_path = |frames: &[Vec<Transform>], leg: &Leg, world: &mut [Transform]| {
        frames
            .iter()
            .map(|local| {
                world_of(skeleton, local, world)?;
                Ok(world[leg.ankle].translation)
            })
            .collect::<Result<Vec<Vec3>>>()
    };
    // Joints strictly between `from` and its descendant `to`, outermost first.
    let between = |from: usize, to: usize| {
        let mut path = Vec::new();
        let mut j = skeleton.parent(to);
        while let Some(p) = j {
            if p == from {
                break;
            }
            path.push(p);
            j = skeleton.parent(p);
        }
        path.reverse();
        path
    };
    let mut reports = Vec::with_capacity(legs.len());
    for (leg, contact) in legs.iter().zip(contacts) {
        let (to_knee, to_ankle) = (between(leg.hip, leg.knee), between(leg.knee, leg.ankle));
        let before_path = ankle_path(frames, leg, &mut world)?;
        let weights = lock_weights(contact, options.blend_frames);
        let anchors = lock_anchor(contact, options.blend_frames);
        let mut unreachable = 0;
        let mut limited = 0;
        for (k, local) in frames.iter_mut().enumerate() {
            let (Some(anchor), w) = (anchors[k], weights[k]) else {
                continue;
            };
            if w <= 0.0 {
                continue;
            }
            let locked = before_path[anchor];
            world_of(skeleton, local, &mut world)?;
            let (h, kn, a) = (
                world[leg.hip].translation,
                world[leg.knee].translation,
                world[leg.ankle].translation,
            );
            let goal = a.lerp(locked, w);
            let (l1, l2) = (h.distance(kn), kn.distance(a));
            if l1 <= 0.0 || l2 <= 0.0 {
                continue;
            }
            let old_normal = (kn - h).cross(a - h);
            // The knee limit as a range of hip-to-goal distances.
            let bend = options.knee_bend;
            let goal = if bend.is_free() {
                goal
            } else {
                let (l1d, l2d) = (f64::from(l1), f64::from(l2));
                let distance = |theta: f64| {
                    let theta = theta.clamp(0.0, std::f64::consts::PI);
                    (l1d * l1d + l2d * l2d + 2.0 * l1d * l2d * theta.cos())
                        .max(0.0)
                        .sqrt()
                };
                let (near, far) = (distance(bend.max), distance(bend.min));
                let to_goal = (goal - h).as_dvec3();
                let length = to_goal.length();
                let kept = length.clamp(near, far);
                if (kept - length).abs() > 1e-9 * (l1d + l2d) {
                    limited += 1;
                }
                if length > 0.0 {
                    h + (to_goal * (kept / length)).as_vec3()
                } else {
                    goal
                }
            };
            let solved = two_bone_positions(
                h.as_dvec3(),
                f64::from(l1),
                f64::from(l2),
                goal.as_dvec3(),
                kn.as_dvec3(),
                (a - h).as_dvec3(),
                old_normal.normalize_or(Vec3::X).as_dvec3(),
            )?;
            if !solved.reachable {
                unreachable += 1;
            }
            let (new_knee, new_ankle) = (solved.mid.as_vec3(), solved.tip.as_vec3());
            // The thigh: the frame (bone, bending normal) onto the solved one.
            let frame = |bone: Vec3, normal: Vec3| {
                let x = bone.normalize();
                let z = normal
                    .reject_from_normalized(x)
                    .normalize_or(x.any_orthonormal_vector());
                glam::Mat3::from_cols(x, z.cross(x), z)
            };
            let old_frame = frame(kn - h, old_normal);
            let new_frame = frame(new_knee - h, solved.normal.as_vec3());
            let thigh_turn = Quat::from_mat3(&(new_frame * old_frame.transpose())).normalize();
            // The shin after the thigh's turn, onto its solved direction.
            let shin_after = thigh_turn * (a - kn);
            let shin_turn = Quat::from_rotation_arc(
                shin_after.normalize_or(Vec3::X),
                (new_ankle - new_knee).normalize_or(Vec3::X),
            );
            let hip_world = (thigh_turn * world[leg.hip].rotation).normalize();
            let knee_world = (shin_turn * thigh_turn * world[leg.knee].rotation).normalize();
            let ankle_world = world[leg.ankle].rotation;
            let parent_rotation = |j: usize| {
                skeleton
                    .parent(j)
                    .map_or(Quat::IDENTITY, |p| world[p].rotation)
            };
            let hip_parent = parent_rotation(leg.hip);
            local[leg.hip].rotation = (hip_parent.inverse() * hip_world).normalize();
            // The knee and ankle are children of the hip and the knee, possibly through
            // joints the lock does not move, which keep their local rotations.
            let through = |path: &[usize], from_world: Quat, local: &[Transform]| {
                path.iter()
                    .fold(from_world, |q, &p| (q * local[p].rotation).normalize())
            };
            let knee_parent = through(&to_knee, hip_world, local);
            local[leg.knee].rotation = (knee_parent.inverse() * knee_world).normalize();
            let ankle_parent = through(&to_ankle, knee_world, local);
            local[leg.ankle].rotation = (ankle_parent.inverse() * ankle_world).normalize();
        }
        let after_path = ankle_path(frames, leg, &mut world)?;
        reports.push(LegLock {
            contact_frames: contact.iter().filter(|&&c| c).count(),
            before: sliding(&before_path, contact),
            after: sliding(&after_path, contact),
            unreachable,
            limited,
        });
    }
    Ok(reports)
}
