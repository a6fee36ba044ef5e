//! A glTF 2.0 writer: meshes, the node hierarchy, skins, morph targets and animations, as
//! a binary GLB container or as a `.gltf` document with a separate `.bin` buffer.
//!
//! # Input
//!
//! [`GltfDocument`] is plain data in glTF's own shape: [`DocumentNode`]s with a TRS
//! transform and children (glTF 2.0 section 3.5), [`DocumentMesh`]es of triangle
//! primitives (the readers' [`Primitive`], with [`RawInfluences`] and [`MorphTarget`]s;
//! section 3.7), skins (the readers' [`Skin`]; section 3.7.3) and [`DocumentAnimation`]s
//! whose channels hold their key times and values in the layout of a sampler's output
//! accessor ([`KeySampler`]; section 3.11). [`GltfDocument::from_scene`] builds one from
//! what [`gltf_skin::read`] returns, and [`GltfDocument::read`] reads a file through the
//! readers, so converting a file is `GltfDocument::read(input)?.write_file(output)`
//! ([`GltfDocument::write_file`] picks GLB or `.gltf` from the extension).
//!
//! # Output
//!
//! - `asset.version` is `"2.0"`, `asset.generator` names Sinew ([`GENERATOR`]); one scene
//!   lists the root nodes (section 3.5.1), and it is the document's `scene`. The scene
//!   also lists the root of every tree holding a joint of a skinned mesh it draws, so
//!   that the output is valid even when the input's joints were outside its scene (see
//!   [`GltfDocument::scene_roots`]).
//! - One buffer. Every accessor has its own buffer view, tightly packed, so no view needs
//!   a `byteStride` (section 3.6.2.4 requires one only for views shared by several vertex
//!   attributes); every view starts on a 4-byte boundary (section 3.6.2.4, and the GLB
//!   chunks of section 4.4 are padded to 4 bytes). Vertex attributes get the target
//!   `ARRAY_BUFFER`, indices `ELEMENT_ARRAY_BUFFER`; animation and skin data none.
//! - Component types and types as section 3.7.2.1 allows them: `POSITION`, `NORMAL`
//!   float VEC3; `TEXCOORD_n` float VEC2; `JOINTS_n` unsigned byte VEC4 (unsigned short
//!   when a primitive refers to a joint beyond 255); `WEIGHTS_n` float VEC4; indices
//!   unsigned short (unsigned int beyond 65535 vertices), SCALAR; inverse bind matrices float MAT4;
//!   key times float SCALAR; outputs float VEC3, VEC4 or SCALAR (section 3.11).
//! - `POSITION` accessors (of primitives and of morph targets) and animation inputs carry
//!   `min` and `max` (sections 3.6.2.5, 3.7.2.1, 3.11).
//! - Node rotations and LINEAR / STEP rotation keys are normalized (section 3.5.3 and
//!   3.11 require unit quaternions); CUBICSPLINE keys are written as given, tangents
//!   included. Default TRS components are omitted.
//! - Skin weights: `4 * n` slots for `n` sets `JOINTS_n` / `WEIGHTS_n` (section
//!   3.7.3.3), the last set padded with joint 0 and weight 0; every zero-weight slot gets
//!   joint 0 (the specification asks for unused joints to be 0), and a joint that a
//!   vertex lists twice is merged into its first slot, with a warning. Each vertex's
//!   weights are divided by their sum, as three.js does on load; when some vertex's sum was
//!   further than [`WEIGHT_SUM_TOLERANCE`] from 1, the writer returns a warning naming
//!   the worst vertex (a vertex whose weights are all zero is kept, with a warning).
//! - Not written: materials, textures, cameras, tangents, sparse accessors, extensions
//!   (the readers do not return them).
//! - Normals must be unit vectors (section 3.7.2.1): those within 1e-6 of unit length
//!   are written as given, other non-zero ones are normalized, and a zero normal is
//!   replaced by the area-weighted normal of the triangles around its vertex (`+Y` where
//!   they have no area); normals off by more than 1e-3, and zero ones, give a warning.
//! - Output is deterministic: the same document gives the same bytes (no hash-map
//!   order, no time stamps).
//!
//! Documents are checked before anything is written: an index out of range (a child, a
//! mesh, a skin, a joint of a vertex, a channel's node), nodes that are not a forest,
//! attribute lengths that do not match, non-finite numbers, key times that are empty,
//! not finite or not strictly increasing, and sampler outputs of the wrong length are
//! [`Error::Gltf`] naming the element; nothing is panicked on.
//!
//! # Builders
//!
//! Documents of what the other readers return are built by
//! [`GltfDocument::from_tri_mesh`], [`GltfDocument::from_tet_boundary`] and
//! [`GltfDocument::from_bvh`] (a BVH skeleton with its motion and an optional skinned
//! bone mesh, [`BvhExportOptions`]); the libigl rig by the solver's
//! `rig::tgf_rig_document`.
//!
//! The JSON is built with `gltf-json`'s typed document (the serialization half of the
//! `gltf` crate the readers use), so its field names and enumerations are the crate's.
//!
//! [`gltf_skin::read`]: super::gltf_skin::read

use std::io::Write;
use std::path::Path;

use glam::{Mat4, Quat, Vec2, Vec3};
use gltf_json as json;
use json::accessor::{ComponentType, GenericComponentType, Type};
use json::animation::{Interpolation as JsonInterpolation, Property};
use json::buffer::Target;
use json::mesh::Semantic;
use json::validation::{Checked, USize64};
use json::{Index, Value};

mod build;

pub use build::{BvhExportOptions, area_weighted_normals};

use super::gltf_animation::{MorphWeights, Skin};
use super::gltf_skin::{
    self, GltfScene, MorphTarget, Primitive, RawInfluences, WEIGHT_SUM_TOLERANCE,
};
use super::{stream_error, with_path};
use crate::clip::Clip;
use crate::curve::{Animatable, Interpolation, Track};
use crate::error::{Error, Result};
use crate::transform::Transform;

/// `asset.generator` of every file this module writes (glTF 2.0 section 5.9, `asset`).
pub const GENERATOR: &str = concat!("Sinew ", env!("CARGO_PKG_VERSION"));

/// A node: a TRS transform, children, and optionally a mesh with a skin (glTF 2.0
/// section 3.5).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DocumentNode {
    /// The node's name (written when not empty).
    pub name: String,
    /// Local transform `T * R * S` (section 3.5.3).
    pub transform: Transform,
    /// Child nodes (indices into [`GltfDocument::nodes`]); every node has at most one
    /// parent, and there are no cycles.
    pub children: Vec<usize>,
    /// The mesh drawn at this node (index into [`GltfDocument::meshes`]).
    pub mesh: Option<usize>,
    /// The mesh's skin (index into [`GltfDocument::skins`]); needs `mesh`.
    pub skin: Option<usize>,
    /// Default morph weights of this node, overriding the mesh's (section 3.7.2.2).
    pub weights: Option<Vec<f32>>,
}

impl DocumentNode {
    /// A node called `name` with transform `transform` and nothing else.
    pub fn new(name: impl Into<String>, transform: Transform) -> Self {
        DocumentNode {
            name: name.into(),
            transform,
            ..Default::default()
        }
    }

    /// The node with `children`.
    pub fn with_children(mut self, children: Vec<usize>) -> Self {
        self.children = children;
        self
    }

    /// The node drawing mesh `mesh`, skinned by `skin`.
    pub fn with_mesh(mut self, mesh: usize, skin: Option<usize>) -> Self {
        self.mesh = Some(mesh);
        self.skin = skin;
        self
    }
}

/// A mesh: triangle primitives and the default weights of their morph targets (glTF 2.0
/// section 3.7). Every primitive must have the same number of morph targets.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DocumentMesh {
    /// The mesh's name (written when not empty).
    pub name: String,
    /// The primitives ([`Primitive::index`] is ignored: primitives are written in order).
    pub primitives: Vec<Primitive>,
    /// Default morph weights, one per morph target, or empty (all 0).
    pub weights: Vec<f32>,
}

impl DocumentMesh {
    /// A mesh of one primitive with positions and triangles.
    pub fn new(name: impl Into<String>, positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Self {
        DocumentMesh {
            name: name.into(),
            primitives: vec![Primitive {
                index: 0,
                positions,
                normals: None,
                texcoords: Vec::new(),
                triangles,
                influences: None,
                targets: Vec::new(),
            }],
            weights: Vec::new(),
        }
    }
}

/// What an animation channel drives (glTF 2.0 section 3.11, `channel.target.path`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ChannelPath {
    /// The node's translation: 3 floats per value.
    Translation,
    /// The node's rotation, a quaternion `x, y, z, w`: 4 floats per value.
    Rotation,
    /// The node's scale: 3 floats per value.
    Scale,
    /// The morph weights of the node's mesh: one float per morph target per value.
    Weights,
}

impl ChannelPath {
    fn name(self) -> &'static str {
        match self {
            ChannelPath::Translation => "translation",
            ChannelPath::Rotation => "rotation",
            ChannelPath::Scale => "scale",
            ChannelPath::Weights => "weights",
        }
    }
}

/// A sampler's interpolation (glTF 2.0 section 3.11, `sampler.interpolation`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyInterpolation {
    /// Hold each key's value until the next key.
    Step,
    /// Linear, spherical linear for rotations.
    Linear,
    /// Cubic Hermite with an in-tangent, a value and an out-tangent per key (Appendix C).
    CubicSpline,
}

/// Key times and values of one channel, in glTF's layout: `values` is the sampler's
/// output accessor flattened, so `times.len() * c * (1 or 3)` floats with `c` the
/// components per value ([`ChannelPath`]); for [`KeyInterpolation::CubicSpline`] each
/// key holds in-tangent, value, out-tangent in that order (glTF 2.0 section 3.11).
#[derive(Clone, Debug, PartialEq)]
pub struct KeySampler {
    /// How values between keys are computed.
    pub interpolation: KeyInterpolation,
    /// Key times in seconds: finite, strictly increasing, at least one.
    pub times: Vec<f32>,
    /// The output values (see the type's documentation).
    pub values: Vec<f32>,
}

impl KeySampler {
    /// A sampler from a [`Track`]: `Step` and `Linear` as they are, cubic Hermite and
    /// Catmull-Rom tracks as CUBICSPLINE with their tangents. Eased tracks have no glTF
    /// form and are refused. The track's extrapolation is not written (glTF holds the
    /// end values).
    pub fn from_track<T: Animatable + KeyComponents>(track: &Track<T>) -> Result<Self> {
        let mut values = Vec::new();
        let interpolation = match track.interpolation() {
            Interpolation::Step | Interpolation::Linear => {
                for v in track.values() {
                    v.push_components(&mut values);
                }
                if track.interpolation() == Interpolation::Step {
                    KeyInterpolation::Step
                } else {
                    KeyInterpolation::Linear
                }
            }
            Interpolation::CubicHermite | Interpolation::CatmullRom => {
                for k in 0..track.key_count() {
                    track.in_tangents()[k].push_components(&mut values);
                    track.values()[k].push_components(&mut values);
                    track.out_tangents()[k].push_components(&mut values);
                }
                KeyInterpolation::CubicSpline
            }
            Interpolation::Eased(_) => {
                return Err(Error::Gltf(
                    "an eased track has no glTF interpolation (resample it first)".into(),
                ));
            }
        };
        Ok(KeySampler {
            interpolation,
            times: track.times().to_vec(),
            values,
        })
    }

    /// A morph-weight sampler from one track per morph target; the tracks must share
    /// their key times and interpolation, as one glTF sampler drives all targets.
    pub fn from_weight_tracks(tracks: &[&Track<f32>]) -> Result<Self> {
        let Some(first) = tracks.first() else {
            return Err(Error::Gltf(
                "a weights channel needs at least one track".into(),
            ));
        };
        let m = tracks.len();
        for (k, t) in tracks.iter().enumerate() {
            if t.times() != first.times() || t.interpolation() != first.interpolation() {
                return Err(Error::Gltf(format!(
                    "morph weight track {k} has other key times or interpolation than track 0; one glTF sampler drives every target"
                )));
            }
        }
        let per: Vec<KeySampler> = tracks
            .iter()
            .map(|t| KeySampler::from_track(*t))
            .collect::<Result<_>>()?;
        let per_key = per[0].values.len() / per[0].times.len().max(1);
        let mut values = Vec::with_capacity(per[0].values.len() * m);
        for k in 0..per[0].times.len() {
            for e in 0..per_key {
                for s in &per {
                    values.push(s.values[k * per_key + e]);
                }
            }
        }
        Ok(KeySampler {
            interpolation: per[0].interpolation,
            times: per[0].times.clone(),
            values,
        })
    }
}

/// Values that a [`KeySampler`] stores as floats.
pub trait KeyComponents: Copy {
    /// Appends the value's components in glTF order.
    fn push_components(&self, out: &mut Vec<f32>);
}

impl KeyComponents for f32 {
    fn push_components(&self, out: &mut Vec<f32>) {
        out.push(*self);
    }
}

impl KeyComponents for Vec3 {
    fn push_components(&self, out: &mut Vec<f32>) {
        out.extend_from_slice(&self.to_array());
    }
}

impl KeyComponents for Quat {
    fn push_components(&self, out: &mut Vec<f32>) {
        out.extend_from_slice(&self.to_array());
    }
}

/// One animation channel: a node's property driven by a sampler.
#[derive(Clone, Debug, PartialEq)]
pub struct DocumentChannel {
    /// The animated node.
    pub node: usize,
    /// The animated property.
    pub path: ChannelPath,
    /// Keys.
    pub sampler: KeySampler,
}

/// An animation: channels, at most one per node and path (glTF 2.0 section 3.11).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DocumentAnimation {
    /// The animation's name (written when not empty).
    pub name: String,
    /// The channels, written in this order, each with its own sampler.
    pub channels: Vec<DocumentChannel>,
}

/// A whole document to write (see the module documentation).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GltfDocument {
    /// Nodes; their indices are kept in the file.
    pub nodes: Vec<DocumentNode>,
    /// Meshes.
    pub meshes: Vec<DocumentMesh>,
    /// Skins: joints (node indices), inverse bind matrices (written when
    /// [`Skin::has_inverse_bind_matrices`] is set or any is not the identity) and the
    /// optional `skeleton` node ([`Skin::skeleton_root`]; [`Skin::root`] is not written).
    pub skins: Vec<Skin>,
    /// Animations.
    pub animations: Vec<DocumentAnimation>,
    /// The nodes of the scene; empty: every node without a parent, in index order. The
    /// writer appends the root of every tree holding a joint (or `skeleton` node) of a
    /// skin drawn in the scene when the list misses it (glTF requires a scene drawing a
    /// skinned mesh to contain its joints; the validator's `NODE_SKIN_NO_SCENE`).
    pub scene_roots: Vec<usize>,
}

impl GltfDocument {
    /// Reads a `.gltf` or `.glb` file through [`gltf_skin::read`] (see
    /// [`GltfDocument::from_scene`]).
    pub fn read(path: &Path) -> Result<Self> {
        Self::from_scene(&gltf_skin::read(path)?)
    }

    /// Parses a glTF or GLB with embedded buffers (see [`GltfDocument::read`]).
    pub fn parse(input: &[u8]) -> Result<Self> {
        Self::from_scene(&gltf_skin::parse(input)?)
    }

    /// The document of a scene read by [`gltf_skin`]: every node with its index, name,
    /// rest TRS and children; one mesh per mesh instance (a mesh drawn by two nodes is
    /// written twice), with the node's default morph weights; every skin; every clip as
    /// an animation, each track a channel (joint tracks in node order, then morph
    /// weights). The scene keeps the root nodes of the scene read, in its order. Channels
    /// of morph weights of nodes whose mesh is not in the scene are dropped (the mesh is
    /// not read), and so are clips left without channels. The reader's warnings stay in
    /// `scene.warnings`.
    pub fn from_scene(scene: &GltfScene) -> Result<Self> {
        let anim = &scene.animation;
        let skeleton = anim.nodes();
        let n = skeleton.joint_count();
        let joint = |node: usize| {
            anim.joint_of_node(node)
                .ok_or_else(|| Error::Gltf(format!("node {node} is not in the document")))
        };
        let node_of = |j: usize| {
            anim.node_of_joint(j)
                .ok_or_else(|| Error::Gltf(format!("joint {j} has no node")))
        };
        let rest = anim.rest_pose();
        let mut nodes = Vec::with_capacity(n);
        for i in 0..n {
            let j = joint(i)?;
            let children = skeleton
                .children(j)
                .iter()
                .map(|&c| node_of(c))
                .collect::<Result<_>>()?;
            nodes.push(DocumentNode {
                name: skeleton.names()[j].clone(),
                transform: skeleton.rest_local()[j],
                children,
                mesh: None,
                skin: None,
                weights: None,
            });
        }
        let slots_of = |node: usize| -> Option<MorphWeights> {
            anim.morph_weights()
                .iter()
                .find(|m| m.node == node)
                .copied()
        };
        let mut meshes = Vec::with_capacity(scene.instances.len());
        for inst in &scene.instances {
            let node = nodes
                .get_mut(inst.node)
                .ok_or_else(|| Error::Gltf(format!("mesh node {} does not exist", inst.node)))?;
            node.mesh = Some(meshes.len());
            node.skin = inst.skin;
            let weights = slots_of(inst.node)
                .and_then(|m| rest.weights.get(m.first..m.first + m.count))
                .map(<[f32]>::to_vec)
                .unwrap_or_default();
            meshes.push(DocumentMesh {
                name: String::new(),
                primitives: inst.primitives.clone(),
                weights,
            });
        }
        let mut animations = Vec::with_capacity(anim.clips.len());
        for clip in &anim.clips {
            let channels = clip_channels(clip, &node_of, anim.morph_weights(), &nodes)?;
            if !channels.is_empty() {
                animations.push(DocumentAnimation {
                    name: clip.name.clone(),
                    channels,
                });
            }
        }
        Ok(GltfDocument {
            nodes,
            meshes,
            skins: anim.skins.clone(),
            animations,
            scene_roots: scene.scene_roots.clone(),
        })
    }

    /// Appends the nodes, meshes, skins and animations of `other`, renumbered after
    /// this document's, and its scene roots (every parentless node of `other` when it
    /// lists none) to this scene's. Returns the index `other`'s node 0 now has.
    pub fn append(&mut self, other: GltfDocument) -> usize {
        let (nodes, meshes, skins) = (self.nodes.len(), self.meshes.len(), self.skins.len());
        if self.scene_roots.is_empty() {
            self.scene_roots = roots_of(&self.nodes);
        }
        let other_roots = if other.scene_roots.is_empty() {
            roots_of(&other.nodes)
        } else {
            other.scene_roots.clone()
        };
        self.scene_roots
            .extend(other_roots.iter().map(|r| r + nodes));
        self.nodes.extend(other.nodes.into_iter().map(|mut n| {
            n.children.iter_mut().for_each(|c| *c += nodes);
            n.mesh = n.mesh.map(|m| m + meshes);
            n.skin = n.skin.map(|s| s + skins);
            n
        }));
        self.meshes.extend(other.meshes);
        self.skins.extend(other.skins.into_iter().map(|mut s| {
            s.joints.iter_mut().for_each(|j| *j += nodes);
            s.skeleton_root = s.skeleton_root.map(|r| r + nodes);
            s.root = s.root.map(|r| r + nodes);
            s
        }));
        self.animations
            .extend(other.animations.into_iter().map(|mut a| {
                a.channels.iter_mut().for_each(|c| c.node += nodes);
                a
            }));
        nodes
    }

    /// Appends `clip` as an animation: the tracks of joint `j` drive node
    /// `node_of_joint[j]` (translation, rotation and scale channels; morph weights are
    /// not carried). A clip without tracks adds nothing.
    pub fn add_clip(&mut self, clip: &Clip, node_of_joint: &[usize]) -> Result<()> {
        if node_of_joint.len() < clip.joint_count() {
            return Err(Error::invalid_parameter(
                "node_of_joint",
                format!(
                    "the clip has {} joints but only {} nodes are given",
                    clip.joint_count(),
                    node_of_joint.len()
                ),
            ));
        }
        let node_of = |j: usize| Ok(node_of_joint[j]);
        let channels = clip_channels(clip, &node_of, &[], &self.nodes)?;
        if !channels.is_empty() {
            self.animations.push(DocumentAnimation {
                name: clip.name.clone(),
                channels,
            });
        }
        Ok(())
    }

    /// Writes the document as GLB (glTF 2.0 section 4); returns the warnings (skin
    /// weights that had to be normalized or merged, normals that had to be normalized or
    /// replaced).
    pub fn write_glb(&self, w: &mut impl Write) -> Result<Vec<String>> {
        let (bytes, warnings) = self.to_glb()?;
        w.write_all(&bytes).map_err(stream_error)?;
        Ok(warnings)
    }

    /// The GLB bytes and the warnings.
    pub fn to_glb(&self) -> Result<(Vec<u8>, Vec<String>)> {
        let built = build(self, None)?;
        let mut json = built.json;
        while !json.len().is_multiple_of(4) {
            json.push(b' ');
        }
        let mut bin = built.bin;
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let total = 12 + 8 + json.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
        let total = u32::try_from(total)
            .map_err(|_| Error::Gltf("the GLB would be larger than 4 GiB".into()))?;
        let mut out = Vec::with_capacity(total as usize);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&total.to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json);
        if !bin.is_empty() {
            out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&bin);
        }
        Ok((out, built.warnings))
    }

    /// The `.gltf` JSON (referring to its buffer by `bin_uri`, a URI relative to the
    /// document, percent-encoded here), the buffer's bytes and the warnings.
    pub fn to_gltf(&self, bin_uri: &str) -> Result<(Vec<u8>, Vec<u8>, Vec<String>)> {
        let built = build(self, Some(&percent_encode(bin_uri)))?;
        Ok((built.json, built.bin, built.warnings))
    }

    /// Writes the document to `path`, choosing the container from the extension: `glb`
    /// ([`GltfDocument::write_glb_file`]) or `gltf` ([`GltfDocument::write_gltf_file`],
    /// with the buffer beside it); any other extension is [`Error::UnsupportedFormat`].
    pub fn write_file(&self, path: &Path) -> Result<Vec<String>> {
        match super::extension(path).as_str() {
            "glb" => self.write_glb_file(path),
            "gltf" => self.write_gltf_file(path),
            other => Err(Error::UnsupportedFormat(format!(
                "{}: unknown glTF extension '{other}' (expected glb or gltf)",
                path.display()
            ))),
        }
    }

    /// Writes the document as GLB to `path`; I/O errors name the path.
    pub fn write_glb_file(&self, path: &Path) -> Result<Vec<String>> {
        let (bytes, warnings) = self.to_glb()?;
        with_path(path, |w| w.write_all(&bytes).map_err(stream_error))?;
        Ok(warnings)
    }

    /// Writes the document as `path` (JSON) and its buffer beside it, named like `path`
    /// with the extension `bin`; I/O errors name the file.
    pub fn write_gltf_file(&self, path: &Path) -> Result<Vec<String>> {
        let bin_path = path.with_extension("bin");
        let bin_name = bin_path
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| {
                Error::invalid_parameter(
                    "path",
                    format!("{}: the file name is not valid UTF-8", path.display()),
                )
            })?
            .to_string();
        let (json, bin, warnings) = self.to_gltf(&bin_name)?;
        with_path(path, |w| w.write_all(&json).map_err(stream_error))?;
        with_path(&bin_path, |w| w.write_all(&bin).map_err(stream_error))?;
        Ok(warnings)
    }
}

/// The channels of one clip (see [`GltfDocument::from_scene`]).
fn clip_channels(
    clip: &Clip,
    node_of: &impl Fn(usize) -> Result<usize>,
    morph: &[MorphWeights],
    nodes: &[DocumentNode],
) -> Result<Vec<DocumentChannel>> {
    let what = |e: Error, node: usize, path: ChannelPath| match e {
        Error::Gltf(m) => Error::Gltf(format!(
            "clip '{}' node {node} {}: {m}",
            clip.name,
            path.name()
        )),
        other => other,
    };
    let mut channels = Vec::new();
    for j in 0..clip.joint_count() {
        let Some(tracks) = clip.joint(j) else {
            continue;
        };
        let node = node_of(j)?;
        if let Some(t) = &tracks.translation {
            channels.push(DocumentChannel {
                node,
                path: ChannelPath::Translation,
                sampler: KeySampler::from_track(t)
                    .map_err(|e| what(e, node, ChannelPath::Translation))?,
            });
        }
        if let Some(t) = &tracks.rotation {
            channels.push(DocumentChannel {
                node,
                path: ChannelPath::Rotation,
                sampler: KeySampler::from_track(t)
                    .map_err(|e| what(e, node, ChannelPath::Rotation))?,
            });
        }
        if let Some(t) = &tracks.scale {
            channels.push(DocumentChannel {
                node,
                path: ChannelPath::Scale,
                sampler: KeySampler::from_track(t)
                    .map_err(|e| what(e, node, ChannelPath::Scale))?,
            });
        }
    }
    for m in morph {
        let tracks: Vec<Option<&Track<f32>>> = (m.first..m.first + m.count)
            .map(|s| clip.weight(s))
            .collect();
        if tracks.iter().all(Option::is_none) {
            continue;
        }
        if nodes.get(m.node).and_then(|n| n.mesh).is_none() {
            continue;
        }
        // A target without a track keeps its rest weight; glTF has one sampler for all.
        let filled: Vec<Track<f32>> = tracks
            .iter()
            .map(|t| match t {
                Some(t) => Ok((*t).clone()),
                None => Err(Error::Gltf(format!(
                    "clip '{}': node {} has tracks for some morph targets but not all; one glTF sampler drives every target",
                    clip.name, m.node
                ))),
            })
            .collect::<Result<_>>()?;
        let refs: Vec<&Track<f32>> = filled.iter().collect();
        channels.push(DocumentChannel {
            node: m.node,
            path: ChannelPath::Weights,
            sampler: KeySampler::from_weight_tracks(&refs)
                .map_err(|e| what(e, m.node, ChannelPath::Weights))?,
        });
    }
    Ok(channels)
}

/// `uri` with every byte outside RFC 3986's unreserved set and `/` percent-encoded (the
/// `.bin` beside a `.gltf`, here and in the baker).
pub(super) fn percent_encode(uri: &str) -> String {
    let mut out = String::with_capacity(uri.len());
    for b in uri.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

fn err(message: String) -> Error {
    Error::Gltf(message)
}

/// The serialized document: JSON, buffer, warnings.
struct Built {
    json: Vec<u8>,
    bin: Vec<u8>,
    warnings: Vec<String>,
}

/// The JSON document under construction and its buffer.
struct Builder {
    root: json::Root,
    bin: Vec<u8>,
}

fn f32_value(x: f32) -> Value {
    Value::from(f64::from(x))
}

impl Builder {
    /// Appends a buffer view holding `bytes` at a 4-byte boundary.
    fn view(&mut self, bytes: &[u8], target: Option<Target>) -> Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Checked::Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    /// An accessor of `count` elements over a view of `bytes`.
    #[allow(clippy::too_many_arguments)]
    fn accessor(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: ComponentType,
        type_: Type,
        target: Option<Target>,
        bounds: Option<(Vec<f32>, Vec<f32>)>,
    ) -> Index<json::Accessor> {
        let view = self.view(bytes, target);
        let (min, max) = match bounds {
            Some((lo, hi)) => (
                Some(Value::Array(lo.into_iter().map(f32_value).collect())),
                Some(Value::Array(hi.into_iter().map(f32_value).collect())),
            ),
            None => (None, None),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Checked::Valid(GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Checked::Valid(type_),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// A float accessor of `count` elements of `width` components; `bounds` adds `min` and
    /// `max`.
    fn floats(
        &mut self,
        values: &[f32],
        width: usize,
        type_: Type,
        target: Option<Target>,
        bounds: bool,
    ) -> Index<json::Accessor> {
        let count = values.len() / width;
        let bounds = bounds.then(|| {
            let mut lo = vec![f32::INFINITY; width];
            let mut hi = vec![f32::NEG_INFINITY; width];
            for chunk in values.chunks_exact(width) {
                for (c, &v) in chunk.iter().enumerate() {
                    lo[c] = lo[c].min(v);
                    hi[c] = hi[c].max(v);
                }
            }
            (lo, hi)
        });
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.accessor(&bytes, count, ComponentType::F32, type_, target, bounds)
    }
}

fn vec3s(v: &[Vec3]) -> Vec<f32> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

fn vec2s(v: &[Vec2]) -> Vec<f32> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

/// The first non-finite value of `values`, as (element, component).
fn first_non_finite(values: &[f32], width: usize) -> Option<usize> {
    values
        .iter()
        .position(|v| !v.is_finite())
        .map(|k| k / width)
}

/// Checks the structure of `doc` that does not depend on mesh data.
fn check_document(doc: &GltfDocument) -> Result<Vec<Option<usize>>> {
    let n = doc.nodes.len();
    if n == 0 {
        return Err(err(
            "the document has no nodes (a glTF scene needs at least one)".into(),
        ));
    }
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for (i, node) in doc.nodes.iter().enumerate() {
        for &c in &node.children {
            if c >= n {
                return Err(err(format!(
                    "node {i} has child {c}, but there are {n} nodes"
                )));
            }
            if c == i {
                return Err(err(format!("node {i} is its own child")));
            }
            if let Some(p) = parent[c] {
                return Err(err(format!(
                    "node {c} is a child of both node {p} and node {i}: glTF nodes must form trees"
                )));
            }
            parent[c] = Some(i);
        }
        if let Some(m) = node.mesh
            && m >= doc.meshes.len()
        {
            return Err(err(format!(
                "node {i} uses mesh {m}, but there are {} meshes",
                doc.meshes.len()
            )));
        }
        if let Some(s) = node.skin {
            if s >= doc.skins.len() {
                return Err(err(format!(
                    "node {i} uses skin {s}, but there are {} skins",
                    doc.skins.len()
                )));
            }
            if node.mesh.is_none() {
                return Err(err(format!("node {i} has a skin but no mesh")));
            }
        }
        let t = &node.transform;
        if !t.translation.is_finite() || !t.scale.is_finite() || !t.rotation.is_finite() {
            return Err(err(format!("node {i} has a non-finite transform")));
        }
        if t.rotation.length() == 0.0 {
            return Err(err(format!("node {i} has a zero rotation quaternion")));
        }
    }
    // Cycles: every node must reach a root.
    for i in 0..n {
        let mut at = i;
        let mut steps = 0;
        while let Some(p) = parent[at] {
            at = p;
            steps += 1;
            if steps > n {
                return Err(err(format!("node {i} is on a cycle of the node hierarchy")));
            }
        }
    }
    for &r in &doc.scene_roots {
        if r >= n {
            return Err(err(format!(
                "the scene lists node {r}, but there are {n} nodes"
            )));
        }
        if let Some(p) = parent[r] {
            return Err(err(format!(
                "the scene lists node {r}, which is a child of node {p} (scene nodes must be roots)"
            )));
        }
    }
    for (s, skin) in doc.skins.iter().enumerate() {
        if skin.joints.is_empty() {
            return Err(err(format!("skin {s} has no joints")));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (k, &j) in skin.joints.iter().enumerate() {
            if j >= n {
                return Err(err(format!(
                    "skin {s}: joint {k} refers to node {j}, but there are {n} nodes"
                )));
            }
            if !seen.insert(j) {
                return Err(err(format!(
                    "skin {s}: node {j} is listed twice as a joint"
                )));
            }
        }
        if skin.inverse_bind.len() != skin.joints.len() {
            return Err(err(format!(
                "skin {s} has {} joints but {} inverse bind matrices",
                skin.joints.len(),
                skin.inverse_bind.len()
            )));
        }
        if let Some(k) = skin.inverse_bind.iter().position(|m| !m.is_finite()) {
            return Err(err(format!(
                "skin {s}: the inverse bind matrix of joint {k} is not finite"
            )));
        }
        if let Some(r) = skin.skeleton_root
            && r >= n
        {
            return Err(err(format!(
                "skin {s}: the skeleton root is node {r}, but there are {n} nodes"
            )));
        }
    }
    Ok(parent)
}

/// The root nodes of the scene: [`GltfDocument::scene_roots`] (or every parentless node
/// when it is empty), then the root of every tree that holds a joint (or the `skeleton`
/// node) of a skin drawn in the scene but is not in it yet, in the order the skinned
/// nodes and their joints are found, until no skinned node of the scene misses a joint.
///
/// glTF 2.0 section 3.7.3.1 poses a skinned mesh from its joints' nodes, and the
/// validator's `NODE_SKIN_NO_SCENE` error requires the scene drawing a skinned mesh to
/// contain its joints; a document read from a file whose joints are outside the scene
/// (asset generator `Animation_Skin_03`) is therefore written with their trees added.
/// Adding them changes no pose (the reader keeps nodes outside the scene and poses
/// joints from the hierarchy either way); meshes in the added trees become part of the
/// scene.
fn scene_roots(doc: &GltfDocument, parent: &[Option<usize>]) -> Vec<usize> {
    let n = doc.nodes.len();
    let mut roots: Vec<usize> = if doc.scene_roots.is_empty() {
        (0..n).filter(|&i| parent[i].is_none()).collect()
    } else {
        doc.scene_roots.clone()
    };
    let root_of = |mut i: usize| {
        while let Some(p) = parent[i] {
            i = p;
        }
        i
    };
    let mut in_scene = vec![false; n];
    let mut stack: Vec<usize> = roots.clone();
    loop {
        while let Some(i) = stack.pop() {
            if !in_scene[i] {
                in_scene[i] = true;
                stack.extend(&doc.nodes[i].children);
            }
        }
        for node in (0..n).filter(|&k| in_scene[k]) {
            let Some(skin) = doc.nodes[node].skin.and_then(|s| doc.skins.get(s)) else {
                continue;
            };
            for &j in skin.joints.iter().chain(&skin.skeleton_root) {
                let r = root_of(j);
                if !in_scene[r] && !roots.contains(&r) {
                    roots.push(r);
                    stack.push(r);
                }
            }
        }
        if stack.is_empty() {
            break;
        }
    }
    roots
}

/// The number of morph targets of mesh `m` (checked equal across primitives).
fn target_count(mesh: &DocumentMesh, m: usize) -> Result<usize> {
    let count = mesh.primitives.first().map_or(0, |p| p.targets.len());
    if let Some(p) = mesh
        .primitives
        .iter()
        .position(|p| p.targets.len() != count)
    {
        return Err(err(format!(
            "mesh {m}: primitive {p} has {} morph targets but primitive 0 has {count} (glTF requires the same number)",
            mesh.primitives[p].targets.len()
        )));
    }
    Ok(count)
}

/// The influences of a primitive, checked, normalized and padded to whole sets of four:
/// `(slots, joints, weights)`, and the warnings.
fn prepare_influences(
    inf: &RawInfluences,
    vertices: usize,
    joint_count: Option<usize>,
    what: &str,
    warnings: &mut Vec<String>,
) -> Result<(usize, Vec<u32>, Vec<f32>)> {
    let slots = inf.slots;
    if slots == 0 {
        return Err(err(format!(
            "{what}: skin influences with 0 slots per vertex"
        )));
    }
    if inf.joints.len() != slots * vertices || inf.weights.len() != slots * vertices {
        return Err(err(format!(
            "{what}: {vertices} vertices with {slots} influence slots need {} joints and weights, found {} and {}",
            slots * vertices,
            inf.joints.len(),
            inf.weights.len()
        )));
    }
    let padded = slots.div_ceil(4) * 4;
    let mut joints = vec![0u32; padded * vertices];
    let mut weights = vec![0f32; padded * vertices];
    let mut off = 0usize;
    let mut worst: Option<(usize, f64)> = None;
    let mut zero = Vec::new();
    let mut merged: Option<usize> = None;
    let mut merged_count = 0usize;
    for v in 0..vertices {
        let js = &inf.joints[v * slots..(v + 1) * slots];
        let ws = &inf.weights[v * slots..(v + 1) * slots];
        for (s, (&j, &w)) in js.iter().zip(ws).enumerate() {
            if !w.is_finite() || w < 0.0 {
                return Err(err(format!(
                    "{what}: vertex {v} slot {s} has the weight {w} (weights must be finite and not negative)"
                )));
            }
            if w > 0.0
                && let Some(count) = joint_count
                && j as usize >= count
            {
                return Err(err(format!(
                    "{what}: vertex {v} refers to joint {j}, but its skin has {count} joints"
                )));
            }
        }
        let sum: f64 = ws.iter().map(|&w| f64::from(w)).sum();
        if sum == 0.0 {
            zero.push(v);
        } else {
            let off_by = (sum - 1.0).abs();
            if off_by > WEIGHT_SUM_TOLERANCE {
                off += 1;
                if worst.is_none_or(|(_, e)| off_by > e) {
                    worst = Some((v, off_by));
                }
            }
        }
        for (s, (&j, &w)) in js.iter().zip(ws).enumerate() {
            if w == 0.0 {
                continue;
            }
            // A joint listed twice gets one slot with the sum (glTF 2.0 section 3.7.3.3:
            // a joint MUST NOT appear more than once with a non-zero weight).
            let w = f64::from(w) / sum;
            let row = v * padded;
            match (0..s).find(|&e| weights[row + e] > 0.0 && joints[row + e] == j) {
                Some(e) => {
                    weights[row + e] = (f64::from(weights[row + e]) + w) as f32;
                    merged.get_or_insert(v);
                    merged_count += 1;
                }
                None => {
                    joints[row + s] = j;
                    weights[row + s] = w as f32;
                }
            }
        }
    }
    if let Some(v) = merged {
        warnings.push(format!(
            "{what}: {merged_count} slots repeated a joint of their vertex and were merged into its first slot (the first such vertex is {v})"
        ));
    }
    if let Some((v, e)) = worst {
        let sum: f32 = inf.weights[v * slots..(v + 1) * slots].iter().sum();
        warnings.push(format!(
            "{what}: the skin weights of {off} vertices did not sum to 1 and were normalized; the worst is vertex {v}, whose weights summed to {sum} (off by {e:.3e})"
        ));
    }
    if let Some(&v) = zero.first() {
        warnings.push(format!(
            "{what}: {} vertices have no skin weight (the first is vertex {v}); glTF requires weights that sum to 1",
            zero.len()
        ));
    }
    Ok((padded, joints, weights))
}

/// Unit normals for the file (glTF 2.0 section 3.7.2.1: `NORMAL` is a unit vector): a
/// normal within 1e-6 of unit length is written as given; any other non-zero normal `n`
/// as `n / |n|`; a zero normal as the area-weighted normal of the primitive's triangles
/// around its vertex, `normalize(sum_f (b_f - a_f) x (c_f - a_f))`, or `+Y` where they
/// have no area (an unreferenced vertex, or one whose triangles are all degenerate: it
/// draws nothing). Returns the flat values, the vertices whose length was off by more
/// than 1e-3, and the zero ones. Triangles that refer to missing vertices are skipped
/// here (the caller rejects them).
fn unit_normals(
    normals: &[Vec3],
    positions: &[Vec3],
    triangles: &[[u32; 3]],
) -> (Vec<f32>, Vec<usize>, Vec<usize>) {
    let mut out = Vec::with_capacity(3 * normals.len());
    let mut off = Vec::new();
    let mut zero = Vec::new();
    for (v, n) in normals.iter().enumerate() {
        let n = n.as_dvec3();
        let len = n.length();
        let unit = if (len - 1.0).abs() <= 1e-6 {
            n
        } else if len > 0.0 {
            if (len - 1.0).abs() > 1e-3 {
                off.push(v);
            }
            n / len
        } else {
            zero.push(v);
            glam::DVec3::ZERO
        };
        out.extend_from_slice(&unit.as_vec3().to_array());
    }
    if !zero.is_empty() {
        let mut face = vec![glam::DVec3::ZERO; normals.len()];
        for tri in triangles {
            if tri
                .iter()
                .any(|&i| i as usize >= positions.len().min(normals.len()))
            {
                continue;
            }
            let [a, b, c] = tri.map(|i| positions[i as usize].as_dvec3());
            let f = (b - a).cross(c - a);
            for &i in tri {
                face[i as usize] += f;
            }
        }
        for &v in &zero {
            let n = face[v].try_normalize().unwrap_or(glam::DVec3::Y);
            out[3 * v..3 * v + 3].copy_from_slice(&n.as_vec3().to_array());
        }
    }
    (out, off, zero)
}

/// Writes one primitive's accessors.
fn build_primitive(
    b: &mut Builder,
    prim: &Primitive,
    joint_count: Option<usize>,
    what: &str,
    warnings: &mut Vec<String>,
) -> Result<json::mesh::Primitive> {
    let nv = prim.positions.len();
    if nv == 0 {
        return Err(err(format!("{what} has no vertices")));
    }
    let positions = vec3s(&prim.positions);
    if let Some(v) = first_non_finite(&positions, 3) {
        return Err(err(format!("{what}: vertex {v} has a non-finite position")));
    }
    let mut attributes = std::collections::BTreeMap::new();
    let pos = b.floats(&positions, 3, Type::Vec3, Some(Target::ArrayBuffer), true);
    attributes.insert(Checked::Valid(Semantic::Positions), pos);
    if let Some(normals) = &prim.normals {
        if normals.len() != nv {
            return Err(err(format!(
                "{what}: {} normals for {nv} vertices",
                normals.len()
            )));
        }
        let values = vec3s(normals);
        if let Some(v) = first_non_finite(&values, 3) {
            return Err(err(format!("{what}: vertex {v} has a non-finite normal")));
        }
        let (values, off, zero) = unit_normals(normals, &prim.positions, &prim.triangles);
        if let Some(&v) = off.first() {
            warnings.push(format!(
                "{what}: {} normals were not unit vectors, which glTF requires, and were normalized (the first is vertex {v}, of length {})",
                off.len(),
                normals[v].length()
            ));
        }
        if let Some(&v) = zero.first() {
            warnings.push(format!(
                "{what}: {} normals were zero (the first is vertex {v}); each was replaced by the area-weighted normal of the triangles around its vertex, or +Y where they have no area",
                zero.len()
            ));
        }
        let a = b.floats(&values, 3, Type::Vec3, Some(Target::ArrayBuffer), false);
        attributes.insert(Checked::Valid(Semantic::Normals), a);
    }
    for (set, uv) in prim.texcoords.iter().enumerate() {
        if uv.len() != nv {
            return Err(err(format!(
                "{what}: TEXCOORD_{set} has {} values for {nv} vertices",
                uv.len()
            )));
        }
        let values = vec2s(uv);
        if let Some(v) = first_non_finite(&values, 2) {
            return Err(err(format!(
                "{what}: vertex {v} has a non-finite TEXCOORD_{set}"
            )));
        }
        let a = b.floats(&values, 2, Type::Vec2, Some(Target::ArrayBuffer), false);
        attributes.insert(Checked::Valid(Semantic::TexCoords(set as u32)), a);
    }
    if let Some(inf) = &prim.influences {
        let (slots, joints, weights) = prepare_influences(inf, nv, joint_count, what, warnings)?;
        let wide = joints.iter().any(|&j| j > 255);
        let sets = slots / 4;
        for set in 0..sets {
            let mut jb = Vec::new();
            let mut wv = Vec::with_capacity(nv * 4);
            for v in 0..nv {
                let base = v * slots + set * 4;
                for s in 0..4 {
                    let j = joints[base + s];
                    if wide {
                        let j = u16::try_from(j).map_err(|_| {
                            err(format!(
                                "{what}: vertex {v} refers to joint {j}, beyond 65535"
                            ))
                        })?;
                        jb.extend_from_slice(&j.to_le_bytes());
                    } else {
                        jb.push(j as u8);
                    }
                    wv.push(weights[base + s]);
                }
            }
            let component = if wide {
                ComponentType::U16
            } else {
                ComponentType::U8
            };
            let ja = b.accessor(
                &jb,
                nv,
                component,
                Type::Vec4,
                Some(Target::ArrayBuffer),
                None,
            );
            attributes.insert(Checked::Valid(Semantic::Joints(set as u32)), ja);
            let wa = b.floats(&wv, 4, Type::Vec4, Some(Target::ArrayBuffer), false);
            attributes.insert(Checked::Valid(Semantic::Weights(set as u32)), wa);
        }
    }
    if prim.triangles.is_empty() {
        return Err(err(format!("{what} has no triangles")));
    }
    if let Some((t, &i)) = prim
        .triangles
        .iter()
        .enumerate()
        .find_map(|(t, tri)| tri.iter().find(|&&i| i as usize >= nv).map(|i| (t, i)))
    {
        return Err(err(format!(
            "{what}: triangle {t} refers to vertex {i}, but there are {nv} vertices"
        )));
    }
    let indices = if nv <= 65535 {
        let bytes: Vec<u8> = prim
            .triangles
            .iter()
            .flatten()
            .flat_map(|&i| (i as u16).to_le_bytes())
            .collect();
        b.accessor(
            &bytes,
            prim.triangles.len() * 3,
            ComponentType::U16,
            Type::Scalar,
            Some(Target::ElementArrayBuffer),
            None,
        )
    } else {
        let bytes: Vec<u8> = prim
            .triangles
            .iter()
            .flatten()
            .flat_map(|&i| i.to_le_bytes())
            .collect();
        b.accessor(
            &bytes,
            prim.triangles.len() * 3,
            ComponentType::U32,
            Type::Scalar,
            Some(Target::ElementArrayBuffer),
            None,
        )
    };
    let mut targets = Vec::with_capacity(prim.targets.len());
    for (k, target) in prim.targets.iter().enumerate() {
        targets.push(build_target(
            b,
            target,
            nv,
            &format!("{what} morph target {k}"),
        )?);
    }
    Ok(json::mesh::Primitive {
        attributes,
        extensions: None,
        extras: Default::default(),
        indices: Some(indices),
        material: None,
        mode: Checked::Valid(json::mesh::Mode::Triangles),
        targets: (!targets.is_empty()).then_some(targets),
    })
}

fn build_target(
    b: &mut Builder,
    target: &MorphTarget,
    nv: usize,
    what: &str,
) -> Result<json::mesh::MorphTarget> {
    let mut one = |values: &Option<Vec<Vec3>>, name: &str, bounds: bool| -> Result<_> {
        let Some(v) = values else { return Ok(None) };
        if v.len() != nv {
            return Err(err(format!(
                "{what}: {} {name} displacements for {nv} vertices",
                v.len()
            )));
        }
        let values = vec3s(v);
        if let Some(i) = first_non_finite(&values, 3) {
            return Err(err(format!(
                "{what}: vertex {i} has a non-finite {name} displacement"
            )));
        }
        Ok(Some(b.floats(
            &values,
            3,
            Type::Vec3,
            Some(Target::ArrayBuffer),
            bounds,
        )))
    };
    let positions = one(&target.positions, "position", true)?;
    let normals = one(&target.normals, "normal", false)?;
    Ok(json::mesh::MorphTarget {
        positions,
        normals,
        tangents: None,
    })
}

/// Checks a channel's sampler and returns its output, rotation values normalized.
fn check_sampler(ch: &DocumentChannel, targets: usize, what: &str) -> Result<Vec<f32>> {
    let s = &ch.sampler;
    if s.times.is_empty() {
        return Err(err(format!("{what}: the sampler has no keys")));
    }
    if let Some(k) = s.times.iter().position(|t| !t.is_finite()) {
        return Err(err(format!("{what}: key {k} has a non-finite time")));
    }
    if let Some(k) = s.times.windows(2).position(|w| w[1] <= w[0]) {
        return Err(err(format!(
            "{what}: key times must increase strictly, but key {k} is at {} and key {} at {}",
            s.times[k],
            k + 1,
            s.times[k + 1]
        )));
    }
    let width = match ch.path {
        ChannelPath::Translation | ChannelPath::Scale => 3,
        ChannelPath::Rotation => 4,
        ChannelPath::Weights => targets,
    };
    let per_key = if s.interpolation == KeyInterpolation::CubicSpline {
        3
    } else {
        1
    };
    let expected = s.times.len() * per_key * width;
    if s.values.len() != expected {
        return Err(err(format!(
            "{what}: {} key times need {expected} output values ({per_key} x {width} per key), found {}",
            s.times.len(),
            s.values.len()
        )));
    }
    if let Some(k) = s.values.iter().position(|v| !v.is_finite()) {
        return Err(err(format!(
            "{what}: output value {k} (key {}) is not finite",
            k / (per_key * width)
        )));
    }
    let mut values = s.values.clone();
    if ch.path == ChannelPath::Rotation && s.interpolation != KeyInterpolation::CubicSpline {
        for (k, q) in values.chunks_exact_mut(4).enumerate() {
            let len = q
                .iter()
                .map(|&c| f64::from(c) * f64::from(c))
                .sum::<f64>()
                .sqrt();
            if len == 0.0 {
                return Err(err(format!("{what}: the rotation of key {k} is zero")));
            }
            if (len - 1.0).abs() > 1e-6 {
                for c in q.iter_mut() {
                    *c = (f64::from(*c) / len) as f32;
                }
            }
        }
    }
    Ok(values)
}

fn build(doc: &GltfDocument, bin_uri: Option<&str>) -> Result<Built> {
    let parent = check_document(doc)?;
    let mut warnings = Vec::new();
    let mut b = Builder {
        root: json::Root {
            asset: json::Asset {
                generator: Some(GENERATOR.to_string()),
                version: "2.0".to_string(),
                ..Default::default()
            },
            ..Default::default()
        },
        bin: Vec::new(),
    };

    // The skin of each mesh, for the joint-index check (a mesh drawn by nodes with
    // different skins is checked against the smallest).
    let mut mesh_joints: Vec<Option<usize>> = vec![None; doc.meshes.len()];
    for node in &doc.nodes {
        if let (Some(m), Some(s)) = (node.mesh, node.skin) {
            let count = doc.skins[s].joints.len();
            mesh_joints[m] = Some(mesh_joints[m].map_or(count, |c: usize| c.min(count)));
        }
    }
    let mut targets_of_mesh = Vec::with_capacity(doc.meshes.len());
    for (m, mesh) in doc.meshes.iter().enumerate() {
        if mesh.primitives.is_empty() {
            return Err(err(format!("mesh {m} has no primitives")));
        }
        let targets = target_count(mesh, m)?;
        if !mesh.weights.is_empty() && mesh.weights.len() != targets {
            return Err(err(format!(
                "mesh {m} has {} default weights for {targets} morph targets",
                mesh.weights.len()
            )));
        }
        if let Some(k) = mesh.weights.iter().position(|w| !w.is_finite()) {
            return Err(err(format!("mesh {m}: default weight {k} is not finite")));
        }
        targets_of_mesh.push(targets);
        let mut primitives = Vec::with_capacity(mesh.primitives.len());
        for (p, prim) in mesh.primitives.iter().enumerate() {
            primitives.push(build_primitive(
                &mut b,
                prim,
                mesh_joints[m],
                &format!("mesh {m} primitive {p}"),
                &mut warnings,
            )?);
        }
        b.root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: (!mesh.name.is_empty()).then(|| mesh.name.clone()),
            primitives,
            weights: (!mesh.weights.is_empty()).then(|| mesh.weights.clone()),
        });
    }

    for (i, node) in doc.nodes.iter().enumerate() {
        let t = &node.transform;
        if let (Some(w), Some(m)) = (&node.weights, node.mesh)
            && w.len() != targets_of_mesh[m]
        {
            return Err(err(format!(
                "node {i} has {} morph weights, but its mesh {m} has {} morph targets",
                w.len(),
                targets_of_mesh[m]
            )));
        }
        if node.weights.is_some() && node.mesh.is_none() {
            return Err(err(format!("node {i} has morph weights but no mesh")));
        }
        let r = t.rotation.normalize();
        b.root.push(json::Node {
            children: (!node.children.is_empty()).then(|| {
                node.children
                    .iter()
                    .map(|&c| Index::new(c as u32))
                    .collect()
            }),
            mesh: node.mesh.map(|m| Index::new(m as u32)),
            skin: node.skin.map(|s| Index::new(s as u32)),
            name: (!node.name.is_empty()).then(|| node.name.clone()),
            translation: (t.translation != Vec3::ZERO).then(|| t.translation.to_array()),
            rotation: (r != Quat::IDENTITY).then(|| json::scene::UnitQuaternion(r.to_array())),
            scale: (t.scale != Vec3::ONE).then(|| t.scale.to_array()),
            weights: node.weights.clone(),
            ..Default::default()
        });
    }

    for skin in &doc.skins {
        let write_ibm = skin.has_inverse_bind_matrices
            || skin.inverse_bind.iter().any(|m| *m != Mat4::IDENTITY);
        let ibm = write_ibm.then(|| {
            let values: Vec<f32> = skin
                .inverse_bind
                .iter()
                .flat_map(|m| m.to_cols_array())
                .collect();
            b.floats(&values, 16, Type::Mat4, None, false)
        });
        b.root.push(json::Skin {
            extensions: None,
            extras: Default::default(),
            inverse_bind_matrices: ibm,
            joints: skin.joints.iter().map(|&j| Index::new(j as u32)).collect(),
            name: (!skin.name.is_empty()).then(|| skin.name.clone()),
            skeleton: skin.skeleton_root.map(|r| Index::new(r as u32)),
        });
    }

    for (a, anim) in doc.animations.iter().enumerate() {
        if anim.channels.is_empty() {
            return Err(err(format!(
                "animation {a} has no channels (glTF requires at least one)"
            )));
        }
        let mut seen = std::collections::BTreeSet::new();
        let mut channels = Vec::with_capacity(anim.channels.len());
        let mut samplers = Vec::with_capacity(anim.channels.len());
        for (c, ch) in anim.channels.iter().enumerate() {
            let what = format!(
                "animation {a} channel {c} (node {} {})",
                ch.node,
                ch.path.name()
            );
            let Some(node) = doc.nodes.get(ch.node) else {
                return Err(err(format!(
                    "{what}: the node does not exist (there are {} nodes)",
                    doc.nodes.len()
                )));
            };
            if !seen.insert((ch.node, ch.path)) {
                return Err(err(format!(
                    "{what}: a second channel for the same node and path"
                )));
            }
            let targets = match (ch.path, node.mesh) {
                (ChannelPath::Weights, Some(m)) if targets_of_mesh[m] > 0 => targets_of_mesh[m],
                (ChannelPath::Weights, _) => {
                    return Err(err(format!(
                        "{what}: the node has no mesh with morph targets"
                    )));
                }
                _ => 0,
            };
            let values = check_sampler(ch, targets, &what)?;
            let (lo, hi) = (
                ch.sampler.times[0],
                ch.sampler.times[ch.sampler.times.len() - 1],
            );
            let view_bytes: Vec<u8> = ch
                .sampler
                .times
                .iter()
                .flat_map(|t| t.to_le_bytes())
                .collect();
            let input = b.accessor(
                &view_bytes,
                ch.sampler.times.len(),
                ComponentType::F32,
                Type::Scalar,
                None,
                Some((vec![lo], vec![hi])),
            );
            let (width, type_) = match ch.path {
                ChannelPath::Translation | ChannelPath::Scale => (3, Type::Vec3),
                ChannelPath::Rotation => (4, Type::Vec4),
                ChannelPath::Weights => (1, Type::Scalar),
            };
            let output = b.floats(&values, width, type_, None, false);
            let sampler = Index::new(samplers.len() as u32);
            samplers.push(json::animation::Sampler {
                extensions: None,
                extras: Default::default(),
                input,
                interpolation: Checked::Valid(match ch.sampler.interpolation {
                    KeyInterpolation::Step => JsonInterpolation::Step,
                    KeyInterpolation::Linear => JsonInterpolation::Linear,
                    KeyInterpolation::CubicSpline => JsonInterpolation::CubicSpline,
                }),
                output,
            });
            channels.push(json::animation::Channel {
                sampler,
                target: json::animation::Target {
                    extensions: None,
                    extras: Default::default(),
                    node: Index::new(ch.node as u32),
                    path: Checked::Valid(match ch.path {
                        ChannelPath::Translation => Property::Translation,
                        ChannelPath::Rotation => Property::Rotation,
                        ChannelPath::Scale => Property::Scale,
                        ChannelPath::Weights => Property::MorphTargetWeights,
                    }),
                },
                extensions: None,
                extras: Default::default(),
            });
        }
        b.root.push(json::Animation {
            extensions: None,
            extras: Default::default(),
            channels,
            name: (!anim.name.is_empty()).then(|| anim.name.clone()),
            samplers,
        });
    }

    let roots = scene_roots(doc, &parent);
    let scene = b.root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: None,
        nodes: roots.iter().map(|&r| Index::new(r as u32)).collect(),
    });
    b.root.scene = Some(scene);

    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    if !b.bin.is_empty() {
        b.root.push(json::Buffer {
            byte_length: USize64::from(b.bin.len()),
            name: None,
            uri: bin_uri.map(str::to_string),
            extensions: None,
            extras: Default::default(),
        });
    }
    let json = b
        .root
        .to_vec()
        .map_err(|e| err(format!("the document could not be serialized: {e}")))?;
    Ok(Built {
        json,
        bin: b.bin,
        warnings,
    })
}

/// The nodes no node lists as a child, in index order.
fn roots_of(nodes: &[DocumentNode]) -> Vec<usize> {
    let mut child = vec![false; nodes.len()];
    for n in nodes {
        for &c in &n.children {
            if let Some(slot) = child.get_mut(c) {
                *slot = true;
            }
        }
    }
    (0..nodes.len()).filter(|&n| !child[n]).collect()
}
