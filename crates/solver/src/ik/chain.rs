//! Joint chains (and trees) for inverse kinematics, in f64.
//!
//! A [`Chain`] is a small forest of joints in topological order (every parent comes before
//! its children; a serial chain has `parent(i) = i - 1`). Joint `i` sits at `offset_i` in
//! its parent's frame (or in the chain's [`Frame`] base for a root) and rotates by
//!
//! ```text
//! L_i = R_rest,i * R(a_1, theta_1) * R(a_2, theta_2) * ...        (one factor per DOF)
//! W_i = W_parent * L_i,      p_i = p_parent + W_parent * offset_i
//! ```
//!
//! where `a_k` are the joint's local degree-of-freedom axes and `theta_k` its angles
//! (radians). A [`JointKind::Hinge`] has one axis; a [`JointKind::Ball`] has three, the
//! intrinsic Euler sequence of a [`glam::EulerRot`] (so `XYZ` is `Rx * Ry * Rz`), which
//! gives per-axis limits; a [`JointKind::Fixed`] joint does not move. Each angle has a
//! [`Limit`]: the feasible set is a box, and every solver projects onto it by clamping.
//!
//! Effectors are points fixed in a joint's frame (`p = p_j + W_j * offset`). The Jacobian
//! column of angle `theta_k` of joint `i` for an effector at `p` downstream of `i` is
//!
//! ```text
//! dp / dtheta_k = w_k x (p - p_i)
//! ```
//!
//! with `w_k` the world direction of the axis at the current pose (Orin and Schrader 1984;
//! Buss 2004, section 2). [`Chain::jacobian`] fills it; the tests check it against central
//! finite differences.
//!
//! Forward kinematics ([`Chain::update`]) runs in one pass over a cache held by the chain
//! and never allocates. [`Chain::from_skeleton`] builds a chain from a path of a
//! [`sinew_geometry::Skeleton`]; [`Chain::read_skeleton_pose`] and
//! [`Chain::write_skeleton_pose`] move poses between the two (f32 at that boundary).

use std::ops::Range;

use glam::{DQuat, DVec3, EulerRot, Quat, Vec3};
use sinew_geometry::{Skeleton, Transform};

use crate::error::{Error, Result};

/// Bounds of one joint angle, in radians (`min <= max`; infinite bounds mean free).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    /// Lower bound (radians).
    pub min: f64,
    /// Upper bound (radians).
    pub max: f64,
}

impl Default for Limit {
    fn default() -> Self {
        Limit::FREE
    }
}

impl Limit {
    /// No bound.
    pub const FREE: Limit = Limit {
        min: f64::NEG_INFINITY,
        max: f64::INFINITY,
    };

    /// Bounds in radians; `min <= max`, neither NaN.
    pub fn new(min: f64, max: f64) -> Result<Limit> {
        let limit = Limit { min, max };
        limit.check()?;
        Ok(limit)
    }

    /// Bounds in degrees.
    pub fn degrees(min: f64, max: f64) -> Result<Limit> {
        Limit::new(min.to_radians(), max.to_radians())
    }

    fn check(&self) -> Result<()> {
        if self.min.is_nan() || self.max.is_nan() || self.min > self.max {
            return Err(Error::invalid_parameter(
                "limit",
                format!(
                    "bounds must satisfy min <= max and not be NaN (got [{}, {}])",
                    self.min, self.max
                ),
            ));
        }
        Ok(())
    }

    /// `x` projected onto `[min, max]`.
    pub fn clamp(&self, x: f64) -> f64 {
        x.max(self.min).min(self.max)
    }

    /// Whether `min <= x <= max`.
    pub fn contains(&self, x: f64) -> bool {
        x >= self.min && x <= self.max
    }

    /// Whether both bounds are infinite.
    pub fn is_free(&self) -> bool {
        self.min == f64::NEG_INFINITY && self.max == f64::INFINITY
    }
}

/// How a joint rotates (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointKind {
    /// No degree of freedom.
    Fixed,
    /// One angle about `axis` (in the joint's rest frame; normalised by [`Chain::new`]).
    Hinge {
        /// Rotation axis in the joint's rest frame.
        axis: DVec3,
        /// Bounds of the angle.
        limit: Limit,
    },
    /// Three angles about the local axes of an intrinsic Tait-Bryan sequence (one of
    /// `XYZ`, `XZY`, `YXZ`, `YZX`, `ZXY`, `ZYX`), each with its own bounds (per-axis
    /// Euler limits, in the order of the sequence).
    Ball {
        /// The axis sequence.
        order: EulerRot,
        /// Bounds of the three angles, in sequence order.
        limits: [Limit; 3],
    },
}

impl JointKind {
    /// A free ball joint (intrinsic `XYZ`).
    pub fn ball() -> JointKind {
        JointKind::Ball {
            order: EulerRot::XYZ,
            limits: [Limit::FREE; 3],
        }
    }

    /// A free hinge about `axis`.
    pub fn hinge(axis: DVec3) -> JointKind {
        JointKind::Hinge {
            axis,
            limit: Limit::FREE,
        }
    }

    /// Number of angles: 0, 1 or 3.
    pub fn dof_count(&self) -> usize {
        match self {
            JointKind::Fixed => 0,
            JointKind::Hinge { .. } => 1,
            JointKind::Ball { .. } => 3,
        }
    }
}

/// The local axes of an intrinsic Tait-Bryan sequence, or `None` for the other
/// [`EulerRot`] variants.
fn euler_axes(order: EulerRot) -> Option<[DVec3; 3]> {
    let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
    Some(match order {
        EulerRot::XYZ => [x, y, z],
        EulerRot::XZY => [x, z, y],
        EulerRot::YXZ => [y, x, z],
        EulerRot::YZX => [y, z, x],
        EulerRot::ZXY => [z, x, y],
        EulerRot::ZYX => [z, y, x],
        _ => return None,
    })
}

/// One joint of [`Chain::new`].
#[derive(Clone, Debug, PartialEq)]
pub struct JointSpec {
    /// Name (for reports and the skeleton adapter).
    pub name: String,
    /// Parent joint, which must have a smaller index; `None` attaches to the chain base.
    pub parent: Option<usize>,
    /// Position in the parent's frame (metres).
    pub offset: DVec3,
    /// Rest rotation relative to the parent (applied before the DOF rotations).
    pub rest_rotation: DQuat,
    /// Degrees of freedom and limits.
    pub kind: JointKind,
}

impl JointSpec {
    /// A joint with the identity rest rotation.
    pub fn new(
        name: impl Into<String>,
        parent: Option<usize>,
        offset: DVec3,
        kind: JointKind,
    ) -> Self {
        JointSpec {
            name: name.into(),
            parent,
            offset,
            rest_rotation: DQuat::IDENTITY,
            kind,
        }
    }
}

/// A point fixed in a joint's frame whose position the solvers drive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Effector {
    /// The joint the point moves with.
    pub joint: usize,
    /// Position in that joint's frame (metres).
    pub offset: DVec3,
}

/// A rigid frame: a rotation, then a translation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Origin (metres).
    pub position: DVec3,
    /// Orientation (unit quaternion).
    pub rotation: DQuat,
}

impl Default for Frame {
    fn default() -> Self {
        Frame::IDENTITY
    }
}

impl Frame {
    /// The world frame.
    pub const IDENTITY: Frame = Frame {
        position: DVec3::ZERO,
        rotation: DQuat::IDENTITY,
    };

    /// A frame from its parts.
    pub fn new(position: DVec3, rotation: DQuat) -> Self {
        Frame { position, rotation }
    }

    /// `self * p`.
    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.position + self.rotation * p
    }
}

/// A joint chain or tree with its current pose and forward-kinematics cache (see the
/// module documentation).
#[derive(Clone, Debug)]
pub struct Chain {
    names: Vec<String>,
    parents: Vec<Option<usize>>,
    offsets: Vec<DVec3>,
    rest: Vec<DQuat>,
    kinds: Vec<JointKind>,
    /// Angles of joint `i`: `dof_start[i]..dof_start[i + 1]`.
    dof_start: Vec<usize>,
    dof_joint: Vec<usize>,
    dof_axis: Vec<DVec3>,
    limits: Vec<Limit>,
    angles: Vec<f64>,
    effectors: Vec<Effector>,
    /// Joints from a root down to each effector's joint.
    paths: Vec<Vec<usize>>,
    /// `moves[e * joints + j]`: joint `j` is on effector `e`'s path.
    moves: Vec<bool>,
    base: Frame,
    /// Skeleton joint of each chain joint, when built by [`Chain::from_skeleton`].
    skeleton_joints: Vec<usize>,
    /// Uniform scale of the skeleton above each chain joint's parent (1 otherwise).
    skeleton_scale: Vec<f64>,
    // Forward-kinematics cache.
    position: Vec<DVec3>,
    rotation: Vec<DQuat>,
    dof_axis_world: Vec<DVec3>,
    effector_position: Vec<DVec3>,
}

fn non_finite(what: &'static str, index: usize) -> Error {
    Error::NonFinite { what, index }
}

impl Chain {
    /// A chain from joints in topological order and at least one effector. Checks: at
    /// least one joint and one degree of freedom, parents before children, finite
    /// offsets and rest rotations (normalised), non-zero hinge axes (normalised), valid
    /// limits, Tait-Bryan ball orders, effectors on existing joints, and a non-zero length
    /// from the top of every effector's path to the effector. Angles start at zero,
    /// clamped into their limits.
    pub fn new(base: Frame, joints: Vec<JointSpec>, effectors: Vec<Effector>) -> Result<Chain> {
        let n = joints.len();
        if n == 0 {
            return Err(Error::invalid_parameter(
                "joints",
                "a chain needs at least one joint",
            ));
        }
        check_frame(&base, "base")?;
        let mut names = Vec::with_capacity(n);
        let mut parents = Vec::with_capacity(n);
        let mut offsets = Vec::with_capacity(n);
        let mut rest = Vec::with_capacity(n);
        let mut kinds = Vec::with_capacity(n);
        let mut dof_start = Vec::with_capacity(n + 1);
        let mut dof_joint = Vec::new();
        let mut dof_axis = Vec::new();
        let mut limits = Vec::new();
        dof_start.push(0);
        for (i, spec) in joints.into_iter().enumerate() {
            if let Some(p) = spec.parent
                && p >= i
            {
                return Err(Error::invalid_parameter(
                    "joints",
                    format!(
                        "joint {i} ('{}') has parent {p}; parents must come first",
                        spec.name
                    ),
                ));
            }
            if !spec.offset.is_finite() {
                return Err(non_finite("joint offset", i));
            }
            let len = spec.rest_rotation.length();
            if !spec.rest_rotation.is_finite() || len.is_nan() || len <= 0.0 {
                return Err(Error::invalid_parameter(
                    "rest_rotation",
                    format!(
                        "joint {i} ('{}') has a non-finite or zero quaternion",
                        spec.name
                    ),
                ));
            }
            let kind = match spec.kind {
                JointKind::Fixed => JointKind::Fixed,
                JointKind::Hinge { axis, limit } => {
                    let l = axis.length();
                    if !axis.is_finite() || l.is_nan() || l <= 0.0 {
                        return Err(Error::invalid_parameter(
                            "axis",
                            format!(
                                "joint {i} ('{}') has a zero or non-finite hinge axis",
                                spec.name
                            ),
                        ));
                    }
                    limit.check()?;
                    let axis = axis / l;
                    dof_axis.push(axis);
                    limits.push(limit);
                    dof_joint.push(i);
                    JointKind::Hinge { axis, limit }
                }
                JointKind::Ball { order, limits: l } => {
                    let Some(axes) = euler_axes(order) else {
                        return Err(Error::invalid_parameter(
                            "order",
                            format!(
                                "joint {i} ('{}'): a ball joint needs an intrinsic three-axis order (XYZ, XZY, YXZ, YZX, ZXY, ZYX), got {order:?}",
                                spec.name
                            ),
                        ));
                    };
                    for k in 0..3 {
                        l[k].check()?;
                        dof_axis.push(axes[k]);
                        limits.push(l[k]);
                        dof_joint.push(i);
                    }
                    JointKind::Ball { order, limits: l }
                }
            };
            names.push(spec.name);
            parents.push(spec.parent);
            offsets.push(spec.offset);
            rest.push(spec.rest_rotation / len);
            kinds.push(kind);
            dof_start.push(dof_axis.len());
        }
        let dofs = dof_axis.len();
        if dofs == 0 {
            return Err(Error::invalid_parameter(
                "joints",
                "a chain needs at least one degree of freedom (every joint is Fixed)",
            ));
        }
        if effectors.is_empty() {
            return Err(Error::invalid_parameter(
                "effectors",
                "a chain needs at least one effector",
            ));
        }
        let mut paths = Vec::with_capacity(effectors.len());
        let mut moves = vec![false; effectors.len() * n];
        for (e, eff) in effectors.iter().enumerate() {
            if eff.joint >= n {
                return Err(Error::invalid_parameter(
                    "effectors",
                    format!("effector {e} names joint {} of {n}", eff.joint),
                ));
            }
            if !eff.offset.is_finite() {
                return Err(non_finite("effector offset", e));
            }
            let mut path = vec![eff.joint];
            let mut j = eff.joint;
            while let Some(p) = parents[j] {
                path.push(p);
                j = p;
            }
            path.reverse();
            // Length from the top joint of the path (whose position does not move) to
            // the effector: the lever arms the rotations act on.
            let length: f64 =
                path[1..].iter().map(|&j| offsets[j].length()).sum::<f64>() + eff.offset.length();
            if length.is_nan() || length <= 0.0 {
                return Err(Error::invalid_parameter(
                    "joints",
                    format!(
                        "the chain from joint {} to effector {e} has zero length",
                        path[0]
                    ),
                ));
            }
            for &j in &path {
                moves[e * n + j] = true;
            }
            paths.push(path);
        }
        let angles = limits.iter().map(|l| l.clamp(0.0)).collect();
        let mut chain = Chain {
            names,
            parents,
            offsets,
            rest,
            kinds,
            dof_start,
            dof_joint,
            dof_axis,
            limits,
            angles,
            paths,
            moves,
            base,
            skeleton_joints: Vec::new(),
            skeleton_scale: Vec::new(),
            position: vec![DVec3::ZERO; n],
            rotation: vec![DQuat::IDENTITY; n],
            dof_axis_world: vec![DVec3::ZERO; dofs],
            effector_position: vec![DVec3::ZERO; effectors.len()],
            effectors,
        };
        chain.update();
        Ok(chain)
    }

    /// A serial chain along `offsets` (joint `i + 1` at `offsets[i + 1]` from joint `i`,
    /// joint 0 at `offsets[0]` from the base) with the tip effector at `tip` in the last
    /// joint's frame.
    pub fn serial(
        base: Frame,
        offsets: &[DVec3],
        kinds: &[JointKind],
        tip: DVec3,
    ) -> Result<Chain> {
        if offsets.len() != kinds.len() {
            return Err(Error::DimensionMismatch {
                what: "joint kinds",
                expected: offsets.len(),
                got: kinds.len(),
            });
        }
        let joints = offsets
            .iter()
            .zip(kinds)
            .enumerate()
            .map(|(i, (&o, &k))| JointSpec::new(format!("joint{i}"), i.checked_sub(1), o, k))
            .collect::<Vec<_>>();
        let last = joints.len().saturating_sub(1);
        Chain::new(
            base,
            joints,
            vec![Effector {
                joint: last,
                offset: tip,
            }],
        )
    }

    /// A chain over the skeleton path from `root` down to `tip` (both included), in the
    /// skeleton's rest pose, with one effector at `tip`'s origin. `kind(skeleton_joint,
    /// name)` gives each joint's degrees of freedom; the tip joint's rotation cannot move
    /// its own origin, so give it [`JointKind::Fixed`] unless later effectors need it.
    /// The base is the rest world frame of `root`'s parent. Skeleton scales must be
    /// uniform along the path and above it (they are folded into the offsets).
    pub fn from_skeleton(
        skeleton: &Skeleton,
        root: usize,
        tip: usize,
        mut kind: impl FnMut(usize, &str) -> JointKind,
    ) -> Result<Chain> {
        let path = skeleton.chain(root, tip).ok_or_else(|| {
            Error::invalid_parameter(
                "root",
                format!("joint {root} is not `tip` ({tip}) or an ancestor of it (or out of range)"),
            )
        })?;
        let rest = skeleton.rest_local();
        let (base, base_scale) = ancestor_frame(skeleton, rest, root)?;
        let mut joints = Vec::with_capacity(path.len());
        let mut scales = Vec::with_capacity(path.len());
        let mut scale = base_scale;
        for (i, &j) in path.iter().enumerate() {
            let t = rest[j];
            let name = skeleton.name(j).unwrap_or("").to_string();
            scales.push(scale);
            joints.push(JointSpec {
                kind: kind(j, &name),
                name,
                parent: i.checked_sub(1),
                offset: to_dvec3(t.translation) * scale,
                rest_rotation: to_dquat(t.rotation),
            });
            scale *= uniform_scale(t.scale, j)?;
        }
        let mut chain = Chain::new(
            base,
            joints,
            vec![Effector {
                joint: path.len() - 1,
                offset: DVec3::ZERO,
            }],
        )?;
        chain.skeleton_joints = path;
        chain.skeleton_scale = scales;
        Ok(chain)
    }

    /// Sets the base frame and the angles from a skeleton pose (`local`, one transform per
    /// skeleton joint), for a chain built by [`Chain::from_skeleton`]: each joint's
    /// rotation relative to its rest rotation is decomposed into the joint's angles
    /// (clamped into the limits; a hinge keeps the twist about its axis), its translation
    /// becomes the offset. Allocation-free.
    pub fn read_skeleton_pose(&mut self, skeleton: &Skeleton, local: &[Transform]) -> Result<()> {
        self.check_skeleton(skeleton, local.len())?;
        let root = self.skeleton_joints[0];
        let (base, base_scale) = ancestor_frame(skeleton, local, root)?;
        self.base = base;
        let mut scale = base_scale;
        for i in 0..self.joint_count() {
            let j = self.skeleton_joints[i];
            let t = local[j];
            if !t.is_finite() {
                return Err(non_finite("skeleton pose", j));
            }
            self.offsets[i] = to_dvec3(t.translation) * scale;
            self.skeleton_scale[i] = scale;
            scale *= uniform_scale(t.scale, j)?;
            let relative = self.rest[i].inverse() * to_dquat(t.rotation).normalize();
            self.set_relative_rotation(i, relative);
        }
        self.update();
        Ok(())
    }

    /// Writes the chain joints' local rotations (`R_rest * R(angles)`) into a skeleton
    /// pose, for a chain built by [`Chain::from_skeleton`]; other joints and the
    /// translations and scales are left as they are. Allocation-free.
    pub fn write_skeleton_pose(&self, skeleton: &Skeleton, local: &mut [Transform]) -> Result<()> {
        self.check_skeleton(skeleton, local.len())?;
        for i in 0..self.joint_count() {
            let q = self.local_rotation(i);
            local[self.skeleton_joints[i]].rotation =
                Quat::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32).normalize();
        }
        Ok(())
    }

    /// Skeleton joint of each chain joint (empty unless built by [`Chain::from_skeleton`]).
    pub fn skeleton_joints(&self) -> &[usize] {
        &self.skeleton_joints
    }

    fn check_skeleton(&self, skeleton: &Skeleton, len: usize) -> Result<()> {
        if self.skeleton_joints.is_empty() {
            return Err(Error::invalid_parameter(
                "chain",
                "the chain was not built from a skeleton",
            ));
        }
        if len != skeleton.joint_count() {
            return Err(Error::DimensionMismatch {
                what: "skeleton pose",
                expected: skeleton.joint_count(),
                got: len,
            });
        }
        if self.skeleton_joints.iter().any(|&j| j >= len) {
            return Err(Error::invalid_parameter(
                "skeleton",
                "the skeleton has fewer joints than the one the chain was built from",
            ));
        }
        Ok(())
    }

    /// Number of joints.
    pub fn joint_count(&self) -> usize {
        self.parents.len()
    }

    /// Number of angles (degrees of freedom).
    pub fn dof_count(&self) -> usize {
        self.angles.len()
    }

    /// Number of effectors.
    pub fn effector_count(&self) -> usize {
        self.effectors.len()
    }

    /// Joint names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Parent of `joint` (`None` for a root or out of range).
    pub fn parent(&self, joint: usize) -> Option<usize> {
        self.parents.get(joint).copied().flatten()
    }

    /// Kind of `joint`.
    pub fn kind(&self, joint: usize) -> Option<&JointKind> {
        self.kinds.get(joint)
    }

    /// Offset of `joint` in its parent's frame.
    pub fn offset(&self, joint: usize) -> Option<DVec3> {
        self.offsets.get(joint).copied()
    }

    /// The angle indices of `joint`.
    pub fn dof_range(&self, joint: usize) -> Range<usize> {
        self.dof_start[joint]..self.dof_start[joint + 1]
    }

    /// The joint that angle `dof` belongs to.
    pub fn dof_joint(&self, dof: usize) -> usize {
        self.dof_joint[dof]
    }

    /// Bounds of every angle.
    pub fn limits(&self) -> &[Limit] {
        &self.limits
    }

    /// Current angles (radians).
    pub fn angles(&self) -> &[f64] {
        &self.angles
    }

    /// Sets all angles (clamped into their limits) and updates the forward kinematics.
    pub fn set_angles(&mut self, angles: &[f64]) -> Result<()> {
        if angles.len() != self.angles.len() {
            return Err(Error::DimensionMismatch {
                what: "angles",
                expected: self.angles.len(),
                got: angles.len(),
            });
        }
        if let Some(i) = angles.iter().position(|a| !a.is_finite()) {
            return Err(non_finite("angles", i));
        }
        for ((a, &v), l) in self.angles.iter_mut().zip(angles).zip(&self.limits) {
            *a = l.clamp(v);
        }
        self.update();
        Ok(())
    }

    /// The effectors.
    pub fn effectors(&self) -> &[Effector] {
        &self.effectors
    }

    /// Joints from a root down to effector `e`'s joint.
    pub fn path(&self, effector: usize) -> &[usize] {
        &self.paths[effector]
    }

    /// Whether joint `joint` moves effector `effector` (it lies on its path).
    pub fn moves(&self, effector: usize, joint: usize) -> bool {
        self.moves[effector * self.joint_count() + joint]
    }

    /// Distance the chain can reach from the top of effector `e`'s path: the sum of the
    /// bone lengths along it (the largest possible distance from that joint).
    pub fn reach(&self, effector: usize) -> f64 {
        let path = &self.paths[effector];
        path[1..]
            .iter()
            .map(|&j| self.offsets[j].length())
            .sum::<f64>()
            + self.effectors[effector].offset.length()
    }

    /// The base frame that root joints hang from.
    pub fn base(&self) -> Frame {
        self.base
    }

    /// Moves the base (a character's pelvis, a moving shoulder) and updates the forward
    /// kinematics.
    pub fn set_base(&mut self, base: Frame) -> Result<()> {
        check_frame(&base, "base")?;
        self.base = Frame::new(base.position, base.rotation.normalize());
        self.update();
        Ok(())
    }

    /// World position of `joint` (from the last forward-kinematics update).
    pub fn joint_position(&self, joint: usize) -> DVec3 {
        self.position[joint]
    }

    /// World positions of all joints.
    pub fn joint_positions(&self) -> &[DVec3] {
        &self.position
    }

    /// World rotation of `joint` (after its own angles).
    pub fn joint_rotation(&self, joint: usize) -> DQuat {
        self.rotation[joint]
    }

    /// World position of effector `e`.
    pub fn effector_position(&self, effector: usize) -> DVec3 {
        self.effector_position[effector]
    }

    /// World positions of all effectors.
    pub fn effector_positions(&self) -> &[DVec3] {
        &self.effector_position
    }

    /// World direction of angle `dof`'s axis at the current pose.
    pub fn dof_axis_world(&self, dof: usize) -> DVec3 {
        self.dof_axis_world[dof]
    }

    /// Local rotation of `joint`: `R_rest * R(a_1, theta_1) * ...`.
    pub fn local_rotation(&self, joint: usize) -> DQuat {
        let mut q = self.rest[joint];
        for d in self.dof_range(joint) {
            q *= DQuat::from_axis_angle(self.dof_axis[d], self.angles[d]);
        }
        q
    }

    /// Forward kinematics: joint and effector positions, joint rotations and world axes
    /// from the current angles and base (see the module documentation). Allocation-free.
    pub fn update(&mut self) {
        for i in 0..self.joint_count() {
            self.update_joint(i);
        }
        self.update_effectors();
    }

    /// Forward kinematics of one joint from its parent's cached frame.
    pub(crate) fn update_joint(&mut self, i: usize) {
        let (pp, pr) = match self.parents[i] {
            Some(p) => (self.position[p], self.rotation[p]),
            None => (self.base.position, self.base.rotation),
        };
        self.position[i] = pp + pr * self.offsets[i];
        let mut r = pr * self.rest[i];
        for d in self.dof_start[i]..self.dof_start[i + 1] {
            self.dof_axis_world[d] = r * self.dof_axis[d];
            r *= DQuat::from_axis_angle(self.dof_axis[d], self.angles[d]);
        }
        self.rotation[i] = r.normalize();
    }

    pub(crate) fn update_effectors(&mut self) {
        for (e, eff) in self.effectors.iter().enumerate() {
            self.effector_position[e] =
                self.position[eff.joint] + self.rotation[eff.joint] * eff.offset;
        }
    }

    /// Mutable angles for the solvers (which clamp and update themselves).
    pub(crate) fn angles_mut(&mut self) -> &mut [f64] {
        &mut self.angles
    }

    /// Mutable angles with their limits.
    pub(crate) fn angles_and_limits_mut(&mut self) -> (&mut [f64], &[Limit]) {
        (&mut self.angles, &self.limits)
    }

    /// Sets joint `i`'s angles so that its rotation relative to the rest rotation is as
    /// close to `relative` as its kind allows: a ball joint takes the Euler decomposition
    /// of `relative`, a hinge the twist of `relative` about its axis (swing-twist
    /// decomposition, `theta = 2 atan2(q_v . a, q_w)`). Each angle is moved by whole turns
    /// to the value nearest its current one, then clamped. Does not update the cache.
    pub(crate) fn set_relative_rotation(&mut self, i: usize, relative: DQuat) {
        let start = self.dof_start[i];
        match self.kinds[i] {
            JointKind::Fixed => {}
            JointKind::Hinge { axis, limit } => {
                let q = relative;
                let theta = 2.0 * f64::atan2(DVec3::new(q.x, q.y, q.z).dot(axis), q.w);
                self.angles[start] = limit.clamp(nearest_turn(theta, self.angles[start]));
            }
            JointKind::Ball { order, limits } => {
                let (a, b, c) = relative.to_euler(order);
                for (k, v) in [a, b, c].into_iter().enumerate() {
                    let cur = self.angles[start + k];
                    self.angles[start + k] = limits[k].clamp(nearest_turn(v, cur));
                }
            }
        }
    }

    /// Sets joint `i`'s angles so that its world rotation is as close to `world` as its
    /// kind allows (see [`Chain::set_relative_rotation`]), using the cached frame of its
    /// parent, and updates joint `i`'s cache entry (not its descendants').
    pub(crate) fn set_world_rotation(&mut self, i: usize, world: DQuat) {
        let parent = match self.parents[i] {
            Some(p) => self.rotation[p],
            None => self.base.rotation,
        };
        let relative = (parent * self.rest[i]).inverse() * world;
        self.set_relative_rotation(i, relative.normalize());
        self.update_joint(i);
    }

    /// The Jacobian of all effector positions with respect to all angles, row-major,
    /// `3 * effector_count` rows by `dof_count` columns (rows `3e..3e + 3` are effector
    /// `e`'s x, y, z), at the current pose: `w_k x (p_e - p_joint(k))` where the joint
    /// moves the effector, 0 elsewhere. Allocation-free.
    pub fn jacobian(&self, out: &mut [f64]) -> Result<()> {
        let rows = 3 * self.effector_count();
        let cols = self.dof_count();
        if out.len() != rows * cols {
            return Err(Error::DimensionMismatch {
                what: "jacobian buffer",
                expected: rows * cols,
                got: out.len(),
            });
        }
        self.jacobian_weighted(None, out);
        Ok(())
    }

    /// [`Chain::jacobian`] with effector rows scaled by `scale[e]` (square roots of the
    /// weights), buffer size already checked.
    pub(crate) fn jacobian_weighted(&self, scale: Option<&[f64]>, out: &mut [f64]) {
        let cols = self.dof_count();
        let n = self.joint_count();
        for e in 0..self.effector_count() {
            let s = scale.map_or(1.0, |s| s[e]);
            let p = self.effector_position[e];
            for d in 0..cols {
                let j = self.dof_joint[d];
                let col = if s != 0.0 && self.moves[e * n + j] {
                    self.dof_axis_world[d].cross(p - self.position[j]) * s
                } else {
                    DVec3::ZERO
                };
                out[(3 * e) * cols + d] = col.x;
                out[(3 * e + 1) * cols + d] = col.y;
                out[(3 * e + 2) * cols + d] = col.z;
            }
        }
    }
}

/// The smallest rotation taking unit vector `from` onto unit vector `to`:
/// `q = normalize(1 + from . to, from x to)`, accurate for nearly parallel vectors (a
/// rotation of 1e-8 rad is kept, not rounded to the identity); a half turn about a
/// perpendicular axis for opposite vectors.
pub(crate) fn rotation_arc(from: DVec3, to: DVec3) -> DQuat {
    let dot = from.dot(to);
    let cross = from.cross(to);
    if 1.0 + dot <= 1e-15 && cross.length() <= 1e-7 {
        return DQuat::from_axis_angle(from.any_orthonormal_vector(), std::f64::consts::PI);
    }
    DQuat::from_xyzw(cross.x, cross.y, cross.z, 1.0 + dot).normalize()
}

/// `theta` plus the whole number of turns that brings it nearest `current`.
fn nearest_turn(theta: f64, current: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    theta + ((current - theta) / tau).round() * tau
}

fn check_frame(frame: &Frame, what: &'static str) -> Result<()> {
    if !frame.position.is_finite() || !frame.rotation.is_finite() {
        return Err(non_finite(what, 0));
    }
    if frame.rotation.length().is_nan() || frame.rotation.length() <= 0.0 {
        return Err(Error::invalid_parameter(what, "zero rotation quaternion"));
    }
    Ok(())
}

fn to_dvec3(v: Vec3) -> DVec3 {
    v.as_dvec3()
}

fn to_dquat(q: Quat) -> DQuat {
    DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64)
}

/// The common factor of a uniform scale (relative spread below 1e-5), or an error.
fn uniform_scale(s: Vec3, joint: usize) -> Result<f64> {
    let s = to_dvec3(s);
    let mean = (s.x + s.y + s.z) / 3.0;
    let spread = (s.x - mean)
        .abs()
        .max((s.y - mean).abs())
        .max((s.z - mean).abs());
    if mean.is_nan() || mean <= 0.0 || spread > 1e-5 * mean {
        return Err(Error::invalid_parameter(
            "skeleton",
            format!(
                "joint {joint} has a non-uniform or non-positive scale {s:?}; IK chains need uniform scales"
            ),
        ));
    }
    Ok(mean)
}

/// World frame and accumulated uniform scale of `joint`'s parent under pose `local`
/// (identity for a root). Walks up the ancestors without allocating.
fn ancestor_frame(skeleton: &Skeleton, local: &[Transform], joint: usize) -> Result<(Frame, f64)> {
    // W_parent = L_a1 * L_a2 * ... * L_parent, composed from the parent upwards.
    let mut position = DVec3::ZERO;
    let mut rotation = DQuat::IDENTITY;
    let mut scale = 1.0;
    let mut j = skeleton.parent(joint);
    while let Some(a) = j {
        let t = local[a];
        if !t.is_finite() {
            return Err(non_finite("skeleton pose", a));
        }
        let s = uniform_scale(t.scale, a)?;
        let r = to_dquat(t.rotation).normalize();
        // (T_a R_a s_a) * (position, rotation, scale)
        position = to_dvec3(t.translation) + r * (position * s);
        rotation = r * rotation;
        scale *= s;
        j = skeleton.parent(a);
    }
    Ok((Frame::new(position, rotation.normalize()), scale))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ball_angles_follow_glam_intrinsic_order() {
        // The DOF axes must compose exactly as glam's from_euler, so that to_euler is the
        // inverse the solvers rely on.
        for order in [
            EulerRot::XYZ,
            EulerRot::XZY,
            EulerRot::YXZ,
            EulerRot::YZX,
            EulerRot::ZXY,
            EulerRot::ZYX,
        ] {
            let axes = euler_axes(order).unwrap();
            let (a, b, c) = (0.3, -0.7, 1.1);
            let ours = DQuat::from_axis_angle(axes[0], a)
                * DQuat::from_axis_angle(axes[1], b)
                * DQuat::from_axis_angle(axes[2], c);
            let glam = DQuat::from_euler(order, a, b, c);
            assert!(ours.dot(glam).abs() > 1.0 - 1e-14, "{order:?}");
            let (x, y, z) = ours.to_euler(order);
            assert!((x - a).abs() < 1e-12 && (y - b).abs() < 1e-12 && (z - c).abs() < 1e-12);
        }
    }

    #[test]
    fn nearest_turn_picks_the_closest_equivalent_angle() {
        let tau = std::f64::consts::TAU;
        assert!((nearest_turn(-3.0, 3.2) - (-3.0 + tau)).abs() < 1e-15);
        assert!((nearest_turn(0.5, 0.4) - 0.5).abs() < 1e-15);
    }
}
