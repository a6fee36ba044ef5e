//! `sinew skin --gpu`: the skinning step of a glTF character on the GPU.
//!
//! Morphs and rigid nodes are evaluated on the CPU (`GltfCharacter::evaluate_on`); each
//! skinned primitive is uploaded once to a resident `SkinnedMeshGpu`, gets its skin's
//! matrices, is skinned by `shaders/skin_lbs.wgsl` or `skin_dqs.wgsl` and read back.

use sinew::geometry::glam::Vec3;
use sinew::solver::gpu::GpuContext;
use sinew::solver::gpu::skinning::{SkinnedMeshGpu, SkinningPipeline};
use sinew::solver::rig::{GltfCharacter, SkinWeights, SkinningMethod};

use crate::Failure;

/// Poses `character` with the skinning on the GPU.
pub fn evaluate(
    character: &mut GltfCharacter,
    clip: Option<usize>,
    time: f32,
    method: SkinningMethod,
) -> Result<(), Failure> {
    let ctx = GpuContext::headless()?;
    let pipeline = SkinningPipeline::new(&ctx, method)?;
    character.evaluate_on(clip, time, &mut |job| {
        let weights = SkinWeights::from_influences(job.influences);
        let mut mesh = SkinnedMeshGpu::new(&ctx, &pipeline, job.positions, job.normals, &weights)?;
        mesh.set_bones(&ctx, job.matrices)?;
        mesh.run(&ctx)?;
        for ((p, n), v) in job
            .out_positions
            .iter_mut()
            .zip(job.out_normals.iter_mut())
            .zip(mesh.read_vertices(&ctx)?)
        {
            *p = Vec3::from_array(v.position);
            *n = Vec3::from_array(v.normal);
        }
        Ok(())
    })?;
    eprintln!("skinned on the GPU: {}", ctx.adapter_info.name);
    Ok(())
}
