//! `sinew info`: a mesh file's format, counts, bounds and every defect found.
//!
//! The analysis lives in the geometry library ([`sinew::geometry::defects`] for triangle
//! meshes, [`sinew::geometry::TetMesh::validate`] for tet meshes); this command only
//! prints it, as text or as one JSON object.

use std::path::Path;

use serde_json::{Value, json};
use sinew::geometry::Aabb;
use sinew::geometry::defects::{self, MeshDefects};
use sinew::geometry::io::{self, Mesh};

use crate::Failure;

/// How many culprits of each kind the text output names.
const SHOWN: usize = 8;

fn format_name(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// The defects as JSON: every list in full, plus counts.
fn defects_json(d: &MeshDefects) -> Value {
    json!({
        "clean": d.is_clean(),
        "unreferenced_vertices": {
            "count": d.unreferenced_vertices.len(),
            "indices": d.unreferenced_vertices,
        },
        "duplicate_vertices": {
            "count": d.duplicate_vertex_count(),
            "groups": d.duplicate_vertices,
        },
        "degenerate_faces": {
            "count": d.degenerate_faces.len(),
            "indices": d.degenerate_faces,
        },
        "duplicate_faces": {
            "count": d.duplicate_faces.len(),
            "pairs": d.duplicate_faces.iter().map(|f| json!({"face": f.face, "first": f.first})).collect::<Vec<_>>(),
        },
        "non_manifold_edges": {
            "count": d.non_manifold_edges.len(),
            "edges": d.non_manifold_edges.iter().map(|e| json!({"edge": e.edge, "faces": e.faces})).collect::<Vec<_>>(),
        },
        "non_manifold_vertices": {
            "count": d.non_manifold_vertices.len(),
            "indices": d.non_manifold_vertices,
        },
        "boundary_loops": {
            "count": d.boundary_loops.len(),
            "sizes": d.boundary_loop_sizes(),
            "loops": d.boundary_loops,
        },
        "components": {
            "count": d.components.len(),
            "list": d.components.iter().map(|c| json!({"first_vertex": c.first_vertex, "vertices": c.vertices, "faces": c.faces})).collect::<Vec<_>>(),
        },
        "orientation": {
            "consistent": d.is_consistently_oriented(),
            "inconsistent_edges": d.inconsistent_edges,
        },
    })
}

/// What is printed about a mesh.
struct Summary {
    kind: &'static str,
    vertices: usize,
    elements: usize,
    bounds: Option<Aabb>,
    /// Triangle meshes only.
    defects: Option<MeshDefects>,
    warnings: Vec<String>,
    /// Tet meshes only: the number of boundary triangles.
    boundary: Option<usize>,
}

pub fn info(file: &Path, json_output: bool) -> Result<(), Failure> {
    let mesh = io::read_mesh(file)?;
    let Summary {
        kind,
        vertices,
        elements,
        bounds,
        defects,
        warnings,
        boundary,
    } = match &mesh {
        Mesh::Tri(m) => {
            let d = defects::defects(m)?;
            Summary {
                kind: "triangle",
                vertices: m.vertex_count(),
                elements: m.triangle_count(),
                bounds: m.bounds(),
                warnings: d.lines(SHOWN),
                defects: Some(d),
                boundary: None,
            }
        }
        Mesh::Tet(m) => Summary {
            kind: "tetrahedral",
            vertices: m.vertex_count(),
            elements: m.tet_count(),
            bounds: m.bounds(),
            defects: None,
            warnings: m.validate().warnings(),
            boundary: Some(m.boundary_triangles().len()),
        },
    };
    let element_name = if kind == "triangle" {
        "triangles"
    } else {
        "tetrahedra"
    };
    if json_output {
        let bounds_json = bounds.map(|b| {
            json!({"min": [b.min.x, b.min.y, b.min.z], "max": [b.max.x, b.max.y, b.max.z], "diagonal": b.diagonal()})
        });
        let mut object = json!({
            "file": file.display().to_string(),
            "format": format_name(file),
            "mesh": kind,
            "vertices": vertices,
            element_name: elements,
            "bounds": bounds_json,
            "warnings": warnings,
        });
        if let Some(boundary) = boundary {
            object["boundary_triangles"] = boundary.into();
        }
        if let Some(d) = &defects {
            object["defects"] = defects_json(d);
        }
        println!("{}", serde_json::to_string_pretty(&object)?);
    } else {
        println!("file: {}", file.display());
        println!("format: {}", format_name(file));
        println!("mesh: {kind}");
        println!("vertices: {vertices}");
        println!("{element_name}: {elements}");
        if let Some(boundary) = boundary {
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
        if let Some(d) = &defects {
            println!("components: {}", d.components.len());
            println!("boundary loops: {}", d.boundary_loops.len());
            println!(
                "orientation: {}",
                if d.is_consistently_oriented() {
                    "consistent"
                } else {
                    "inconsistent"
                }
            );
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
