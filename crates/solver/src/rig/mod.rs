//! Rigging: linear blend and dual quaternion skinning, blendshapes, automatic weights and
//! glTF characters.
//!
//! Two paths compute the same skinning formulas:
//!
//! - this module's functions are the CPU reference path, in f64: bone transforms as rigid
//!   motions (unit quaternion and translation), per-vertex sparse weights
//!   ([`SkinWeights`]). [`tgf_forward_kinematics`] poses a libigl-style TGF skeleton.
//! - [`skinning`] is the real-time path in f32 over fixed-width [`Influences`]:
//!   positions and normals, both methods reading one per-frame [`BonePalette`] (affine
//!   matrices for LBS; dual quaternions with the two-phase treatment of scale for DQS),
//!   parallel, allocation-free. On x86-64 its positions run through SIMD kernels that
//!   skin runs of eight or sixteen consecutive vertices with the same joints at once
//!   (found when the [`Influences`] are built), and the other vertices one at a time. The GPU kernels in `crate::gpu` are checked
//!   against it.
//!
//! - **Linear blend skinning** (Magnenat-Thalmann et al. 1988; Lewis et al. 2000):
//!   `x' = sum_b w_b (R_b x + t_b)`: exact for one bone, but blending rotation
//!   matrices shrinks the mesh at twisted joints (the candy-wrapper artefact).
//! - **Dual quaternion skinning** (Kavan, Collins, Zara, O'Sullivan 2008): blend the
//!   bones' unit dual quaternions `q_b = r_b + eps (t_b r_b) / 2` with the weights, after
//!   flipping each into the hemisphere of the vertex's first bone, normalize by the real
//!   part's length and apply the resulting rigid motion: rigid transforms are reproduced
//!   exactly and twists keep their volume.

use glam::{DQuat, DVec3};

use crate::error::{Error, Result};

pub mod bbw;
mod blendshape;
mod character;
mod gltf_rig;
mod influences;
// Only the x86-64 SIMD kernels read the groups; elsewhere they are built and unused.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
mod lane_groups;
mod measures;
#[cfg(target_arch = "x86_64")]
pub(crate) mod simd;
pub mod skinning;
pub mod weights;

pub use bbw::{
    BbwDomain, BbwHandle, BbwOptions, BbwReport, BbwWeights, BoundaryConditions, PartitionOfUnity,
    bbw_boundary_conditions, biharmonic_weights, bounded_biharmonic_weights,
};
pub use blendshape::Blendshapes;
pub use character::{GltfCharacter, PosedPrimitive, SkinJob, SkinStep, SkinningMethod};
pub use gltf_rig::{TgfRigOptions, TgfRigReport, tgf_bone_segments, tgf_rig_document};
pub use influences::{InfluenceReport, Influences, NORMALIZATION_TOLERANCE};
pub use measures::mean_ring_radius;
pub use skinning::{
    BonePalette, dual_quaternion_skin, dual_quaternion_skin_normals, linear_blend_skin,
    linear_blend_skin_normals,
};
/// Renamed to [`BonePalette`], which now feeds both skinning methods.
#[deprecated(since = "0.2.0", note = "renamed to `BonePalette`")]
pub type DualQuatPalette = BonePalette;

pub use weights::{
    BoneHeatOptions, BoneHeatReport, BoneSegment, InverseDistanceOptions, bone_heat_weights,
    inverse_distance_weights,
};

/// A rigid bone motion `x -> rotation * x + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoneTransform {
    /// Unit quaternion.
    pub rotation: DQuat,
    /// Translation.
    pub translation: DVec3,
}

impl BoneTransform {
    /// The identity motion.
    pub const IDENTITY: Self = BoneTransform {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// Applies the motion to a point.
    pub fn apply(&self, x: DVec3) -> DVec3 {
        self.rotation * x + self.translation
    }
}

/// Sparse skinning weights: for vertex `v`, bones `bones[offsets[v]..offsets[v + 1]]`
/// with the matching `weights`, in increasing order of bone. Any number of influences
/// per vertex.
///
/// # Weights as solvers and exporters write them
///
/// Weights are taken as given, as libigl's `lbs_matrix` and `dqs` take them: bounded
/// biharmonic weights from an active-set solver come out with small negatives (down to
/// about -0.004) and row sums off by a few 1e-9, and skinning them as they are is what
/// reproduces the tool that made them. Only what cannot be skinned is an error:
///
/// - a weight that is not finite;
/// - a weight outside `[-WEIGHT_BOUND, 1 + WEIGHT_BOUND]` ([`WEIGHT_BOUND`] = 1): no
///   solver or exporter writes those, they are a wrong file or a wrong column order;
/// - a vertex without any non-zero weight (it would collapse onto the origin under LBS
///   and has no rotation to blend under DQS).
///
/// What was given but is unusual is reported in a [`WeightReport`]: a weight below
/// `-WEIGHT_WARNING_TOLERANCE` or a row whose sum is further than
/// [`WEIGHT_WARNING_TOLERANCE`] (1e-6) from 1 makes [`WeightReport::warnings`] name the
/// worst vertex. Normalization is the caller's explicit choice
/// ([`WeightNormalization::DivideBySum`]), never a silent change.
#[derive(Clone, Debug, PartialEq)]
pub struct SkinWeights {
    offsets: Vec<usize>,
    bones: Vec<u32>,
    weights: Vec<f64>,
    bone_count: usize,
}

/// Weights outside `[-WEIGHT_BOUND, 1 + WEIGHT_BOUND]` are rejected by
/// [`SkinWeights::from_dense`] (see [`SkinWeights`]).
pub const WEIGHT_BOUND: f64 = 1.0;

/// A weight below `-WEIGHT_WARNING_TOLERANCE`, or a row sum further than this from 1,
/// makes [`WeightReport::warnings`] name the worst vertex. Bounded biharmonic weights
/// (negatives of a few 1e-3) warn; their row sums (off by a few 1e-9) do not.
pub const WEIGHT_WARNING_TOLERANCE: f64 = 1e-6;

/// What [`SkinWeights::from_dense_with`] does with rows that do not sum to 1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum WeightNormalization {
    /// Keep every weight as given (libigl's convention; the default).
    #[default]
    AsGiven,
    /// Divide each row by its sum (three.js's `normalizeSkinWeights`); a row whose sum
    /// is not positive is an error.
    DivideBySum,
}

/// What [`SkinWeights::from_dense_with`] found in the weights it was given.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WeightReport {
    /// Number of negative weights.
    pub negative: usize,
    /// The most negative weight: `(vertex, bone, weight)`.
    pub most_negative: Option<(usize, usize, f64)>,
    /// Number of rows whose sum is further than [`WEIGHT_WARNING_TOLERANCE`] from 1.
    pub off_sum: usize,
    /// The row whose sum is furthest from 1: `(vertex, sum)`.
    pub worst_sum: Option<(usize, f64)>,
    /// Rows that were divided by their sum ([`WeightNormalization::DivideBySum`]).
    pub normalized: usize,
}

impl WeightReport {
    /// Human-readable warnings naming the worst vertex (empty when the weights are
    /// within [`WEIGHT_WARNING_TOLERANCE`] of non-negative rows summing to 1).
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Some((v, b, w)) = self.most_negative
            && w < -WEIGHT_WARNING_TOLERANCE
        {
            out.push(format!(
                "{} negative skin weights, the most negative {w:e} (vertex {v}, bone {b}); \
                 taken as given",
                self.negative
            ));
        }
        if let Some((v, sum)) = self.worst_sum
            && (sum - 1.0).abs() > WEIGHT_WARNING_TOLERANCE
        {
            let what = if self.normalized > 0 {
                "divided by their sums"
            } else {
                "taken as given"
            };
            out.push(format!(
                "{} vertices have skin weights that do not sum to 1, the furthest vertex {v} \
                 (sum {sum}); {what}",
                self.off_sum
            ));
        }
        out
    }
}

impl SkinWeights {
    /// From a dense row-major `vertices x bones` matrix (a libigl DMAT), as given
    /// ([`WeightNormalization::AsGiven`]); zeros are dropped. See [`SkinWeights`] for
    /// what is accepted and [`SkinWeights::from_dense_with`] for the report.
    pub fn from_dense(vertices: usize, bones: usize, data: &[f64]) -> Result<Self> {
        Self::from_dense_with(vertices, bones, data, WeightNormalization::AsGiven).map(|r| r.0)
    }

    /// [`SkinWeights::from_dense`] with an explicit normalization, and the report of
    /// negative weights and row sums (measured on the weights as given).
    pub fn from_dense_with(
        vertices: usize,
        bones: usize,
        data: &[f64],
        normalization: WeightNormalization,
    ) -> Result<(Self, WeightReport)> {
        if data.len() != vertices * bones {
            return Err(Error::DimensionMismatch {
                what: "dense weights (vertices * bones)",
                expected: vertices * bones,
                got: data.len(),
            });
        }
        let mut out = SkinWeights {
            offsets: vec![0],
            bones: Vec::new(),
            weights: Vec::new(),
            bone_count: bones,
        };
        let mut report = WeightReport::default();
        for v in 0..vertices {
            let row = &data[v * bones..(v + 1) * bones];
            let start = out.bones.len();
            let mut sum = 0.0;
            for (b, &w) in row.iter().enumerate() {
                if !w.is_finite() || !(-WEIGHT_BOUND..=1.0 + WEIGHT_BOUND).contains(&w) {
                    return Err(Error::invalid_parameter(
                        "weights",
                        format!(
                            "vertex {v}, bone {b}: weight {w} (weights must be finite and \
                             within [{}, {}])",
                            -WEIGHT_BOUND,
                            1.0 + WEIGHT_BOUND
                        ),
                    ));
                }
                if w < 0.0 {
                    report.negative += 1;
                    if report.most_negative.is_none_or(|(_, _, m)| w < m) {
                        report.most_negative = Some((v, b, w));
                    }
                }
                if w != 0.0 {
                    out.bones.push(b as u32);
                    out.weights.push(w);
                    sum += w;
                }
            }
            if out.bones.len() == start {
                return Err(Error::invalid_parameter(
                    "weights",
                    format!("vertex {v} has no bone with a non-zero weight"),
                ));
            }
            let off = (sum - 1.0).abs();
            if off > WEIGHT_WARNING_TOLERANCE {
                report.off_sum += 1;
            }
            if report.worst_sum.is_none_or(|(_, s)| off > (s - 1.0).abs()) {
                report.worst_sum = Some((v, sum));
            }
            if normalization == WeightNormalization::DivideBySum {
                if sum <= 0.0 {
                    return Err(Error::invalid_parameter(
                        "weights",
                        format!("vertex {v}: its weights sum to {sum}, which cannot be normalized"),
                    ));
                }
                if sum != 1.0 {
                    out.weights[start..].iter_mut().for_each(|w| *w /= sum);
                    report.normalized += 1;
                }
            }
            out.offsets.push(out.bones.len());
        }
        Ok((out, report))
    }

    /// From fixed-width influences: each vertex's non-zero-weight slots, repeated joints
    /// merged, in increasing order of joint (the first is the dual quaternion hemisphere
    /// pivot, as on the f32 path).
    pub fn from_influences(influences: &Influences) -> Self {
        let mut out = SkinWeights {
            offsets: vec![0],
            bones: Vec::new(),
            weights: Vec::new(),
            bone_count: influences.joint_count(),
        };
        for v in 0..influences.vertex_count() {
            let (joints, weights) = influences.vertex(v).unwrap_or((&[], &[]));
            let start = out.bones.len();
            for (&j, &w) in joints.iter().zip(weights) {
                if w == 0.0 {
                    continue;
                }
                match out.bones[start..].iter().position(|&b| b == j) {
                    Some(k) => out.weights[start + k] += f64::from(w),
                    None => {
                        out.bones.push(j);
                        out.weights.push(f64::from(w));
                    }
                }
            }
            // Insertion sort by joint (a handful of entries).
            for i in start + 1..out.bones.len() {
                let mut k = i;
                while k > start && out.bones[k - 1] > out.bones[k] {
                    out.bones.swap(k - 1, k);
                    out.weights.swap(k - 1, k);
                    k -= 1;
                }
            }
            out.offsets.push(out.bones.len());
        }
        out
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Number of bones the weights refer to.
    pub fn bone_count(&self) -> usize {
        self.bone_count
    }

    /// Bones and weights of vertex `v`.
    pub fn vertex(&self, v: usize) -> Option<(&[u32], &[f64])> {
        let (a, b) = (*self.offsets.get(v)?, *self.offsets.get(v + 1)?);
        Some((&self.bones[a..b], &self.weights[a..b]))
    }
}

fn check_sizes(
    rest: &[DVec3],
    weights: &SkinWeights,
    bones: &[BoneTransform],
    out: &[DVec3],
) -> Result<()> {
    for (what, expected, got) in [
        (
            "rest positions (one per weighted vertex)",
            weights.vertex_count(),
            rest.len(),
        ),
        ("bone transforms", weights.bone_count(), bones.len()),
        ("output positions", rest.len(), out.len()),
    ] {
        if expected != got {
            return Err(Error::DimensionMismatch {
                what,
                expected,
                got,
            });
        }
    }
    Ok(())
}

/// Linear blend skinning: `out[v] = sum_b w_vb (R_b rest[v] + t_b)`.
pub fn linear_blend(
    rest: &[DVec3],
    weights: &SkinWeights,
    bones: &[BoneTransform],
    out: &mut [DVec3],
) -> Result<()> {
    check_sizes(rest, weights, bones, out)?;
    for (v, (o, &x)) in out.iter_mut().zip(rest).enumerate() {
        let (ids, ws) = weights.vertex(v).unwrap_or((&[], &[]));
        let mut acc = DVec3::ZERO;
        for (&b, &w) in ids.iter().zip(ws) {
            acc += w * bones[b as usize].apply(x);
        }
        *o = acc;
    }
    Ok(())
}

/// Dual quaternion skinning (Kavan et al. 2008); see the module documentation.
pub fn dual_quaternion(
    rest: &[DVec3],
    weights: &SkinWeights,
    bones: &[BoneTransform],
    out: &mut [DVec3],
) -> Result<()> {
    check_sizes(rest, weights, bones, out)?;
    // The unit dual quaternion of a bone: real part r, dual part d = (t, 0) r / 2.
    let dual_of = |b: &BoneTransform| {
        let t = DQuat::from_xyzw(b.translation.x, b.translation.y, b.translation.z, 0.0);
        (b.rotation, t * b.rotation * 0.5)
    };
    for (v, (o, &x)) in out.iter_mut().zip(rest).enumerate() {
        let (ids, ws) = weights.vertex(v).unwrap_or((&[], &[]));
        let Some(&first) = ids.first() else {
            *o = x;
            continue;
        };
        let pivot = bones[first as usize].rotation;
        let mut real = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
        let mut dual = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
        for (&b, &w) in ids.iter().zip(ws) {
            let (r, d) = dual_of(&bones[b as usize]);
            // Shortest path: blend every bone in the hemisphere of the first one.
            let s = if r.dot(pivot) < 0.0 { -w } else { w };
            real += r * s;
            dual += d * s;
        }
        let length = real.length();
        if length.is_nan() || length <= 1e-12 {
            return Err(Error::invalid_parameter(
                "weights",
                format!(
                    "vertex {v}: its weighted bone rotations cancel (blended length {length:e})"
                ),
            ));
        }
        let real = real * (1.0 / length);
        let dual = dual * (1.0 / length);
        // Translation of the normalized dual quaternion: t = 2 d conj(r).
        let t = dual * real.conjugate() * 2.0;
        *o = real * x + DVec3::new(t.x, t.y, t.z);
    }
    Ok(())
}

/// Forward kinematics of a libigl TGF skeleton (libigl's `forward_kinematics`): bone `b`
/// has the relative rotation `relative[b]` about its tail joint `c_b`. A root bone moves
/// by `R = dQ`, `t = c - R c`; a child of bone `p` by `R = R_p dQ`,
/// `t = t_p - R c + R_p c`. `bones` are `[tail, tip]` joint pairs and `parents` come from
/// [`sinew_geometry::io::tgf::Tgf::bone_parents`].
///
/// Bones may come in any order (libigl's tutorial hand lists bones before their
/// parents): they are posed in [`bone_order`], and the result, like `relative`, follows
/// the file's bone order, so weight columns and pose lines keep their meaning. A cycle
/// of parents is an error naming a bone on it.
pub fn tgf_forward_kinematics(
    joints: &[DVec3],
    bones: &[[usize; 2]],
    parents: &[Option<usize>],
    relative: &[DQuat],
) -> Result<Vec<BoneTransform>> {
    if parents.len() != bones.len() || relative.len() != bones.len() {
        return Err(Error::DimensionMismatch {
            what: "relative rotations (one per bone)",
            expected: bones.len(),
            got: relative.len().min(parents.len()),
        });
    }
    for (b, &[tail, _]) in bones.iter().enumerate() {
        if tail >= joints.len() {
            return Err(Error::invalid_parameter(
                "bones",
                format!("bone {b} starts at joint {tail}, out of range"),
            ));
        }
        let dq = relative[b];
        if !dq.is_finite() || (dq.length() - 1.0).abs() > 1e-6 {
            return Err(Error::invalid_parameter(
                "relative",
                format!("rotation {b} is not a unit quaternion: {dq:?}"),
            ));
        }
    }
    let mut out = vec![BoneTransform::IDENTITY; bones.len()];
    for b in bone_order(parents)? {
        let c = joints[bones[b][0]];
        let dq = relative[b];
        out[b] = match parents[b] {
            None => BoneTransform {
                rotation: dq,
                translation: c - dq * c,
            },
            Some(p) => {
                let parent = out[p];
                let rotation = parent.rotation * dq;
                BoneTransform {
                    rotation,
                    translation: parent.translation - rotation * c + parent.rotation * c,
                }
            }
        };
    }
    Ok(out)
}

/// An order of the bones (or joints) of a forest in which every parent comes before its
/// children, whatever order `parents` lists them in: roots in increasing order, each
/// followed depth first by its descendants. Errors: a parent index out of range, or a
/// cycle (naming a bone on it).
pub fn bone_order(parents: &[Option<usize>]) -> Result<Vec<usize>> {
    let n = parents.len();
    if let Some((b, p)) = parents
        .iter()
        .enumerate()
        .find_map(|(b, p)| p.filter(|&p| p >= n || p == b).map(|p| (b, p)))
    {
        return Err(Error::invalid_parameter(
            "parents",
            format!("bone {b} has parent {p}, which is itself or out of range (0..{n})"),
        ));
    }
    // Children lists in compressed form, then a depth-first walk from every root.
    let mut start = vec![0usize; n + 1];
    for p in parents.iter().flatten() {
        start[p + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut children = vec![0usize; start[n]];
    for (b, p) in parents.iter().enumerate() {
        if let Some(p) = *p {
            children[fill[p]] = b;
            fill[p] += 1;
        }
    }
    let mut order = Vec::with_capacity(n);
    let mut stack = Vec::new();
    for root in (0..n).filter(|&b| parents[b].is_none()) {
        stack.push(root);
        while let Some(b) = stack.pop() {
            order.push(b);
            stack.extend(children[start[b]..start[b + 1]].iter().rev());
        }
    }
    if order.len() < n {
        let mut seen = vec![false; n];
        order.iter().for_each(|&b| seen[b] = true);
        let b = seen.iter().position(|&s| !s).unwrap_or(0);
        return Err(Error::invalid_parameter(
            "parents",
            format!("bone {b} is on a cycle of parents: no bone of that cycle is a root"),
        ));
    }
    Ok(order)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_bone_weights() -> (Vec<DVec3>, SkinWeights) {
        let rest: Vec<DVec3> = (0..11)
            .map(|i| DVec3::new(i as f64 * 0.2, 0.1, -0.05))
            .collect();
        let mut dense = Vec::new();
        for i in 0..11 {
            let w = (i as f64 / 10.0).clamp(0.0, 1.0);
            dense.extend([1.0 - w, w]);
        }
        (rest, SkinWeights::from_dense(11, 2, &dense).unwrap())
    }

    /// One rigid motion for every bone moves the mesh rigidly under both methods.
    #[test]
    fn rigid_motions_are_reproduced() {
        let (rest, weights) = two_bone_weights();
        let motion = BoneTransform {
            rotation: DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 2.5),
            translation: DVec3::new(0.3, -1.0, 2.0),
        };
        let bones = [motion; 2];
        let mut out = vec![DVec3::ZERO; rest.len()];
        for skin in [linear_blend, dual_quaternion] {
            skin(&rest, &weights, &bones, &mut out).unwrap();
            for (o, x) in out.iter().zip(&rest) {
                assert!((*o - motion.apply(*x)).length() < 1e-12);
            }
        }
        // q and -q are the same rotation: DQS must not care.
        let flipped = [
            motion,
            BoneTransform {
                rotation: -motion.rotation,
                ..motion
            },
        ];
        dual_quaternion(&rest, &weights, &flipped, &mut out).unwrap();
        for (o, x) in out.iter().zip(&rest) {
            assert!((*o - motion.apply(*x)).length() < 1e-12);
        }
    }

    /// The candy wrapper: a half twist about the bone axis collapses the LBS midpoint onto
    /// the axis while DQS keeps its distance.
    #[test]
    fn dqs_keeps_the_radius_under_a_twist() {
        let (rest, weights) = two_bone_weights();
        let twist = BoneTransform {
            rotation: DQuat::from_rotation_x(std::f64::consts::PI * 0.999),
            translation: DVec3::ZERO,
        };
        let bones = [BoneTransform::IDENTITY, twist];
        let mut lbs = vec![DVec3::ZERO; rest.len()];
        let mut dqs = vec![DVec3::ZERO; rest.len()];
        linear_blend(&rest, &weights, &bones, &mut lbs).unwrap();
        dual_quaternion(&rest, &weights, &bones, &mut dqs).unwrap();
        let radius = |p: DVec3| (p.y * p.y + p.z * p.z).sqrt();
        let r0 = radius(rest[5]);
        assert!(radius(lbs[5]) < 0.01 * r0);
        assert!((radius(dqs[5]) - r0).abs() < 1e-12);
    }

    #[test]
    fn bad_weights_are_rejected() {
        assert!(SkinWeights::from_dense(1, 2, &[0.5, f64::NAN]).is_err());
        assert!(SkinWeights::from_dense(1, 2, &[0.5, -1.5]).is_err());
        assert!(SkinWeights::from_dense(1, 2, &[2.5, 0.5]).is_err());
        assert!(SkinWeights::from_dense(1, 2, &[0.0, 0.0]).is_err());
        let divide = WeightNormalization::DivideBySum;
        assert!(SkinWeights::from_dense_with(1, 2, &[0.5, -0.5], divide).is_err());
        assert!(SkinWeights::from_dense(2, 2, &[1.0, 0.0]).is_err());
        let (rest, weights) = two_bone_weights();
        let mut out = vec![DVec3::ZERO; rest.len()];
        assert!(linear_blend(&rest, &weights, &[BoneTransform::IDENTITY], &mut out).is_err());
    }

    /// Bounded biharmonic weights as libigl's active-set solver writes them: small
    /// negatives and row sums off by 5e-9 are skinned as given, with a warning naming the
    /// most negative weight; the row sums alone do not warn.
    #[test]
    fn solver_weights_are_taken_as_given() {
        let dense = [1.004, -0.004, 0.3, 0.7 + 5e-9, -0.002, 1.002];
        let (w, report) =
            SkinWeights::from_dense_with(3, 2, &dense, WeightNormalization::AsGiven).unwrap();
        assert_eq!(w.vertex(0).unwrap(), (&[0u32, 1][..], &[1.004, -0.004][..]));
        assert_eq!(report.negative, 2);
        assert_eq!(report.most_negative, Some((0, 1, -0.004)));
        assert_eq!(report.off_sum, 0);
        let warnings = report.warnings();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].contains("vertex 0, bone 1"), "{warnings:?}");
        // LBS is linear in the weights: x' = sum_b w_b (R_b x + t_b), negatives included.
        let bones = [
            BoneTransform::IDENTITY,
            BoneTransform {
                rotation: DQuat::IDENTITY,
                translation: DVec3::X,
            },
        ];
        let rest = [DVec3::ZERO; 3];
        let mut out = [DVec3::ZERO; 3];
        linear_blend(&rest, &w, &bones, &mut out).unwrap();
        assert_eq!(out[0], DVec3::new(-0.004, 0.0, 0.0));
        // Row sums far from 1 warn, and normalizing is an explicit choice.
        let (w, report) =
            SkinWeights::from_dense_with(1, 2, &[0.2, 0.3], WeightNormalization::DivideBySum)
                .unwrap();
        assert_eq!(w.vertex(0).unwrap().1, &[0.4, 0.6]);
        assert_eq!((report.off_sum, report.normalized), (1, 1));
        assert!(report.warnings()[0].contains("vertex 0 (sum 0.5)"));
    }

    /// Bones listed before their parents pose exactly as the same skeleton listed
    /// parents first, in the file's bone order; a cycle is an error.
    #[test]
    fn tgf_bones_in_any_order() {
        // A chain 0 -> 1 -> 2 -> 3 of joints along x, and a branch 1 -> 4.
        let joints: Vec<DVec3> = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
        ]
        .map(DVec3::from_array)
        .to_vec();
        let ordered = [[0, 1], [1, 2], [2, 3], [1, 4]];
        let rotations: Vec<DQuat> = (0..4)
            .map(|b| {
                DQuat::from_axis_angle(DVec3::new(1.0, b as f64, 2.0).normalize(), 0.3 + b as f64)
            })
            .collect();
        let parents_of = |bones: &[[usize; 2]]| -> Vec<Option<usize>> {
            bones
                .iter()
                .map(|&[tail, _]| bones.iter().position(|&[_, tip]| tip == tail))
                .collect()
        };
        let expected =
            tgf_forward_kinematics(&joints, &ordered, &parents_of(&ordered), &rotations).unwrap();
        // Children first: the file order reversed.
        let permutation = [2, 3, 1, 0];
        let bones: Vec<[usize; 2]> = permutation.iter().map(|&b| ordered[b]).collect();
        let relative: Vec<DQuat> = permutation.iter().map(|&b| rotations[b]).collect();
        let parents = parents_of(&bones);
        assert_eq!(parents, vec![Some(2), Some(3), Some(3), None]);
        let posed = tgf_forward_kinematics(&joints, &bones, &parents, &relative).unwrap();
        for (k, &b) in permutation.iter().enumerate() {
            assert!((posed[k].rotation - expected[b].rotation).length() < 1e-15);
            assert!((posed[k].translation - expected[b].translation).length() < 1e-15);
        }
        let cycle = [[0, 1], [1, 0]];
        let err = tgf_forward_kinematics(&joints, &cycle, &parents_of(&cycle), &rotations[..2]);
        assert!(format!("{}", err.unwrap_err()).contains("cycle"));
        assert!(bone_order(&[Some(1), Some(2), Some(0)]).is_err());
        assert_eq!(
            bone_order(&[Some(2), None, Some(1), Some(1)]).unwrap(),
            vec![1, 2, 0, 3]
        );
    }
}
