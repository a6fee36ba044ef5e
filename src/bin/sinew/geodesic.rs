//! `sinew geodesic`: heat-method geodesic distance from a source vertex.

use std::io::Write;
use std::path::Path;

use sinew::geometry::io;
use sinew::solver::deform::heat::HeatGeodesic;

use crate::Failure;

/// Reads `mesh` (a tet mesh gives its boundary surface), computes the distance from
/// vertex `source` with heat time `time` (default: mean edge length squared) and writes
/// one value per line, in input vertex order, to `out` (`inf` where unreachable).
pub fn geodesic(mesh: &Path, source: usize, out: &Path, time: Option<f64>) -> Result<(), Failure> {
    let mesh = io::read_mesh(mesh)?.into_tri_mesh();
    let n = mesh.vertex_count();
    if source >= n {
        return Err(format!(
            "--source {source} is out of range: the mesh has {n} vertices (0 to {})",
            n.saturating_sub(1)
        )
        .into());
    }
    let mut heat = HeatGeodesic::new(&mesh, time)?;
    let mut distance = vec![0.0; n];
    heat.distance(&[source], &mut distance)?;
    let file = std::fs::File::create(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut w = std::io::BufWriter::new(file);
    for d in &distance {
        // Shortest representation that reads back to the same f64.
        writeln!(w, "{d:?}")?;
    }
    w.flush().map_err(|e| format!("{}: {e}", out.display()))?;
    let finite = distance.iter().filter(|d| d.is_finite());
    let max = finite.clone().fold(0.0f64, |m, &d| m.max(d));
    eprintln!(
        "wrote {} ({n} distances from vertex {source}, t = {:.6e}, max {max:.6})",
        out.display(),
        heat.time()
    );
    if finite.count() < n {
        eprintln!("warning: some vertices are not connected to the source (written as inf)");
    }
    Ok(())
}
