//! The `sinew` command-line tool.
//!
//! - `sinew info FILE [--json]`: format, counts, bounds and validation warnings.
//! - `sinew laplacian MESH --kind cotan|uniform --out L.mtx [--mass voronoi|barycentric
//!   --mass-out M.mtx] [--symmetric]`: Matrix Market files of the operators.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
mod mesh;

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
        Command::Info { file, json } => mesh::info(&file, json),
        Command::Laplacian {
            mesh,
            kind,
            out,
            mass,
            mass_out,
            symmetric,
        } => mesh::laplacian(&mesh, kind, &out, mass.zip(mass_out), symmetric),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

