//! The `sinew` command-line tool.
//!
//! - `sinew info FILE [--json]`: format, counts, bounds and validation warnings.
//! - `sinew laplacian MESH --kind cotan|uniform --out L.mtx [--mass voronoi|barycentric
//!   --mass-out M.mtx] [--symmetric]`: Matrix Market files of the operators.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use sinew::geometry::io::{self, Mesh};
use sinew::geometry::operators::{self, MassKind};
use sinew::geometry::{Aabb, ValidationReport};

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
enum LaplacianKind {
    Cotan,
    Uniform,
}

#[derive(Clone, Copy, ValueEnum)]
enum MassArg {
    Voronoi,
    Barycentric,
}

type Failure = Box<dyn std::error::Error>;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info { file, json } => info(&file, json),
        Command::Laplacian {
            mesh,
            kind,
            out,
            mass,
            mass_out,
            symmetric,
        } => laplacian(&mesh, kind, &out, mass.zip(mass_out), symmetric),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn symmetry(symmetric: bool) -> io::mtx::Symmetry {
    if symmetric {
        io::mtx::Symmetry::Symmetric
    } else {
        io::mtx::Symmetry::General
    }
}

fn format_name(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

fn info(file: &Path, json: bool) -> Result<(), Failure> {
    let mesh = io::read_mesh(file)?;
    let (kind, vertices, elements, bounds, report, extra): (
        &str,
        usize,
        usize,
        Option<Aabb>,
        ValidationReport,
        Option<usize>,
    ) = match &mesh {
        Mesh::Tri(m) => (
            "triangle",
            m.vertex_count(),
            m.triangle_count(),
            m.bounds(),
            m.validate(),
            None,
        ),
        Mesh::Tet(m) => (
            "tetrahedral",
            m.vertex_count(),
            m.tet_count(),
            m.bounds(),
            m.validate(),
            Some(m.boundary_triangles().len()),
        ),
    };
    let warnings = report.warnings();
    let element_name = if kind == "triangle" {
        "triangles"
    } else {
        "tetrahedra"
    };
    if json {
        let bounds_json = bounds.map(|b| {
            serde_json::json!({"min": [b.min.x, b.min.y, b.min.z], "max": [b.max.x, b.max.y, b.max.z], "diagonal": b.diagonal()})
        });
        let mut object = serde_json::json!({
            "file": file.display().to_string(),
            "format": format_name(file),
            "mesh": kind,
            "vertices": vertices,
            element_name: elements,
            "bounds": bounds_json,
            "warnings": warnings,
        });
        if let Some(boundary) = extra {
            object["boundary_triangles"] = boundary.into();
        }
        println!("{}", serde_json::to_string_pretty(&object)?);
    } else {
        println!("file: {}", file.display());
        println!("format: {}", format_name(file));
        println!("mesh: {kind}");
        println!("vertices: {vertices}");
        println!("{element_name}: {elements}");
        if let Some(boundary) = extra {
            println!("boundary triangles: {boundary}");
        }
        match bounds {
            Some(b) => println!(
                "bounds: [{}, {}, {}] .. [{}, {}, {}] (diagonal {})",
                b.min.x,
                b.min.y,
                b.min.z,
                b.max.x,
                b.max.y,
                b.max.z,
                b.diagonal()
            ),
            None => println!("bounds: none (no vertices)"),
        }
        if warnings.is_empty() {
            println!("validation: clean");
        }
        for w in &warnings {
            println!("warning: {w}");
        }
    }
    Ok(())
}

fn laplacian(
    path: &Path,
    kind: LaplacianKind,
    out: &Path,
    mass: Option<(MassArg, PathBuf)>,
    symmetric: bool,
) -> Result<(), Failure> {
    let mesh = io::read_mesh(path)?;
    let l = match (&mesh, kind) {
        (Mesh::Tri(m), LaplacianKind::Cotan) => operators::cotangent_laplacian(m)?,
        (Mesh::Tri(m), LaplacianKind::Uniform) => operators::uniform_laplacian(m),
        (Mesh::Tet(m), LaplacianKind::Cotan) => operators::tet_cotangent_laplacian(m)?,
        (Mesh::Tet(m), LaplacianKind::Uniform) => operators::tet_uniform_laplacian(m),
    };
    io::mtx::write_file(out, &l, symmetry(symmetric))?;
    eprintln!(
        "wrote {} ({}x{}, {} nonzeros)",
        out.display(),
        l.nrows(),
        l.ncols(),
        l.nnz()
    );
    if let Some((mass_kind, mass_out)) = mass {
        let kind = match mass_kind {
            MassArg::Voronoi => MassKind::Voronoi,
            MassArg::Barycentric => MassKind::Barycentric,
        };
        let m = match &mesh {
            Mesh::Tri(m) => operators::mass_matrix(m, kind)?,
            Mesh::Tet(m) => operators::tet_mass_matrix(m, kind)?,
        };
        io::mtx::write_file(&mass_out, &m, symmetry(symmetric))?;
        eprintln!(
            "wrote {} ({} diagonal entries)",
            mass_out.display(),
            m.nnz()
        );
    }
    Ok(())
}
