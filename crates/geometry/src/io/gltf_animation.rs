//! glTF 2.0 animations and skins (`.gltf`, `.glb`): every node as a joint of one
//! [`Skeleton`], every animation as a [`Clip`], every skin with its joints and inverse
//! bind matrices.
//!
//! # Nodes
//!
//! All nodes of the document form a forest (a node has at most one parent, no cycles);
//! [`GltfAnimation::nodes`] is that forest as a skeleton in a topological order
//! (depth-first from the parentless nodes in index order), with
//! [`GltfAnimation::joint_of_node`] and [`GltfAnimation::node_of_joint`] between node
//! indices and joint indices. A node's local transform is `T * R * S` from its
//! `translation`, `rotation`, `scale`, or its `matrix` decomposed into TRS (glTF 2.0
//! specification, section 3.5.3); world matrices are `W = W_parent * L`
//! ([`GltfAnimation::world`]). Nodes that no scene lists are kept: skins may use them.
//!
//! # Animations
//!
//! Each channel targets a node's `translation`, `rotation`, `scale` or morph `weights`
//! through a sampler whose input accessor holds the key times (seconds, strictly
//! increasing) and whose output holds the values (section 3.11):
//!
//! - `LINEAR` and `STEP`: one value per key (per morph target for weights);
//! - `CUBICSPLINE`: three per key, in-tangent `a_k`, value `v_k`, out-tangent `b_k`;
//!   sampled with the Hermite formula of Appendix C (see [`crate::curve`]).
//!
//! A sampler whose output count does not fit its input count is an error naming the
//! animation, the channel and both counts. Rotation keys are normalised, their
//! hemisphere fixed, and linear rotation keys are slerped on the short arc, as the
//! specification's slerp does. For CUBICSPLINE rotations, a key whose quaternion is on
//! the other hemisphere from the previous one is negated with its tangents (the same
//! rotation); the specification leaves such data to the exporter, and the normalised
//! Hermite curve between opposite quaternions would otherwise pass near zero. Before the first and after the last key a track holds
//! the end value (the specification's clamping). Morph weights of all meshes share one
//! flat array ([`GltfAnimation::morph_weights`] gives each node's slots).
//!
//! # Skins
//!
//! A [`Skin`] lists joint nodes, inverse bind matrices (the identity for each joint when
//! the accessor is absent, as the specification says), the optional `skeleton` node and
//! the skin's root ([`Skin::root`]: that node, else the closest common root of the
//! joints). A document may have several skins, each mesh node naming its own.
//! The skinning matrix of joint `k` is `W(joints[k]) * IBM_k`; the transform of the
//! skinned mesh's own node (and of its parents) is ignored, as the specification
//! requires, so [`GltfAnimation::skinning_matrices`] does not take it. Joints may lie
//! outside every scene. Vertex `JOINTS_n` attributes of skinned meshes must index the
//! skin's joint list. [`GltfAnimation::skin_skeleton`] gives a skeleton of a skin's
//! joints alone, parented to their nearest joint ancestors.

use std::path::Path;

use ::gltf::json;
use glam::{Mat4, Quat, Vec3};
use json::accessor::Type;
use json::animation::{Interpolation as GltfInterpolation, Property};
use json::mesh::Semantic;
use json::validation::Checked;

use super::gltf::{Data, Opened, gltf_error, open};
use super::read_bytes;
use crate::clip::{Clip, Pose};
use crate::curve::{Animatable, Interpolation, Track};
use crate::error::{Error, Result};
use crate::skeleton::Skeleton;
use crate::transform::Transform;

/// A skin: joints (node indices), inverse bind matrices and skeleton root.
#[derive(Clone, Debug, PartialEq)]
pub struct Skin {
    /// The skin's name, or `skin {index}`.
    pub name: String,
    /// Joint nodes, in the skin's order (the order `JOINTS_n` indexes).
    pub joints: Vec<usize>,
    /// One inverse bind matrix per joint (identity where the file has none).
    pub inverse_bind: Vec<Mat4>,
    /// The `skeleton` node, if given.
    pub skeleton_root: Option<usize>,
    /// The skin's root node: `skeleton_root` when the file gives one, else the closest
    /// common root of the joints (the deepest node that is, or is an ancestor of, every
    /// joint); `None` when the joints lie in different trees. glTF 2.0 section 5.28
    /// (`skin.skeleton`): the skeleton MUST be that closest common root or one of its
    /// ancestors; a file where it is not reads with a warning.
    pub root: Option<usize>,
    /// Whether the file gave inverse bind matrices.
    pub has_inverse_bind_matrices: bool,
}

/// The morph-weight slots of one node: `weights[first..first + count]` of a [`Pose`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MorphWeights {
    /// The node with the mesh.
    pub node: usize,
    /// First slot.
    pub first: usize,
    /// Number of morph targets.
    pub count: usize,
}

/// A skeleton of one skin's joints (see [`GltfAnimation::skin_skeleton`]).
#[derive(Clone, Debug, PartialEq)]
pub struct SkinSkeleton {
    /// The joints, parented to their nearest joint ancestors; rest transforms relative to
    /// them (roots: their world transform); the skin's inverse bind matrices.
    pub skeleton: Skeleton,
    /// Skeleton joint `i` is skin joint `skin_joint[i]` (the identity permutation when
    /// the skin lists parents before children, as most files do).
    pub skin_joint: Vec<usize>,
}

/// Nodes, animations and skins of a glTF document (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct GltfAnimation {
    nodes: Skeleton,
    node_of_joint: Vec<usize>,
    joint_of_node: Vec<usize>,
    /// One clip per animation, bound to [`GltfAnimation::nodes`] and the morph weights.
    pub clips: Vec<Clip>,
    /// The skins, in file order.
    pub skins: Vec<Skin>,
    morph: Vec<MorphWeights>,
    rest_weights: Vec<f32>,
    /// Messages about input that was read but is outside the specification's rules
    /// (e.g. an animated node with a `matrix`), or that was skipped (an unsupported
    /// extension that is only in `extensionsUsed`, see [`super::gltf`]).
    pub warnings: Vec<String>,
}

fn node_name(node: &json::scene::Node, index: usize) -> String {
    match node.name.as_deref() {
        Some(n) if !n.trim().is_empty() => n.to_string(),
        _ => format!("node_{index}"),
    }
}

/// Index checks that must run before `gltf`'s own validation (which reports them
/// without saying what they are) or that it does not do (animation channel targets).
fn precheck(root: &json::Root) -> Result<()> {
    let nodes = root.nodes.len();
    for (s, skin) in root.skins.iter().enumerate() {
        for (k, j) in skin.joints.iter().enumerate() {
            if j.value() >= nodes {
                return Err(gltf_error(format!(
                    "skin {s}: joint {k} refers to node {}, but there are {nodes} nodes",
                    j.value()
                )));
            }
        }
        if let Some(r) = skin.skeleton
            && r.value() >= nodes
        {
            return Err(gltf_error(format!(
                "skin {s}: the skeleton root is node {}, but there are {nodes} nodes",
                r.value()
            )));
        }
    }
    for (a, anim) in root.animations.iter().enumerate() {
        for (c, channel) in anim.channels.iter().enumerate() {
            let n = channel.target.node.value();
            if n >= nodes {
                return Err(gltf_error(format!(
                    "animation {a} channel {c} targets node {n}, but there are {nodes} nodes"
                )));
            }
            if channel.sampler.value() >= anim.samplers.len() {
                return Err(gltf_error(format!(
                    "animation {a} channel {c} uses sampler {}, but the animation has {} samplers",
                    channel.sampler.value(),
                    anim.samplers.len()
                )));
            }
        }
    }
    for (i, node) in root.nodes.iter().enumerate() {
        if let Some(s) = node.skin
            && s.value() >= root.skins.len()
        {
            return Err(gltf_error(format!(
                "node {i} uses skin {}, but there are {} skins",
                s.value(),
                root.skins.len()
            )));
        }
    }
    Ok(())
}

/// The parent of every node, checking that the nodes form a forest.
fn node_parents(root: &json::Root) -> Result<Vec<Option<usize>>> {
    let n = root.nodes.len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for (i, node) in root.nodes.iter().enumerate() {
        for c in node.children.iter().flatten() {
            let c = c.value();
            if c >= n {
                return Err(gltf_error(format!(
                    "node {i} has child {c}, but there are {n} nodes"
                )));
            }
            if c == i {
                return Err(gltf_error(format!("node {i} is its own child")));
            }
            if let Some(p) = parent[c] {
                return Err(gltf_error(format!(
                    "node {c} is a child of both node {p} and node {i}: glTF nodes must form trees"
                )));
            }
            parent[c] = Some(i);
        }
    }
    Ok(parent)
}

/// The local TRS of a node; `matrix` is decomposed (`warn` is told when it has shear).
fn node_local(
    node: &json::scene::Node,
    index: usize,
    warnings: &mut Vec<String>,
) -> Result<Transform> {
    if let Some(m) = node.matrix {
        let m = Mat4::from_cols_array(&m);
        if !m.is_finite() {
            return Err(gltf_error(format!("node {index} has a non-finite matrix")));
        }
        return Ok(match Transform::from_mat4(&m) {
            Some(t) => t,
            None => {
                warnings.push(format!(
                    "node {index}: its matrix is not a translation-rotation-scale product (shear or zero scale); its nearest TRS is used"
                ));
                let (s, r, t) = m.to_scale_rotation_translation();
                Transform::new(
                    t,
                    if r.is_finite() {
                        r.normalize()
                    } else {
                        Quat::IDENTITY
                    },
                    s,
                )
            }
        });
    }
    let t = node.translation.map_or(Vec3::ZERO, Vec3::from_array);
    let s = node.scale.map_or(Vec3::ONE, Vec3::from_array);
    let r = match &node.rotation {
        Some(q) => {
            let q = Quat::from_array(q.0);
            let len = q.length();
            if !(len.is_finite() && len > 0.0) {
                return Err(gltf_error(format!(
                    "node {index} has a zero or non-finite rotation"
                )));
            }
            q / len
        }
        None => Quat::IDENTITY,
    };
    if !t.is_finite() || !s.is_finite() {
        return Err(gltf_error(format!(
            "node {index} has a non-finite translation or scale"
        )));
    }
    Ok(Transform::new(t, r, s))
}

/// The path from the root of `node`'s tree down to `node` (the forest is acyclic).
fn root_path(parent: &[Option<usize>], node: usize) -> Vec<usize> {
    let mut path = vec![node];
    let mut at = node;
    while let Some(p) = parent.get(at).copied().flatten() {
        if path.len() > parent.len() {
            break;
        }
        path.push(p);
        at = p;
    }
    path.reverse();
    path
}

/// The closest common root of `joints`: the deepest node on the root path of every
/// joint; `None` when they lie in different trees (or `joints` is empty).
fn common_root(parent: &[Option<usize>], joints: &[usize]) -> Option<usize> {
    let (&first, rest) = joints.split_first()?;
    let mut common = root_path(parent, first);
    for &j in rest {
        let path = root_path(parent, j);
        let shared = common.iter().zip(&path).take_while(|(a, b)| a == b).count();
        common.truncate(shared);
    }
    common.last().copied()
}

/// Whether `ancestor` is `node` or one of its ancestors.
fn is_ancestor_or_self(parent: &[Option<usize>], ancestor: usize, node: usize) -> bool {
    root_path(parent, node).contains(&ancestor)
}

/// Builds a track from sampler data, naming the channel in errors.
fn build_track<T: Animatable>(
    times: Vec<f32>,
    values: Vec<T>,
    interpolation: GltfInterpolation,
    what: &str,
) -> Result<Track<T>> {
    let track = match interpolation {
        GltfInterpolation::Linear => Track::new(times, values, Interpolation::Linear),
        GltfInterpolation::Step => Track::new(times, values, Interpolation::Step),
        GltfInterpolation::CubicSpline => Track::cubic_spline(times, &values),
    };
    track.map_err(|e| match e {
        Error::InvalidParameter { message, .. } => gltf_error(format!("{what}: {message}")),
        other => other,
    })
}

/// Checks `values` (of `per_key` per key time and morph target) against the key count.
fn check_count(
    what: &str,
    keys: usize,
    found: usize,
    interpolation: GltfInterpolation,
    targets: usize,
) -> Result<()> {
    let per_key = if interpolation == GltfInterpolation::CubicSpline {
        3
    } else {
        1
    };
    let expected = keys * per_key * targets;
    if found != expected {
        let name = match interpolation {
            GltfInterpolation::Linear => "LINEAR",
            GltfInterpolation::Step => "STEP",
            GltfInterpolation::CubicSpline => "CUBICSPLINE",
        };
        let per = if targets > 1 {
            format!(" x {targets} morph targets")
        } else {
            String::new()
        };
        return Err(gltf_error(format!(
            "{what}: the sampler has {keys} key times but {found} output values; {name} needs {expected} ({per_key} per key{per})"
        )));
    }
    Ok(())
}

fn parse_impl(input: &[u8], base: Option<&Path>) -> Result<GltfAnimation> {
    let opened = open(input, base, &precheck)?;
    let data = Data {
        root: &opened.root,
        buffers: &opened.buffers,
    };
    from_document(&data, opened.warnings)
}

/// Opens a document with the checks this module needs ([`open`] with its precheck).
pub(crate) fn open_document<'a>(input: &'a [u8], base: Option<&Path>) -> Result<Opened<'a>> {
    open(input, base, &precheck)
}

/// The nodes, skins and clips of an opened document; `warnings` (the document's) come
/// first in [`GltfAnimation::warnings`].
pub(crate) fn from_document(data: &Data<'_>, mut warnings: Vec<String>) -> Result<GltfAnimation> {
    let root = data.root;
    let n = root.nodes.len();
    if n == 0 {
        return Err(gltf_error("the document has no nodes"));
    }
    let parent = node_parents(root)?;

    // Topological order: depth-first from the parentless nodes, children in order.
    let mut node_of_joint = Vec::with_capacity(n);
    let mut stack: Vec<usize> = (0..n).rev().filter(|&i| parent[i].is_none()).collect();
    while let Some(i) = stack.pop() {
        node_of_joint.push(i);
        if let Some(children) = &root.nodes[i].children {
            stack.extend(children.iter().rev().map(|c| c.value()));
        }
    }
    if node_of_joint.len() != n {
        return Err(gltf_error(
            "the node hierarchy has a cycle: some nodes are not reachable from a root",
        ));
    }
    let mut joint_of_node = vec![0; n];
    for (j, &node) in node_of_joint.iter().enumerate() {
        joint_of_node[node] = j;
    }
    let mut rest = Vec::with_capacity(n);
    for &node in &node_of_joint {
        rest.push(node_local(&root.nodes[node], node, &mut warnings)?);
    }
    let nodes = Skeleton::new(
        node_of_joint
            .iter()
            .map(|&i| node_name(&root.nodes[i], i))
            .collect(),
        node_of_joint
            .iter()
            .map(|&i| parent[i].map(|p| joint_of_node[p]))
            .collect(),
        rest,
    )?;

    // Morph weights: slots for every node with a mesh that has targets.
    let mut morph = Vec::new();
    let mut rest_weights = Vec::new();
    for (i, node) in root.nodes.iter().enumerate() {
        let Some(m) = node.mesh else { continue };
        let mesh = root.meshes.get(m.value()).ok_or_else(|| {
            gltf_error(format!(
                "node {i} uses mesh {}, which does not exist",
                m.value()
            ))
        })?;
        let count = mesh
            .primitives
            .first()
            .and_then(|p| p.targets.as_ref())
            .map_or(0, Vec::len);
        if count == 0 {
            continue;
        }
        let defaults = node.weights.as_ref().or(mesh.weights.as_ref());
        let first = rest_weights.len();
        for k in 0..count {
            rest_weights.push(defaults.and_then(|w| w.get(k)).copied().unwrap_or(0.0));
        }
        morph.push(MorphWeights {
            node: i,
            first,
            count,
        });
    }

    // Skins.
    let mut skins = Vec::with_capacity(root.skins.len());
    for (s, skin) in root.skins.iter().enumerate() {
        let joints: Vec<usize> = skin.joints.iter().map(|j| j.value()).collect();
        if joints.is_empty() {
            return Err(gltf_error(format!("skin {s} has no joints")));
        }
        let (inverse_bind, has) = match skin.inverse_bind_matrices {
            Some(a) => {
                let what = format!("skin {s} inverse bind matrices");
                let values = data.accessor(a.value(), Type::Mat4, &what)?;
                if values.len() != 16 * joints.len() {
                    return Err(gltf_error(format!(
                        "{what}: the accessor holds {} matrices, but the skin has {} joints",
                        values.len() / 16,
                        joints.len()
                    )));
                }
                let mats = values
                    .chunks_exact(16)
                    .map(|c| {
                        let mut m = [0.0f32; 16];
                        for (o, v) in m.iter_mut().zip(c) {
                            *o = *v as f32;
                        }
                        Mat4::from_cols_array(&m)
                    })
                    .collect();
                (mats, true)
            }
            None => (vec![Mat4::IDENTITY; joints.len()], false),
        };
        let common = common_root(&parent, &joints);
        let skeleton_root = skin.skeleton.map(|r| r.value());
        if let Some(r) = skeleton_root
            && !common.is_some_and(|c| is_ancestor_or_self(&parent, r, c))
        {
            warnings.push(format!(
                "skin {s}: its skeleton node {r} is not the common root of its joints or an ancestor of it"
            ));
        }
        skins.push(Skin {
            name: skin.name.clone().unwrap_or_else(|| format!("skin {s}")),
            joints,
            inverse_bind,
            skeleton_root,
            root: skeleton_root.or(common),
            has_inverse_bind_matrices: has,
        });
    }
    check_skinned_meshes(root, data, &skins)?;

    // Animations.
    let mut clips = Vec::with_capacity(root.animations.len());
    for (a, anim) in root.animations.iter().enumerate() {
        let name = anim
            .name
            .clone()
            .unwrap_or_else(|| format!("animation {a}"));
        let mut clip = Clip::new(name, n, rest_weights.len());
        let mut seen = std::collections::HashSet::new();
        for (c, channel) in anim.channels.iter().enumerate() {
            let node = channel.target.node.value();
            let joint = joint_of_node[node];
            let path = match channel.target.path {
                Checked::Valid(p) => p,
                Checked::Invalid => {
                    return Err(gltf_error(format!(
                        "animation {a} channel {c}: invalid target path"
                    )));
                }
            };
            let sampler = &anim.samplers[channel.sampler.value()];
            let interpolation = match sampler.interpolation {
                Checked::Valid(i) => i,
                Checked::Invalid => {
                    return Err(gltf_error(format!(
                        "animation {a} channel {c}: invalid interpolation"
                    )));
                }
            };
            let path_name = match path {
                Property::Translation => "translation",
                Property::Rotation => "rotation",
                Property::Scale => "scale",
                Property::MorphTargetWeights => "weights",
            };
            let what = format!("animation {a} channel {c} (node {node} {path_name})");
            if !seen.insert((node, path_name)) {
                warnings.push(format!(
                    "{what}: a second channel for the same target; it replaces the first"
                ));
            }
            if root.nodes[node].matrix.is_some() && path != Property::MorphTargetWeights {
                warnings.push(format!(
                    "{what}: the node has a matrix, which animated nodes must not have; the animation replaces its decomposed TRS"
                ));
            }
            let times: Vec<f32> = data
                .accessor(
                    sampler.input.value(),
                    Type::Scalar,
                    &format!("{what} input"),
                )?
                .into_iter()
                .map(|t| t as f32)
                .collect();
            let keys = times.len();
            let out_what = format!("{what} output");
            match path {
                Property::Translation | Property::Scale => {
                    let v = data.accessor(sampler.output.value(), Type::Vec3, &out_what)?;
                    check_count(&what, keys, v.len() / 3, interpolation, 1)?;
                    let values = v
                        .chunks_exact(3)
                        .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
                        .collect();
                    let track = build_track(times, values, interpolation, &what)?;
                    let tracks = clip.joint_mut(joint)?;
                    if path == Property::Translation {
                        tracks.translation = Some(track);
                    } else {
                        tracks.scale = Some(track);
                    }
                }
                Property::Rotation => {
                    let v = data.accessor(sampler.output.value(), Type::Vec4, &out_what)?;
                    check_count(&what, keys, v.len() / 4, interpolation, 1)?;
                    let values = v
                        .chunks_exact(4)
                        .map(|c| {
                            Quat::from_xyzw(c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32)
                        })
                        .collect();
                    clip.joint_mut(joint)?.rotation =
                        Some(build_track(times, values, interpolation, &what)?);
                }
                Property::MorphTargetWeights => {
                    let Some(slots) = morph.iter().find(|m| m.node == node).copied() else {
                        return Err(gltf_error(format!(
                            "{what}: the node has no mesh with morph targets"
                        )));
                    };
                    let v = data.accessor(sampler.output.value(), Type::Scalar, &out_what)?;
                    check_count(&what, keys, v.len(), interpolation, slots.count)?;
                    let m = slots.count;
                    for target in 0..m {
                        let values: Vec<f32> = v
                            .iter()
                            .skip(target)
                            .step_by(m)
                            .map(|&x| x as f32)
                            .collect();
                        let track = build_track(times.clone(), values, interpolation, &what)?;
                        clip.set_weight(slots.first + target, track)?;
                    }
                }
            }
        }
        clips.push(clip);
    }

    Ok(GltfAnimation {
        nodes,
        node_of_joint,
        joint_of_node,
        clips,
        skins,
        morph,
        rest_weights,
        warnings,
    })
}

/// `JOINTS_n` of every primitive of a skinned node's mesh must index its skin's joints.
fn check_skinned_meshes(root: &json::Root, data: &Data<'_>, skins: &[Skin]) -> Result<()> {
    for (i, node) in root.nodes.iter().enumerate() {
        let (Some(s), Some(m)) = (node.skin, node.mesh) else {
            continue;
        };
        let joint_count = skins[s.value()].joints.len();
        let Some(mesh) = root.meshes.get(m.value()) else {
            continue;
        };
        for (p, prim) in mesh.primitives.iter().enumerate() {
            for (semantic, accessor) in &prim.attributes {
                let Checked::Valid(Semantic::Joints(set)) = semantic else {
                    continue;
                };
                let what = format!("mesh {} primitive {p} JOINTS_{set}", m.value());
                let values = data.accessor(accessor.value(), Type::Vec4, &what)?;
                if let Some(k) = values
                    .iter()
                    .position(|&v| v < 0.0 || v.fract() != 0.0 || v >= joint_count as f64)
                {
                    return Err(gltf_error(format!(
                        "{what}: vertex {} refers to joint {}, but skin {} (used by node {i}) has {joint_count} joints",
                        k / 4,
                        values[k],
                        s.value()
                    )));
                }
            }
        }
    }
    Ok(())
}

/// Parses a glTF document or GLB from bytes (buffers must be embedded).
pub fn parse(input: &[u8]) -> Result<GltfAnimation> {
    parse_impl(input, None)
}

/// Reads a `.gltf` or `.glb` file; external buffers are resolved next to it.
pub fn read(path: &Path) -> Result<GltfAnimation> {
    let bytes = read_bytes(path)?;
    parse_impl(&bytes, Some(path.parent().unwrap_or(Path::new("."))))
}

impl GltfAnimation {
    /// Every node as a joint, in topological order (see the module documentation).
    pub fn nodes(&self) -> &Skeleton {
        &self.nodes
    }

    /// The joint of node `node` in [`GltfAnimation::nodes`].
    pub fn joint_of_node(&self, node: usize) -> Option<usize> {
        self.joint_of_node.get(node).copied()
    }

    /// The node of joint `joint`.
    pub fn node_of_joint(&self, joint: usize) -> Option<usize> {
        self.node_of_joint.get(joint).copied()
    }

    /// The morph-weight slots of each node with morph targets.
    pub fn morph_weights(&self) -> &[MorphWeights] {
        &self.morph
    }

    /// The rest pose: every node's own transform, default morph weights (the node's
    /// `weights`, else its mesh's, else 0).
    pub fn rest_pose(&self) -> Pose {
        Pose {
            local: self.nodes.rest_local().to_vec(),
            weights: self.rest_weights.clone(),
        }
    }

    /// The clip called `name`, or with that index.
    pub fn find_clip(&self, name_or_index: &str) -> Option<usize> {
        self.clips
            .iter()
            .position(|c| c.name == name_or_index)
            .or_else(|| {
                name_or_index
                    .parse::<usize>()
                    .ok()
                    .filter(|&i| i < self.clips.len())
            })
    }

    /// The sorted, distinct key times of every track of clip `clip`.
    pub fn key_times(&self, clip: usize) -> Vec<f32> {
        let Some(c) = self.clips.get(clip) else {
            return Vec::new();
        };
        let mut times: Vec<f32> = Vec::new();
        for j in 0..c.joint_count() {
            if let Some(t) = c.joint(j) {
                for tr in [&t.translation, &t.scale].into_iter().flatten() {
                    times.extend_from_slice(tr.times());
                }
                if let Some(r) = &t.rotation {
                    times.extend_from_slice(r.times());
                }
            }
        }
        for w in 0..c.weight_count() {
            if let Some(t) = c.weight(w) {
                times.extend_from_slice(t.times());
            }
        }
        times.sort_by(f32::total_cmp);
        times.dedup();
        times
    }

    /// The world matrix of every joint of [`GltfAnimation::nodes`] with clip `clip`
    /// (`None`: the rest pose) at time `t`; `pose` is overwritten with the sampled local
    /// pose. Both buffers must be sized for the nodes ([`GltfAnimation::rest_pose`]).
    /// Allocation-free.
    pub fn world(
        &self,
        clip: Option<usize>,
        t: f32,
        pose: &mut Pose,
        world: &mut [Mat4],
    ) -> Result<()> {
        if pose.local.len() != self.nodes.joint_count()
            || pose.weights.len() != self.rest_weights.len()
        {
            return Err(Error::invalid_parameter(
                "pose",
                "the pose does not match the document (use rest_pose())",
            ));
        }
        pose.local.copy_from_slice(self.nodes.rest_local());
        pose.weights.copy_from_slice(&self.rest_weights);
        if let Some(c) = clip {
            let clip = self.clips.get(c).ok_or_else(|| {
                Error::invalid_parameter(
                    "clip",
                    format!(
                        "clip {c} does not exist (the file has {})",
                        self.clips.len()
                    ),
                )
            })?;
            clip.sample(t, pose)?;
        }
        self.nodes.forward_kinematics(&pose.local, world)
    }

    /// Skinning matrices of skin `skin`: `out[k] = world[joint k's node] * IBM_k`, with
    /// `world` from [`GltfAnimation::world`] (the skinned mesh node's own transform is
    /// ignored, as the specification requires). Allocation-free.
    pub fn skinning_matrices(&self, skin: usize, world: &[Mat4], out: &mut [Mat4]) -> Result<()> {
        let s = self.skins.get(skin).ok_or_else(|| {
            Error::invalid_parameter("skin", format!("skin {skin} does not exist"))
        })?;
        if world.len() != self.nodes.joint_count() || out.len() != s.joints.len() {
            return Err(Error::invalid_parameter(
                "out",
                format!(
                    "expected {} world matrices and {} outputs, found {} and {}",
                    self.nodes.joint_count(),
                    s.joints.len(),
                    world.len(),
                    out.len()
                ),
            ));
        }
        for (k, o) in out.iter_mut().enumerate() {
            *o = world[self.joint_of_node[s.joints[k]]] * s.inverse_bind[k];
        }
        Ok(())
    }

    /// A skeleton of skin `skin`'s joints alone: each joint's parent is its nearest
    /// ancestor node that is a joint of the skin, its rest transform the product of the
    /// node transforms in between (decomposed into TRS; for a root joint, its whole world
    /// transform); inverse bind matrices from the skin. Animated nodes between joints
    /// are frozen at rest: pose through [`GltfAnimation::world`] to include them.
    pub fn skin_skeleton(&self, skin: usize) -> Result<SkinSkeleton> {
        let s = self.skins.get(skin).ok_or_else(|| {
            Error::invalid_parameter("skin", format!("skin {skin} does not exist"))
        })?;
        let world = self.nodes.rest_world();
        let mut skin_index_of_joint: Vec<Option<usize>> = vec![None; self.nodes.joint_count()];
        for (k, &node) in s.joints.iter().enumerate() {
            let j = self.joint_of_node[node];
            if skin_index_of_joint[j].is_some() {
                return Err(gltf_error(format!("skin {skin} lists node {node} twice")));
            }
            skin_index_of_joint[j] = Some(k);
        }
        // The nearest ancestor of each skin joint that is a joint too (node-skeleton index).
        let joint_ancestor = |k: usize| {
            let mut a = self.nodes.parent(self.joint_of_node[s.joints[k]]);
            while let Some(p) = a {
                if skin_index_of_joint[p].is_some() {
                    break;
                }
                a = self.nodes.parent(p);
            }
            a
        };
        // The skin's own order when it lists parents first, else the node-skeleton order.
        let parents_first = (0..s.joints.len())
            .all(|k| joint_ancestor(k).is_none_or(|p| skin_index_of_joint[p] < Some(k)));
        let order: Vec<usize> = if parents_first {
            (0..s.joints.len()).collect()
        } else {
            (0..self.nodes.joint_count())
                .filter_map(|j| skin_index_of_joint[j])
                .collect()
        };
        let mut position = vec![0usize; s.joints.len()];
        for (i, &k) in order.iter().enumerate() {
            position[k] = i;
        }
        let mut names = Vec::with_capacity(order.len());
        let mut parents = Vec::with_capacity(order.len());
        let mut rest = Vec::with_capacity(order.len());
        for &k in &order {
            let j = self.joint_of_node[s.joints[k]];
            let a = joint_ancestor(k);
            let parent = a
                .and_then(|p| skin_index_of_joint[p])
                .map(|pk| position[pk]);
            let relative = match a {
                Some(p) => world[p].inverse() * world[j],
                None => world[j],
            };
            let local = Transform::from_mat4(&relative).unwrap_or_else(|| {
                let (sc, r, t) = relative.to_scale_rotation_translation();
                Transform::new(t, r.normalize(), sc)
            });
            names.push(self.nodes.names()[j].clone());
            parents.push(parent);
            rest.push(local);
        }
        let skeleton = Skeleton::new(names, parents, rest)?
            .with_inverse_bind(order.iter().map(|&k| s.inverse_bind[k]).collect())?;
        Ok(SkinSkeleton {
            skeleton,
            skin_joint: order,
        })
    }
}
