//! FEM scenes of `sinew simulate` (tet meshes and generated beams).

use crate::Failure;
use crate::simulate::Run;

/// Runs an FEM scene.
pub fn run(_run: &Run) -> Result<(), Failure> {
    Err("FEM scenes are not wired up yet".into())
}
