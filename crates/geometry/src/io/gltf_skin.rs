//! The mesh side of skinned and morphed glTF 2.0 characters: every mesh primitive of a
//! scene with its vertex attributes, skin influences and morph targets, beside the
//! document's nodes, animations and skins ([`GltfAnimation`]).
//!
//! # What is read
//!
//! The nodes of one scene (the one asked for with [`parse_scene`] / [`read_scene`], else
//! the document's `scene`, else scene 0, else every node; glTF 2.0 section 3.5.1) that
//! carry a mesh are taken in document (node index) order; each gives one
//! [`MeshInstance`] with the triangle primitives of its mesh in order. A mesh used by
//! two nodes appears twice. Points and lines primitives are skipped. Every skin of the
//! document is read ([`GltfAnimation::skins`]); each instance names its own. For each
//! primitive:
//!
//! - `POSITION` and, if present, `NORMAL` (VEC3), the triangles (as [`super::gltf`]
//!   reads them: strips and fans are expanded), vertex order kept;
//! - every `TEXCOORD_n` (VEC2), numbered from 0 without gaps, as stored (a material's
//!   `KHR_texture_transform`, which dequantizes plain integer coordinates, is not
//!   applied: materials are not read);
//! - every `JOINTS_n` / `WEIGHTS_n` pair (VEC4 each; unsigned byte or short joints;
//!   float or normalized unsigned byte or short weights, section 3.7.3.3), as
//!   [`RawInfluences`]: glTF caps nothing, so a vertex has `4 * sets` slots. A
//!   `JOINTS_n` without its `WEIGHTS_n` (or the reverse) is an error naming the
//!   primitive, and so is a negative weight;
//! - every morph target's `POSITION` and `NORMAL` displacements, either of which may be
//!   absent (tangents are not used).
//!
//! Any attribute may be a sparse accessor (section 3.6.2.3), with or without a buffer
//! view under it, and any component type the accessor allows: with
//! `KHR_mesh_quantization`, positions, normals, texture coordinates and morph
//! displacements may be (normalized) bytes or shorts. They are returned as the file
//! gives them, in mesh coordinates: the extension puts the dequantization into the node
//! transform, or for a skinned mesh into the inverse bind matrices, which are applied
//! as usual when the character is posed.
//!
//! # Skin weights
//!
//! The specification says each vertex's weights sum to 1 (section 3.7.3.3). The reader
//! divides each vertex's weights by their sum, as three.js does on load, and when a sum
//! was further than [`WEIGHT_SUM_TOLERANCE`] from 1 it adds one warning per primitive to
//! [`GltfScene::warnings`] with the number of such vertices and the worst one. A vertex
//! whose weights are all zero stays zero: what that means is the skinning code's choice
//! (see `sinew_solver::rig::Influences::from_raw`, which binds it to its first joint).
//!
//! # Extensions
//!
//! A file that requires an extension the reader does not support is refused
//! ([`crate::Error::UnsupportedExtension`]); one that only uses it is read without it,
//! with a warning (see [`super::gltf`]).

use std::path::Path;

use ::gltf::json;
use glam::{DMat4, Vec2, Vec3};
use json::accessor::Type;
use json::mesh::Semantic;
use json::validation::Checked;

use super::gltf::{Data, add_primitive, chosen_scene, gltf_error};
use super::gltf_animation::{self, GltfAnimation};
use super::read_bytes;
use crate::error::Result;

/// A vertex whose skin weights sum to something further than this from 1 is named in a
/// warning (its weights are normalized all the same). glTF 2.0 section 3.7.3.3: float
/// weights SHOULD sum to 1 as closely as reasonably possible, and normalized unsigned
/// byte or short weights MUST sum to exactly 255 or 65535; `2e-3` passes float rounding
/// and an unsigned short off by up to 131, and warns for an unsigned byte off by one.
pub const WEIGHT_SUM_TOLERANCE: f64 = 2e-3;

/// Joint indices and weights of a primitive's vertices, in the file's slot order: vertex
/// `v` has the slots `slots * v .. slots * (v + 1)` of `joints` and `weights`,
/// `slots = 4 * sets`; each vertex's weights sum to 1 unless they are all zero (see the
/// module documentation).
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
    /// Texture coordinates: `texcoords[n]` is `TEXCOORD_n`, one per vertex, as floats
    /// (normalized integers divided out, as glTF specifies).
    pub texcoords: Vec<Vec<Vec2>>,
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
    /// The scene that was read (`None`: the document has no scenes, so every node was).
    pub scene: Option<usize>,
    /// The root nodes of that scene, in the scene's order (empty when the document has
    /// no scenes).
    pub scene_roots: Vec<usize>,
    /// Mesh nodes of the scene, in document order.
    pub instances: Vec<MeshInstance>,
    /// Everything the reader repaired or skipped: the document's and the animation's
    /// warnings (the same as [`GltfAnimation::warnings`]: unsupported extensions in
    /// `extensionsUsed`, nodes, channels, skins), then the meshes' (skin weights that did
    /// not sum to 1).
    pub warnings: Vec<String>,
}

/// Parses a glTF document or GLB container from bytes (buffers must be embedded); the
/// document's `scene` is read, else scene 0.
pub fn parse(input: &[u8]) -> Result<GltfScene> {
    parse_impl(input, None, None)
}

/// Reads a `.gltf` or `.glb` file; external buffers are resolved next to it.
pub fn read(path: &Path) -> Result<GltfScene> {
    read_scene(path, None)
}

/// [`parse`] of scene `scene` (`None`: the document's `scene`, else scene 0). glTF 2.0
/// section 3.5.1: a document may hold several scenes, and `scene` names the one to show
/// when none is asked for.
pub fn parse_scene(input: &[u8], scene: Option<usize>) -> Result<GltfScene> {
    parse_impl(input, None, scene)
}

/// [`read`] of scene `scene` (see [`parse_scene`]).
pub fn read_scene(path: &Path, scene: Option<usize>) -> Result<GltfScene> {
    let bytes = read_bytes(path)?;
    parse_impl(&bytes, Some(path.parent().unwrap_or(Path::new("."))), scene)
}

/// The nodes of scene `scene` (`None`: all nodes), as a membership mask.
fn scene_nodes(root: &json::Root, scene: Option<usize>) -> Result<Vec<bool>> {
    let n = root.nodes.len();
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
    warnings: &mut Vec<String>,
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

    // TEXCOORD_0, TEXCOORD_1, ...: the sets must be numbered from 0 without gaps
    // (glTF 2.0 section 3.7.2.1).
    let mut uv_sets: Vec<u32> = prim
        .attributes
        .keys()
        .filter_map(|k| match k {
            Checked::Valid(Semantic::TexCoords(s)) => Some(*s),
            _ => None,
        })
        .collect();
    uv_sets.sort_unstable();
    let mut texcoords = Vec::with_capacity(uv_sets.len());
    for (k, &s) in uv_sets.iter().enumerate() {
        if s as usize != k {
            return Err(gltf_error(format!(
                "{what}: TEXCOORD_{s} without TEXCOORD_{k} (sets must be numbered 0, 1, ...)"
            )));
        }
        let name = format!("TEXCOORD_{s}");
        let a = attribute(&Semantic::TexCoords(s)).unwrap_or_default();
        let uv = sized(
            data.accessor(a, Type::Vec2, &format!("{what} {name}"))?,
            2,
            &name,
        )?;
        texcoords.push(
            uv.chunks_exact(2)
                .map(|c| Vec2::new(c[0] as f32, c[1] as f32))
                .collect(),
        );
    }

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
        let mut weights64 = vec![0.0f64; n * slots];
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
                    let weight = weights[4 * v + c];
                    if weight < 0.0 {
                        return Err(gltf_error(format!(
                            "{what}: WEIGHTS_{s} of vertex {v}, component {c}, is {weight} (weights must be finite and non-negative)"
                        )));
                    }
                    raw.joints[slots * v + 4 * k + c] = joint as u32;
                    weights64[slots * v + 4 * k + c] = weight;
                }
            }
        }
        if let Some(w) = normalize_weights(&weights64, slots, &mut raw.weights) {
            warnings.push(format!("{what}: {w}"));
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
        texcoords,
        triangles,
        influences,
        targets,
    }))
}

/// Divides each vertex's weights (`slots` of them, from `weights`) by their sum into
/// `out`; vertices whose weights are all zero stay zero. Returns a warning naming the
/// worst vertex when some sum was further than [`WEIGHT_SUM_TOLERANCE`] from 1.
fn normalize_weights(weights: &[f64], slots: usize, out: &mut [f32]) -> Option<String> {
    let mut off = 0usize;
    let mut worst: Option<(usize, f64)> = None;
    for (v, (w, o)) in weights
        .chunks_exact(slots)
        .zip(out.chunks_exact_mut(slots))
        .enumerate()
    {
        let sum: f64 = w.iter().sum();
        if sum > 0.0 {
            for (o, &w) in o.iter_mut().zip(w) {
                *o = (w / sum) as f32;
            }
            let error = (sum - 1.0).abs();
            if error > WEIGHT_SUM_TOLERANCE {
                off += 1;
                if worst.is_none_or(|(_, s)| error > (s - 1.0).abs()) {
                    worst = Some((v, sum));
                }
            }
        }
    }
    let (v, sum) = worst?;
    Some(format!(
        "the skin weights of {off} of {} vertices do not sum to 1 (by more than {WEIGHT_SUM_TOLERANCE}; the worst, vertex {v}, sums to {sum:.6}); every vertex's weights were normalized to sum to 1",
        weights.len() / slots
    ))
}

fn parse_impl(input: &[u8], base: Option<&Path>, scene: Option<usize>) -> Result<GltfScene> {
    let opened = gltf_animation::open_document(input, base)?;
    let root = &opened.root;
    let data = Data {
        root,
        buffers: &opened.buffers,
    };
    let animation = gltf_animation::from_document(&data, opened.warnings)?;
    let scene = chosen_scene(root, scene)?;
    let member = scene_nodes(root, scene)?;
    let mut warnings = animation.warnings.clone();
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
            let mut found = Vec::new();
            let read = read_primitive(&data, (mesh_index, p), prim, &mut found)?;
            for w in found {
                // A mesh drawn by several nodes is read (and warned about) once per node.
                if !warnings.contains(&w) {
                    warnings.push(w);
                }
            }
            if let Some(primitive) = read {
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
    let scene_roots = scene
        .and_then(|s| root.scenes.get(s))
        .map(|s| s.nodes.iter().map(|n| n.value()).collect())
        .unwrap_or_default();
    Ok(GltfScene {
        animation,
        scene,
        scene_roots,
        instances,
        warnings,
    })
}
