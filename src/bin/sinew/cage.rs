//! `sinew cage`: deform a mesh by the motion of a closed triangle cage.
//!
//! `sinew cage MESH --cage CAGE.obj --deformed CAGE2.obj [--coordinates mvc|harmonic]
//! [--resolution N | --tets TETS] --out OUT.obj`: the coordinates of MESH's vertices are
//! computed at the rest cage (mean value coordinates, Ju, Schaefer and Warren 2005; or
//! harmonic coordinates, Joshi et al. 2007, on a grid of N cells along the cage's longest
//! side, or on the tet mesh TETS of the cage's interior: Medit .mesh, Gmsh .msh, TetGen
//! .node/.ele),
//! then each vertex goes to `sum_j w_j c'_j` with the deformed cage's vertices `c'`.
//! `CAGE2` must have the cage's vertices in the same order. `OUT.obj` lists the vertices
//! in the input order, then the faces.

use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, ValueEnum};
use sinew::geometry::{TriMesh, io};
use sinew::solver::deform::cage::{
    CageCoordinateKind, CageCoordinates, CageDeformer, HarmonicCage, HarmonicCageOptions,
};

use crate::Failure;

/// Arguments of `sinew cage`.
#[derive(Args)]
pub struct CageArgs {
    /// The mesh to deform (OBJ, OFF, glTF/GLB, ...).
    mesh: PathBuf,
    /// The rest cage: a closed, consistently oriented triangle mesh around MESH.
    #[arg(long)]
    cage: PathBuf,
    /// The deformed cage: the same vertices, in the same order, moved.
    #[arg(long)]
    deformed: PathBuf,
    /// Which cage coordinates.
    #[arg(long, value_enum, default_value_t = Coordinates::Mvc)]
    coordinates: Coordinates,
    /// Harmonic coordinates: grid cells along the cage's longest side.
    #[arg(long, default_value_t = HarmonicCageOptions::default().resolution)]
    resolution: usize,
    /// Harmonic coordinates on this tet mesh of the cage's interior instead of a grid
    /// (its boundary must lie on the cage).
    #[arg(long)]
    tets: Option<PathBuf>,
    /// Output OBJ (vertices in input order, then faces).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Clone, Copy, ValueEnum)]
enum Coordinates {
    /// Mean value coordinates (closed form; negative in concave cages).
    Mvc,
    /// Harmonic coordinates (grid Laplace solve; non-negative, inside the cage only).
    Harmonic,
}

/// Runs `sinew cage`.
pub fn run(args: &CageArgs) -> Result<(), Failure> {
    let mesh = io::read_tri_mesh(&args.mesh)?;
    let cage = io::read_tri_mesh(&args.cage)?;
    let deformed = io::read_tri_mesh(&args.deformed)?;
    if deformed.vertex_count() != cage.vertex_count() {
        return Err(format!(
            "the deformed cage {} has {} vertices, the cage {} has {}: they must be the same vertices, moved",
            args.deformed.display(),
            deformed.vertex_count(),
            args.cage.display(),
            cage.vertex_count()
        )
        .into());
    }
    let kind = match args.coordinates {
        Coordinates::Mvc => CageCoordinateKind::MeanValue,
        Coordinates::Harmonic => CageCoordinateKind::Harmonic(HarmonicCageOptions {
            resolution: args.resolution,
            ..HarmonicCageOptions::default()
        }),
    };
    let start = Instant::now();
    let deformer = match (&args.tets, args.coordinates) {
        (Some(path), Coordinates::Harmonic) => {
            let tets = io::read_tet_mesh(path)?;
            CageDeformer::Harmonic(
                HarmonicCage::from_tet_mesh(
                    &cage,
                    &tets,
                    mesh.positions(),
                    HarmonicCageOptions::default().drop_below,
                )
                .map_err(|e| format!("tet mesh {}: {e}", path.display()))?,
            )
        }
        (Some(_), Coordinates::Mvc) => {
            return Err("--tets is for --coordinates harmonic".into());
        }
        (None, _) => CageDeformer::new(&kind, &cage, mesh.positions())
            .map_err(|e| format!("cage {}: {e}", args.cage.display()))?,
    };
    let precompute = start.elapsed();
    let mut out = mesh.positions().to_vec();
    deformer.deform(deformed.positions(), &mut out)?;
    let result = TriMesh::new(out, mesh.triangles().to_vec())?;
    io::obj::write_file(&args.out, &result)?;
    let least = deformer.min_weight().map_or(0.0, |(_, w)| w);
    let detail = match &deformer {
        CageDeformer::MeanValue(_) => "mean value coordinates".to_string(),
        CageDeformer::Harmonic(h) => match h.grid() {
            Some(grid) => format!(
                "harmonic coordinates on a {}x{}x{} grid (h = {:.4e}, {} interior nodes, {} of {} coordinates kept)",
                grid.dims[0],
                grid.dims[1],
                grid.dims[2],
                grid.spacing,
                grid.interior_nodes,
                h.stored_count(),
                h.point_count() * h.cage_vertex_count()
            ),
            None => format!(
                "harmonic coordinates on {} tets ({} interior vertices, {} negative cotangent weights)",
                h.tet_mesh().map_or(0, |t| t.tets),
                h.tet_mesh().map_or(0, |t| t.interior_vertices),
                h.tet_mesh().map_or(0, |t| t.negative_weights)
            ),
        },
    };
    eprintln!(
        "wrote {} ({} vertices, {} cage vertices; {detail}; least coordinate {least:.4e}; precompute {:.1} ms)",
        args.out.display(),
        result.vertex_count(),
        cage.vertex_count(),
        precompute.as_secs_f64() * 1e3
    );
    Ok(())
}
