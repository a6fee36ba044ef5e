//! `sinew deform`: handle-based deformation of a surface mesh.
//!
//! `sinew deform MESH --method laplacian|laplacian-soft|arap|harmonic|biharmonic|triharmonic
//! --handles H.json --out OUT.obj [--weights cotan|uniform] [--iterations N]`, where
//! `H.json` is `{"handles": [{"vertex": i, "position": [x, y, z]}, ...]}`. Every vertex
//! not listed is free. `OUT.obj` lists the vertices in the input order, then the faces.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use serde::Deserialize;
use sinew::geometry::glam::DVec3;
use sinew::geometry::{TriMesh, io};
use sinew::solver::deform::arap::{ArapDeformer, ArapEnergy, ArapOptions};
use sinew::solver::deform::harmonic::HarmonicDeformer;
use sinew::solver::deform::laplacian::{
    HandleConstraints, LaplacianEditor, LaplacianOptions, LaplacianWeights,
};

use crate::Failure;

/// Arguments of `sinew deform`.
#[derive(Args)]
pub struct DeformArgs {
    /// The surface mesh (OBJ, OFF, glTF/GLB, ...).
    mesh: PathBuf,
    /// Deformation method.
    #[arg(long, value_enum)]
    method: Method,
    /// Handles: `{"handles": [{"vertex": i, "position": [x, y, z]}, ...]}`.
    #[arg(long)]
    handles: PathBuf,
    /// Output OBJ (vertices in input order, then faces).
    #[arg(long)]
    out: PathBuf,
    /// Laplacian weights of the Laplacian-editing methods (ARAP and the k-harmonic
    /// methods always use cotangent weights).
    #[arg(long, value_enum, default_value_t = Weights::Cotan)]
    weights: Weights,
    /// Iterations: ARAP local/global iterations (default 10); for the Laplacian methods,
    /// rounds of rotation re-estimation (default 0: plain Laplacian editing).
    #[arg(long)]
    iterations: Option<usize>,
    /// Weight of the handle rows for `laplacian-soft`.
    #[arg(long, default_value_t = 10.0)]
    soft_weight: f64,
    /// ARAP energy.
    #[arg(long, value_enum, default_value_t = ArapEnergyArg::SpokesAndRims)]
    arap_energy: ArapEnergyArg,
}

#[derive(Clone, Copy, ValueEnum)]
enum Method {
    Laplacian,
    LaplacianSoft,
    Arap,
    Harmonic,
    Biharmonic,
    Triharmonic,
}

#[derive(Clone, Copy, ValueEnum)]
enum Weights {
    Cotan,
    Uniform,
}

#[derive(Clone, Copy, ValueEnum)]
enum ArapEnergyArg {
    Spokes,
    SpokesAndRims,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HandleFile {
    handles: Vec<HandleEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HandleEntry {
    vertex: usize,
    position: [f64; 3],
}

/// Reads a handle file into vertex indices and target positions.
fn read_handles(path: &Path) -> Result<(Vec<usize>, Vec<DVec3>), Failure> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read handle file {}: {e}", path.display()))?;
    let file: HandleFile =
        serde_json::from_str(&text).map_err(|e| format!("handle file {}: {e}", path.display()))?;
    Ok(file
        .handles
        .iter()
        .map(|h| (h.vertex, DVec3::from_array(h.position)))
        .unzip())
}

/// Runs `sinew deform`.
pub fn run(args: &DeformArgs) -> Result<(), Failure> {
    let mesh = io::read_tri_mesh(&args.mesh)?;
    let (vertices, targets) = read_handles(&args.handles)?;
    let mut out = mesh.positions().to_vec();
    match args.method {
        Method::Laplacian | Method::LaplacianSoft => {
            let options = LaplacianOptions {
                weights: match args.weights {
                    Weights::Cotan => LaplacianWeights::Cotangent,
                    Weights::Uniform => LaplacianWeights::Uniform,
                },
                constraints: match args.method {
                    Method::LaplacianSoft => HandleConstraints::Soft {
                        weight: args.soft_weight,
                    },
                    _ => HandleConstraints::Hard,
                },
            };
            let mut editor = LaplacianEditor::new(&mesh, &vertices, &options)?;
            editor.solve_rotation_aware(&targets, args.iterations.unwrap_or(0), &mut out)?;
        }
        Method::Arap => {
            let options = ArapOptions {
                energy: match args.arap_energy {
                    ArapEnergyArg::Spokes => ArapEnergy::Spokes,
                    ArapEnergyArg::SpokesAndRims => ArapEnergy::SpokesAndRims,
                },
            };
            let mut arap = ArapDeformer::new(&mesh, &vertices, &options)?;
            let report = arap.solve(&targets, args.iterations.unwrap_or(10), &mut out)?;
            if let (Some(first), Some(last)) = (report.energies.first(), report.energies.last()) {
                eprintln!(
                    "ARAP: {} iterations, energy {first:.6e} -> {last:.6e}",
                    report.energies.len() - 1
                );
            }
        }
        Method::Harmonic | Method::Biharmonic | Method::Triharmonic => {
            let k = match args.method {
                Method::Harmonic => 1,
                Method::Biharmonic => 2,
                _ => 3,
            };
            let mut deformer = HarmonicDeformer::new(&mesh, k, &vertices)?;
            deformer.solve(&targets, &mut out)?;
        }
    }
    let deformed = TriMesh::new(out, mesh.triangles().to_vec())?;
    io::obj::write_file(&args.out, &deformed)?;
    eprintln!(
        "wrote {} ({} vertices, {} handles)",
        args.out.display(),
        deformed.vertex_count(),
        vertices.len()
    );
    Ok(())
}
