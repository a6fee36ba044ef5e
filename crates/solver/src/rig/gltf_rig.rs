//! A libigl-style rig (a mesh, a TGF skeleton, skin weights and pose files) as a skinned,
//! animated glTF document ([`tgf_rig_document`]), what `sinew convert MESH --skeleton`
//! writes.
//!
//! The document:
//!
//! - node `b` is TGF bone `b`, placed at the bone's tail joint: its translation is
//!   `tail(b) - tail(parent(b))` (a root bone: `tail(b)`), its rest rotation the identity,
//!   parented like [`Tgf::bone_parents`]; node `m` (after the `m` bones) draws the mesh,
//!   skinned by all bone nodes;
//! - the skin's inverse bind matrix of bone `b` is the inverse of its rest world matrix,
//!   the translation by `-tail(b)` (glTF 2.0 section 3.7.3.1: `M_b = W_b * IBM_b` is then
//!   the identity at rest);
//! - rotating node `b` by a pose line's relative rotation `q_b` gives the world matrix
//!   `W_b = W_parent * T(offset_b) * R(q_b)`, so that `M_b` maps `x` to
//!   `W_parent * (q_b (x - tail(b)) + tail(b))`: libigl's forward kinematics of relative
//!   rotations about each bone's tail ([`super::tgf_forward_kinematics`]), and linear
//!   blend skinning of the file moves the mesh as [`super::linear_blend`] does;
//! - the weights become `JOINTS_n` / `WEIGHTS_n` with each vertex's positive weights
//!   (negative ones are dropped and counted in the report; glTF weights are not negative),
//!   slots rounded up to a multiple of 4; the writer divides each vertex's weights by their
//!   sum;
//! - the clip `poses` (when poses are given) has the rest pose at `t = 0` and pose `k`
//!   (1-based) at `t = k / fps`, LINEAR rotation channels on every bone node.
//!
//! [`tgf_bone_segments`] gives the bones as segments for the automatic weights
//! ([`super::bone_heat_weights`], [`super::inverse_distance_weights`]).

use glam::{DQuat, Mat4, Quat};
use sinew_geometry::TriMesh;
use sinew_geometry::io::gltf_animation::Skin;
use sinew_geometry::io::gltf_skin::Primitive;
use sinew_geometry::io::gltf_skin::RawInfluences;
use sinew_geometry::io::gltf_write::{
    ChannelPath, DocumentAnimation, DocumentChannel, DocumentMesh, DocumentNode, GltfDocument,
    KeyInterpolation, KeySampler, area_weighted_normals,
};
use sinew_geometry::io::tgf::Tgf;
use sinew_geometry::transform::Transform;

use super::{BoneSegment, SkinWeights, bone_order};
use crate::error::{Error, Result};

/// Options of [`tgf_rig_document`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TgfRigOptions {
    /// Keys per second of the `poses` clip (default 30): pose `k` is at `k / fps`
    /// seconds.
    pub fps: f32,
}

impl Default for TgfRigOptions {
    fn default() -> Self {
        TgfRigOptions { fps: 30.0 }
    }
}

/// What [`tgf_rig_document`] changed in its input.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TgfRigReport {
    /// Negative weights left out of the file (glTF weights are not negative).
    pub dropped_negative_weights: usize,
}

impl TgfRigReport {
    /// One line per change, for the user.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.dropped_negative_weights > 0 {
            out.push(format!(
                "{} negative weights were dropped (glTF weights are not negative)",
                self.dropped_negative_weights
            ));
        }
        out
    }
}

/// The TGF's bones as segments from their tail joint (`head`) to their tip joint
/// (`tail`), for the automatic weights. A bone naming a joint that does not exist is
/// [`Error::InvalidParameter`].
pub fn tgf_bone_segments(tgf: &Tgf) -> Result<Vec<BoneSegment>> {
    tgf.bones
        .iter()
        .enumerate()
        .map(
            |(b, &[a, c])| match (tgf.joints.get(a), tgf.joints.get(c)) {
                (Some(&head), Some(&tail)) => Ok(BoneSegment { head, tail }),
                _ => Err(Error::invalid_parameter(
                    "tgf",
                    format!(
                        "bone {b} joins joints {a} and {c}, but there are {} joints",
                        tgf.joints.len()
                    ),
                )),
            },
        )
        .collect()
}

/// The rig as a skinned glTF document (see the module documentation); `poses[k][b]` is
/// bone `b`'s rotation relative to its rest frame in pose `k` (a unit quaternion; it is
/// normalized).
///
/// Errors ([`Error::InvalidParameter`] naming the argument): a skeleton without bones,
/// with a bone naming a missing joint or with a cycle of bones ([`super::bone_order`]);
/// weights for another number of vertices or bones; a pose with another number of
/// rotations than bones, or a zero or non-finite rotation; `fps` not positive and
/// finite.
pub fn tgf_rig_document(
    mesh: &TriMesh,
    tgf: &Tgf,
    weights: &SkinWeights,
    poses: &[Vec<DQuat>],
    options: &TgfRigOptions,
) -> Result<(GltfDocument, TgfRigReport)> {
    let m = tgf.bones.len();
    if m == 0 {
        return Err(Error::invalid_parameter("tgf", "the skeleton has no bones"));
    }
    let segments = tgf_bone_segments(tgf)?;
    let parents = tgf.bone_parents();
    bone_order(&parents)?;
    if !(options.fps.is_finite() && options.fps > 0.0) {
        return Err(Error::invalid_parameter(
            "fps",
            format!("must be positive and finite, got {}", options.fps),
        ));
    }
    if weights.vertex_count() != mesh.vertex_count() || weights.bone_count() != m {
        return Err(Error::invalid_parameter(
            "weights",
            format!(
                "the weights are {} x {}, but the mesh has {} vertices and the skeleton {m} bones",
                weights.vertex_count(),
                weights.bone_count(),
                mesh.vertex_count()
            ),
        ));
    }
    for (k, pose) in poses.iter().enumerate() {
        if pose.len() != m {
            return Err(Error::invalid_parameter(
                "poses",
                format!(
                    "pose {k} has {} rotations, but the skeleton has {m} bones",
                    pose.len()
                ),
            ));
        }
        if let Some(b) = pose
            .iter()
            .position(|q| !q.is_finite() || q.length() == 0.0)
        {
            return Err(Error::invalid_parameter(
                "poses",
                format!("pose {k}: the rotation of bone {b} is zero or not finite"),
            ));
        }
    }
    let head = |b: usize| segments[b].head;
    let mut nodes: Vec<DocumentNode> = (0..m)
        .map(|b| {
            let offset = match parents[b] {
                Some(p) => head(b) - head(p),
                None => head(b),
            };
            DocumentNode::new(
                format!("bone {b}"),
                Transform::from_translation(offset.as_vec3()),
            )
        })
        .collect();
    for (b, p) in parents.iter().enumerate() {
        if let Some(p) = *p {
            nodes[p].children.push(b);
        }
    }
    let (influences, report) = influences_of(weights);
    let prim = Primitive {
        index: 0,
        normals: Some(area_weighted_normals(mesh.positions(), mesh.triangles())?),
        positions: mesh.positions().iter().map(|p| p.as_vec3()).collect(),
        texcoords: Vec::new(),
        triangles: mesh.triangles().to_vec(),
        influences: Some(influences),
        targets: Vec::new(),
    };
    nodes.push(DocumentNode::new("mesh", Transform::IDENTITY).with_mesh(0, Some(0)));
    let skin = Skin {
        name: "rig".into(),
        joints: (0..m).collect(),
        inverse_bind: (0..m)
            .map(|b| Mat4::from_translation(-head(b).as_vec3()))
            .collect(),
        skeleton_root: None,
        root: None,
        has_inverse_bind_matrices: true,
    };
    let mut animations = Vec::new();
    if !poses.is_empty() {
        let times: Vec<f32> = (0..=poses.len()).map(|k| k as f32 / options.fps).collect();
        if times.windows(2).any(|w| w[0] >= w[1]) {
            return Err(Error::invalid_parameter(
                "fps",
                format!("{} does not give increasing key times", options.fps),
            ));
        }
        let channels = (0..m)
            .map(|b| {
                let mut values = Quat::IDENTITY.to_array().to_vec();
                for p in poses {
                    values.extend_from_slice(&p[b].normalize().as_quat().to_array());
                }
                DocumentChannel {
                    node: b,
                    path: ChannelPath::Rotation,
                    sampler: KeySampler {
                        interpolation: KeyInterpolation::Linear,
                        times: times.clone(),
                        values,
                    },
                }
            })
            .collect();
        animations.push(DocumentAnimation {
            name: "poses".into(),
            channels,
        });
    }
    let doc = GltfDocument {
        nodes,
        meshes: vec![DocumentMesh {
            name: "mesh".into(),
            primitives: vec![prim],
            weights: Vec::new(),
        }],
        skins: vec![skin],
        animations,
        scene_roots: Vec::new(),
    };
    Ok((doc, report))
}

/// glTF influences of skin weights: the positive weights of each vertex, slots rounded
/// up to a multiple of 4, and the count of negative weights left out.
fn influences_of(weights: &SkinWeights) -> (RawInfluences, TgfRigReport) {
    let n = weights.vertex_count();
    let mut per: Vec<Vec<(u32, f32)>> = Vec::with_capacity(n);
    let mut report = TgfRigReport::default();
    for v in 0..n {
        let (bones, ws) = weights.vertex(v).unwrap_or_default();
        let mut list = Vec::with_capacity(bones.len());
        for (&b, &w) in bones.iter().zip(ws) {
            if w > 0.0 {
                list.push((b, w as f32));
            } else if w < 0.0 {
                report.dropped_negative_weights += 1;
            }
        }
        per.push(list);
    }
    let slots = per
        .iter()
        .map(Vec::len)
        .max()
        .unwrap_or(0)
        .max(1)
        .div_ceil(4)
        * 4;
    let mut inf = RawInfluences {
        slots,
        joints: vec![0; n * slots],
        weights: vec![0.0; n * slots],
    };
    for (v, list) in per.iter().enumerate() {
        for (s, &(b, w)) in list.iter().enumerate() {
            inf.joints[v * slots + s] = b;
            inf.weights[v * slots + s] = w;
        }
    }
    (inf, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn two_bones() -> (TriMesh, Tgf, SkinWeights) {
        let mesh = TriMesh::new(
            vec![
                DVec3::ZERO,
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(2.0, 0.1, 0.0),
            ],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let tgf = Tgf {
            joints: vec![DVec3::ZERO, DVec3::X, DVec3::new(2.0, 0.0, 0.0)],
            bones: vec![[0, 1], [1, 2]],
        };
        let data = [1.0, 0.0, 0.5, 0.5, -0.1, 1.1];
        let (w, _) =
            SkinWeights::from_dense_with(3, 2, &data, super::super::WeightNormalization::AsGiven)
                .unwrap();
        (mesh, tgf, w)
    }

    #[test]
    fn bones_sit_at_their_tails_and_bind_at_rest() {
        let (mesh, tgf, w) = two_bones();
        let pose = vec![DQuat::IDENTITY, DQuat::from_rotation_z(0.5)];
        let (doc, report) =
            tgf_rig_document(&mesh, &tgf, &w, &[pose], &TgfRigOptions { fps: 2.0 }).unwrap();
        assert_eq!(report.dropped_negative_weights, 1);
        assert_eq!(doc.nodes.len(), 3);
        assert_eq!(doc.nodes[0].children, vec![1]);
        assert_eq!(doc.nodes[1].transform.translation, glam::Vec3::X);
        // W_b * IBM_b is the identity at rest.
        let w1 = doc.nodes[0].transform.to_mat4() * doc.nodes[1].transform.to_mat4();
        let m = w1 * doc.skins[0].inverse_bind[1];
        assert!(m.abs_diff_eq(Mat4::IDENTITY, 1e-6), "{m}");
        let s = &doc.animations[0].channels[1].sampler;
        assert_eq!(s.times, vec![0.0, 0.5]);
        let inf = doc.meshes[0].primitives[0].influences.as_ref().unwrap();
        assert_eq!(inf.slots, 4);
        // Vertex 2: the negative weight is gone, the positive one kept.
        assert_eq!((inf.joints[8], inf.weights[8]), (1, 1.1));
        assert!(doc.to_glb().is_ok());
    }

    #[test]
    fn bad_input_names_the_argument() {
        let (mesh, tgf, w) = two_bones();
        let opts = TgfRigOptions::default();
        let short = vec![vec![DQuat::IDENTITY]];
        let e = tgf_rig_document(&mesh, &tgf, &w, &short, &opts).unwrap_err();
        assert!(e.to_string().contains("pose 0 has 1 rotations"), "{e}");
        let e = tgf_rig_document(&mesh, &tgf, &w, &[], &TgfRigOptions { fps: 0.0 }).unwrap_err();
        assert!(e.to_string().contains("fps"), "{e}");
        let other = SkinWeights::from_dense(2, 2, &[1.0, 0.0, 0.0, 1.0]).unwrap();
        let e = tgf_rig_document(&mesh, &tgf, &other, &[], &opts).unwrap_err();
        assert!(e.to_string().contains("2 x 2"), "{e}");
        let bad = Tgf {
            joints: tgf.joints.clone(),
            bones: vec![[0, 7]],
        };
        assert!(tgf_bone_segments(&bad).is_err());
    }
}
