//! The `sinew` command-line tool.
//!
//! - `sinew info FILE [--json]`: format, counts, bounds and every mesh defect found.
//! - `sinew laplacian MESH --kind cotan|uniform --out L.mtx [--mass voronoi|barycentric
//!   --mass-out M.mtx] [--symmetric]`: Matrix Market files of the operators.
//! - `sinew deform MESH --method laplacian|laplacian-soft|arap|harmonic|biharmonic|triharmonic
//!   --handles H.json --out OUT.obj [--weights cotan|uniform] [--iterations N]`.
//! - `sinew cage MESH --cage CAGE.obj --deformed CAGE2.obj [--coordinates mvc|harmonic]
//!   [--resolution N | --tets TETS] --out OUT.obj`: a mesh moved by a cage (mean value
//!   or harmonic coordinates, on a grid or a given tet mesh).
//! - `sinew skin FILE.glb|.gltf [--clip NAME|INDEX] [--time T | --rest] [--method lbs|dqs]
//!   [--gpu] --out OUT.obj`: a glTF character posed (morphs, then skinning) in world space;
//!   `--bake OUT.glb [--fps F]` instead bakes the whole clip to glTF vertex animation.
//! - `sinew skin MESH --skeleton S.tgf --weights W.dmat --pose P.txt [--method lbs|dqs]
//!   --out OUT.obj`: libigl-style skinning.
//! - `sinew geodesic MESH --source I --out D.txt [--time T]`: heat-method geodesic
//!   distance from vertex I, one value per line.
//! - `sinew pose FILE(.bvh|.gltf|.glb) [--clip NAME|INDEX] (--frame N | --time T) [--json]`:
//!   world position and rotation of every joint at a frame or time.
//! - `sinew simulate SCENE.json --frames N [--out OUT.obj | --out-dir DIR] [--stats S.json]
//!   [--precision f32|f64]`: mass-spring and FEM scenes (f32 real-time paths by default
//!   where the scene has one).
//! - `sinew bake SCENE.json --frames N --out OUT.glb [--every K] [--precision f32|f64]`:
//!   a scene simulated and baked to glTF vertex animation (morph targets).
//! - `sinew convert IN --out OUT.glb|OUT.gltf`: glTF re-export, static or tet meshes
//!   (boundary surface, normals), BVH (`--mesh bones` adds a skinned bone mesh), or a
//!   libigl rig: `MESH --skeleton S.tgf --weights W.dmat|bone-heat [--influences K]
//!   [--pose P.txt ...] [--fps F]`, as a skinned glTF.
//! - `sinew weights MESH --skeleton S.tgf --method bbw|bone-heat|distance [--influences K]
//!   [--partition-unity | --normalize] --out W.dmat`: automatic skin weights, one column
//!   per bone.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
mod bake;
mod bake_character;
mod cage;
mod convert;
mod deform;
mod geodesic;
mod info;
mod mesh;
mod pose;
mod retarget;
mod simulate;
mod simulate_fem;
mod simulate_springs;
mod skin;
mod skin_gpu;
mod weights;

#[derive(Parser)]
#[command(
    name = "sinew",
    version,
    about = "Sinew: animation and simulation toolkit"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write glTF (GLB or .gltf) from glTF, a mesh, a BVH or a libigl rig.
    Convert(convert::ConvertArgs),
    /// Deform a surface with handles: Laplacian editing, ARAP or k-harmonic fields.
    Deform(deform::DeformArgs),
    /// Deform a mesh by a cage's motion: mean value or harmonic coordinates.
    Cage(cage::CageArgs),
    /// Pose a glTF character, or skin a mesh with a TGF skeleton, DMAT weights and a pose
    /// (LBS or DQS).
    Skin(skin::SkinArgs),
    /// Play a BVH clip on another skeleton (a glTF character or a BVH) and write it as glTF.
    Retarget(retarget::RetargetArgs),
    /// Automatic skin weights (bounded biharmonic, bone heat or inverse distance) as DMAT.
    Weights(weights::WeightsArgs),
    /// Run a mass-spring or FEM scene (JSON) for some frames.
    Simulate(simulate::SimulateArgs),
    /// Simulate a mass-spring or FEM scene and bake it to glTF vertex animation.
    Bake(bake::BakeArgs),
    /// Print a mesh file's format, element counts, bounds and validation warnings.
    Info {
        /// A mesh file: OBJ, OFF, glTF/GLB, Medit .mesh, Gmsh .msh, TetGen .node/.ele.
        file: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write the Laplacian (and optionally the lumped mass matrix) as Matrix Market.
    Laplacian {
        /// The mesh (a tet mesh gives the tet Laplacian and tet mass).
        mesh: PathBuf,
        /// Which Laplacian.
        #[arg(long, value_enum, default_value_t = LaplacianKind::Cotan)]
        kind: LaplacianKind,
        /// Output Matrix Market file for L.
        #[arg(long)]
        out: PathBuf,
        /// Which lumped mass matrix to write to --mass-out.
        #[arg(long, value_enum, requires = "mass_out")]
        mass: Option<MassArg>,
        /// Output Matrix Market file for M.
        #[arg(long, requires = "mass")]
        mass_out: Option<PathBuf>,
        /// Write `symmetric` Matrix Market (lower triangle only) instead of `general`.
        #[arg(long)]
        symmetric: bool,
    },
    /// Write the heat-method geodesic distance from a vertex, one value per line.
    Geodesic {
        /// The mesh (a tet mesh gives its boundary surface).
        mesh: PathBuf,
        /// The source vertex (0-based).
        #[arg(long)]
        source: usize,
        /// Output text file: one distance per line, in vertex order.
        #[arg(long)]
        out: PathBuf,
        /// Heat flow time t (squared length units); default: mean edge length squared.
        #[arg(long)]
        time: Option<f64>,
    },
    /// Print every joint's world position and rotation (quaternion x y z w) at a frame or
    /// time of a BVH or glTF animation.
    Pose {
        /// A .bvh, .gltf or .glb file.
        file: PathBuf,
        /// The animation (glTF), by name or index; default the first.
        #[arg(long)]
        clip: Option<String>,
        /// Frame index: BVH motion row, or glTF key time of the clip (0-based).
        #[arg(long, conflicts_with = "time", required_unless_present = "time")]
        frame: Option<usize>,
        /// Time in seconds.
        #[arg(long)]
        time: Option<f32>,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Clone, Copy, ValueEnum)]
pub enum LaplacianKind {
    Cotan,
    Uniform,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum MassArg {
    Voronoi,
    Barycentric,
}

/// Any error a command reports: printed as `error: ...` with a failing exit status.
pub type Failure = Box<dyn std::error::Error>;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Convert(args) => convert::run(&args),
        Command::Deform(args) => deform::run(&args),
        Command::Cage(args) => cage::run(&args),
        Command::Skin(args) => skin::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Retarget(args) => retarget::run(&args),
        Command::Bake(args) => bake::run(&args),
        Command::Weights(args) => weights::run(&args),
        Command::Info { file, json } => info::info(&file, json),
        Command::Laplacian {
            mesh,
            kind,
            out,
            mass,
            mass_out,
            symmetric,
        } => mesh::laplacian(&mesh, kind, &out, mass.zip(mass_out), symmetric),
        Command::Geodesic {
            mesh,
            source,
            out,
            time,
        } => geodesic::geodesic(&mesh, source, &out, time),
        Command::Pose {
            file,
            clip,
            frame,
            time,
            json,
        } => match (frame, time) {
            (Some(f), _) => pose::pose(&file, clip.as_deref(), pose::At::Frame(f), json),
            (None, Some(t)) => pose::pose(&file, clip.as_deref(), pose::At::Time(t), json),
            (None, None) => Err("give --frame N or --time T".into()),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
