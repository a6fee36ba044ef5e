//! Procedural meshes the app can show with no files: a torus (closed) and a wavy sheet
//! (open, to show two-sided lighting).
//!
//! These are the app's own so it does not wait on `sinew_geometry::generate`; once that
//! module is settled, spheres, grids, cylinders and the capsule arm come from there
//! (`generate::icosphere`, `generate::grid`, ...) and only the torus needs to stay here.

use std::f64::consts::TAU;

use glam::DVec3;
use sinew_geometry::TriMesh;

/// A torus around the Y axis: `ring_segments` quads around the ring of radius
/// `major_radius`, `tube_segments` around the tube of radius `minor_radius`.
/// Triangles are counter-clockwise seen from outside. Segment counts below 3 are raised
/// to 3.
pub fn torus(
    major_radius: f64,
    minor_radius: f64,
    ring_segments: usize,
    tube_segments: usize,
) -> sinew_geometry::Result<TriMesh> {
    let ring_segments = ring_segments.max(3);
    let tube_segments = tube_segments.max(3);
    let mut positions = Vec::with_capacity(ring_segments * tube_segments);
    for i in 0..ring_segments {
        let (sin_u, cos_u) = (TAU * i as f64 / ring_segments as f64).sin_cos();
        for j in 0..tube_segments {
            let (sin_v, cos_v) = (TAU * j as f64 / tube_segments as f64).sin_cos();
            let radial = major_radius + minor_radius * cos_v;
            positions.push(DVec3::new(
                radial * cos_u,
                minor_radius * sin_v,
                -radial * sin_u,
            ));
        }
    }
    let index =
        |i: usize, j: usize| ((i % ring_segments) * tube_segments + j % tube_segments) as u32;
    let mut triangles = Vec::with_capacity(2 * ring_segments * tube_segments);
    for i in 0..ring_segments {
        for j in 0..tube_segments {
            let (a, b, c, d) = (
                index(i, j),
                index(i + 1, j),
                index(i + 1, j + 1),
                index(i, j + 1),
            );
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    TriMesh::new(positions, triangles)
}

/// An open square sheet of side `size` in the XZ plane, `cells` quads a side, with a
/// gentle wave in Y of amplitude `amplitude`. Its upper side faces +Y.
pub fn wavy_sheet(size: f64, cells: usize, amplitude: f64) -> sinew_geometry::Result<TriMesh> {
    let cells = cells.max(1);
    let side = cells + 1;
    let mut positions = Vec::with_capacity(side * side);
    for row in 0..side {
        for column in 0..side {
            let x = size * (column as f64 / cells as f64 - 0.5);
            let z = size * (row as f64 / cells as f64 - 0.5);
            let y = amplitude * (TAU * x / size).sin() * (TAU * 0.5 * z / size).cos();
            positions.push(DVec3::new(x, y, z));
        }
    }
    let mut triangles = Vec::with_capacity(2 * cells * cells);
    for row in 0..cells {
        for column in 0..cells {
            let a = (row * side + column) as u32;
            let b = a + 1;
            let c = a + side as u32 + 1;
            let d = a + side as u32;
            // Seen from +Y, rows run towards +Z, so (a, d, c) is counter-clockwise.
            triangles.push([a, d, c]);
            triangles.push([a, c, b]);
        }
    }
    TriMesh::new(positions, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torus_is_closed_and_faces_outwards() {
        let mesh = torus(1.0, 0.3, 24, 12).expect("valid torus");
        assert_eq!(mesh.vertex_count(), 24 * 12);
        assert_eq!(mesh.triangle_count(), 2 * 24 * 12);
        assert!(mesh.validate().is_clean());
        // Every face normal points away from the tube's centre line.
        for (t, normal) in mesh.face_normals().iter().enumerate() {
            let c = mesh.corners(t);
            let centroid = (c[0] + c[1] + c[2]) / 3.0;
            let on_ring = DVec3::new(centroid.x, 0.0, centroid.z).normalize();
            assert!(
                normal.dot(centroid - on_ring) > 0.0,
                "face {t} points inwards"
            );
        }
    }

    #[test]
    fn sheet_faces_up() {
        let mesh = wavy_sheet(2.0, 8, 0.0).expect("valid sheet");
        assert_eq!(mesh.vertex_count(), 81);
        for normal in mesh.face_normals() {
            assert!((normal - DVec3::Y).length() < 1e-12);
        }
    }
}
