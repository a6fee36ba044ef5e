//! The mesh side of skinned and morphed glTF 2.0 characters: every mesh primitive of the
//! default scene with its vertex attributes, skin influences and morph targets, beside
//! the document's nodes, animations and skins ([`GltfAnimation`]).
//!
//! # What is read
//!
//! The nodes of the default scene (else scene 0, else every node) that carry a mesh are
//! taken in document (node index) order; each gives one [`MeshInstance`] with the
//! triangle primitives of its mesh in order. A mesh used by two nodes appears twice.
//! Points and lines primitives are skipped. For each primitive:
//!
//! - `POSITION` and, if present, `NORMAL` (VEC3), the triangles (as [`super::gltf`]
//!   reads them: strips and fans are expanded), vertex order kept;
//! - every `JOINTS_n` / `WEIGHTS_n` pair (VEC4 each; unsigned byte or short joints;
//!   float or normalized integer weights), as [`RawInfluences`]: glTF caps nothing, so
//!   a vertex has `4 * sets` slots. A `JOINTS_n` without its `WEIGHTS_n` (or the
//!   reverse) is an error naming the primitive;
//! - every morph target's `POSITION` and `NORMAL` displacements (tangents are not used).
//!
//! Influences are *not* normalised here: the skinning code does that, with the
//! warnings viewers give (see `sinew_solver::rig::Influences::from_raw`).

use std::path::Path;

use ::gltf::json;
use glam::{DMat4, Vec3};
use json::accessor::Type;
use json::mesh::Semantic;
use json::validation::Checked;

use super::gltf::{Data, add_primitive, gltf_error, open};
use super::gltf_animation::{self, GltfAnimation};
use super::read_bytes;
use crate::error::Result;

/// Joint indices and weights of a primitive's vertices, as stored: vertex `v` has the
/// slots `slots * v .. slots * (v + 1)` of `joints` and `weights`, `slots = 4 * sets`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RawInfluences {
    /// Number of slots per vertex (4 per `JOINTS_n` / `WEIGHTS_n` set).
    pub slots: usize,
    /// Joint index of each slot (an index into the skin's joint list).
    pub joints: Vec<u32>,
    /// Weight of each slot.
    pub weights: Vec<f32>,
}

/// One morph target of a primitive: displacements of its vertices (either may be
/// absent).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MorphTarget {
    /// Position displacements, one per vertex.
    pub positions: Option<Vec<Vec3>>,
    /// Normal displacements, one per vertex.
    pub normals: Option<Vec<Vec3>>,
}

/// One triangle primitive of a mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct Primitive {
    /// Index of the primitive in its mesh.
    pub index: usize,
    /// Vertex positions in the mesh's coordinates.
    pub positions: Vec<Vec3>,
    /// Vertex normals, when the file has them.
    pub normals: Option<Vec<Vec3>>,
    /// Triangles (indices into `positions`).
    pub triangles: Vec<[u32; 3]>,
    /// Skin influences (`JOINTS_n` / `WEIGHTS_n`), when the primitive has any.
    pub influences: Option<RawInfluences>,
    /// Morph targets, in order (the weights of the node's slots apply to them).
    pub targets: Vec<MorphTarget>,
}

/// A node that draws a mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshInstance {
    /// The node's index in the document.
    pub node: usize,
    /// The mesh's index.
    pub mesh: usize,
    /// The node's skin, if any (then the node's own transform is ignored, as glTF says).
    pub skin: Option<usize>,
    /// The triangle primitives, in order.
    pub primitives: Vec<Primitive>,
}

/// A glTF character: meshes with their skins and morph targets, and the document's
/// nodes, clips and skins.
#[derive(Clone, Debug, PartialEq)]
pub struct GltfScene {
    /// Nodes, clips, skins and morph weight slots.
    pub animation: GltfAnimation,
    /// Mesh nodes of the default scene, in document order.
    pub instances: Vec<MeshInstance>,
}

/// Parses a glTF document or GLB container from bytes (buffers must be embedded).
pub fn parse(input: &[u8]) -> Result<GltfScene> {
    parse_impl(input, None)
}

/// Reads a `.gltf` or `.glb` file; external buffers are resolved next to it.
pub fn read(path: &Path) -> Result<GltfScene> {
    let bytes = read_bytes(path)?;
    parse_impl(&bytes, Some(path.parent().unwrap_or(Path::new("."))))
}

/// The nodes of the default scene (else scene 0, else all nodes), as a membership mask.
fn scene_nodes(root: &json::Root) -> Result<Vec<bool>> {
    let n = root.nodes.len();
    let scene = root
        .scene
        .map(|s| s.value())
        .or((!root.scenes.is_empty()).then_some(0));
    let Some(s) = scene else {
        return Ok(vec![true; n]);
    };
    let scene = root
        .scenes
        .get(s)
        .ok_or_else(|| gltf_error(format!("scene {s} does not exist")))?;
    let mut member = vec![false; n];
    let mut stack: Vec<usize> = scene.nodes.iter().map(|i| i.value()).collect();
    while let Some(i) = stack.pop() {
        match member.get_mut(i) {
            Some(flag) if !*flag => *flag = true,
            Some(_) => continue,
            None => {
                return Err(gltf_error(format!(
                    "scene {s} lists node {i}, which does not exist"
                )));
            }
        }
        if let Some(children) = &root.nodes[i].children {
            stack.extend(children.iter().map(|c| c.value()));
        }
    }
    Ok(member)
}

fn vec3s(values: Vec<f64>) -> Vec<Vec3> {
    values
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
        .collect()
}

fn read_primitive(
    data: &Data<'_>,
    (m, p): (usize, usize),
    prim: &json::mesh::Primitive,
) -> Result<Option<Primitive>> {
    let what = format!("mesh {m} primitive {p}");
    let mut positions64 = Vec::new();
    let mut triangles = Vec::new();
    if !add_primitive(
        data,
        (m, p),
        prim,
        DMat4::IDENTITY,
        &mut positions64,
        &mut triangles,
    )? {
        return Ok(None);
    }
    let n = positions64.len();
    let positions: Vec<Vec3> = positions64.iter().map(|p| p.as_vec3()).collect();
    let attribute = |semantic: &Semantic| {
        prim.attributes
            .iter()
            .find(|(k, _)| matches!(k, Checked::Valid(s) if s == semantic))
            .map(|(_, a)| a.value())
    };
    let sized = |values: Vec<f64>, per: usize, name: &str| -> Result<Vec<f64>> {
        if values.len() != n * per {
            return Err(gltf_error(format!(
                "{what}: {name} has {} elements, but POSITION has {n}",
                values.len() / per
            )));
        }
        Ok(values)
    };
    let normals = match attribute(&Semantic::Normals) {
        Some(a) => Some(vec3s(sized(
            data.accessor(a, Type::Vec3, &format!("{what} NORMAL"))?,
            3,
            "NORMAL",
        )?)),
        None => None,
    };

    // Every JOINTS_n / WEIGHTS_n pair, n = 0, 1, ...
    let mut sets = Vec::new();
    for k in prim.attributes.keys() {
        if let Checked::Valid(Semantic::Joints(s) | Semantic::Weights(s)) = k
            && !sets.contains(s)
        {
            sets.push(*s);
        }
    }
    sets.sort_unstable();
    let influences = if sets.is_empty() {
        None
    } else {
        let slots = 4 * sets.len();
        let mut raw = RawInfluences {
            slots,
            joints: vec![0; n * slots],
            weights: vec![0.0; n * slots],
        };
        for (k, &s) in sets.iter().enumerate() {
            let (Some(j), Some(w)) = (
                attribute(&Semantic::Joints(s)),
                attribute(&Semantic::Weights(s)),
            ) else {
                return Err(gltf_error(format!(
                    "{what}: JOINTS_{s} and WEIGHTS_{s} must come together"
                )));
            };
            let joints = sized(
                data.accessor(j, Type::Vec4, &format!("{what} JOINTS_{s}"))?,
                4,
                &format!("JOINTS_{s}"),
            )?;
            let weights = sized(
                data.accessor(w, Type::Vec4, &format!("{what} WEIGHTS_{s}"))?,
                4,
                &format!("WEIGHTS_{s}"),
            )?;
            for v in 0..n {
                for c in 0..4 {
                    let joint = joints[4 * v + c];
                    if joint < 0.0 || joint.fract() != 0.0 || joint > f64::from(u32::MAX) {
                        return Err(gltf_error(format!(
                            "{what}: JOINTS_{s} of vertex {v} holds {joint}, not a joint index"
                        )));
                    }
                    raw.joints[slots * v + 4 * k + c] = joint as u32;
                    raw.weights[slots * v + 4 * k + c] = weights[4 * v + c] as f32;
                }
            }
        }
        Some(raw)
    };

    let mut targets = Vec::new();
    for (t, target) in prim.targets.iter().flatten().enumerate() {
        let read = |a: Option<json::Index<json::Accessor>>, name: &str| -> Result<_> {
            a.map(|a| {
                data.accessor(a.value(), Type::Vec3, &format!("{what} target {t} {name}"))
                    .and_then(|v| sized(v, 3, &format!("target {t} {name}")))
                    .map(vec3s)
            })
            .transpose()
        };
        targets.push(MorphTarget {
            positions: read(target.positions, "POSITION")?,
            normals: read(target.normals, "NORMAL")?,
        });
    }
    Ok(Some(Primitive {
        index: p,
        positions,
        normals,
        triangles,
        influences,
        targets,
    }))
}

fn parse_impl(input: &[u8], base: Option<&Path>) -> Result<GltfScene> {
    let animation = gltf_animation::parse_with_base(input, base)?;
    let (root, buffers) = open(input, base, &|_| Ok(()))?;
    let data = Data {
        root: &root,
        buffers: &buffers,
    };
    let member = scene_nodes(&root)?;
    let mut instances = Vec::new();
    for (i, node) in root.nodes.iter().enumerate() {
        let Some(mesh_index) = node.mesh.map(|m| m.value()) else {
            continue;
        };
        if !member[i] {
            continue;
        }
        let mesh = root.meshes.get(mesh_index).ok_or_else(|| {
            gltf_error(format!(
                "node {i} uses mesh {mesh_index}, which does not exist"
            ))
        })?;
        let mut primitives = Vec::new();
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(primitive) = read_primitive(&data, (mesh_index, p), prim)? {
                primitives.push(primitive);
            }
        }
        instances.push(MeshInstance {
            node: i,
            mesh: mesh_index,
            skin: node.skin.map(|s| s.value()),
            primitives,
        });
    }
    if instances.is_empty() {
        return Err(gltf_error("the scene has no mesh nodes"));
    }
    Ok(GltfScene {
        animation,
        instances,
    })
}
