//! A glTF character skinned on the GPU.
//!
//! [`CharacterSkinnerGpu::evaluate`] poses a [`GltfCharacter`] as
//! [`GltfCharacter::evaluate`] does, with the skinning step — linear blend or dual
//! quaternion, `skin_lbs.wgsl` or `skin_dqs.wgsl` — on the device: morphs, the animated
//! skeleton and rigid nodes are evaluated on the CPU ([`GltfCharacter::evaluate_on`]),
//! then each skinned primitive gets its skin's matrices `M_j = W(joint j) * IBM_j`, is
//! skinned by the kernel and read back into [`GltfCharacter::primitives`].
//!
//! Each primitive is uploaded once and stays resident (rest vertices, weights, palette
//! and output buffers); it is uploaded again only when its morphed rest vertices change
//! (an animated blendshape), so a character without animated morphs transfers only its
//! bone palettes and the skinned vertices per frame. Reading back blocks, so this is for
//! native code (tests, the CLI, offline baking); the app draws the output buffers
//! directly.

use glam::Vec3;

use super::GpuContext;
use super::skinning::{SkinnedMeshGpu, SkinningPipeline};
use crate::error::Result;
use crate::rig::{GltfCharacter, SkinJob, SkinWeights, SkinningMethod};

/// A resident GPU skinning of one glTF character (see the module documentation).
#[derive(Debug)]
pub struct CharacterSkinnerGpu {
    pipeline: SkinningPipeline,
    /// Per primitive of the character: its resident mesh and the rest vertices it holds.
    meshes: Vec<Option<(SkinnedMeshGpu, Vec<Vec3>)>>,
}

impl CharacterSkinnerGpu {
    /// Compiles the skinning kernel of `method` on `ctx`. Errors: [`crate::Error::Gpu`]
    /// when the device rejects the pipeline.
    pub fn new(ctx: &GpuContext, method: SkinningMethod) -> Result<Self> {
        Ok(CharacterSkinnerGpu {
            pipeline: SkinningPipeline::new(ctx, method)?,
            meshes: Vec::new(),
        })
    }

    /// The skinning method of the kernel.
    pub fn method(&self) -> SkinningMethod {
        self.pipeline.method()
    }

    /// Poses `character`: clip `clip` at time `t` (seconds), or the rest pose for
    /// `None`, skinning on the GPU; the result is in `character.primitives()`. Errors:
    /// those of [`GltfCharacter::evaluate_on`] and of the GPU upload, dispatch and
    /// read-back.
    pub fn evaluate(
        &mut self,
        ctx: &GpuContext,
        character: &mut GltfCharacter,
        clip: Option<usize>,
        t: f32,
    ) -> Result<()> {
        let primitive_count = character.primitives().len();
        if self.meshes.len() != primitive_count {
            self.meshes = (0..primitive_count).map(|_| None).collect();
        }
        let pipeline = &self.pipeline;
        let meshes = &mut self.meshes;
        character.evaluate_on(clip, t, &mut |job: SkinJob<'_>| {
            let slot = &mut meshes[job.primitive];
            let stale = slot
                .as_ref()
                .is_none_or(|(_, rest)| rest.as_slice() != job.positions);
            if stale {
                *slot = None;
            }
            let (mesh, _) = match slot {
                Some(resident) => resident,
                None => {
                    let weights = SkinWeights::from_influences(job.influences);
                    let mesh =
                        SkinnedMeshGpu::new(ctx, pipeline, job.positions, job.normals, &weights)?;
                    slot.insert((mesh, job.positions.to_vec()))
                }
            };
            mesh.set_bones(ctx, job.matrices)?;
            mesh.run(ctx)?;
            let skinned = mesh.read_vertices(ctx)?;
            for ((p, n), v) in job
                .out_positions
                .iter_mut()
                .zip(job.out_normals.iter_mut())
                .zip(&skinned)
            {
                *p = Vec3::from_array(v.position);
                *n = Vec3::from_array(v.normal);
            }
            Ok(())
        })
    }
}
