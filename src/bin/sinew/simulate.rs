//! `sinew simulate SCENE.json --frames N [--out OUT.obj | --out-dir DIR] [--stats STATS.json]`.
//!
//! One scene format for mass-spring systems and FEM (documented in `docs/scenes.md`). This
//! module reads the file, decides from `object` which simulator runs it, and hands over a
//! [`Run`] with the command-line options; `simulate_springs` and `simulate_fem` do the rest.

use std::path::{Path, PathBuf};

use clap::Args;

use crate::Failure;

/// Arguments of `sinew simulate`.
#[derive(Args)]
pub struct SimulateArgs {
    /// The scene description (JSON).
    pub scene: PathBuf,
    /// Number of frames to simulate (each frame advances `dt`).
    #[arg(long)]
    pub frames: usize,
    /// Write the final positions as OBJ (`v` lines in particle / node order, then faces).
    #[arg(long, conflicts_with = "out_dir")]
    pub out: Option<PathBuf>,
    /// Write one OBJ per frame into this folder (`frame_0000.obj`, ...).
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Write per-frame statistics as JSON (`{"frames": [...]}`).
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// A parsed scene and where its outputs go.
#[allow(dead_code)] // read by the simulators as they land
pub struct Run<'a> {
    /// The whole scene document.
    pub scene: &'a serde_json::Value,
    /// The folder relative paths in the scene (meshes) are resolved against.
    pub base_dir: &'a Path,
    /// The command-line options.
    pub args: &'a SimulateArgs,
}

/// Which simulator a scene's `object` selects.
enum MassSpringSimulation {
    Springs,
    Fem,
}

fn simulator_for(scene: &serde_json::Value) -> Result<MassSpringSimulation, Failure> {
    let object = scene
        .get("object")
        .and_then(|o| o.as_object())
        .ok_or("scene: `object` is missing or not an object")?;
    let (kind, _) = object
        .iter()
        .next()
        .ok_or("scene: `object` is empty; give one of cloth, rope, mesh, tet_mesh, beam")?;
    match kind.as_str() {
        "cloth" | "rope" | "mesh" | "tet_springs" => Ok(MassSpringSimulation::Springs),
        "tet_mesh" | "beam" => Ok(MassSpringSimulation::Fem),
        other => Err(format!(
            "scene: unknown `object` kind `{other}`; expected cloth, rope, mesh, tet_springs, tet_mesh or beam"
        )
        .into()),
    }
}

/// Runs `sinew simulate`.
pub fn run(args: &SimulateArgs) -> Result<(), Failure> {
    if args.frames == 0 {
        return Err("--frames must be at least 1".into());
    }
    let text = std::fs::read_to_string(&args.scene)
        .map_err(|e| format!("{}: {e}", args.scene.display()))?;
    let scene: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", args.scene.display()))?;
    let base_dir = args
        .scene
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let run = Run {
        scene: &scene,
        base_dir: &base_dir,
        args,
    };
    match simulator_for(&scene)? {
        MassSpringSimulation::Springs => crate::simulate_springs::run(&run),
        MassSpringSimulation::Fem => crate::simulate_fem::run(&run),
    }
}
