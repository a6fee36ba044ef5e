//! Wavefront OBJ surfaces: positions and faces.
//!
//! # Format
//!
//! A line-based text format; `#` starts a comment. The reader uses:
//!
//! - `v x y z [w]` a vertex position (with the optional homogeneous `w`, the position is
//!   `(x, y, z) / w`); extra values after `x y z` (vertex colours `r g b`) are ignored.
//! - `f a b c ...` a polygon of three or more corners; each corner is `v`, `v/vt`,
//!   `v//vn` or `v/vt/vn`, where `v` is a 1-based position index or, when negative, counts
//!   back from the last position defined so far (`-1` is the latest). Only the position
//!   index is used: texture coordinates and normals are ignored. Polygons are
//!   fan-triangulated `(c0, c_i, c_i+1)`.
//!
//! Everything else (`vt`, `vn`, `l`, `p`, `o`, `g`, `s`, `usemtl`, `mtllib`, ...) is
//! ignored, so several objects and groups are merged into one mesh whose vertices keep
//! the file's order and numbering.
//!
//! The reader is hand-written rather than built on `tobj` because `tobj` (4.0) parses
//! positions as f32 unless a crate-wide feature is set, renumbers and drops vertices per
//! object (so file order is lost), gives no line numbers, and overflows on crafted relative
//! indices (`f 1//-9999999999999999`).
//!
//! The writer emits `v` lines with every f64 digit needed to read back the same value,
//! then `f` lines with 1-based indices.

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use super::text::{self, Lines, check_distinct, fmt_f64};
use super::{read_bytes, stream_error, with_path};
use crate::error::Result;
use crate::mesh::TriMesh;

const FORMAT: &str = "OBJ";

/// Parses OBJ text into a triangle mesh (polygons fan-triangulated, all objects merged).
pub fn parse(input: &[u8]) -> Result<TriMesh> {
    let text = text::decode(FORMAT, input)?;

    // First pass: how many positions the file defines, so that positive indices can be
    // checked against the total (positions may be defined after the faces using them).
    let mut total = 0usize;
    let mut lines = Lines::new(FORMAT, text, Some('#'));
    while let Some(mut line) = lines.next_line() {
        if line.token().is_some_and(|t| t.text == "v") {
            total += 1;
        }
    }

    let mut positions: Vec<DVec3> = Vec::with_capacity(total);
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut corners: Vec<u32> = Vec::new();
    let mut faces = 0usize;
    let mut lines = Lines::new(FORMAT, text, Some('#'));
    while let Some(mut line) = lines.next_line() {
        let Some(keyword) = line.token() else {
            continue;
        };
        match keyword.text {
            "v" => {
                let vertex = positions.len() + 1;
                let mut xyz = [0.0; 3];
                for (k, c) in xyz.iter_mut().enumerate() {
                    let found = k;
                    let token = line.token().ok_or_else(|| {
                        line.error(format!(
                            "expected 3 coordinates for vertex {vertex}, found {found}"
                        ))
                    })?;
                    *c = token
                        .finite_f64(format_args!("coordinate {} of vertex {vertex}", k + 1))?;
                }
                let mut p = DVec3::from_array(xyz);
                if line.remaining() == 1
                    && let Some(w) = line.token()
                {
                    let w = w.finite_f64(format_args!("w of vertex {vertex}"))?;
                    if w == 0.0 {
                        return Err(line.error(format!("vertex {vertex} has w = 0")));
                    }
                    p /= w;
                    if !p.is_finite() {
                        return Err(line
                            .error(format!("vertex {vertex} is not finite after dividing by w")));
                    }
                }
                positions.push(p);
            }
            "f" => {
                faces += 1;
                corners.clear();
                while let Some(corner) = line.token() {
                    let v = corner.text.split('/').next().unwrap_or_default();
                    let raw: i64 = v.parse().map_err(|_| {
                        corner.error(format!(
                            "expected a vertex index in corner {} of face {faces}, found {}",
                            text::show(corner.text),
                            text::show(v)
                        ))
                    })?;
                    let defined = positions.len();
                    let index = if raw > 0 {
                        let i = raw as u64 - 1;
                        if i >= total as u64 {
                            return Err(corner.error(format!(
                                "face {faces} refers to vertex {raw} but there are {total} vertices"
                            )));
                        }
                        i
                    } else if raw < 0 {
                        let back = raw.unsigned_abs();
                        if back > defined as u64 {
                            return Err(corner.error(format!(
                                "face {faces} refers to vertex {raw} (relative), but only {defined} vertices are defined before it"
                            )));
                        }
                        defined as u64 - back
                    } else {
                        return Err(corner.error(format!(
                            "face {faces} refers to vertex 0, but OBJ indices start at 1"
                        )));
                    };
                    // `index < total <= number of lines`, which fits u32 for any file that
                    // fits in memory; checked anyway.
                    let index = u32::try_from(index)
                        .map_err(|_| corner.error("vertex index does not fit 32 bits"))?;
                    corners.push(index);
                }
                if corners.len() < 3 {
                    return Err(line.error(format!(
                        "face {faces} has {} corners, a face needs at least 3",
                        corners.len()
                    )));
                }
                check_distinct(&line.here(), &corners, format_args!("face {faces}"))?;
                for k in 1..corners.len() - 1 {
                    triangles.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            _ => {}
        }
    }
    TriMesh::new(positions, triangles)
}

/// Reads an OBJ file (see [`parse`]).
pub fn read(path: &Path) -> Result<TriMesh> {
    parse(&read_bytes(path)?)
}

/// Writes `mesh` as OBJ: a comment line, `v x y z` lines (full f64 precision) and
/// `f a b c` lines with 1-based indices.
pub fn write(w: &mut impl Write, mesh: &TriMesh) -> Result<()> {
    write_io(w, mesh).map_err(stream_error)
}

fn write_io(w: &mut impl Write, mesh: &TriMesh) -> std::io::Result<()> {
    writeln!(
        w,
        "# sinew-geometry: {} vertices, {} triangles",
        mesh.vertex_count(),
        mesh.triangle_count()
    )?;
    for p in mesh.positions() {
        writeln!(w, "v {} {} {}", fmt_f64(p.x), fmt_f64(p.y), fmt_f64(p.z))?;
    }
    for [a, b, c] in mesh.triangles() {
        writeln!(w, "f {} {} {}", a + 1, b + 1, c + 1)?;
    }
    Ok(())
}

/// Writes `mesh` to an OBJ file (see [`write()`]); I/O errors name the path.
pub fn write_file(path: &Path, mesh: &TriMesh) -> Result<()> {
    with_path(path, |w| write(w, mesh))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    #[test]
    fn quads_relative_indices_and_groups() {
        let src = "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\ng a\nf 1/1 2/2 3/3 4/4\no b\nv 0 0 2 2\nf -1 -4 -3\n";
        let m = parse(src.as_bytes()).unwrap();
        assert_eq!(m.triangles(), &[[0, 1, 2], [0, 2, 3], [4, 1, 2]]);
        assert_eq!(m.positions()[4], DVec3::new(0.0, 0.0, 1.0));
    }

    #[test]
    fn errors_name_the_line() {
        let err = parse(b"v 0 0 0\nv 1 0\n").unwrap_err();
        assert!(
            matches!(err, Error::Parse { line: 2, ref message, .. } if message.contains("expected 3 coordinates for vertex 2, found 2")),
            "{err}"
        );
        let err = parse(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").unwrap_err();
        assert!(matches!(err, Error::Parse { line: 4, .. }), "{err}");
        assert!(parse(b"v 0 0 0\nf 1 -2 1\n").is_err());
        assert!(parse(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//-9999999999999999 2 3\n").is_ok());
    }
}
