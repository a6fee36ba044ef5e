//! Retargeting: a clip of one skeleton played by another that differs in joint names and
//! count, proportions, rest pose, up axis and units.
//!
//! # The method
//!
//! Write `R_j(t)` for the world rotation of joint `j` at time `t` and `R_j^0` for its
//! rest world rotation, `p_j` for world positions, `S` for source joints and `T` for
//! target joints, and `C` for the rotation that carries the source's world frame into the
//! target's (the smallest rotation taking the source's up axis onto the target's; the
//! identity when both are the same).
//!
//! 1. **Bone directions.** A joint's rest bone directions point from the joint to its
//!    mapped children: for each child, the first joint down its branch that is mapped
//!    and not at the joint's own position (zero-length bones such as CMU's `LHipJoint`
//!    are looked through), paired with that joint's partner in the other skeleton. A
//!    joint without mapped children takes its parent's alignment below.
//! 2. **Rest alignment.** For a target joint `t` mapped to a source joint `s` with one
//!    bone direction, `A_t = arc(A_p d_t, C d_s) A_p`: the alignment `A_p` of its nearest
//!    aligned ancestor, then the smallest rotation taking the target's rest bone
//!    direction so turned onto the source's, carried into the target frame. It absorbs
//!    the difference of the two rest poses (a T-pose against an A-pose) whatever they
//!    are, and a spine above hips that turned to face the source's way turns with them
//!    (with `A_p = I`, the plain smallest rotation `arc(d_t, C d_s)`). A branching joint (the hips with a spine and two legs, the chest with the
//!    arms) has several directions `d_t^i`, `d_s^i`, which fix its twist too (which way
//!    the body faces): `A_t` is the rotation that best takes all of them onto the
//!    source's, maximizing `sum_i (C d_s^i) . (A d_t^i)` (Wahba's problem; Kabsch 1976),
//!    the rotation nearest to `sum_i (C d_s^i) (d_t^i)^T`. For one direction, or
//!    directions along one line, it is the smallest rotation above.
//! 3. **Pose.** The source bone's world rotation relative to its rest,
//!    `Delta_s(t) = R_s(t) (R_s^0)^-1`, is carried into the target frame and applied
//!    through the alignment:
//!
//!    ```text
//!    R_t(t) = C Delta_s(t) C^-1  A_t  R_t^0
//!    ```
//!
//!    so the target bone points where the source bone points,
//!    `R_t(t) (R_t^0)^-1 d_t = C Delta_s(t) d_s`, and the twist about the bone follows the
//!    source. Unmapped target joints keep their rest local rotation (they follow their
//!    parent). Local rotations are `(R_parent)^-1 R_t`; local translations stay the
//!    target's, so bone lengths stay the target's.
//! 4. **Root motion.** The root (the target joint mapped to the source's root) follows
//!    the source root's world position, scaled by the ratio of leg lengths
//!    `r = l_T / l_S` and carried into the target frame: `p_root(t) = r C p_S(t)`. The
//!    source's world origin (the floor of a motion capture) goes to the target's, so
//!    feet on the floor stay on the floor as far as the legs' proportions agree, and the
//!    root's path from its first position is the source's, scaled by `r` and turned by
//!    `C`. The leg length is the rest length of the bone chain from the root to the
//!    lowest joint along the up axis (the sole of a foot), in each skeleton's own units,
//!    so centimetres against metres come out of the ratio too.
//!
//! # Up axes
//!
//! glTF is +Y up (glTF 2.0 section 3.4); for BVH and TGF the up axis is given
//! ([`RetargetOptions::source_up`], [`RetargetOptions::target_up`]) or detected from the
//! rest pose: the signed coordinate axis closest to the direction from the hips to the
//! head ([`detect_up`]).
//!
//! # Joint maps
//!
//! A map pairs source joint names with target joint names
//! ([`JointMap::from_json`]: `{"Hips": "mixamorig:Hips", ...}`). Without one, both
//! skeletons' naming schemes are recognised ([`NamingScheme::detect`]) and joints with
//! the same canonical role are paired; then joints with the same name, a `prefix:`
//! aside, are paired too.

use glam::{DMat3, Quat, Vec3};
use sinew_geometry::clip::Clip;
use sinew_geometry::curve::{Interpolation, Track};
use sinew_geometry::{Skeleton, Transform};

use super::naming::{HumanJoint, NamingScheme};
use crate::error::{Error, Result};
use crate::linalg::rotation::closest_rotation;

/// A signed coordinate axis, as the command line writes it (`x`, `-y`, `+z`, ...).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    /// +X.
    X,
    /// +Y.
    Y,
    /// +Z.
    Z,
    /// -X.
    NegX,
    /// -Y.
    NegY,
    /// -Z.
    NegZ,
}

impl Axis {
    /// The unit vector.
    pub fn vector(self) -> Vec3 {
        match self {
            Axis::X => Vec3::X,
            Axis::Y => Vec3::Y,
            Axis::Z => Vec3::Z,
            Axis::NegX => Vec3::NEG_X,
            Axis::NegY => Vec3::NEG_Y,
            Axis::NegZ => Vec3::NEG_Z,
        }
    }

    /// The signed axis closest to `v` (the largest component in magnitude).
    pub fn closest(v: Vec3) -> Axis {
        let a = v.abs();
        if a.x >= a.y && a.x >= a.z {
            if v.x >= 0.0 { Axis::X } else { Axis::NegX }
        } else if a.y >= a.z {
            if v.y >= 0.0 { Axis::Y } else { Axis::NegY }
        } else if v.z >= 0.0 {
            Axis::Z
        } else {
            Axis::NegZ
        }
    }

    /// The name the command line takes.
    pub fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
            Axis::NegX => "-x",
            Axis::NegY => "-y",
            Axis::NegZ => "-z",
        }
    }
}

impl std::str::FromStr for Axis {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        Ok(match s.trim().to_ascii_lowercase().as_str() {
            "x" | "+x" => Axis::X,
            "y" | "+y" => Axis::Y,
            "z" | "+z" => Axis::Z,
            "-x" => Axis::NegX,
            "-y" => Axis::NegY,
            "-z" => Axis::NegZ,
            other => {
                return Err(Error::invalid_parameter(
                    "axis",
                    format!("{other:?} is not an axis (x, y, z, -x, -y or -z)"),
                ));
            }
        })
    }
}

/// Source joint names paired with target joint names.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct JointMap {
    /// `(source name, target name)` pairs, in the order given.
    pub pairs: Vec<(String, String)>,
}

impl JointMap {
    /// A map from JSON: one object whose keys are source joint names and whose values are
    /// target joint names (`{"Hips": "mixamorig:Hips"}`).
    pub fn from_json(text: &str) -> Result<Self> {
        let value: serde_json::Value = serde_json::from_str(text).map_err(|error| {
            Error::invalid_parameter("map", format!("the joint map is not JSON: {error}"))
        })?;
        let object = value.as_object().ok_or_else(|| {
            Error::invalid_parameter(
                "map",
                "the joint map must be one JSON object of source name to target name",
            )
        })?;
        let mut pairs = Vec::with_capacity(object.len());
        for (source, target) in object {
            let target = target.as_str().ok_or_else(|| {
                Error::invalid_parameter(
                    "map",
                    format!("the target of {source:?} must be a joint name (a string)"),
                )
            })?;
            pairs.push((source.clone(), target.to_owned()));
        }
        Ok(JointMap { pairs })
    }
}

/// How to retarget.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RetargetOptions {
    /// The joint map; `None` pairs joints by naming scheme and by equal names.
    pub map: Option<JointMap>,
    /// The source's up axis; `None` detects it from the rest pose.
    pub source_up: Option<Axis>,
    /// The target's up axis; `None` detects it from the rest pose.
    pub target_up: Option<Axis>,
}

/// Where an up axis came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpSource {
    /// Given by the caller (the format defines it, or the user said so).
    Given,
    /// Detected from the rest pose, hips towards head.
    Detected,
}

/// What [`Retargeter::new`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct RetargetReport {
    /// `(source joint, target joint)` indices of the mapped joints, in target order.
    pub pairs: Vec<(usize, usize)>,
    /// Target joints left at rest (no source joint maps to them).
    pub unmapped_target: Vec<usize>,
    /// The source's and the target's naming schemes, when pairing used them.
    pub schemes: (Option<NamingScheme>, Option<NamingScheme>),
    /// The root's leg-length ratio `l_T / l_S` that scales the root's motion.
    pub leg_ratio: f32,
    /// The legs' lengths `(l_S, l_T)` in each skeleton's units.
    pub leg_lengths: (f32, f32),
    /// The up axes and where they came from.
    pub source_up: (Axis, UpSource),
    /// The target's up axis and where it came from.
    pub target_up: (Axis, UpSource),
}

/// A prepared source-to-target retargeting (see the module documentation).
#[derive(Clone, Debug)]
pub struct Retargeter {
    source: Skeleton,
    target: Skeleton,
    /// For each target joint, its source joint.
    source_of: Vec<Option<usize>>,
    /// `A_t R_t^0` for each mapped target joint (identity for the others).
    aligned_rest: Vec<Quat>,
    /// `(R_s^0)^-1` for each source joint.
    source_rest_inverse: Vec<Quat>,
    /// `C`, source world to target world.
    frame: Quat,
    /// The target's root (mapped to the source's root) and the source's root.
    roots: (usize, usize),
    /// The target root's ancestors, outermost first (they stay at rest).
    root_ancestors: Vec<usize>,
    report: RetargetReport,
    /// Scratch: world transforms of the source and world rotations of the target.
    source_world: Vec<Transform>,
    target_world: Vec<Quat>,
}

/// World transforms of the rest pose.
fn rest_world(skeleton: &Skeleton) -> Result<Vec<Transform>> {
    let mut world = vec![Transform::IDENTITY; skeleton.joint_count()];
    skeleton.forward_kinematics_transforms(skeleton.rest_local(), &mut world)?;
    Ok(world)
}

/// The hips and the head of a humanoid skeleton: by naming scheme, else the joint whose
/// name contains "head" and the first root.
fn hips_and_head(skeleton: &Skeleton) -> Option<(usize, usize)> {
    let scheme = NamingScheme::detect(skeleton);
    let by_scheme = |joint| scheme.and_then(|s| s.find(skeleton, joint));
    let head = by_scheme(HumanJoint::Head).or_else(|| {
        skeleton
            .names()
            .iter()
            .position(|n| n.to_ascii_lowercase().contains("head"))
    })?;
    let hips = by_scheme(HumanJoint::Hips).or_else(|| skeleton.roots().next())?;
    Some((hips, head))
}

/// The signed axis closest to the rest direction from joint `from` to joint `to`.
fn axis_between(skeleton: &Skeleton, from: usize, to: usize) -> Option<Axis> {
    let world = rest_world(skeleton).ok()?;
    let v = world[to].translation - world[from].translation;
    (v.length() > 0.0).then(|| Axis::closest(v))
}

/// The up axis of a humanoid skeleton from its rest pose: the signed coordinate axis
/// closest to the direction from the hips to the head (found by naming scheme, or by a
/// joint whose name contains "head"). `None` when neither joint is found.
pub fn detect_up(skeleton: &Skeleton) -> Option<Axis> {
    let (hips, head) = hips_and_head(skeleton)?;
    axis_between(skeleton, hips, head)
}

/// The naming schemes of the source and the target, where recognised.
type SchemePair = (Option<NamingScheme>, Option<NamingScheme>);

/// Pairs of `(source joint, target joint)`: by the map, or by naming scheme and equal
/// names. Every name of a map must exist.
fn pair_joints(
    source: &Skeleton,
    target: &Skeleton,
    map: Option<&JointMap>,
) -> Result<(Vec<Option<usize>>, SchemePair)> {
    let mut source_of = vec![None; target.joint_count()];
    if let Some(map) = map {
        for (s, t) in &map.pairs {
            let si = source.find(s).ok_or_else(|| Error::UnknownJoint {
                side: "source",
                name: s.clone(),
            })?;
            let ti = target.find(t).ok_or_else(|| Error::UnknownJoint {
                side: "target",
                name: t.clone(),
            })?;
            source_of[ti] = Some(si);
        }
        return Ok((source_of, (None, None)));
    }
    let schemes = (NamingScheme::detect(source), NamingScheme::detect(target));
    if let (Some(ss), Some(ts)) = schemes {
        for joint in HumanJoint::ALL {
            if let (Some(si), Some(ti)) = (ss.find(source, joint), ts.find(target, joint)) {
                source_of[ti] = Some(si);
            }
        }
    }
    // Then equal names, a `prefix:` aside (`mixamorig:Hips` is `Hips`).
    let bare = |name: &str| {
        name.rsplit_once(':')
            .map_or(name, |(_, rest)| rest)
            .to_owned()
    };
    let source_names: Vec<String> = source.names().iter().map(|n| bare(n)).collect();
    for (ti, name) in target.names().iter().enumerate() {
        let name = bare(name);
        if source_of[ti].is_none()
            && let Some(si) = source_names.iter().position(|n| *n == name)
            && !source_of.contains(&Some(si))
        {
            source_of[ti] = Some(si);
        }
    }
    Ok((source_of, schemes))
}

/// For each joint, the first joints down each child branch that pass `keep` and sit at
/// another position than the joint (zero-length bones are looked through).
fn branch_ends(
    skeleton: &Skeleton,
    world: &[Transform],
    joint: usize,
    keep: &dyn Fn(usize) -> bool,
) -> Vec<usize> {
    let origin = world[joint].translation;
    let scale = world
        .iter()
        .map(|w| w.translation.distance(origin))
        .fold(0.0f32, f32::max)
        .max(f32::MIN_POSITIVE);
    let mut ends = Vec::new();
    let mut stack: Vec<usize> = skeleton.children(joint).iter().rev().copied().collect();
    while let Some(j) = stack.pop() {
        if keep(j) && world[j].translation.distance(origin) > 1e-6 * scale {
            ends.push(j);
        } else {
            stack.extend(skeleton.children(j).iter().rev());
        }
    }
    ends
}

/// The rest alignment `A` of a joint from its bone directions `(d_t^i, C d_s^i)` (unit
/// vectors; see the module documentation): for one direction or directions along one
/// line, the parent's alignment `inherited` followed by the smallest rotation from
/// there, `arc(A_p d_t, C d_s) A_p`; else the rotation nearest to
/// `sum_i (C d_s^i) (d_t^i)^T`.
fn alignment(directions: &[(Vec3, Vec3)], inherited: Quat) -> Option<Quat> {
    let &(first, _) = directions.first()?;
    if directions
        .iter()
        .all(|(dt, _)| dt.cross(first).length() < 1e-4)
    {
        let (t, s) = directions
            .iter()
            .fold((Vec3::ZERO, Vec3::ZERO), |(t, s), (dt, ds)| {
                let sign = dt.dot(first).signum();
                (t + sign * *dt, s + sign * *ds)
            });
        let turned = inherited * t.normalize_or(first);
        let arc =
            Quat::from_rotation_arc(turned.normalize_or(first), s.normalize_or(directions[0].1));
        return Some((arc * inherited).normalize());
    }
    let covariance = directions.iter().fold(DMat3::ZERO, |m, (dt, ds)| {
        let ds = ds.as_dvec3();
        m + DMat3::from_cols(
            ds * f64::from(dt.x),
            ds * f64::from(dt.y),
            ds * f64::from(dt.z),
        )
    });
    let rotation = closest_rotation(covariance);
    Some(Quat::from_mat3(&rotation.as_mat3()).normalize())
}

/// The rest length of the bone chain from `root` to its lowest descendant along `up`.
fn leg_length(skeleton: &Skeleton, world: &[Transform], root: usize, up: Vec3) -> f32 {
    let lowest = skeleton
        .subtree(root)
        .into_iter()
        .min_by(|&a, &b| {
            let (ha, hb) = (world[a].translation.dot(up), world[b].translation.dot(up));
            ha.total_cmp(&hb)
        })
        .unwrap_or(root);
    let mut length = 0.0;
    let mut j = lowest;
    while j != root {
        let Some(parent) = skeleton.parent(j) else {
            break;
        };
        length += world[j].translation.distance(world[parent].translation);
        j = parent;
    }
    length
}

impl Retargeter {
    /// Prepares retargeting from `source` to `target` (see the module documentation).
    ///
    /// Errors: a map naming a joint that does not exist ([`Error::UnknownJoint`]), no
    /// mapped joint at all, or a root that cannot be found ([`Error::NoMappedJoints`]),
    /// an up axis that can be neither read nor detected.
    pub fn new(source: &Skeleton, target: &Skeleton, options: &RetargetOptions) -> Result<Self> {
        let (source_of, schemes) = pair_joints(source, target, options.map.as_ref())?;
        if source_of.iter().all(Option::is_none) {
            return Err(Error::NoMappedJoints {
                reason: format!(
                    "the source's joints ({}) and the target's ({}) share no name and no \
                     known naming scheme; give a joint map",
                    source
                        .names()
                        .iter()
                        .take(4)
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", "),
                    target
                        .names()
                        .iter()
                        .take(4)
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            });
        }
        let up = |given: Option<Axis>, skeleton: &Skeleton, side: &str| match given {
            Some(axis) => Ok((axis, UpSource::Given)),
            None => detect_up(skeleton)
                .map(|axis| (axis, UpSource::Detected))
                .ok_or_else(|| {
                    Error::invalid_parameter(
                        "up",
                        format!(
                            "the {side}'s up axis cannot be detected (no hips and head \
                             found); give it"
                        ),
                    )
                }),
        };
        let source_up = up(options.source_up, source, "source")?;
        // A target whose names say nothing takes the partners of the source's hips and
        // head.
        let partner = |s: usize| source_of.iter().position(|&m| m == Some(s));
        let target_up = match (options.target_up, detect_up(target)) {
            (None, None) => hips_and_head(source)
                .and_then(|(hips, head)| Some((partner(hips)?, partner(head)?)))
                .and_then(|(hips, head)| axis_between(target, hips, head))
                .map(|axis| (axis, UpSource::Detected))
                .ok_or_else(|| {
                    Error::invalid_parameter(
                        "up",
                        "the target's up axis cannot be detected (no hips and head found); give it",
                    )
                })?,
            _ => up(options.target_up, target, "target")?,
        };
        let frame = Quat::from_rotation_arc(source_up.0.vector(), target_up.0.vector());

        let sw = rest_world(source)?;
        let tw = rest_world(target)?;
        // The source root: the mapped source joint nearest to a source root (fewest
        // ancestors); its target partner is the target's root.
        let depth = |skeleton: &Skeleton, mut j: usize| {
            let mut d = 0;
            while let Some(p) = skeleton.parent(j) {
                d += 1;
                j = p;
            }
            d
        };
        let (target_root, source_root) = source_of
            .iter()
            .enumerate()
            .filter_map(|(t, s)| s.map(|s| (t, s)))
            .min_by_key(|&(_, s)| depth(source, s))
            .ok_or_else(|| Error::NoMappedJoints {
                reason: "no root".into(),
            })?;

        let n = target.joint_count();
        let mut alignments = vec![None::<Quat>; n];
        for t in 0..n {
            let Some(s) = source_of[t] else {
                continue;
            };
            let directions: Vec<(Vec3, Vec3)> =
                branch_ends(target, &tw, t, &|j| source_of[j].is_some())
                    .into_iter()
                    .filter_map(|e| {
                        let dt = tw[e].translation - tw[t].translation;
                        let ds = sw[source_of[e]?].translation - sw[s].translation;
                        let (dt, ds) = (dt.normalize_or_zero(), ds.normalize_or_zero());
                        (dt != Vec3::ZERO && ds != Vec3::ZERO).then(|| (dt, frame * ds))
                    })
                    .collect();
            // The nearest aligned ancestor's alignment (parents come before children).
            let mut a = target.parent(t);
            let inherited = loop {
                match a {
                    Some(p) if alignments[p].is_some() => break alignments[p].unwrap_or_default(),
                    Some(p) => a = target.parent(p),
                    None => break Quat::IDENTITY,
                }
            };
            alignments[t] = alignment(&directions, inherited);
        }
        // Joints without a direction take their nearest aligned ancestor's alignment.
        for t in 0..n {
            if alignments[t].is_none() && source_of[t].is_some() {
                let mut a = target.parent(t);
                while let Some(p) = a {
                    if alignments[p].is_some() {
                        break;
                    }
                    a = target.parent(p);
                }
                alignments[t] = Some(a.and_then(|p| alignments[p]).unwrap_or(Quat::IDENTITY));
            }
        }
        let aligned_rest = (0..n)
            .map(|t| (alignments[t].unwrap_or(Quat::IDENTITY) * tw[t].rotation).normalize())
            .collect();
        let source_rest_inverse = sw.iter().map(|w| w.rotation.inverse()).collect();
        let leg_s = leg_length(source, &sw, source_root, source_up.0.vector());
        let leg_t = leg_length(target, &tw, target_root, target_up.0.vector());
        let leg_ratio = if leg_s > 0.0 && leg_t > 0.0 {
            leg_t / leg_s
        } else {
            1.0
        };
        let pairs = source_of
            .iter()
            .enumerate()
            .filter_map(|(t, s)| s.map(|s| (s, t)))
            .collect();
        let unmapped_target = (0..n).filter(|&t| source_of[t].is_none()).collect();
        let mut root_ancestors = Vec::new();
        let mut a = target.parent(target_root);
        while let Some(p) = a {
            root_ancestors.push(p);
            a = target.parent(p);
        }
        root_ancestors.reverse();
        Ok(Retargeter {
            source: source.clone(),
            target: target.clone(),
            source_of,
            aligned_rest,
            source_rest_inverse,
            frame,
            roots: (target_root, source_root),
            root_ancestors,
            report: RetargetReport {
                pairs,
                unmapped_target,
                schemes,
                leg_ratio,
                leg_lengths: (leg_s, leg_t),
                source_up,
                target_up,
            },
            source_world: vec![Transform::IDENTITY; source.joint_count()],
            target_world: vec![Quat::IDENTITY; n],
        })
    }

    /// What was paired, the leg ratio and the up axes.
    pub fn report(&self) -> &RetargetReport {
        &self.report
    }

    /// The source skeleton.
    pub fn source(&self) -> &Skeleton {
        &self.source
    }

    /// The target skeleton.
    pub fn target(&self) -> &Skeleton {
        &self.target
    }

    /// The target's local poses for `frames` source poses: `source_pose(k, local)`
    /// fills the source's local pose of frame `k`.
    pub fn retarget_frames(
        &mut self,
        frames: usize,
        mut source_pose: impl FnMut(usize, &mut [Transform]) -> Result<()>,
    ) -> Result<Vec<Vec<Transform>>> {
        let mut source_local = self.source.rest_local().to_vec();
        let mut out = Vec::with_capacity(frames);
        for k in 0..frames {
            source_pose(k, &mut source_local)?;
            let mut target_local = self.target.rest_local().to_vec();
            self.retarget_pose(&source_local, &mut target_local)?;
            out.push(target_local);
        }
        Ok(out)
    }

    /// The clip of target poses `frames` at `times` (from [`Retargeter::retarget_frames`],
    /// perhaps with the feet locked): mapped joints and any joint whose rotation leaves
    /// its rest get a rotation track, the root a translation track too, all LINEAR
    /// (rotations kept on one hemisphere from key to key); the other joints get none, so
    /// they stay at rest.
    pub fn clip_from_frames(
        &self,
        name: &str,
        times: &[f32],
        frames: &[Vec<Transform>],
    ) -> Result<Clip> {
        let n = self.target.joint_count();
        if frames.len() != times.len() || frames.iter().any(|f| f.len() != n) {
            return Err(Error::DimensionMismatch {
                what: "retargeted frames",
                expected: times.len(),
                got: frames.len(),
            });
        }
        let rest = self.target.rest_local();
        let root = self.roots.0;
        let mut clip = Clip::new(name, n, 0);
        for t in 0..n {
            let moves = self.source_of[t].is_some()
                || frames
                    .iter()
                    .any(|f| f[t].rotation.dot(rest[t].rotation).abs() < 1.0 - 1e-7);
            if moves {
                let mut keys = Vec::with_capacity(frames.len());
                for f in frames {
                    let mut q = f[t].rotation;
                    if let Some(&previous) = keys.last()
                        && q.dot(previous) < 0.0
                    {
                        q = -q;
                    }
                    keys.push(q);
                }
                clip.joint_mut(t)?.rotation =
                    Some(Track::new(times.to_vec(), keys, Interpolation::Linear)?);
            }
        }
        let translations = frames.iter().map(|f| f[root].translation).collect();
        clip.joint_mut(root)?.translation = Some(Track::new(
            times.to_vec(),
            translations,
            Interpolation::Linear,
        )?);
        Ok(clip)
    }

    /// [`Retargeter::retarget_frames`] then [`Retargeter::clip_from_frames`].
    pub fn retarget_clip(
        &mut self,
        name: &str,
        times: &[f32],
        source_pose: impl FnMut(usize, &mut [Transform]) -> Result<()>,
    ) -> Result<Clip> {
        let frames = self.retarget_frames(times.len(), source_pose)?;
        self.clip_from_frames(name, times, &frames)
    }

    /// The target's local pose for the source's local pose `source_local` (one transform
    /// per joint of each). Allocation-free.
    pub fn retarget_pose(
        &mut self,
        source_local: &[Transform],
        target_local: &mut [Transform],
    ) -> Result<()> {
        let n = self.target.joint_count();
        if target_local.len() != n {
            return Err(Error::DimensionMismatch {
                what: "target pose",
                expected: n,
                got: target_local.len(),
            });
        }
        self.source
            .forward_kinematics_transforms(source_local, &mut self.source_world)?;
        let frame_inverse = self.frame.inverse();
        let (target_root, source_root) = self.roots;
        target_local.copy_from_slice(self.target.rest_local());
        // World rotations (and the root's position) in topological order, then locals.
        let mut root_world = None;
        for t in 0..n {
            let parent_world = self
                .target
                .parent(t)
                .map_or(Quat::IDENTITY, |p| self.target_world[p]);
            let world = match self.source_of[t] {
                Some(s) => {
                    let delta = self.source_world[s].rotation * self.source_rest_inverse[s];
                    (self.frame * delta * frame_inverse * self.aligned_rest[t]).normalize()
                }
                None => (parent_world * target_local[t].rotation).normalize(),
            };
            self.target_world[t] = world;
            target_local[t].rotation = (parent_world.inverse() * world).normalize();
            if t == target_root {
                let source_position = self.source_world[source_root].translation;
                root_world = Some(self.report.leg_ratio * (self.frame * source_position));
            }
        }
        if let Some(position) = root_world {
            // Local translation of the root under its (unmapped, resting) ancestors.
            let parent = self
                .root_ancestors
                .iter()
                .fold(Transform::IDENTITY, |world, &p| {
                    world.mul_transform(&target_local[p])
                });
            let local = parent.inverse().transform_point3(position);
            target_local[target_root].translation = local;
        }
        Ok(())
    }
}
