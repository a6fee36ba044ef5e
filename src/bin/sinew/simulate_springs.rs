//! Mass-spring scenes of `sinew simulate` (cloth, rope, triangle meshes).

use crate::Failure;
use crate::simulate::Run;

/// Runs a mass-spring scene.
pub fn run(_run: &Run) -> Result<(), Failure> {
    Err("mass-spring scenes are not wired up yet".into())
}
