//! Object File Format (OFF) surfaces.
//!
//! # Format
//!
//! ```text
//! OFF                      header keyword (also COFF, NOFF, CNOFF, STOFF, STCNOFF, ...)
//! nv nf ne                 counts; may follow the keyword on the same line; ne is unused
//! x y z [extra ...]        nv vertex lines; extra values (colour, normal, texture) ignored
//! k i0 i1 ... ik-1 [rgb]   nf face lines: k 0-based vertex indices, then an optional colour
//! ```
//!
//! `#` starts a comment. Faces with more than three corners are fan-triangulated
//! `(i0, i_j, i_j+1)`. The `4OFF` and `nOFF` (higher-dimensional) variants and binary OFF
//! are not supported. Anything after the last face is ignored.
//!
//! The writer emits `OFF`, `nv nf 0`, the vertices with full f64 precision and `3 a b c`
//! faces.

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use super::text::{self, Lines, capacity, check_distinct, fmt_f64};
use super::{read_bytes, stream_error, with_path};
use crate::error::Result;
use crate::mesh::TriMesh;

const FORMAT: &str = "OFF";

/// Whether `keyword` is an OFF header this reader understands: `OFF` with any of the
/// prefixes `ST`, `C`, `N` (in that order).
fn is_header(keyword: &str) -> bool {
    let rest = keyword.strip_prefix("ST").unwrap_or(keyword);
    let rest = rest.strip_prefix('C').unwrap_or(rest);
    let rest = rest.strip_prefix('N').unwrap_or(rest);
    rest == "OFF"
}

/// Parses OFF text into a triangle mesh.
pub fn parse(input: &[u8]) -> Result<TriMesh> {
    let text = text::decode(FORMAT, input)?;
    let mut lines = Lines::new(FORMAT, text, Some('#'));
    let mut line = lines.expect(|| "the file is empty (expected the OFF header)".into())?;
    let keyword = line.expect("the OFF header")?;
    if !is_header(keyword.text) {
        let hint = if keyword.text.ends_with("OFF") {
            " (4OFF, nOFF and binary OFF are not supported)"
        } else {
            ""
        };
        return Err(keyword.error(format!(
            "expected the header 'OFF' (or COFF, NOFF, ...), found {}{hint}",
            text::show(keyword.text)
        )));
    }
    if line.remaining() > 0 && line.remaining() < 2 {
        return Err(line.error("expected the counts 'nv nf ne' after OFF"));
    }
    if line.remaining() == 0 {
        line = lines.expect(|| "the file ends before the counts 'nv nf ne'".into())?;
    }
    let nv = line.expect("the vertex count")?.usize("the vertex count")?;
    let nf = line.expect("the face count")?.usize("the face count")?;
    if let Some(ne) = line.token() {
        ne.usize("the edge count")?;
    }
    if u32::try_from(nv).is_err() {
        return Err(line.error(format!("{nv} vertices do not fit 32-bit indices")));
    }

    let mut positions = Vec::with_capacity(capacity(nv, input.len()));
    for v in 0..nv {
        let mut line = lines.expect(|| format!("the file ends after {v} of {nv} vertices"))?;
        let mut xyz = [0.0; 3];
        for (k, c) in xyz.iter_mut().enumerate() {
            let token = line.token().ok_or_else(|| {
                line.error(format!("expected 3 coordinates for vertex {v}, found {k}"))
            })?;
            *c = token.finite_f64(format_args!("coordinate {} of vertex {v}", k + 1))?;
        }
        positions.push(DVec3::from_array(xyz));
    }

    let mut triangles = Vec::with_capacity(capacity(nf, input.len()));
    let mut corners = Vec::new();
    for f in 0..nf {
        let mut line = lines.expect(|| format!("the file ends after {f} of {nf} faces"))?;
        let k = line
            .expect(format_args!("the corner count of face {f}"))?
            .usize(format_args!("the corner count of face {f}"))?;
        if k < 3 {
            return Err(line.error(format!("face {f} has {k} corners, a face needs at least 3")));
        }
        if line.remaining() < k {
            return Err(line.error(format!(
                "expected {k} vertex indices for face {f}, found {}",
                line.remaining()
            )));
        }
        corners.clear();
        for _ in 0..k {
            let token = line.expect("a vertex index")?;
            corners.push(token.index(0, nv, format_args!("face {f}"))?);
        }
        check_distinct(&line.here(), &corners, format_args!("face {f}"))?;
        for j in 1..k - 1 {
            triangles.push([corners[0], corners[j], corners[j + 1]]);
        }
    }
    TriMesh::new(positions, triangles)
}

/// Reads an OFF file (see [`parse`]).
pub fn read(path: &Path) -> Result<TriMesh> {
    parse(&read_bytes(path)?)
}

/// Writes `mesh` as OFF with full f64 precision.
pub fn write(w: &mut impl Write, mesh: &TriMesh) -> Result<()> {
    write_io(w, mesh).map_err(stream_error)
}

fn write_io(w: &mut impl Write, mesh: &TriMesh) -> std::io::Result<()> {
    writeln!(w, "OFF")?;
    writeln!(w, "{} {} 0", mesh.vertex_count(), mesh.triangle_count())?;
    for p in mesh.positions() {
        writeln!(w, "{} {} {}", fmt_f64(p.x), fmt_f64(p.y), fmt_f64(p.z))?;
    }
    for [a, b, c] in mesh.triangles() {
        writeln!(w, "3 {a} {b} {c}")?;
    }
    Ok(())
}

/// Writes `mesh` to an OFF file (see [`write()`]); I/O errors name the path.
pub fn write_file(path: &Path, mesh: &TriMesh) -> Result<()> {
    with_path(path, |w| write(w, mesh))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    #[test]
    fn header_variants_comments_and_polygons() {
        let src = "# c\nCOFF 4 2 0\n0 0 0 1 1 1 1\n1 0 0 1 1 1 1\n1 1 0 1 1 1 1\n0 1 0 1 1 1 1\n4 0 1 2 3 255 0 0\n3 0 2 1\n";
        let m = parse(src.as_bytes()).unwrap();
        assert_eq!(m.triangles(), &[[0, 1, 2], [0, 2, 3], [0, 2, 1]]);
    }

    #[test]
    fn messages_say_what_was_expected() {
        let err = parse(b"OFF\n2 1 0\n0 0 0\n1 0\n3 0 1 2\n").unwrap_err();
        assert!(
            matches!(&err, Error::Parse { line: 4, message, .. } if message.contains("expected 3 coordinates for vertex 1, found 2")),
            "{err}"
        );
        let err = parse(b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 900\n").unwrap_err();
        assert!(
            err.to_string()
                .contains("face 0 refers to vertex 900 but there are 3 vertices"),
            "{err}"
        );
        let err = parse(b"OFF\n3 1000 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").unwrap_err();
        assert!(
            err.to_string().contains("file ends after 1 of 1000 faces"),
            "{err}"
        );
        assert!(parse(b"OFF\n999999999999 1 0\n").is_err());
    }
}
