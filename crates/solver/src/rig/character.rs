//! End-to-end evaluation of a skinned, morphed, animated glTF character.
//!
//! [`GltfCharacter::evaluate`] samples a clip at time `t` (or takes the rest pose: node
//! transforms from the file, default morph weights), then for every mesh primitive of
//! the scene, in the order of [`GltfScene::instances`]:
//!
//! 1. **morphs**: `V = V_0 + sum_k w_k D_k` with the node's animated weights
//!    ([`Blendshapes`]; normals likewise, renormalized);
//! 2. **skinning**, for a node with a skin: the skinning matrices
//!    `M_j = W(joint j) * IBM_j` (the mesh node's own transform is ignored, as the glTF
//!    specification requires) drive linear blend or dual quaternion skinning of the
//!    morphed vertices, which gives world coordinates directly; a node without a skin
//!    is moved by its world matrix (normals by its inverse transpose).
//!
//! Everything is sized at construction; `evaluate` allocates nothing. The bounds of the
//! posed meshes are recomputed after skinning ([`GltfCharacter::bounds`]).

use glam::{Affine3A, Mat3A, Mat4, Vec3, Vec3A};
use sinew_geometry::clip::Pose;
use sinew_geometry::io::gltf_skin::{GltfScene, Primitive};

use super::skinning::cofactor;
use super::{
    Blendshapes, BonePalette, Influences, dual_quaternion_skin_normals, linear_blend_skin_normals,
};
use crate::error::{Error, Result};

/// Which skinning formula [`GltfCharacter::evaluate`] uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SkinningMethod {
    /// Linear blend skinning.
    #[default]
    Linear,
    /// Dual quaternion skinning (two-phase for scaled joints).
    DualQuaternion,
}

/// A posed primitive of a [`GltfCharacter`].
#[derive(Clone, Debug)]
pub struct PosedPrimitive {
    /// The node that draws it.
    pub node: usize,
    /// Its mesh.
    pub mesh: usize,
    /// Its index in the mesh.
    pub primitive: usize,
    /// World-space positions after [`GltfCharacter::evaluate`] (vertex order of the file).
    pub positions: Vec<Vec3>,
    /// World-space unit normals (zero where the file has none).
    pub normals: Vec<Vec3>,
    /// Triangles, indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
}

/// One skinned primitive handed to the skinning step of
/// `GltfCharacter::evaluate_with`: the morphed vertices, their influences, the skin's
/// matrices `M_j = W(joint j) * IBM_j`, and where the world-space result goes.
pub struct SkinJob<'a> {
    /// Index of the primitive in [`GltfCharacter::primitives`].
    pub primitive: usize,
    /// Morphed positions (skin space).
    pub positions: &'a [Vec3],
    /// Morphed normals (zero where the file has none).
    pub normals: &'a [Vec3],
    /// The primitive's influences.
    pub influences: &'a Influences,
    /// The skin's matrices, one per joint.
    pub matrices: &'a [Mat4],
    /// World-space positions to fill.
    pub out_positions: &'a mut [Vec3],
    /// World-space unit normals to fill.
    pub out_normals: &'a mut [Vec3],
}

/// A skinning step that replaces the CPU's (see [`GltfCharacter::evaluate_on`]).
pub type SkinStep<'s> = dyn FnMut(SkinJob<'_>) -> Result<()> + 's;

/// Per-primitive state: rest data, skinning and morph inputs, scratch.
#[derive(Clone, Debug)]
struct PrimitiveState {
    instance: usize,
    rest: Vec<Vec3>,
    rest_normals: Vec<Vec3>,
    influences: Option<Influences>,
    shapes: Option<(Blendshapes, usize)>,
    morphed: Vec<Vec3>,
    morphed_normals: Vec<Vec3>,
}

/// Per-skin palettes, reused every frame.
#[derive(Clone, Debug)]
struct SkinState {
    matrices: Vec<Mat4>,
    /// The palette of linear blend skinning (no dual quaternion work per frame).
    linear: BonePalette,
    dual: BonePalette,
}

/// A glTF character ready to be posed (see the module documentation).
#[derive(Clone, Debug)]
pub struct GltfCharacter {
    scene: GltfScene,
    states: Vec<PrimitiveState>,
    skins: Vec<SkinState>,
    posed: Vec<PosedPrimitive>,
    pose: Pose,
    world: Vec<Mat4>,
    warnings: Vec<String>,
}

fn primitive_name(node: usize, p: &Primitive) -> String {
    format!("node {node} primitive {}", p.index)
}

impl GltfCharacter {
    /// Validates the scene and sizes every buffer: influences are normalized (with
    /// warnings, see [`Influences::from_raw`]), morph targets become sparse
    /// [`Blendshapes`].
    ///
    /// Errors: a skinned node whose primitive has no `JOINTS_0`/`WEIGHTS_0`, joint
    /// indices out of the skin's range, negative or non-finite weights, or a primitive
    /// whose morph target count differs from the node's weight count.
    pub fn new(scene: GltfScene) -> Result<Self> {
        let animation = &scene.animation;
        // The reader's warnings first (skipped extensions, weights it normalized).
        let mut warnings = scene.warnings.clone();
        let mut states = Vec::new();
        let mut posed = Vec::new();
        for (i, instance) in scene.instances.iter().enumerate() {
            let slots = animation
                .morph_weights()
                .iter()
                .find(|m| m.node == instance.node)
                .copied();
            for p in &instance.primitives {
                let name = primitive_name(instance.node, p);
                let n = p.positions.len();
                let influences = match (instance.skin, &p.influences) {
                    (Some(s), Some(raw)) => {
                        let skin = animation.skins.get(s).ok_or_else(|| {
                            Error::invalid_parameter(
                                "skin",
                                format!("{name} uses skin {s}, which does not exist"),
                            )
                        })?;
                        let (influences, report) = Influences::from_raw(raw, skin.joints.len())
                            .map_err(|e| {
                                Error::invalid_parameter("influences", format!("{name}: {e}"))
                            })?;
                        warnings.extend(
                            report
                                .warnings()
                                .into_iter()
                                .map(|w| format!("{name}: {w}")),
                        );
                        Some(influences)
                    }
                    (Some(s), None) => {
                        return Err(Error::invalid_parameter(
                            "influences",
                            format!("{name} is skinned by skin {s} but has no JOINTS_0/WEIGHTS_0"),
                        ));
                    }
                    (None, _) => None,
                };
                let shapes = if p.targets.is_empty() {
                    None
                } else {
                    let slots = slots.ok_or_else(|| {
                        Error::invalid_parameter(
                            "targets",
                            format!("{name} has morph targets but its node has no weights"),
                        )
                    })?;
                    if slots.count != p.targets.len() {
                        return Err(Error::invalid_parameter(
                            "targets",
                            format!(
                                "{name} has {} morph targets, but its node has {} weights",
                                p.targets.len(),
                                slots.count
                            ),
                        ));
                    }
                    let mut shapes = Blendshapes::new(n);
                    for t in &p.targets {
                        shapes.add_dense(t.positions.as_deref(), t.normals.as_deref())?;
                    }
                    Some((shapes, slots.first))
                };
                let rest_normals = p.normals.clone().unwrap_or_else(|| vec![Vec3::ZERO; n]);
                states.push(PrimitiveState {
                    instance: i,
                    rest: p.positions.clone(),
                    rest_normals,
                    influences,
                    shapes,
                    morphed: p.positions.clone(),
                    morphed_normals: p.normals.clone().unwrap_or_else(|| vec![Vec3::ZERO; n]),
                });
                posed.push(PosedPrimitive {
                    node: instance.node,
                    mesh: instance.mesh,
                    primitive: p.index,
                    positions: vec![Vec3::ZERO; n],
                    normals: vec![Vec3::ZERO; n],
                    triangles: p.triangles.clone(),
                });
            }
        }
        let skins = animation
            .skins
            .iter()
            .map(|s| SkinState {
                matrices: vec![Mat4::IDENTITY; s.joints.len()],
                linear: BonePalette::linear_only(s.joints.len()),
                dual: BonePalette::new(s.joints.len()),
            })
            .collect();
        let pose = animation.rest_pose();
        let world = vec![Mat4::IDENTITY; animation.nodes().joint_count()];
        let mut character = GltfCharacter {
            scene,
            states,
            skins,
            posed,
            pose,
            world,
            warnings,
        };
        character.evaluate(None, 0.0, SkinningMethod::Linear)?;
        Ok(character)
    }

    /// The scene this character was built from.
    pub fn scene(&self) -> &GltfScene {
        &self.scene
    }

    /// What was repaired or skipped on load: the reader's warnings
    /// ([`GltfScene::warnings`]), then the influences' ([`Influences::from_raw`]).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The posed primitives, in scene order (see the module documentation).
    pub fn primitives(&self) -> &[PosedPrimitive] {
        &self.posed
    }

    /// World matrices of the scene's nodes after the last evaluation, indexed like the
    /// joints of `scene().animation.nodes()` (see `GltfAnimation::joint_of_node`).
    pub fn joint_world(&self) -> &[Mat4] {
        &self.world
    }

    /// The skinning matrices `M_j = W(joint j) * IBM_j` of skin `skin` after the last
    /// evaluation, one per joint of the skin; `None` for a skin that does not exist.
    pub fn skinning_matrices(&self, skin: usize) -> Option<&[Mat4]> {
        self.skins.get(skin).map(|s| s.matrices.as_slice())
    }

    /// The skin that deforms primitive `primitive` (an index into
    /// [`GltfCharacter::primitives`]) and its normalized influences; `None` for a rigid
    /// primitive or an index out of range.
    pub fn skin_influences(&self, primitive: usize) -> Option<(usize, &Influences)> {
        let state = self.states.get(primitive)?;
        let skin = self.scene.instances[state.instance].skin?;
        Some((skin, state.influences.as_ref()?))
    }

    /// The local pose and morph weights of the last evaluation.
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Poses the character: clip `clip` at time `t` (seconds; clamped to the clip as
    /// glTF says), or the rest pose for `None`, skinning on the CPU with `method`.
    pub fn evaluate(&mut self, clip: Option<usize>, t: f32, method: SkinningMethod) -> Result<()> {
        self.evaluate_with(clip, t, method, None)
    }

    /// [`GltfCharacter::evaluate`] with the skinning step done by `skin` (for example on
    /// the GPU): morphs and rigid nodes are evaluated here, then `skin` gets one
    /// [`SkinJob`] per skinned primitive and must fill its outputs.
    pub fn evaluate_on(
        &mut self,
        clip: Option<usize>,
        t: f32,
        skin: &mut SkinStep<'_>,
    ) -> Result<()> {
        self.evaluate_with(clip, t, SkinningMethod::Linear, Some(skin))
    }

    fn evaluate_with(
        &mut self,
        clip: Option<usize>,
        t: f32,
        method: SkinningMethod,
        mut external: Option<&mut SkinStep<'_>>,
    ) -> Result<()> {
        if !t.is_finite() {
            return Err(Error::invalid_parameter(
                "t",
                format!("time {t} is not finite"),
            ));
        }
        let animation = &self.scene.animation;
        animation.world(clip, t, &mut self.pose, &mut self.world)?;
        for (s, state) in self.skins.iter_mut().enumerate() {
            animation.skinning_matrices(s, &self.world, &mut state.matrices)?;
            if external.is_some() {
                continue;
            }
            match method {
                SkinningMethod::Linear => state.linear.set_matrices(&state.matrices)?,
                SkinningMethod::DualQuaternion => state.dual.set_matrices(&state.matrices)?,
            }
        }
        for (index, (state, out)) in self
            .states
            .iter_mut()
            .zip(self.posed.iter_mut())
            .enumerate()
        {
            let instance = &self.scene.instances[state.instance];
            let (positions, normals) = match &state.shapes {
                Some((shapes, first)) => {
                    let weights = &self.pose.weights[*first..*first + shapes.target_count()];
                    shapes.apply_with_normals(
                        &state.rest,
                        &state.rest_normals,
                        weights,
                        &mut state.morphed,
                        &mut state.morphed_normals,
                    )?;
                    (&state.morphed, &state.morphed_normals)
                }
                None => (&state.rest, &state.rest_normals),
            };
            match (instance.skin, &state.influences) {
                (Some(s), Some(influences)) => {
                    let skin = &self.skins[s];
                    if let Some(external) = external.as_mut() {
                        external(SkinJob {
                            primitive: index,
                            positions,
                            normals,
                            influences,
                            matrices: &skin.matrices,
                            out_positions: &mut out.positions,
                            out_normals: &mut out.normals,
                        })?;
                        continue;
                    }
                    match method {
                        SkinningMethod::Linear => linear_blend_skin_normals(
                            positions,
                            normals,
                            influences,
                            &skin.linear,
                            &mut out.positions,
                            &mut out.normals,
                        )?,
                        SkinningMethod::DualQuaternion => dual_quaternion_skin_normals(
                            positions,
                            normals,
                            influences,
                            &skin.dual,
                            &mut out.positions,
                            &mut out.normals,
                        )?,
                    }
                }
                _ => {
                    let joint = animation.joint_of_node(instance.node).ok_or_else(|| {
                        Error::invalid_parameter(
                            "node",
                            format!("node {} does not exist", instance.node),
                        )
                    })?;
                    let m = Affine3A::from_mat4(self.world[joint]);
                    // The inverse transpose up to a positive factor, defined for singular
                    // matrices too; the sign keeps mirrored nodes' normals outward.
                    let normal_matrix: Mat3A =
                        cofactor(&m.matrix3) * m.matrix3.determinant().signum();
                    for ((o, on), (p, n)) in out
                        .positions
                        .iter_mut()
                        .zip(out.normals.iter_mut())
                        .zip(positions.iter().zip(normals))
                    {
                        *o = m.transform_point3(*p);
                        *on = (normal_matrix * Vec3A::from(*n)).normalize_or_zero().into();
                    }
                }
            }
        }
        Ok(())
    }

    /// Axis-aligned bounds `(min, max)` of every posed vertex; `None` without vertices.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut all = self.posed.iter().flat_map(|p| p.positions.iter());
        let first = *all.next()?;
        Some(all.fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))))
    }
}
