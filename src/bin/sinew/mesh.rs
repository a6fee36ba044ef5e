//! `sinew info` and `sinew laplacian`: inspect a mesh file and write its operators.

use std::path::{Path, PathBuf};

use sinew::geometry::io::{self, Mesh};
use sinew::geometry::operators::{self, MassKind};
use sinew::geometry::{Aabb, ValidationReport};

use crate::{Failure, LaplacianKind, MassArg};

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

pub fn info(file: &Path, json: bool) -> Result<(), Failure> {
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

pub fn laplacian(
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
