//! `sinew skin --gpu`: glTF skinning on the GPU.

use sinew::solver::rig::{GltfCharacter, SkinningMethod};

use crate::Failure;

/// Poses `character` on the GPU.
pub fn evaluate(
    _character: &mut GltfCharacter,
    _clip: Option<usize>,
    _time: f32,
    _method: SkinningMethod,
) -> Result<(), Failure> {
    Err("--gpu: GPU skinning is not wired into the CLI yet".into())
}
