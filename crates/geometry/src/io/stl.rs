//! STL (stereolithography) surfaces, ASCII and binary, welded into an indexed mesh.
//!
//! # Format
//!
//! As described in 3D Systems' "StereoLithography Interface Specification" (1989) and
//! written by CAD exporters:
//!
//! ```text
//! solid name                   ASCII: keywords and numbers, whitespace-separated
//!   facet normal nx ny nz
//!     outer loop
//!       vertex x y z           three vertices, counter-clockwise seen from outside
//!       vertex x y z
//!       vertex x y z
//!     endloop
//!   endfacet
//!   ...
//! endsolid name
//! ```
//!
//! Binary: an 80-byte header (free text), a little-endian `u32` triangle count `n`, then
//! `n` records of 50 bytes: the normal and three vertices as 12 little-endian `f32`s and a
//! 2-byte "attribute byte count" (unused here). A file is binary when its length is
//! exactly `84 + 50 n` for the count it holds, even when its header starts with `solid`
//! (many CAD exporters write such headers); otherwise it is ASCII when it starts with
//! `solid`, and an error otherwise. An ASCII file may hold several `solid ... endsolid`
//! blocks; their facets are concatenated.
//!
//! Stored normals are ignored (the winding defines the orientation). Coordinates must be
//! finite. ASCII errors are [`Error::Parse`] with the line, binary errors
//! [`Error::ParseBinary`] with the byte offset.
//!
//! # Welding
//!
//! STL stores three corners per facet and no indices; the reader merges equal corners
//! into shared vertices, in order of first appearance. With the default
//! [`StlReadOptions::weld_tolerance`] of 0, corners are merged when their coordinates are
//! exactly equal (`-0.0` equals `0.0`): exporters write a shared vertex as the same
//! bits in every facet, so this recovers the mesh's connectivity without moving any
//! vertex. A positive tolerance `t` merges a corner into the first earlier vertex within
//! distance `t * d`, `d` the diagonal of the bounding box of all corners (for files whose
//! shared corners differ by rounding). Facets whose welded corners repeat a vertex
//! (zero-area slivers, common in exported files) cannot be triangles of a [`TriMesh`]
//! and are dropped.
//!
//! # Writer
//!
//! [`write()`] emits ASCII (`solid sinew` ... `endsolid sinew`, coordinates with full f64
//! precision) or binary (an 80-byte header that does not start with `solid`, f32
//! coordinates), with each facet's unit normal computed from its corners (zero for a
//! degenerate facet).
//!
//! # Why hand-written
//!
//! The maintained STL crate reads vertices as f32 (losing the precision of ASCII files),
//! welds only bit-identical corners with no tolerance, reports errors as I/O errors
//! without the line or offset, and would still need a conversion into [`TriMesh`]. The
//! format is small; this reader checks the binary size before allocating, never panics
//! (it is fuzzed) and needs no dependency.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use glam::DVec3;

use super::text::{self, Tokens, fmt_f64};
use super::{read_bytes, stream_error, with_path};
use crate::error::{Error, Result};
use crate::mesh::TriMesh;

const FORMAT: &str = "STL";

/// Size of the binary header plus the triangle count.
const BINARY_PREFIX: usize = 84;
/// Size of one binary facet record.
const RECORD: usize = 50;

/// Renamed to [`StlReadOptions`].
#[deprecated(since = "0.2.0", note = "renamed to `StlReadOptions`")]
pub type ReadOptions = StlReadOptions;

/// Options of the STL reader.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StlReadOptions {
    /// Corners closer than this fraction of the bounding-box diagonal are welded into one
    /// vertex; 0 (the default) welds only exactly equal corners. Must be finite and not
    /// negative.
    pub weld_tolerance: f64,
}

impl Default for StlReadOptions {
    fn default() -> Self {
        StlReadOptions {
            weld_tolerance: 0.0,
        }
    }
}

/// Renamed to [`StlEncoding`].
#[deprecated(since = "0.2.0", note = "renamed to `StlEncoding`")]
pub type Encoding = StlEncoding;

/// The encoding [`write()`] uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StlEncoding {
    /// `solid` ... `endsolid` text.
    Ascii,
    /// 80-byte header, count and 50-byte records (f32 coordinates).
    #[default]
    Binary,
}

/// Whether `input` is a binary STL: 84 bytes or more and exactly as long as its count says.
fn binary_count(input: &[u8]) -> Option<usize> {
    let count = input.get(80..84)?;
    let n = u32::from_le_bytes([count[0], count[1], count[2], count[3]]) as usize;
    (n.checked_mul(RECORD)?.checked_add(BINARY_PREFIX)? == input.len()).then_some(n)
}

fn starts_with_solid(input: &[u8]) -> bool {
    let start = input
        .strip_prefix(b"\xEF\xBB\xBF")
        .unwrap_or(input)
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(input.len());
    input
        .get(start..)
        .is_some_and(|rest| rest.len() >= 5 && rest[..5].eq_ignore_ascii_case(b"solid"))
}

/// The corners of every facet, as read.
fn parse_corners(input: &[u8]) -> Result<Vec<[DVec3; 3]>> {
    if let Some(n) = binary_count(input) {
        let mut facets = Vec::with_capacity(n);
        for f in 0..n {
            let at = BINARY_PREFIX + f * RECORD;
            let record = input.get(at..at + RECORD).unwrap_or_default();
            let mut corners = [DVec3::ZERO; 3];
            for (k, corner) in corners.iter_mut().enumerate() {
                for c in 0..3 {
                    let o = 12 + 12 * k + 4 * c;
                    let b = record.get(o..o + 4).unwrap_or(&[0; 4]);
                    let x = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                    if !x.is_finite() {
                        return Err(Error::ParseBinary {
                            format: FORMAT,
                            offset: at + o,
                            message: format!("vertex {} of facet {f} is not finite ({x})", k + 1),
                        });
                    }
                    corner[c] = f64::from(x);
                }
            }
            facets.push(corners);
        }
        return Ok(facets);
    }
    if !starts_with_solid(input) {
        let message = match input.get(80..84) {
            Some(b) => {
                let n = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64;
                format!(
                    "not an STL file: it does not start with 'solid' (ASCII), and as binary its \
                     count of {n} triangles needs {} bytes, but the file has {}",
                    BINARY_PREFIX as u64 + n * RECORD as u64,
                    input.len()
                )
            }
            None => format!(
                "not an STL file: it does not start with 'solid' and is shorter than a \
                 binary header ({} of {BINARY_PREFIX} bytes)",
                input.len()
            ),
        };
        return Err(Error::ParseBinary {
            format: FORMAT,
            offset: 0,
            message,
        });
    }
    let text = text::decode(FORMAT, input).map_err(|e| match e {
        Error::Parse { line, message, .. } => Error::parse(
            FORMAT,
            line,
            format!("{message}; as binary STL the file's length does not match its triangle count"),
        ),
        other => other,
    })?;
    parse_ascii(text)
}

fn parse_ascii(text: &str) -> Result<Vec<[DVec3; 3]>> {
    let mut tokens = Tokens::new(FORMAT, text, None);
    let mut facets = Vec::new();
    let mut solids = 0usize;
    loop {
        // `solid [name]` (the name runs to the end of the line).
        let Some(solid) = tokens.next_token() else {
            if solids == 0 {
                return Err(tokens.end_error("the file is empty (expected 'solid')"));
            }
            return Ok(facets);
        };
        if !solid.text.eq_ignore_ascii_case("solid") {
            return Err(solid.error(format!(
                "expected 'solid' or the end of the file, found {}",
                text::show(solid.text)
            )));
        }
        solids += 1;
        tokens.skip_rest_of_line();
        loop {
            let t = tokens.expect("'facet' or 'endsolid'")?;
            if t.text.eq_ignore_ascii_case("endsolid") {
                tokens.skip_rest_of_line();
                break;
            }
            let f = facets.len();
            let keyword = |tokens: &mut Tokens, t: Option<text::Token>, word: &str| -> Result<()> {
                let t = match t {
                    Some(t) => t,
                    None => tokens.expect(format_args!("'{word}' in facet {f}"))?,
                };
                if t.text.eq_ignore_ascii_case(word) {
                    Ok(())
                } else {
                    Err(t.error(format!(
                        "expected '{word}' in facet {f}, found {}",
                        text::show(t.text)
                    )))
                }
            };
            keyword(&mut tokens, Some(t), "facet")?;
            keyword(&mut tokens, None, "normal")?;
            // The stored normal is not used; some exporters write `nan` for degenerate
            // facets, so any number is accepted.
            for _ in 0..3 {
                let t = tokens.expect(format_args!("the normal of facet {f}"))?;
                if t.text.parse::<f64>().is_err() {
                    return Err(t.error(format!(
                        "expected a component of the normal of facet {f}, found {}",
                        text::show(t.text)
                    )));
                }
            }
            keyword(&mut tokens, None, "outer")?;
            keyword(&mut tokens, None, "loop")?;
            let mut corners = [DVec3::ZERO; 3];
            for (k, corner) in corners.iter_mut().enumerate() {
                let t = tokens.expect(format_args!("vertex {} of facet {f}", k + 1))?;
                if t.text.eq_ignore_ascii_case("endloop") {
                    return Err(t.error(format!(
                        "facet {f} has {k} vertices (STL facets are triangles)"
                    )));
                }
                keyword(&mut tokens, Some(t), "vertex")?;
                for c in 0..3 {
                    corner[c] = tokens
                        .expect(format_args!("vertex {} of facet {f}", k + 1))?
                        .finite_f64(format_args!(
                            "a coordinate of vertex {} of facet {f}",
                            k + 1
                        ))?;
                }
            }
            let t = tokens.expect(format_args!("'endloop' in facet {f}"))?;
            if t.text.eq_ignore_ascii_case("vertex") {
                return Err(t.error(format!(
                    "facet {f} has more than 3 vertices (STL facets are triangles)"
                )));
            }
            keyword(&mut tokens, Some(t), "endloop")?;
            keyword(&mut tokens, None, "endfacet")?;
            facets.push(corners);
        }
    }
}

/// Merges corners into vertices (see the module documentation).
fn weld(facets: &[[DVec3; 3]], tolerance: f64) -> Result<TriMesh> {
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        return Err(Error::invalid_parameter(
            "weld_tolerance",
            format!("must be finite and not negative, got {tolerance}"),
        ));
    }
    let mut positions: Vec<DVec3> = Vec::new();
    let mut triangles = Vec::with_capacity(facets.len());
    let too_many =
        || Error::invalid_parameter("STL", "more vertices than 32-bit indices can address");
    if tolerance == 0.0 {
        let mut index: HashMap<[u64; 3], u32> = HashMap::with_capacity(facets.len() / 2 + 1);
        for facet in facets {
            let mut t = [0u32; 3];
            for (slot, &p) in t.iter_mut().zip(facet) {
                let next = u32::try_from(positions.len()).map_err(|_| too_many())?;
                *slot = *index
                    .entry(crate::defects::exact_key(p))
                    .or_insert_with(|| {
                        positions.push(p);
                        next
                    });
            }
            if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                triangles.push(t);
            }
        }
    } else {
        let corners = facets.iter().flatten().copied();
        let (lo, hi) = corners.clone().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(p), hi.max(p)),
        );
        let eps = tolerance * (hi - lo).length();
        if !(eps.is_finite() && eps > 0.0) {
            return weld(facets, 0.0);
        }
        // A grid of cells of size eps: a vertex within eps of p lies in p's cell or one of
        // its 26 neighbours.
        let cell = |p: DVec3| -> [i64; 3] { ((p - lo) / eps).floor().to_array().map(|c| c as i64) };
        let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        for facet in facets {
            let mut t = [0u32; 3];
            for (slot, &p) in t.iter_mut().zip(facet) {
                let c = cell(p);
                let mut found = None;
                'search: for dx in -1..=1 {
                    for dy in -1..=1 {
                        for dz in -1..=1 {
                            let key = [
                                c[0].saturating_add(dx),
                                c[1].saturating_add(dy),
                                c[2].saturating_add(dz),
                            ];
                            for &v in grid.get(&key).map(Vec::as_slice).unwrap_or_default() {
                                if positions[v as usize].distance(p) <= eps
                                    && found.is_none_or(|f: u32| v < f)
                                {
                                    found = Some(v);
                                }
                            }
                            if found == Some(0) {
                                break 'search;
                            }
                        }
                    }
                }
                *slot = match found {
                    Some(v) => v,
                    None => {
                        let v = u32::try_from(positions.len()).map_err(|_| too_many())?;
                        positions.push(p);
                        grid.entry(c).or_default().push(v);
                        v
                    }
                };
            }
            if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                triangles.push(t);
            }
        }
    }
    TriMesh::new(positions, triangles)
}

/// Parses an STL file (ASCII or binary, see the module documentation) and welds it with
/// `options`.
pub fn parse_with(input: &[u8], options: &StlReadOptions) -> Result<TriMesh> {
    let facets = parse_corners(input)?;
    weld(&facets, options.weld_tolerance)
}

/// Parses an STL file with the default options (exact welding).
pub fn parse(input: &[u8]) -> Result<TriMesh> {
    parse_with(input, &StlReadOptions::default())
}

/// Reads an STL file with the default options (see [`parse`]).
pub fn read(path: &Path) -> Result<TriMesh> {
    parse(&read_bytes(path)?)
}

/// Reads an STL file with `options` (see [`parse_with`]).
pub fn read_with(path: &Path, options: &StlReadOptions) -> Result<TriMesh> {
    parse_with(&read_bytes(path)?, options)
}

/// The unit normal of a facet, zero when it is degenerate.
fn facet_normal([a, b, c]: [DVec3; 3]) -> DVec3 {
    (b - a).cross(c - a).normalize_or_zero()
}

/// Writes `mesh` as STL in `encoding` (see the module documentation). Binary STL holds at
/// most `u32::MAX` facets; more is an [`Error::InvalidParameter`].
pub fn write(w: &mut impl Write, mesh: &TriMesh, encoding: StlEncoding) -> Result<()> {
    let n = u32::try_from(mesh.triangle_count())
        .map_err(|_| Error::invalid_parameter("mesh", "more triangles than binary STL can hold"))?;
    write_io(w, mesh, encoding, n).map_err(stream_error)
}

fn write_io(
    w: &mut impl Write,
    mesh: &TriMesh,
    encoding: StlEncoding,
    n: u32,
) -> std::io::Result<()> {
    match encoding {
        StlEncoding::Ascii => {
            writeln!(w, "solid sinew")?;
            for t in 0..mesh.triangle_count() {
                let corners = mesh.corners(t);
                let nrm = facet_normal(corners);
                writeln!(
                    w,
                    "  facet normal {} {} {}\n    outer loop",
                    fmt_f64(nrm.x),
                    fmt_f64(nrm.y),
                    fmt_f64(nrm.z)
                )?;
                for p in corners {
                    writeln!(
                        w,
                        "      vertex {} {} {}",
                        fmt_f64(p.x),
                        fmt_f64(p.y),
                        fmt_f64(p.z)
                    )?;
                }
                writeln!(w, "    endloop\n  endfacet")?;
            }
            writeln!(w, "endsolid sinew")
        }
        StlEncoding::Binary => {
            let mut header = [b' '; 80];
            let title = b"binary STL written by sinew-geometry";
            header[..title.len()].copy_from_slice(title);
            w.write_all(&header)?;
            w.write_all(&n.to_le_bytes())?;
            let mut record = [0u8; RECORD];
            for t in 0..mesh.triangle_count() {
                let corners = mesh.corners(t);
                let values = [facet_normal(corners), corners[0], corners[1], corners[2]];
                for (k, v) in values.iter().enumerate() {
                    for c in 0..3 {
                        let o = 12 * k + 4 * c;
                        record[o..o + 4].copy_from_slice(&(v[c] as f32).to_le_bytes());
                    }
                }
                w.write_all(&record)?;
            }
            Ok(())
        }
    }
}

/// Writes `mesh` to an STL file (see [`write()`]); I/O errors name the path.
pub fn write_file(path: &Path, mesh: &TriMesh, encoding: StlEncoding) -> Result<()> {
    with_path(path, |w| write(w, mesh, encoding))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TETRA: &str = "solid t\nfacet normal 0 0 -1\nouter loop\nvertex 0 0 0\nvertex 0 1 0\nvertex 1 0 0\nendloop\nendfacet\nfacet normal 0 0 0\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 0 1\nendloop\nendfacet\nfacet normal 0 0 0\n outer loop\nvertex -0 0 0\nvertex 0 0 1\nvertex 0 1 0\nendloop\nendfacet\nfacet normal 1 1 1\nouter loop\nvertex 1 0 0\nvertex 0 1 0\nvertex 0 0 1\nendloop\nendfacet\nendsolid t\n";

    #[test]
    fn ascii_welds_shared_corners() {
        let m = parse(TETRA.as_bytes()).unwrap();
        assert_eq!(m.vertex_count(), 4);
        assert_eq!(m.triangle_count(), 4);
        let mut bin = Vec::new();
        write(&mut bin, &m, StlEncoding::Binary).unwrap();
        assert_eq!(bin.len(), 84 + 4 * 50);
        let back = parse(&bin).unwrap();
        assert_eq!(back.triangles(), m.triangles());
    }

    #[test]
    fn tolerance_welds_near_corners() {
        let near = TETRA.replace(
            "vertex 0 0 1\nvertex 0 1 0",
            "vertex 0 0 1.0000001\nvertex 0 1 0",
        );
        assert_eq!(parse(near.as_bytes()).unwrap().vertex_count(), 5);
        let options = StlReadOptions {
            weld_tolerance: 1e-6,
        };
        assert_eq!(
            parse_with(near.as_bytes(), &options)
                .unwrap()
                .vertex_count(),
            4
        );
        let bad = StlReadOptions {
            weld_tolerance: -1.0,
        };
        assert!(parse_with(TETRA.as_bytes(), &bad).is_err());
    }
}
