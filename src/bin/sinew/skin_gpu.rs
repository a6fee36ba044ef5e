//! `sinew skin --gpu`: the skinning step of a glTF character on the GPU, through the
//! solver's resident [`CharacterSkinnerGpu`] (`shaders/skin_lbs.wgsl` or `skin_dqs.wgsl`).

use sinew::solver::gpu::GpuContext;
use sinew::solver::gpu::character::CharacterSkinnerGpu;
use sinew::solver::rig::{GltfCharacter, SkinningMethod};

use crate::Failure;

/// Poses `character` with the skinning on the GPU.
pub fn evaluate(
    character: &mut GltfCharacter,
    clip: Option<usize>,
    time: f32,
    method: SkinningMethod,
) -> Result<(), Failure> {
    let ctx = GpuContext::headless()?;
    let mut skinner = CharacterSkinnerGpu::new(&ctx, method)?;
    skinner.evaluate(&ctx, character, clip, time)?;
    eprintln!("skinned on the GPU: {}", ctx.adapter_info.name);
    Ok(())
}
