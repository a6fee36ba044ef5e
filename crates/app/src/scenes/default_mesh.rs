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

/// Solid bones for skeleton displays: a cylinder of `radius` along each segment plus a
/// ball at each segment's start, merged into one mesh (rebuilt when the pose changes).
pub fn bone_mesh(segments: &[(DVec3, DVec3)], radius: f64) -> TriMesh {
    let (Ok(tube), Ok(ball)) = (
        generate::cylinder(radius, 1.0, 12, 1, true),
        generate::uv_sphere(1.6 * radius, 12, 6),
    ) else {
        return TriMesh::default();
    };
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut append = |mesh: &TriMesh, map: &dyn Fn(DVec3) -> DVec3| {
        let offset = positions.len() as u32;
        positions.extend(mesh.positions().iter().map(|&p| map(p)));
        triangles.extend(mesh.triangles().iter().map(|t| t.map(|i| i + offset)));
    };
    for &(head, tail) in segments {
        let axis = tail - head;
        let length = axis.length();
        if !(length.is_finite() && length > 1e-9) {
            continue;
        }
        // The unit cylinder runs along +y from 0 to 1: scale y by the length and turn +y
        // onto the bone.
        let rotation = glam::DQuat::from_rotation_arc(DVec3::Y, axis / length);
        append(&tube, &|p| {
            head + rotation * DVec3::new(p.x, p.y * length, p.z)
        });
        append(&ball, &|p| head + p);
    }
    TriMesh::new(positions, triangles).unwrap_or_default()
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
