//! Rigging: linear blend and dual quaternion skinning, blendshapes, automatic weights and
//! glTF characters.
//!
//! Two paths compute the same skinning formulas:
//!
//! - this module's functions are the CPU reference path, in f64: bone transforms as rigid
//!   motions (unit quaternion and translation), per-vertex sparse weights
//!   ([`SkinWeights`]). [`tgf_forward_kinematics`] poses a libigl-style TGF skeleton.
//! - [`skinning`] is the real-time path in f32 over fixed-width [`Influences`]:
//!   positions and normals, affine palettes (LBS) and [`DualQuatPalette`]s with the
//!   two-phase treatment of scale (DQS), parallel, allocation-free. On x86-64 its
//!   positions run through SIMD kernels that skin runs of eight or sixteen consecutive
//!   vertices with the same joints at once (found when the [`Influences`] are built), and
//!   the other vertices one at a time. The GPU kernels in `crate::gpu` are checked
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

mod blendshape;
mod character;
mod influences;
// Only the x86-64 SIMD kernels read the groups; elsewhere they are built and unused.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
mod lane_groups;
#[cfg(target_arch = "x86_64")]
pub(crate) mod simd;
pub mod skinning;
pub mod weights;

pub use blendshape::Blendshapes;
pub use character::{GltfCharacter, PosedPrimitive, SkinJob, SkinStep, SkinningMethod};
pub use influences::{InfluenceReport, Influences, NORMALIZATION_TOLERANCE};
pub use skinning::{
    DualQuatPalette, dual_quaternion_skin, dual_quaternion_skin_normals, linear_blend_skin,
    linear_blend_skin_normals,
};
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
#[derive(Clone, Debug, PartialEq)]
pub struct SkinWeights {
    offsets: Vec<usize>,
    bones: Vec<u32>,
    weights: Vec<f64>,
    bone_count: usize,
}

impl SkinWeights {
    /// From a dense row-major `vertices x bones` matrix (a libigl DMAT); zeros are dropped.
    ///
    /// Errors: a non-finite or negative weight, or a vertex whose weights sum to zero.
    /// Weights that do not sum to 1 are kept as given (libigl does not normalize).
    pub fn from_dense(vertices: usize, bones: usize, data: &[f64]) -> Result<Self> {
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
        for v in 0..vertices {
            let row = &data[v * bones..(v + 1) * bones];
            let mut sum = 0.0;
            for (b, &w) in row.iter().enumerate() {
                if !w.is_finite() || w < 0.0 {
                    return Err(Error::invalid_parameter(
                        "weights",
                        format!(
                            "vertex {v}, bone {b}: weight {w} (weights must be finite and non-negative)"
                        ),
                    ));
                }
                if w != 0.0 {
                    out.bones.push(b as u32);
                    out.weights.push(w);
                    sum += w;
                }
            }
            if sum == 0.0 {
                return Err(Error::invalid_parameter(
                    "weights",
                    format!("vertex {v} has no bone with a positive weight"),
                ));
            }
            out.offsets.push(out.bones.len());
        }
        Ok(out)
    }

    /// From fixed-width influences: each vertex's positive-weight slots, repeated joints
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
                if w <= 0.0 {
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
/// `t = t_p - R c + R_p c`. `bones` are `[tail, tip]` joint pairs and `parents` from
/// [`sinew_geometry::io::tgf::Tgf::bone_parents`] must list parents before children.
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
    let mut out: Vec<BoneTransform> = Vec::with_capacity(bones.len());
    for (b, (&[tail, _], &parent)) in bones.iter().zip(parents).enumerate() {
        let c = *joints.get(tail).ok_or_else(|| {
            Error::invalid_parameter(
                "bones",
                format!("bone {b} starts at joint {tail}, out of range"),
            )
        })?;
        let dq = relative[b];
        if !dq.is_finite() || (dq.length() - 1.0).abs() > 1e-6 {
            return Err(Error::invalid_parameter(
                "relative",
                format!("rotation {b} is not a unit quaternion: {dq:?}"),
            ));
        }
        let transform = match parent {
            None => BoneTransform {
                rotation: dq,
                translation: c - dq * c,
            },
            Some(p) if p < b => {
                let parent = out[p];
                let rotation = parent.rotation * dq;
                BoneTransform {
                    rotation,
                    translation: parent.translation - rotation * c + parent.rotation * c,
                }
            }
            Some(p) => {
                return Err(Error::invalid_parameter(
                    "bones",
                    format!("bone {b}'s parent {p} comes after it; list parents first"),
                ));
            }
        };
        out.push(transform);
    }
    Ok(out)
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
        assert!(SkinWeights::from_dense(1, 2, &[0.5, -0.1]).is_err());
        assert!(SkinWeights::from_dense(1, 2, &[0.0, 0.0]).is_err());
        assert!(SkinWeights::from_dense(2, 2, &[1.0, 0.0]).is_err());
        let (rest, weights) = two_bone_weights();
        let mut out = vec![DVec3::ZERO; rest.len()];
        assert!(linear_blend(&rest, &weights, &[BoneTransform::IDENTITY], &mut out).is_err());
    }
}
