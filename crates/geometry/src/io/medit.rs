//! Medit ASCII meshes (`.mesh`, as written by TetGen, MMG, libigl, CGAL).
//!
//! # Format
//!
//! A free-format stream of whitespace-separated tokens; `#` starts a comment. Keywords are
//! matched without regard to case:
//!
//! ```text
//! MeshVersionFormatted 1
//! Dimension 3                 (2 is accepted: vertices then have x y ref, z = 0)
//! Vertices    n   then n x (x y z ref)
//! Triangles   n   then n x (a b c ref)        1-based vertex indices
//! Tetrahedra  n   then n x (a b c d ref)
//! Edges, Quadrilaterals, Hexahedra, Prisms, Corners, Ridges, Required*, Normals,
//! Tangents, ...   n   then n records of a known size: skipped
//! End
//! ```
//!
//! A keyword this reader does not know must be followed by its count `n`; it and the next
//! `n` lines are skipped (one record per line, as writers emit them). Element sections
//! must come after `Vertices`. Indices are converted to 0-based and checked to be in range;
//! the `ref` labels are read and dropped. Binary `.meshb` is not supported.

use std::path::Path;

use glam::DVec3;

use super::text::{self, Tokens, capacity, check_distinct};
use super::{MixedMesh, read_bytes};
use crate::error::Result;

const FORMAT: &str = "Medit";

/// Sections that are skipped, with the number of tokens in one record (`None` = the
/// dimension).
const SKIPPED: &[(&str, Option<usize>)] = &[
    ("Edges", Some(3)),
    ("Quadrilaterals", Some(5)),
    ("Hexahedra", Some(9)),
    ("Prisms", Some(7)),
    ("Pyramids", Some(6)),
    ("Corners", Some(1)),
    ("Ridges", Some(1)),
    ("RequiredVertices", Some(1)),
    ("RequiredEdges", Some(1)),
    ("RequiredTriangles", Some(1)),
    ("RequiredQuadrilaterals", Some(1)),
    ("RequiredTetrahedra", Some(1)),
    ("Normals", None),
    ("Tangents", None),
    ("NormalAtVertices", Some(2)),
    ("NormalAtTriangleVertices", Some(3)),
    ("NormalAtQuadrilateralVertices", Some(3)),
    ("TangentAtVertices", Some(2)),
    ("TangentAtEdges", Some(3)),
    ("EdgesP2", Some(4)),
    ("TrianglesP2", Some(7)),
    ("QuadrilateralsQ2", Some(10)),
    ("TetrahedraP2", Some(11)),
    ("HexahedraQ2", Some(28)),
];

/// Reads one element section: `count` records of `N` 1-based indices and a reference.
fn elements<const N: usize>(
    tokens: &mut Tokens<'_>,
    count: usize,
    input_len: usize,
    vertex_count: usize,
    kind: &str,
) -> Result<Vec<[u32; N]>> {
    let mut out = Vec::with_capacity(capacity(count, input_len));
    for e in 0..count {
        let mut element = [0u32; N];
        let mut first = None;
        for slot in element.iter_mut() {
            let token = tokens.expect(format_args!(
                "{kind} {} of {count} is complete (expected {N} vertex indices and a reference)",
                e + 1
            ))?;
            first.get_or_insert(token);
            *slot = token.index(1, vertex_count, format_args!("{kind} {}", e + 1))?;
        }
        let reference = tokens.expect(format_args!("the reference of {kind} {}", e + 1))?;
        reference.i64(format_args!("the reference of {kind} {}", e + 1))?;
        if let Some(at) = first {
            check_distinct(&at, &element, format_args!("{kind} {}", e + 1))?;
        }
        out.push(element);
    }
    Ok(out)
}

/// Parses a Medit `.mesh` text into positions, triangles and tetrahedra.
pub fn parse(input: &[u8]) -> Result<MixedMesh> {
    let text = text::decode(FORMAT, input)?;
    let mut tokens = Tokens::new(FORMAT, text, Some('#'));
    let mut dimension = 3usize;
    let mut positions: Option<Vec<DVec3>> = None;
    let mut mesh = MixedMesh::default();
    while let Some(keyword) = tokens.next_token() {
        let is = |name: &str| keyword.text.eq_ignore_ascii_case(name);
        if is("End") {
            break;
        }
        if is("MeshVersionFormatted") {
            tokens
                .expect("the version number")?
                .u64("the version number")?;
            continue;
        }
        if is("Dimension") {
            let token = tokens.expect("the dimension")?;
            dimension = token.usize("the dimension")?;
            if dimension != 2 && dimension != 3 {
                return Err(token.error(format!("expected dimension 2 or 3, found {dimension}")));
            }
            continue;
        }
        if keyword.text.parse::<f64>().is_ok()
            || !keyword.text.starts_with(|c: char| c.is_ascii_alphabetic())
        {
            return Err(keyword.error(format!(
                "expected a keyword (Vertices, Triangles, Tetrahedra, ...), found {}",
                text::show(keyword.text)
            )));
        }
        let count_token = tokens.expect(format_args!("the count of {}", keyword.text))?;
        let count = count_token.usize(format_args!("the count of {}", keyword.text))?;
        if is("Vertices") {
            if positions.is_some() {
                return Err(keyword.error("a second Vertices section"));
            }
            if u32::try_from(count).is_err() {
                return Err(
                    count_token.error(format!("{count} vertices do not fit 32-bit indices"))
                );
            }
            let mut p = Vec::with_capacity(capacity(count, input.len()));
            for v in 0..count {
                let mut xyz = [0.0; 3];
                for (k, c) in xyz.iter_mut().take(dimension).enumerate() {
                    let token = tokens.expect(format_args!(
                        "vertex {} of {count} is complete (expected {dimension} coordinates and a reference)",
                        v + 1
                    ))?;
                    *c = token.finite_f64(format_args!(
                        "coordinate {} of vertex {}",
                        k + 1,
                        v + 1
                    ))?;
                }
                let reference = tokens.expect(format_args!("the reference of vertex {}", v + 1))?;
                reference.i64(format_args!("the reference of vertex {}", v + 1))?;
                p.push(DVec3::from_array(xyz));
            }
            positions = Some(p);
        } else if is("Triangles") || is("Tetrahedra") {
            let Some(p) = positions.as_ref() else {
                return Err(keyword.error(format!(
                    "the {} section comes before the Vertices section",
                    keyword.text
                )));
            };
            if is("Triangles") {
                let t = elements::<3>(&mut tokens, count, input.len(), p.len(), "triangle")?;
                mesh.triangles.extend(t);
            } else {
                let t = elements::<4>(&mut tokens, count, input.len(), p.len(), "tetrahedron")?;
                mesh.tets.extend(t);
            }
        } else if let Some(&(name, size)) = SKIPPED.iter().find(|(name, _)| is(name)) {
            let size = size.unwrap_or(dimension);
            for r in 0..count {
                for _ in 0..size {
                    tokens.expect(format_args!(
                        "record {} of {count} in the {name} section is complete",
                        r + 1
                    ))?;
                }
            }
        } else {
            // Unknown keyword: skip its records, one per line.
            tokens.skip_rest_of_line();
            if !tokens.skip_lines(count as u64) {
                return Err(tokens.end_error(format!(
                    "the file ends inside the unknown section {} of {count} lines",
                    text::show(keyword.text)
                )));
            }
        }
    }
    match positions {
        Some(p) => mesh.positions = p,
        None => return Err(tokens.end_error("the file has no Vertices section")),
    }
    Ok(mesh)
}

/// Reads a Medit `.mesh` file (see [`parse`]).
pub fn read(path: &Path) -> Result<MixedMesh> {
    parse(&read_bytes(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    const TET: &str = "MeshVersionFormatted 1\nDimension\n3\nVertices\n4\n0 0 0 1\n1 0 0 1\n0 1 0 1\n0 0 1 1\nCorners 2\n1\n2\nTriangles 1\n1 2 3 0\nMyUnknown 2\na b c\nd e\nTetrahedra\n1\n1 2 3 4 5\nEdges\n0\n End";

    #[test]
    fn reads_sections_and_skips_the_rest() {
        let m = parse(TET.as_bytes()).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        assert_eq!(m.tets, vec![[0, 1, 2, 3]]);
    }

    #[test]
    fn out_of_range_and_zero_indices() {
        let bad = TET.replace("1 2 3 4 5", "1 2 3 5 5");
        let err = parse(bad.as_bytes()).unwrap_err();
        assert!(
            matches!(&err, Error::Parse { line: 20, message, .. } if message.contains("refers to vertex 5 but there are 4")),
            "{err}"
        );
        let bad = TET.replace("1 2 3 0\n", "0 2 3 0\n");
        assert!(
            parse(bad.as_bytes())
                .unwrap_err()
                .to_string()
                .contains("start at 1")
        );
    }
}
