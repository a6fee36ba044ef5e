//! Biovision Hierarchy motion capture (`.bvh`): a joint hierarchy and per-frame channel
//! values.
//!
//! # Format
//!
//! ```text
//! HIERARCHY
//! ROOT Hips
//! {
//!     OFFSET 0 0 0
//!     CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
//!     JOINT Chest
//!     {
//!         OFFSET 0 5.21 0
//!         CHANNELS 3 Zrotation Xrotation Yrotation
//!         End Site
//!         {
//!             OFFSET 0 3.87 0
//!         }
//!     }
//! }
//! MOTION
//! Frames: 2
//! Frame Time: 0.033333
//! 8.03 35.01 88.36 -3.41 14.78 -164.35 13.09 40.30 -24.60
//! 7.81 35.10 86.47 -3.78 12.94 -166.97 12.64 42.57 -22.34
//! ```
//!
//! Each `ROOT`/`JOINT` has an `OFFSET` (its position in the parent's frame) and
//! `CHANNELS`: any of `Xposition Yposition Zposition Xrotation Yrotation Zrotation` in any
//! order, on any joint. Several `ROOT`s may follow each other. An `End Site` holds only an
//! `OFFSET`: the tip of a chain, not a joint. Each motion row holds one value per channel,
//! joints in HIERARCHY order and each joint's channels in the order listed.
//!
//! # Conventions
//!
//! The local transform of a joint at a frame is `T(p) R`, where
//!
//! - `p` is the `OFFSET`, with each component that has a position channel replaced by the
//!   channel's value (`Xposition` sets `p.x`, and so on);
//! - `R = R_c1(a_1) R_c2(a_2) ...` is the product of the axis rotations in the order the
//!   rotation channels are listed (intrinsic rotations: `Zrotation Xrotation Yrotation`
//!   gives `Rz Rx Ry`), angles in degrees, right-handed.
//!
//! These are the conventions of the `bvhio` Python package (checked in its source), which
//! the tests use as an independent evaluator. Euler angles are converted to quaternions
//! here, in f64, and exist nowhere else in Sinew. [`BvhReadOptions::scale`] multiplies
//! offsets and position channels (e.g. `0.01` for centimetres to metres, `0.0254` for
//! inches); the axes are taken as they are (BVH files are usually Y up, like Sinew).
//!
//! # Reading
//!
//! The parser is hand-written and reports [`Error::Parse`] with the 1-based line: unknown
//! keywords or channel names, a `CHANNELS` count that does not match its names, missing
//! braces, non-numeric or non-finite values, a motion row whose value count differs from
//! the channel count, a file that ends before `Frames:` rows. More rows than `Frames:`
//! declares are not an error: the declared frames are read and [`Bvh::warnings`] says
//! how many rows were ignored.
//!
//! # Writing
//!
//! [`write()`] emits the hierarchy with tab indentation and every value with the digits
//! that read back to the same f64, so that parse -> write -> parse gives the same
//! [`Bvh`]. [`Bvh::with_poses`] converts local poses (quaternions) back to channel
//! values in each joint's rotation order.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use glam::{DMat3, DQuat, DVec3, Mat4, Quat, Vec3};

use super::text::{self, Line, Lines, Token, fmt_f64, show};
use super::{read_bytes, stream_error, with_path};
use crate::clip::Clip;
use crate::curve::{Interpolation, Track};
use crate::error::{Error, Result};
use crate::skeleton::Skeleton;
use crate::transform::Transform;

const FORMAT: &str = "BVH";

/// Most frames kept for a hierarchy without channels (whose frames hold nothing).
const MAX_EMPTY_FRAMES: usize = 1 << 20;

/// One channel of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// Translation along x.
    Xposition,
    /// Translation along y.
    Yposition,
    /// Translation along z.
    Zposition,
    /// Rotation about x, degrees.
    Xrotation,
    /// Rotation about y, degrees.
    Yrotation,
    /// Rotation about z, degrees.
    Zrotation,
}

impl Channel {
    /// Every channel, in the order of the enum.
    pub const ALL: [Channel; 6] = [
        Channel::Xposition,
        Channel::Yposition,
        Channel::Zposition,
        Channel::Xrotation,
        Channel::Yrotation,
        Channel::Zrotation,
    ];

    /// The name used in files (`Xposition`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }

    /// The channel of a name, ignoring ASCII case.
    pub fn from_name(name: &str) -> Option<Channel> {
        Channel::ALL
            .into_iter()
            .find(|c| c.name().eq_ignore_ascii_case(name))
    }

    /// The axis (0, 1, 2 for x, y, z).
    pub fn axis(self) -> usize {
        match self {
            Channel::Xposition | Channel::Xrotation => 0,
            Channel::Yposition | Channel::Yrotation => 1,
            Channel::Zposition | Channel::Zrotation => 2,
        }
    }

    /// Whether this is a rotation channel.
    pub fn is_rotation(self) -> bool {
        matches!(
            self,
            Channel::Xrotation | Channel::Yrotation | Channel::Zrotation
        )
    }
}

/// A `ROOT` or `JOINT` of the hierarchy.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhJoint {
    /// The name (tokens after `JOINT` joined by single spaces).
    pub name: String,
    /// The parent joint (`None` for a `ROOT`); parents come first.
    pub parent: Option<usize>,
    /// `OFFSET`, scaled by [`BvhReadOptions::scale`].
    pub offset: DVec3,
    /// `CHANNELS`, in file order.
    pub channels: Vec<Channel>,
}

/// An `End Site`: the tip of a chain.
#[derive(Clone, Debug, PartialEq)]
pub struct EndSite {
    /// The joint it belongs to.
    pub parent: usize,
    /// `OFFSET`, scaled by [`BvhReadOptions::scale`].
    pub offset: DVec3,
}

/// Renamed to [`BvhReadOptions`].
#[deprecated(since = "0.2.0", note = "renamed to `BvhReadOptions`")]
pub type ReadOptions = BvhReadOptions;

/// Options of the BVH reader.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BvhReadOptions {
    /// Factor applied to offsets and position channels (default 1: the file's units).
    pub scale: f64,
}

impl Default for BvhReadOptions {
    fn default() -> Self {
        BvhReadOptions { scale: 1.0 }
    }
}

/// A BVH file: hierarchy, end sites and motion (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    joints: Vec<BvhJoint>,
    end_sites: Vec<EndSite>,
    /// Index of each joint's first channel in a motion row.
    first_channel: Vec<usize>,
    channel_count: usize,
    frame_time: f64,
    frame_count: usize,
    frames: Vec<f64>,
    /// Messages about input that was read but not as written (e.g. extra motion rows).
    /// Not written by [`write()`].
    pub warnings: Vec<String>,
}

/// The quaternion of `angle_deg` degrees about `axis` (0, 1, 2), in f64.
fn axis_rotation(axis: usize, angle_deg: f64) -> DQuat {
    let a = angle_deg.to_radians();
    match axis {
        0 => DQuat::from_rotation_x(a),
        1 => DQuat::from_rotation_y(a),
        _ => DQuat::from_rotation_z(a),
    }
}

fn invalid(message: String) -> Error {
    Error::invalid_parameter("bvh", message)
}

impl Bvh {
    /// A BVH from its parts: joints in HIERARCHY order (parents first), end sites,
    /// `frame_time > 0` seconds and `frames` holding `frame_count * channel_count` finite
    /// values, row by row. Names must be non-empty, without line breaks or braces.
    pub fn new(
        joints: Vec<BvhJoint>,
        end_sites: Vec<EndSite>,
        frame_time: f64,
        frames: Vec<f64>,
    ) -> Result<Self> {
        if joints.is_empty() {
            return Err(Error::Empty("a BVH hierarchy needs at least one joint"));
        }
        let mut first_channel = Vec::with_capacity(joints.len());
        let mut channel_count = 0usize;
        for (i, j) in joints.iter().enumerate() {
            if let Some(p) = j.parent
                && p >= i
            {
                return Err(invalid(format!(
                    "joint {i} ('{}') has parent {p}; parents must come first",
                    j.name
                )));
            }
            if j.name.trim().is_empty() || j.name.contains(['\n', '\r', '{', '}']) {
                return Err(invalid(format!(
                    "joint {i} has the name {}, which cannot be written",
                    show(&j.name)
                )));
            }
            if !j.offset.is_finite() {
                return Err(invalid(format!("joint {i} has a non-finite offset")));
            }
            first_channel.push(channel_count);
            channel_count += j.channels.len();
        }
        for (k, e) in end_sites.iter().enumerate() {
            if e.parent >= joints.len() || !e.offset.is_finite() {
                return Err(invalid(format!(
                    "end site {k} has parent {} or a non-finite offset",
                    e.parent
                )));
            }
        }
        if !(frame_time.is_finite() && frame_time > 0.0) {
            return Err(invalid(format!(
                "the frame time is {frame_time}; it must be positive"
            )));
        }
        let frame_count = if channel_count == 0 {
            if !frames.is_empty() {
                return Err(invalid("values given but there are no channels".into()));
            }
            0
        } else {
            if !frames.len().is_multiple_of(channel_count) {
                return Err(invalid(format!(
                    "{} values are not a whole number of frames of {channel_count} channels",
                    frames.len()
                )));
            }
            frames.len() / channel_count
        };
        if let Some(i) = frames.iter().position(|v| !v.is_finite()) {
            return Err(invalid(format!(
                "value {} of frame {} is not finite",
                i % channel_count,
                i / channel_count
            )));
        }
        Ok(Bvh {
            joints,
            end_sites,
            first_channel,
            channel_count,
            frame_time,
            frame_count,
            frames,
            warnings: Vec::new(),
        })
    }

    /// The joints, in HIERARCHY order (without end sites).
    pub fn joints(&self) -> &[BvhJoint] {
        &self.joints
    }

    /// The end sites.
    pub fn end_sites(&self) -> &[EndSite] {
        &self.end_sites
    }

    /// Channels per motion row.
    pub fn channel_count(&self) -> usize {
        self.channel_count
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.frame_count
    }

    /// Seconds per frame.
    pub fn frame_time(&self) -> f64 {
        self.frame_time
    }

    /// All channel values, row by row.
    pub fn frames(&self) -> &[f64] {
        &self.frames
    }

    /// The channel values of `frame`.
    pub fn frame(&self, frame: usize) -> Option<&[f64]> {
        let c = self.channel_count;
        self.frames
            .get(frame.checked_mul(c)?..frame.checked_add(1)?.checked_mul(c)?)
            .filter(|_| frame < self.frame_count)
    }

    /// The channel values of `joint` at `frame`.
    pub fn joint_channels(&self, frame: usize, joint: usize) -> Option<&[f64]> {
        let row = self.frame(frame)?;
        let start = *self.first_channel.get(joint)?;
        row.get(start..start + self.joints[joint].channels.len())
    }

    /// The joint called `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The skeleton: one joint per BVH joint (end sites excluded), rest local transform
    /// = the offset, no rotation.
    pub fn skeleton(&self) -> Result<Skeleton> {
        Skeleton::new(
            self.joints.iter().map(|j| j.name.clone()).collect(),
            self.joints.iter().map(|j| j.parent).collect(),
            self.joints
                .iter()
                .map(|j| Transform::from_translation(j.offset.as_vec3()))
                .collect(),
        )
    }

    /// The local transform of `joint` from its channel values (see the module
    /// documentation), in f64.
    fn joint_local(&self, joint: usize, values: &[f64]) -> (DVec3, DQuat) {
        let j = &self.joints[joint];
        let mut p = j.offset;
        let mut r = DQuat::IDENTITY;
        for (c, &v) in j.channels.iter().zip(values) {
            if c.is_rotation() {
                r *= axis_rotation(c.axis(), v);
            } else {
                p[c.axis()] = v;
            }
        }
        (p, r.normalize())
    }

    /// The local transforms of every joint at every frame ([`Bvh::local_pose`] of each
    /// frame): `poses[k][j]` is joint `j` at frame `k`.
    pub fn local_poses(&self) -> Result<Vec<Vec<Transform>>> {
        let mut local = vec![Transform::IDENTITY; self.joints.len()];
        (0..self.frame_count)
            .map(|k| {
                self.local_pose(k, &mut local)?;
                Ok(local.clone())
            })
            .collect()
    }

    /// Writes the local transforms of every joint at `frame` into `local` (one per
    /// joint). Allocation-free.
    pub fn local_pose(&self, frame: usize, local: &mut [Transform]) -> Result<()> {
        let row = self.frame(frame).ok_or_else(|| {
            Error::invalid_parameter(
                "frame",
                format!(
                    "frame {frame} does not exist (the file has {} frames)",
                    self.frame_count
                ),
            )
        })?;
        if local.len() != self.joints.len() {
            return Err(Error::invalid_parameter(
                "local",
                format!(
                    "expected {} transforms, found {}",
                    self.joints.len(),
                    local.len()
                ),
            ));
        }
        for (i, out) in local.iter_mut().enumerate() {
            let start = self.first_channel[i];
            let values = &row[start..start + self.joints[i].channels.len()];
            let (p, r) = self.joint_local(i, values);
            *out = Transform::from_translation_rotation(p.as_vec3(), r.as_quat());
        }
        Ok(())
    }

    /// World (model-space) positions of every joint at `frame`, through the skeleton's
    /// forward kinematics.
    pub fn world_positions(&self, frame: usize) -> Result<Vec<Vec3>> {
        let skeleton = self.skeleton()?;
        let mut local = skeleton.rest_local().to_vec();
        self.local_pose(frame, &mut local)?;
        let mut world = vec![Mat4::IDENTITY; local.len()];
        skeleton.forward_kinematics(&local, &mut world)?;
        Ok(Skeleton::positions(&world).collect())
    }

    /// World positions of the end sites, given the joints' world matrices.
    pub fn end_site_positions(&self, world: &[Mat4]) -> Vec<Vec3> {
        self.end_sites
            .iter()
            .filter_map(|e| {
                world
                    .get(e.parent)
                    .map(|m| m.transform_point3(e.offset.as_vec3()))
            })
            .collect()
    }

    /// The motion as a [`Clip`]: keys at `k * frame_time`, linear interpolation
    /// (rotations by slerp on the short arc), a rotation track for each joint with
    /// rotation channels and a translation track for each joint with position channels.
    pub fn to_clip(&self, name: &str) -> Result<Clip> {
        let n = self.joints.len();
        let mut clip = Clip::new(name, n, 0);
        if self.frame_count == 0 {
            return Ok(clip);
        }
        let times: Vec<f32> = (0..self.frame_count)
            .map(|k| (k as f64 * self.frame_time) as f32)
            .collect();
        for i in 0..n {
            let channels = &self.joints[i].channels;
            let has_rotation = channels.iter().any(|c| c.is_rotation());
            let has_position = channels.iter().any(|c| !c.is_rotation());
            if channels.is_empty() {
                continue;
            }
            let mut positions = Vec::with_capacity(self.frame_count);
            let mut rotations = Vec::with_capacity(self.frame_count);
            for f in 0..self.frame_count {
                let values = self.joint_channels(f, i).unwrap_or_default();
                let (p, r) = self.joint_local(i, values);
                positions.push(p.as_vec3());
                rotations.push(r.as_quat());
            }
            let tracks = clip.joint_mut(i)?;
            if has_position {
                tracks.translation =
                    Some(Track::new(times.clone(), positions, Interpolation::Linear)?);
            }
            if has_rotation {
                tracks.rotation =
                    Some(Track::new(times.clone(), rotations, Interpolation::Linear)?);
            }
        }
        Ok(clip)
    }

    /// A BVH with this one's hierarchy and channels and new motion: one local pose per
    /// frame. Rotations become Euler angles in each joint's channel order (a joint needs
    /// 0, 1 or 3 distinct rotation axes; with one axis the twist about it is kept);
    /// position channels take the translation's components. Scale is not representable
    /// and is ignored.
    pub fn with_poses(&self, poses: &[Vec<Transform>], frame_time: f64) -> Result<Bvh> {
        let mut frames = Vec::with_capacity(poses.len() * self.channel_count);
        for (f, pose) in poses.iter().enumerate() {
            if pose.len() != self.joints.len() {
                return Err(Error::invalid_parameter(
                    "poses",
                    format!(
                        "pose {f} has {} transforms, the hierarchy {} joints",
                        pose.len(),
                        self.joints.len()
                    ),
                ));
            }
            for (i, (j, t)) in self.joints.iter().zip(pose).enumerate() {
                let axes: Vec<usize> = j
                    .channels
                    .iter()
                    .filter(|c| c.is_rotation())
                    .map(|c| c.axis())
                    .collect();
                let angles = euler_angles(t.rotation.as_dquat(), &axes).ok_or_else(|| {
                    Error::invalid_parameter(
                        "poses",
                        format!(
                            "joint {i} ('{}') has rotation channels on axes {axes:?}: only 0, 1 or 3 distinct axes can be written",
                            j.name
                        ),
                    )
                })?;
                let mut next_angle = angles.iter();
                for c in &j.channels {
                    frames.push(if c.is_rotation() {
                        next_angle.next().copied().unwrap_or(0.0)
                    } else {
                        f64::from(t.translation[c.axis()])
                    });
                }
            }
        }
        Bvh::new(
            self.joints.clone(),
            self.end_sites.clone(),
            frame_time,
            frames,
        )
    }

    /// A BVH layout (hierarchy and channels, no frames) for a skeleton: every joint gets
    /// rotation channels in the order `order` (three distinct axes, e.g. `[2, 0, 1]` for
    /// `Zrotation Xrotation Yrotation`), roots also `Xposition Yposition Zposition`;
    /// offsets are the rest translations (rest rotations and scales are not
    /// representable); add frames with [`Bvh::with_poses`].
    pub fn layout_for(skeleton: &Skeleton, order: [usize; 3]) -> Result<Bvh> {
        if order.iter().any(|&a| a > 2)
            || order[0] == order[1]
            || order[1] == order[2]
            || order[0] == order[2]
        {
            return Err(Error::invalid_parameter(
                "order",
                format!("{order:?} is not an order of the three axes 0, 1, 2"),
            ));
        }
        let rot = [Channel::Xrotation, Channel::Yrotation, Channel::Zrotation];
        let pos = [Channel::Xposition, Channel::Yposition, Channel::Zposition];
        let joints = (0..skeleton.joint_count())
            .map(|i| {
                let parent = skeleton.parent(i);
                let mut channels = Vec::new();
                if parent.is_none() {
                    channels.extend(pos);
                }
                channels.extend(order.map(|a| rot[a]));
                BvhJoint {
                    name: skeleton.name(i).unwrap_or_default().to_string(),
                    parent,
                    offset: skeleton.rest_local()[i].translation.as_dvec3(),
                    channels,
                }
            })
            .collect();
        Bvh::new(joints, Vec::new(), 1.0 / 30.0, Vec::new())
    }
}

/// Intrinsic Euler angles (degrees) of `q` about `axes` (0, 1 or 3 distinct axes), such
/// that `R = R_axes[0](a_0) R_axes[1](a_1) R_axes[2](a_2)`; `None` for other axis sets.
///
/// With `(i, j, k)` the axes and `e = +1` when they are a cyclic order of `x, y, z`
/// (`-1` otherwise): `a_1 = asin(e R_ik)`, `a_0 = atan2(-e R_jk, R_kk)`,
/// `a_2 = atan2(-e R_ij, R_ii)`; at gimbal lock (`cos a_1 = 0`) `a_2 = 0` and
/// `a_0 = atan2(e R_kj, R_jj)`. One axis `i`: the twist angle `2 atan2(q_i, q_w)`.
pub fn euler_angles(q: DQuat, axes: &[usize]) -> Option<Vec<f64>> {
    match *axes {
        [] => Some(Vec::new()),
        [i] if i < 3 => {
            let v = [q.x, q.y, q.z][i];
            let mut a = 2.0 * v.atan2(q.w);
            if a > std::f64::consts::PI {
                a -= 2.0 * std::f64::consts::PI;
            } else if a < -std::f64::consts::PI {
                a += 2.0 * std::f64::consts::PI;
            }
            Some(vec![a.to_degrees()])
        }
        [i, j, k] if i < 3 && j < 3 && k < 3 && i != j && j != k && i != k => {
            let m = DMat3::from_quat(q.normalize());
            // r(row, col): glam matrices are column-major.
            let r = |row: usize, col: usize| m.col(col)[row];
            let e = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
            let s = (e * r(i, k)).clamp(-1.0, 1.0);
            let b = s.asin();
            let (a, c) = if (1.0 - s.abs()) > 1e-12 {
                ((-e * r(j, k)).atan2(r(k, k)), (-e * r(i, j)).atan2(r(i, i)))
            } else {
                ((e * r(k, j)).atan2(r(j, j)), 0.0)
            };
            Some(vec![a.to_degrees(), b.to_degrees(), c.to_degrees()])
        }
        _ => None,
    }
}

/// Reads tokens across lines and, for the motion section, whole lines.
struct Cursor<'a> {
    lines: Lines<'a>,
    current: Option<Line<'a>>,
}

impl<'a> Cursor<'a> {
    fn token(&mut self) -> Option<Token<'a>> {
        loop {
            if let Some(line) = self.current.as_mut()
                && let Some(t) = line.token()
            {
                return Some(t);
            }
            self.current = Some(self.lines.next_line()?);
        }
    }

    fn expect(&mut self, what: &str) -> Result<Token<'a>> {
        self.token()
            .ok_or_else(|| self.lines.end_error(format!("the file ends before {what}")))
    }

    /// The rest of the current line's tokens.
    fn rest_of_line(&mut self) -> Vec<Token<'a>> {
        let mut out = Vec::new();
        if let Some(line) = self.current.as_mut() {
            while let Some(t) = line.token() {
                out.push(t);
            }
        }
        out
    }

    /// Fails if the current line has tokens left.
    fn end_of_line(&mut self, after: &str) -> Result<()> {
        if let Some(t) = self.current.as_mut().and_then(|l| l.token()) {
            return Err(t.error(format!("unexpected {} after {after}", show(t.text))));
        }
        Ok(())
    }

    /// The next line with content (the rest of the current one is dropped).
    fn next_line(&mut self) -> Option<Line<'a>> {
        self.current = None;
        self.lines.next_line()
    }
}

fn expect_word(cursor: &mut Cursor<'_>, word: &str, context: &str) -> Result<()> {
    let t = cursor.expect(&format!("'{word}' {context}"))?;
    if t.text == word {
        Ok(())
    } else {
        Err(t.error(format!(
            "expected '{word}' {context}, found {}",
            show(t.text)
        )))
    }
}

/// The three values after an `OFFSET` keyword, on its line.
fn read_offset(
    cursor: &mut Cursor<'_>,
    keyword: &Token<'_>,
    scale: f64,
    of: &str,
) -> Result<DVec3> {
    let tokens = cursor.rest_of_line();
    if tokens.len() != 3 {
        return Err(keyword.error(format!(
            "the OFFSET of {of} needs 3 values on its line, found {}",
            tokens.len()
        )));
    }
    let mut v = [0.0; 3];
    for (k, (c, t)) in v.iter_mut().zip(&tokens).enumerate() {
        let axis = ["x", "y", "z"][k];
        *c = t.finite_f64(format_args!("the OFFSET {axis} of {of}"))? * scale;
    }
    Ok(DVec3::from_array(v))
}

/// The joint name after `ROOT`/`JOINT` (rest of the line), and whether the line ended
/// with the opening brace.
fn read_name(cursor: &mut Cursor<'_>, keyword: &Token<'_>) -> Result<(String, bool)> {
    let mut tokens = cursor.rest_of_line();
    let brace = tokens.last().is_some_and(|t| t.text == "{");
    if brace {
        tokens.pop();
    }
    if tokens.is_empty() {
        return Err(keyword.error(format!("{} without a joint name", keyword.text)));
    }
    let name = tokens.iter().map(|t| t.text).collect::<Vec<_>>().join(" ");
    if name.contains(['{', '}']) {
        return Err(keyword.error(format!("the joint name {} contains a brace", show(&name))));
    }
    Ok((name, brace))
}

/// An open `ROOT`/`JOINT` block while parsing.
struct Open {
    joint: usize,
    has_offset: bool,
    has_channels: bool,
}

fn parse_hierarchy(cursor: &mut Cursor<'_>, scale: f64) -> Result<(Vec<BvhJoint>, Vec<EndSite>)> {
    let first = cursor.expect("'HIERARCHY'")?;
    if first.text != "HIERARCHY" {
        return Err(first.error(format!(
            "a BVH file starts with 'HIERARCHY', found {}",
            show(first.text)
        )));
    }
    cursor.end_of_line("HIERARCHY")?;
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut end_sites = Vec::new();
    let mut stack: Vec<Open> = Vec::new();
    loop {
        let t = cursor.expect(if stack.is_empty() {
            "'MOTION'"
        } else {
            "the closing '}' of a joint"
        })?;
        match t.text {
            "ROOT" | "JOINT" => {
                if (t.text == "ROOT") != stack.is_empty() {
                    return Err(t.error(if stack.is_empty() {
                        "expected 'ROOT' (a JOINT must be inside a ROOT)".to_string()
                    } else {
                        "'ROOT' inside a joint (use JOINT)".to_string()
                    }));
                }
                if let Some(open) = stack.last()
                    && !open.has_offset
                {
                    return Err(t.error(format!(
                        "joint '{}' has a child before its OFFSET",
                        joints[open.joint].name
                    )));
                }
                let (name, brace) = read_name(cursor, &t)?;
                if !brace {
                    expect_word(cursor, "{", &format!("after '{} {name}'", t.text))?;
                    cursor.end_of_line("'{'")?;
                }
                joints.push(BvhJoint {
                    name,
                    parent: stack.last().map(|o| o.joint),
                    offset: DVec3::ZERO,
                    channels: Vec::new(),
                });
                stack.push(Open {
                    joint: joints.len() - 1,
                    has_offset: false,
                    has_channels: false,
                });
            }
            "End" => {
                let Some(open) = stack.last() else {
                    return Err(t.error("'End Site' outside a joint"));
                };
                let parent = open.joint;
                expect_word(cursor, "Site", "after 'End'")?;
                let rest = cursor.rest_of_line();
                match rest.as_slice() {
                    [] => {
                        expect_word(cursor, "{", "after 'End Site'")?;
                        cursor.end_of_line("'{'")?;
                    }
                    [b] if b.text == "{" => {}
                    [x, ..] => {
                        return Err(
                            x.error(format!("unexpected {} after 'End Site'", show(x.text)))
                        );
                    }
                }
                let of = format!("the End Site of '{}'", joints[parent].name);
                let keyword = cursor.expect(&format!("'OFFSET' in {of}"))?;
                if keyword.text != "OFFSET" {
                    return Err(keyword.error(format!(
                        "expected 'OFFSET' in {of}, found {}",
                        show(keyword.text)
                    )));
                }
                let offset = read_offset(cursor, &keyword, scale, &of)?;
                let close = cursor.expect(&format!("the closing '}}' of {of}"))?;
                if close.text != "}" {
                    return Err(close.error(format!(
                        "expected the closing '}}' of {of} (an End Site holds only an OFFSET), found {}",
                        show(close.text)
                    )));
                }
                end_sites.push(EndSite { parent, offset });
            }
            "OFFSET" => {
                let Some(open) = stack.last_mut() else {
                    return Err(t.error("OFFSET outside a joint"));
                };
                let name = &joints[open.joint].name;
                if open.has_offset {
                    return Err(t.error(format!("joint '{name}' has a second OFFSET")));
                }
                open.has_offset = true;
                let of = format!("joint '{name}'");
                let joint = open.joint;
                joints[joint].offset = read_offset(cursor, &t, scale, &of)?;
            }
            "CHANNELS" => {
                let Some(open) = stack.last_mut() else {
                    return Err(t.error("CHANNELS outside a joint"));
                };
                let joint = open.joint;
                let name = joints[joint].name.clone();
                if open.has_channels {
                    return Err(t.error(format!("joint '{name}' has a second CHANNELS line")));
                }
                open.has_channels = true;
                let count_token = cursor.expect(&format!("the channel count of '{name}'"))?;
                let count = count_token.usize(format_args!("the channel count of '{name}'"))?;
                let names = cursor.rest_of_line();
                if names.len() != count {
                    return Err(count_token.error(format!(
                        "CHANNELS of '{name}' announces {count} channels but names {}",
                        names.len()
                    )));
                }
                let mut channels = Vec::with_capacity(count);
                for n in names {
                    let c = Channel::from_name(n.text).ok_or_else(|| {
                        n.error(format!(
                            "unknown channel name {} for '{name}' (expected Xposition, Yposition, Zposition, Xrotation, Yrotation or Zrotation)",
                            show(n.text)
                        ))
                    })?;
                    channels.push(c);
                }
                joints[joint].channels = channels;
            }
            "}" => {
                let Some(open) = stack.pop() else {
                    return Err(t.error("'}' without an open joint"));
                };
                if !open.has_offset {
                    return Err(
                        t.error(format!("joint '{}' has no OFFSET", joints[open.joint].name))
                    );
                }
            }
            "MOTION" if stack.is_empty() => {
                cursor.end_of_line("MOTION")?;
                if joints.is_empty() {
                    return Err(t.error("the HIERARCHY has no ROOT"));
                }
                return Ok((joints, end_sites));
            }
            other => {
                return Err(t.error(if stack.is_empty() {
                    format!("expected 'ROOT' or 'MOTION', found {}", show(other))
                } else {
                    format!(
                        "expected OFFSET, CHANNELS, JOINT, End Site or '}}' in joint '{}', found {}",
                        joints[stack[stack.len() - 1].joint].name,
                        show(other)
                    )
                }));
            }
        }
    }
}

/// Parses BVH text (see the module documentation).
pub fn parse(input: &[u8], options: &BvhReadOptions) -> Result<Bvh> {
    let scale = options.scale;
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::invalid_parameter(
            "scale",
            format!("{scale} is not a positive number"),
        ));
    }
    let text = text::decode(FORMAT, input)?;
    let mut cursor = Cursor {
        lines: Lines::new(FORMAT, text, None),
        current: None,
    };
    let (joints, end_sites) = parse_hierarchy(&mut cursor, scale)?;
    let channel_count: usize = joints.iter().map(|j| j.channels.len()).sum();
    // Is each channel a position (scaled) or an angle?
    let is_position: Vec<bool> = joints
        .iter()
        .flat_map(|j| j.channels.iter().map(|c| !c.is_rotation()))
        .collect();

    let mut line = cursor
        .next_line()
        .ok_or_else(|| cursor.lines.end_error("the file ends before 'Frames:'"))?;
    let frames_word = line.expect("'Frames:'")?;
    if frames_word.text != "Frames:" {
        return Err(frames_word.error(format!(
            "expected 'Frames:', found {}",
            show(frames_word.text)
        )));
    }
    let frame_count = line.expect("the frame count")?.usize("the frame count")?;
    if let Some(t) = line.token() {
        return Err(t.error(format!("unexpected {} after the frame count", show(t.text))));
    }

    let mut line = cursor
        .next_line()
        .ok_or_else(|| cursor.lines.end_error("the file ends before 'Frame Time:'"))?;
    let (a, b) = (line.expect("'Frame Time:'")?, line.expect("'Frame Time:'"));
    let b = b?;
    if a.text != "Frame" || b.text != "Time:" {
        return Err(a.error(format!(
            "expected 'Frame Time:', found {} {}",
            show(a.text),
            show(b.text)
        )));
    }
    let ft = line.expect("the frame time")?;
    let frame_time = ft.finite_f64("the frame time")?;
    if frame_time <= 0.0 {
        return Err(ft.error(format!(
            "the frame time is {frame_time}; it must be positive"
        )));
    }
    if let Some(t) = line.token() {
        return Err(t.error(format!("unexpected {} after the frame time", show(t.text))));
    }

    let mut frames = Vec::with_capacity(text::capacity(
        frame_count.saturating_mul(channel_count),
        input.len(),
    ));
    let mut warnings = Vec::new();
    if channel_count > 0 {
        for f in 0..frame_count {
            let Some(mut row) = cursor.next_line() else {
                return Err(cursor.lines.end_error(format!(
                    "the file ends after {f} of the {frame_count} frames that 'Frames:' declares"
                )));
            };
            let found = row.remaining();
            if found != channel_count {
                return Err(row.error(format!(
                    "frame {f} has {found} values, but the hierarchy has {channel_count} channels"
                )));
            }
            for c in 0..channel_count {
                let t = row.expect("a channel value")?;
                let v = t.finite_f64(format_args!("channel {c} of frame {f}"))?;
                frames.push(if is_position[c] { v * scale } else { v });
            }
        }
    }
    let mut extra = 0usize;
    let mut first_extra = None;
    while let Some(l) = cursor.next_line() {
        first_extra.get_or_insert(l.number);
        extra += 1;
    }
    if let Some(at) = first_extra {
        warnings.push(format!(
            "the MOTION section has {extra} more rows than 'Frames: {frame_count}' declares (from line {at}); they were ignored"
        ));
    }
    let mut bvh = Bvh::new(joints, end_sites, frame_time, frames)?;
    if channel_count == 0 {
        // No channels: the frames hold no values and need no rows.
        bvh.frame_count = frame_count.min(MAX_EMPTY_FRAMES);
        if frame_count > MAX_EMPTY_FRAMES {
            warnings.push(format!(
                "'Frames: {frame_count}' with no channels: only {MAX_EMPTY_FRAMES} empty frames are kept"
            ));
        }
    }
    bvh.warnings = warnings;
    Ok(bvh)
}

/// Reads a `.bvh` file.
pub fn read(path: &Path, options: &BvhReadOptions) -> Result<Bvh> {
    parse(&read_bytes(path)?, options)
}

/// Writes `bvh` (see the module documentation).
pub fn write(w: &mut impl Write, bvh: &Bvh) -> Result<()> {
    let mut out = String::from("HIERARCHY\n");
    let n = bvh.joints.len();
    let mut children = vec![Vec::new(); n];
    for (i, j) in bvh.joints.iter().enumerate() {
        if let Some(p) = j.parent {
            children[p].push(i);
        }
    }
    let mut sites = vec![Vec::new(); n];
    for e in &bvh.end_sites {
        sites[e.parent].push(e.offset);
    }
    let vec3 = |v: DVec3| format!("{} {} {}", fmt_f64(v.x), fmt_f64(v.y), fmt_f64(v.z));
    // Depth-first, iteratively: `Enter(joint)` writes the header, `Leave` the close.
    enum Step {
        Enter(usize),
        Leave,
    }
    let mut stack: Vec<Step> = (0..n)
        .rev()
        .filter(|&i| bvh.joints[i].parent.is_none())
        .map(Step::Enter)
        .collect();
    let mut depth = 0usize;
    while let Some(step) = stack.pop() {
        match step {
            Step::Enter(i) => {
                let j = &bvh.joints[i];
                let pad = "\t".repeat(depth);
                let kind = if j.parent.is_none() { "ROOT" } else { "JOINT" };
                let _ = writeln!(out, "{pad}{kind} {}\n{pad}{{", j.name);
                let _ = writeln!(out, "{pad}\tOFFSET {}", vec3(j.offset));
                let names: Vec<&str> = j.channels.iter().map(|c| c.name()).collect();
                let _ = writeln!(out, "{pad}\tCHANNELS {} {}", names.len(), names.join(" "));
                for offset in &sites[i] {
                    let _ = writeln!(
                        out,
                        "{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {}\n{pad}\t}}",
                        vec3(*offset)
                    );
                }
                stack.push(Step::Leave);
                stack.extend(children[i].iter().rev().map(|&c| Step::Enter(c)));
                depth += 1;
            }
            Step::Leave => {
                depth -= 1;
                let _ = writeln!(out, "{}}}", "\t".repeat(depth));
            }
        }
    }
    let _ = writeln!(
        out,
        "MOTION\nFrames: {}\nFrame Time: {}",
        bvh.frame_count,
        fmt_f64(bvh.frame_time)
    );
    w.write_all(out.as_bytes()).map_err(stream_error)?;
    if bvh.channel_count > 0 {
        let mut row = String::new();
        for frame in bvh.frames.chunks_exact(bvh.channel_count) {
            row.clear();
            for (k, v) in frame.iter().enumerate() {
                if k > 0 {
                    row.push(' ');
                }
                row.push_str(&fmt_f64(*v));
            }
            row.push('\n');
            w.write_all(row.as_bytes()).map_err(stream_error)?;
        }
    }
    Ok(())
}

/// Writes `bvh` to a file; I/O errors name the path.
pub fn write_file(path: &Path, bvh: &Bvh) -> Result<()> {
    with_path(path, |w| write(w, bvh))
}

/// The local rotation of a joint from Euler channel values, for tests and tools: the
/// product of axis rotations in the given order (degrees).
pub fn euler_to_quat(axes: &[usize], degrees: &[f64]) -> Quat {
    axes.iter()
        .zip(degrees)
        .fold(DQuat::IDENTITY, |q, (&a, &d)| q * axis_rotation(a, d))
        .normalize()
        .as_quat()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_decomposition_inverts_composition_for_every_order() {
        let orders = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        for order in orders {
            for angles in [
                [10.0, 20.0, 30.0],
                [-170.0, 45.0, 120.0],
                [33.0, 90.0, 0.0],
                [5.0, -89.9, -60.0],
            ] {
                let q = axes_quat(&order, &angles);
                let back = euler_angles(q, &order).unwrap();
                let q2 = axes_quat(&order, &back);
                assert!(
                    q.dot(q2).abs() > 1.0 - 1e-12,
                    "order {order:?} angles {angles:?} -> {back:?}"
                );
            }
        }
    }

    fn axes_quat(axes: &[usize], deg: &[f64]) -> DQuat {
        axes.iter()
            .zip(deg)
            .fold(DQuat::IDENTITY, |q, (&a, &d)| q * axis_rotation(a, d))
    }
}
