//! The wavy sheet of the "Lit mesh" scene (open, to show two-sided lighting), made from
//! `sinew_geometry::generate::grid`; closed shapes come from `generate` directly.

use std::f64::consts::TAU;

use glam::DVec3;
use sinew_geometry::{TriMesh, generate};

/// An open square sheet of side `size` in the XZ plane, `cells` quads a side, with a
/// gentle wave in Y of amplitude `amplitude`. Its upper side faces +Y.
pub fn wavy_sheet(size: f64, cells: usize, amplitude: f64) -> sinew_geometry::Result<TriMesh> {
    // generate::grid lies in the x-y plane facing +z; the rotation (x, y, z) -> (x, z, -y)
    // lays it in the x-z plane facing +y, centred on the origin.
    let mut sheet = generate::grid(cells.max(1) + 1, cells.max(1) + 1, size, size)?;
    sheet.map_positions(|p| {
        let (x, z) = (p.x - 0.5 * size, -p.y - 0.5 * size);
        let y = amplitude * (TAU * x / size).sin() * (TAU * 0.5 * z / size).cos();
        DVec3::new(x, y, z)
    })?;
    Ok(sheet)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheet_faces_up() {
        let mesh = wavy_sheet(2.0, 8, 0.0).expect("valid sheet");
        assert_eq!(mesh.vertex_count(), 81);
        for normal in mesh.face_normals() {
            assert!((normal - DVec3::Y).length() < 1e-12);
        }
    }
}
