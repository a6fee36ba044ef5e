//! Documents built from what the other readers return: a triangle mesh, the boundary of a
//! tet mesh, a BVH skeleton with its motion and an optional bone mesh. The libigl rig
//! (TGF skeleton, weights and poses) needs the solver's weights and is built by
//! `sinew_solver::rig::tgf_rig_document`.
//!
//! - [`GltfDocument::from_tri_mesh`]: one node drawing one mesh, with
//!   [`area_weighted_normals`].
//! - [`GltfDocument::from_tet_boundary`]: the boundary surface of a tet mesh, its vertices
//!   compacted to those the boundary uses (kept in their original order), normals as
//!   above.
//! - [`GltfDocument::from_bvh`]: one node per joint (in HIERARCHY order, end sites
//!   excluded), its rest TRS the BVH offset (the file's units and axes, as the BVH reader
//!   gives them), and one clip, `motion`: keys at `k * frame_time`, LINEAR, a rotation
//!   channel for every joint and a translation channel for every joint with position
//!   channels. With [`BvhExportOptions::bone_mesh`], a bone mesh: an octahedron from
//!   each joint to each child joint (and end site), skinned rigidly to the parent joint
//!   (weight 1), drawn by one more node, after the joints.
//! - [`GltfDocument::from_skeleton`]: the same nodes and bone mesh for any
//!   [`Skeleton`] at rest (a TGF's, say), without a clip.

use glam::{DVec3, Vec3};

use super::{
    ChannelPath, DocumentAnimation, DocumentChannel, DocumentMesh, DocumentNode, GltfDocument,
    KeyInterpolation, KeySampler,
};
use crate::error::{Error, Result};
use crate::io::Mesh;
use crate::io::bvh::Bvh;
use crate::io::gltf_animation::Skin;
use crate::io::gltf_skin::{Primitive, RawInfluences};
use crate::mesh::{TetMesh, TriMesh};
use crate::skeleton::Skeleton;
use crate::transform::Transform;

/// Area-weighted unit vertex normals: `n_v = normalize(sum_f (b_f - a_f) x (c_f - a_f))`
/// over the triangles `f = (a, b, c)` around vertex `v` (each face's unnormalized normal
/// is twice its area times its unit normal, so larger faces count more); zero where no
/// face around the vertex has area. A triangle index out of range is
/// [`Error::Gltf`].
pub fn area_weighted_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Result<Vec<Vec3>> {
    let mut n = vec![DVec3::ZERO; positions.len()];
    for (t, tri) in triangles.iter().enumerate() {
        if let Some(&i) = tri.iter().find(|&&i| i as usize >= positions.len()) {
            return Err(Error::Gltf(format!(
                "triangle {t} refers to vertex {i}, but there are {} vertices",
                positions.len()
            )));
        }
        let [a, b, c] = tri.map(|i| positions[i as usize]);
        let face = (b - a).cross(c - a);
        for &i in tri {
            n[i as usize] += face;
        }
    }
    Ok(n.iter().map(|v| v.normalize_or_zero().as_vec3()).collect())
}

/// A primitive of f64 positions (converted to f32) with area-weighted normals.
fn primitive(positions: &[DVec3], triangles: Vec<[u32; 3]>) -> Result<Primitive> {
    Ok(Primitive {
        index: 0,
        normals: Some(area_weighted_normals(positions, &triangles)?),
        positions: positions.iter().map(|p| p.as_vec3()).collect(),
        texcoords: Vec::new(),
        triangles,
        influences: None,
        targets: Vec::new(),
    })
}

/// Options of [`GltfDocument::from_bvh`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BvhExportOptions {
    /// Also write a bone mesh skinned to the joints (see the module documentation).
    pub bone_mesh: bool,
}

impl GltfDocument {
    /// A static mesh: node 0, called `name`, draws mesh 0 (one primitive with the mesh's
    /// positions, triangles and [`area_weighted_normals`]). A mesh without triangles is
    /// [`Error::Gltf`].
    pub fn from_tri_mesh(mesh: &TriMesh, name: &str) -> Result<Self> {
        Self::static_mesh(name, mesh.positions(), mesh.triangles().to_vec())
    }

    /// The boundary surface of a tet mesh as a static mesh (see
    /// [`GltfDocument::from_tri_mesh`]): its triangles, over the vertices they use,
    /// renumbered in their original order.
    pub fn from_tet_boundary(mesh: &TetMesh, name: &str) -> Result<Self> {
        let boundary = mesh.boundary_mesh();
        let mut map = vec![u32::MAX; boundary.positions().len()];
        for tri in boundary.triangles() {
            for &i in tri {
                map[i as usize] = 0;
            }
        }
        let mut positions = Vec::new();
        for (i, m) in map.iter_mut().enumerate() {
            if *m == 0 {
                *m = u32::try_from(positions.len())
                    .map_err(|_| Error::Gltf("more than 2^32 boundary vertices".into()))?;
                positions.push(boundary.positions()[i]);
            }
        }
        let triangles = boundary
            .triangles()
            .iter()
            .map(|t| t.map(|i| map[i as usize]))
            .collect();
        Self::static_mesh(name, &positions, triangles)
    }

    /// [`GltfDocument::from_tri_mesh`] or [`GltfDocument::from_tet_boundary`].
    pub fn from_mesh(mesh: &Mesh, name: &str) -> Result<Self> {
        match mesh {
            Mesh::Tri(m) => Self::from_tri_mesh(m, name),
            Mesh::Tet(t) => Self::from_tet_boundary(t, name),
        }
    }

    fn static_mesh(name: &str, positions: &[DVec3], triangles: Vec<[u32; 3]>) -> Result<Self> {
        if triangles.is_empty() {
            return Err(Error::Gltf("the mesh has no triangles".into()));
        }
        let mesh = DocumentMesh {
            name: String::new(),
            primitives: vec![primitive(positions, triangles)?],
            weights: Vec::new(),
        };
        Ok(GltfDocument {
            nodes: vec![DocumentNode::new(name, Transform::IDENTITY).with_mesh(0, None)],
            meshes: vec![mesh],
            ..Default::default()
        })
    }

    /// A BVH's skeleton and motion, and with [`BvhExportOptions::bone_mesh`] a skinned
    /// bone mesh (see the module documentation). Node `j` is joint `j`; the clip's
    /// rotation keys are the BVH's Euler channels composed in the file's order (as
    /// [`Bvh::local_pose`] does), normalized.
    ///
    /// Errors: a frame time that does not give increasing key times, or (with the bone
    /// mesh) a skeleton whose bones all have zero length, are [`Error::Gltf`].
    pub fn from_bvh(motion: &Bvh, options: &BvhExportOptions) -> Result<Self> {
        let skeleton = motion.skeleton()?;
        let n = skeleton.joint_count();
        let world = skeleton.rest_world();
        let tips: Vec<(usize, DVec3)> = motion
            .end_sites()
            .iter()
            .map(|e| {
                let tip = world[e.parent].transform_point3(e.offset.as_vec3());
                (e.parent, tip.as_dvec3())
            })
            .collect();
        let mut doc = Self::skeleton_document(&skeleton, &tips, options.bone_mesh)?;
        if motion.frame_count() > 0 {
            let times: Vec<f32> = (0..motion.frame_count())
                .map(|k| (k as f64 * motion.frame_time()) as f32)
                .collect();
            if times.windows(2).any(|w| w[0] >= w[1]) {
                return Err(Error::Gltf(format!(
                    "the frame time {} does not give increasing key times",
                    motion.frame_time()
                )));
            }
            let mut translations = vec![Vec::new(); n];
            let mut rotations = vec![Vec::new(); n];
            let mut local = skeleton.rest_local().to_vec();
            for f in 0..motion.frame_count() {
                motion.local_pose(f, &mut local)?;
                for (j, t) in local.iter().enumerate() {
                    translations[j].extend_from_slice(&t.translation.to_array());
                    rotations[j].extend_from_slice(&t.rotation.normalize().to_array());
                }
            }
            let mut channels = Vec::new();
            for (j, joint) in motion.joints().iter().enumerate() {
                if joint.channels.iter().any(|c| !c.is_rotation()) {
                    channels.push(DocumentChannel {
                        node: j,
                        path: ChannelPath::Translation,
                        sampler: KeySampler {
                            interpolation: KeyInterpolation::Linear,
                            times: times.clone(),
                            values: std::mem::take(&mut translations[j]),
                        },
                    });
                }
                channels.push(DocumentChannel {
                    node: j,
                    path: ChannelPath::Rotation,
                    sampler: KeySampler {
                        interpolation: KeyInterpolation::Linear,
                        times: times.clone(),
                        values: std::mem::take(&mut rotations[j]),
                    },
                });
            }
            doc.animations.push(DocumentAnimation {
                name: "motion".into(),
                channels,
            });
        }
        Ok(doc)
    }

    /// A skeleton at rest: one node per joint (node `j` is joint `j`, its rest TRS the
    /// skeleton's) and, with `bone_mesh`, the bone mesh of [`GltfDocument::from_bvh`]
    /// (an octahedron from each joint to each child, skinned rigidly to the parent). No
    /// clip: [`GltfDocument::add_clip`] adds one. A TGF skeleton comes from
    /// [`crate::io::tgf::Tgf::skeleton`].
    ///
    /// Errors: with the bone mesh, a skeleton whose bones all have zero length
    /// ([`Error::Gltf`]).
    pub fn from_skeleton(skeleton: &Skeleton, bone_mesh: bool) -> Result<Self> {
        Self::skeleton_document(skeleton, &[], bone_mesh)
    }

    /// A skeleton at rest (as [`GltfDocument::from_skeleton`]) skinning `mesh` rigidly:
    /// vertex `v` follows joint `joint_of_vertex[v]` with weight 1, the inverse bind
    /// matrices are the inverse rest world matrices (so the mesh is given at the rest
    /// pose, in world coordinates). The mesh node is the last, named `name`.
    ///
    /// Errors: a joint index per vertex missing or out of range.
    pub fn from_rigid_skin(
        skeleton: &Skeleton,
        mesh: &TriMesh,
        joint_of_vertex: &[u32],
        name: &str,
    ) -> Result<Self> {
        let n = skeleton.joint_count();
        if joint_of_vertex.len() != mesh.vertex_count() {
            return Err(Error::invalid_parameter(
                "joint_of_vertex",
                format!(
                    "{} joints for {} vertices",
                    joint_of_vertex.len(),
                    mesh.vertex_count()
                ),
            ));
        }
        if let Some(v) = joint_of_vertex.iter().position(|&j| j as usize >= n) {
            return Err(Error::invalid_parameter(
                "joint_of_vertex",
                format!(
                    "vertex {v} follows joint {}, but the skeleton has {n}",
                    joint_of_vertex[v]
                ),
            ));
        }
        let mut doc = Self::skeleton_document(skeleton, &[], false)?;
        doc.push_rigid_skin(
            skeleton,
            mesh.positions(),
            mesh.triangles().to_vec(),
            joint_of_vertex,
            name,
        )?;
        Ok(doc)
    }

    /// [`GltfDocument::from_skeleton`], with octahedra also from joints to `tips` (a
    /// joint and a point past it: a BVH's end sites).
    fn skeleton_document(
        skeleton: &Skeleton,
        tips: &[(usize, DVec3)],
        bone_mesh: bool,
    ) -> Result<Self> {
        let n = skeleton.joint_count();
        let nodes: Vec<DocumentNode> = (0..n)
            .map(|j| {
                DocumentNode::new(skeleton.names()[j].clone(), skeleton.rest_local()[j])
                    .with_children(skeleton.children(j).to_vec())
            })
            .collect();
        let mut doc = GltfDocument::default();
        if bone_mesh {
            let world = skeleton.rest_world();
            let at = |j: usize| world[j].w_axis.truncate().as_dvec3();
            let mut bones = BoneMesh::default();
            for j in 0..n {
                if let Some(p) = skeleton.parent(j) {
                    bones.push_octahedron(at(p), at(j), p)?;
                }
            }
            for &(joint, tip) in tips {
                bones.push_octahedron(at(joint), tip, joint)?;
            }
            if bones.triangles.is_empty() {
                return Err(Error::Gltf("no bone has a length to draw".into()));
            }
            doc.nodes = nodes;
            doc.push_rigid_skin(
                skeleton,
                &bones.positions,
                bones.triangles,
                &bones.joints,
                "bones",
            )?;
            return Ok(doc);
        }
        doc.nodes = nodes;
        Ok(doc)
    }

    /// Appends a mesh `name` skinned rigidly to every joint of `skeleton` (vertex `v`
    /// follows joint `joints[v]`, weight 1; the inverse bind matrices the inverse rest
    /// world matrices), the node that draws it and the skin.
    fn push_rigid_skin(
        &mut self,
        skeleton: &Skeleton,
        positions: &[DVec3],
        triangles: Vec<[u32; 3]>,
        joints: &[u32],
        name: &str,
    ) -> Result<()> {
        let mut prim = primitive(positions, triangles)?;
        prim.influences = Some(rigid_influences(joints));
        let (mesh, skin) = (self.meshes.len(), self.skins.len());
        self.meshes.push(DocumentMesh {
            name: name.to_owned(),
            primitives: vec![prim],
            weights: Vec::new(),
        });
        self.nodes
            .push(DocumentNode::new(name, Transform::IDENTITY).with_mesh(mesh, Some(skin)));
        self.skins.push(Skin {
            name: "skeleton".into(),
            joints: (0..skeleton.joint_count()).collect(),
            inverse_bind: skeleton.inverse_bind().to_vec(),
            skeleton_root: None,
            root: None,
            has_inverse_bind_matrices: true,
        });
        Ok(())
    }
}

/// The bone mesh under construction: positions, triangles, each vertex's joint.
#[derive(Default)]
struct BoneMesh {
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    joints: Vec<u32>,
}

impl BoneMesh {
    /// An octahedron from `a` to `b`: its waist at a fifth of the way, of radius a tenth
    /// of the length, every vertex on `joint`. Zero-length bones are skipped.
    fn push_octahedron(&mut self, a: DVec3, b: DVec3, joint: usize) -> Result<()> {
        let axis = b - a;
        let length = axis.length();
        if length <= 0.0 || !length.is_finite() {
            return Ok(());
        }
        let too_many = || Error::Gltf("the bone mesh would have more than 2^32 vertices".into());
        let joint = u32::try_from(joint).map_err(|_| too_many())?;
        let d = axis / length;
        let (u, v) = d.any_orthonormal_pair();
        let r = 0.1 * length;
        let mid = a + 0.2 * axis;
        let first = u32::try_from(self.positions.len()).map_err(|_| too_many())?;
        self.positions
            .extend([a, b, mid + r * u, mid + r * v, mid - r * u, mid - r * v]);
        self.joints.extend([joint; 6]);
        for k in 0..4u32 {
            let (p, q) = (first + 2 + k, first + 2 + (k + 1) % 4);
            self.triangles.push([first, q, p]);
            self.triangles.push([first + 1, p, q]);
        }
        Ok(())
    }
}

/// Rigid influences: one joint per vertex with weight 1, padded to 4 slots.
fn rigid_influences(joints: &[u32]) -> RawInfluences {
    let mut inf = RawInfluences {
        slots: 4,
        joints: Vec::with_capacity(joints.len() * 4),
        weights: Vec::with_capacity(joints.len() * 4),
    };
    for &j in joints {
        inf.joints.extend([j, 0, 0, 0]);
        inf.weights.extend([1.0, 0.0, 0.0, 0.0]);
    }
    inf
}
