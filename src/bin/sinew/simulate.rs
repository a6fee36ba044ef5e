//! `sinew simulate SCENE.json --frames N [--out OUT.obj | --out-dir DIR] [--stats STATS.json]
//! [--precision f32|f64]`.
//!
//! One scene format for mass-spring systems and FEM (documented in `docs/scenes.md`). This
//! module reads the file, decides from `object` which simulator runs it, and builds a
//! [`Stepper`]: `simulate_springs` and `simulate_fem` parse their scenes and step them.
//! `sinew simulate` and `sinew bake` both drive a scene through [`build`], so they load
//! and step it the same way.
//!
//! Precision: with `--precision f32` (the default) a mass-spring scene whose integrator
//! has a real-time f32 path runs on it (`symplectic-euler`: `ExplicitClothF32`, `xpbd`:
//! `XpbdF32`; both take pins, gravity, drag, wind and every collider); every other
//! scene, and any scene with `--precision f64`, runs the f64 integrators, the reference.
//! The path that ran is printed and written into the statistics (`"path"`).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{Map, Value};
use sinew::geometry::glam::{DVec3, Vec3};

use crate::Failure;

/// Which arithmetic a scene runs in, where it has the choice.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum Precision {
    /// The real-time f32 path where the scene allows one (the fastest), else f64.
    #[default]
    F32,
    /// The f64 integrators (the reference).
    F64,
}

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
    /// Write per-frame statistics as JSON (`{"path": ..., "frames": [...]}`).
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// f32: the real-time path where the scene has one (symplectic-euler, xpbd cloth);
    /// f64: the reference integrators.
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub precision: Precision,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// A parsed scene document and the folder its relative paths are resolved against.
pub struct Run<'a> {
    /// The whole scene document.
    pub scene: &'a Value,
    /// The folder relative paths in the scene (meshes) are resolved against.
    pub base_dir: &'a Path,
}

/// One frame's statistics, a JSON object (`time`, energies, strain, solver fields).
pub type FrameStats = Map<String, Value>;

/// A scene being simulated, whichever simulator and precision runs it.
pub trait Stepper {
    /// Vertices written per frame: particles, or tet nodes.
    fn vertex_count(&self) -> usize;
    /// The faces written with the vertices (a tet body's boundary; none for a rope).
    fn faces(&self) -> &[[u32; 3]];
    /// Current positions in f64 (converted from the f32 state on the f32 paths), and
    /// the faces.
    fn positions(&mut self) -> (&[DVec3], &[[u32; 3]]);
    /// Current positions rounded to f32, into `out` (one per vertex).
    fn positions_f32(&self, out: &mut [Vec3]);
    /// Advances one frame (`dt`) and returns its statistics.
    fn step(&mut self) -> Result<FrameStats, Failure>;
    /// Frame time `dt` (s).
    fn dt(&self) -> f64;
    /// What ran: integrator and precision, e.g. `xpbd-f32` (the statistics' `path`).
    fn path(&self) -> String;
    /// The same in words, for the summary line.
    fn describe(&self) -> String;
}

/// Which simulator a scene's `object` selects.
enum Simulator {
    Springs,
    Fem,
}

fn simulator_for(scene: &Value) -> Result<Simulator, Failure> {
    let object = scene
        .get("object")
        .and_then(|o| o.as_object())
        .ok_or("scene: `object` is missing or not an object")?;
    let (kind, _) = object
        .iter()
        .next()
        .ok_or("scene: `object` is empty; give one of cloth, rope, mesh, tet_mesh, beam")?;
    match kind.as_str() {
        "cloth" | "rope" | "mesh" | "tet_springs" => Ok(Simulator::Springs),
        "tet_mesh" | "beam" => Ok(Simulator::Fem),
        other => Err(format!(
            "scene: unknown `object` kind `{other}`; expected cloth, rope, mesh, tet_springs, tet_mesh or beam"
        )
        .into()),
    }
}

/// Reads the scene file and builds its stepper.
pub fn build(scene_path: &Path, precision: Precision) -> Result<Box<dyn Stepper>, Failure> {
    let text = std::fs::read_to_string(scene_path)
        .map_err(|e| format!("{}: {e}", scene_path.display()))?;
    let scene: Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", scene_path.display()))?;
    let base_dir = scene_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let run = Run {
        scene: &scene,
        base_dir: &base_dir,
    };
    match simulator_for(&scene)? {
        Simulator::Springs => crate::simulate_springs::build(&run, precision),
        Simulator::Fem => crate::simulate_fem::build(&run),
    }
}

/// The progress bar of `simulate` and `bake` (hidden with `quiet` or without a terminal).
pub fn progress(frames: usize, quiet: bool) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let bar = ProgressBar::new(frames as u64);
        if let Ok(style) = ProgressStyle::with_template("{bar:40} {pos}/{len} frames {msg}") {
            bar.set_style(style);
        }
        bar
    }
}

/// Writes the statistics: `{"path": ..., "precision": ..., "frames": [...]}`.
pub fn write_stats(
    path: &Path,
    stepper: &dyn Stepper,
    frames: Vec<FrameStats>,
) -> Result<(), Failure> {
    let run_path = stepper.path();
    let precision = if run_path.ends_with("f32") {
        "f32"
    } else {
        "f64"
    };
    let frames: Vec<Value> = frames.into_iter().map(Value::Object).collect();
    let doc = serde_json::json!({ "path": run_path, "precision": precision, "frames": frames });
    std::fs::write(path, serde_json::to_string_pretty(&doc)?)
        .map_err(|e| format!("{}: {e}", path.display()).into())
}

/// The error of a frame that failed: its number (1-based) and the frames done.
pub fn frame_failure(frame: usize, frames: usize, e: &Failure) -> String {
    format!(
        "simulation stopped in frame {frame} of {frames} ({} frames done): {e}",
        frame - 1
    )
}

/// Writes positions and faces as OBJ.
pub fn write_obj(path: &Path, positions: &[DVec3], faces: &[[u32; 3]]) -> Result<(), Failure> {
    use std::io::Write;
    let file = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    let mut write = || -> std::io::Result<()> {
        for p in positions {
            writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
        }
        for f in faces {
            writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
        }
        w.flush()
    };
    write().map_err(|e| format!("{}: {e}", path.display()).into())
}

/// Runs `sinew simulate`.
pub fn run(args: &SimulateArgs) -> Result<(), Failure> {
    if args.frames == 0 {
        return Err("--frames must be at least 1".into());
    }
    let mut sim = build(&args.scene, args.precision)?;
    if let Some(dir) = &args.out_dir {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let bar = progress(args.frames, args.quiet);
    let mut frames = Vec::with_capacity(args.frames);
    let mut failure = None;
    let start = std::time::Instant::now();
    for frame in 0..args.frames {
        match sim.step() {
            Ok(stats) => frames.push(stats),
            Err(e) => {
                failure = Some(frame_failure(frame + 1, args.frames, &e));
                break;
            }
        }
        if let Some(dir) = &args.out_dir {
            let path = dir.join(format!("frame_{frame:04}.obj"));
            let (x, faces) = sim.positions();
            write_obj(&path, x, faces)?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let done = frames.len();
    if let Some(path) = &args.stats {
        write_stats(path, sim.as_ref(), frames)?;
    }
    if let Some(e) = failure {
        return Err(e.into());
    }
    if let Some(path) = &args.out {
        let (x, faces) = sim.positions();
        write_obj(path, x, faces)?;
    }
    if !args.quiet {
        eprintln!(
            "simulated {done} frames ({} s) with {} in {:.3} s",
            done as f64 * sim.dt(),
            sim.describe(),
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
