//! TetGen tetrahedral meshes: a `.node` file of points and an `.ele` file of tetrahedra.
//!
//! # Format
//!
//! ```text
//! x.node:  n  dim  attrs  markers      header: dim must be 3; attrs, markers default 0
//!          i  x y z  [attrs values]  [marker]     n lines
//! x.ele:   m  k  attrs                 header: k = 4, or 10 (second order)
//!          j  v1 .. vk  [attrs values]            m lines
//! ```
//!
//! `#` starts a comment. Points are numbered consecutively from 0 or from 1; the first
//! point's number decides, and the same base applies to the vertex indices in `.ele`.
//! Second-order tetrahedra (k = 10) keep their first four (corner) nodes. The tetrahedra
//! are taken in file order, corners as written.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::read_bytes;
use super::text::{self, Lines, capacity, check_distinct};
use crate::error::Result;
use crate::mesh::TetMesh;

const NODE: &str = "TetGen .node";
const ELE: &str = "TetGen .ele";

/// The points of a `.node` file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NodeFile {
    /// Point positions in file order.
    pub positions: Vec<DVec3>,
    /// The number of the first point (0 or 1), which the `.ele` file's indices share.
    pub first_index: u64,
}

/// Parses a `.node` file.
pub fn parse_node(input: &[u8]) -> Result<NodeFile> {
    let text = text::decode(NODE, input)?;
    let mut lines = Lines::new(NODE, text, Some('#'));
    let mut header =
        lines.expect(|| "the file is empty (expected the header 'n dim attrs markers')".into())?;
    let n = header
        .expect("the number of points")?
        .usize("the number of points")?;
    let dim_token = header.expect("the dimension")?;
    let dim = dim_token.usize("the dimension")?;
    if dim != 3 {
        return Err(dim_token.error(format!("expected dimension 3, found {dim}")));
    }
    let attrs = match header.token() {
        Some(t) => t.usize("the number of attributes")?,
        None => 0,
    };
    let markers = match header.token() {
        Some(t) => {
            let m = t.usize("the number of boundary markers")?;
            if m > 1 {
                return Err(t.error(format!("expected 0 or 1 boundary markers, found {m}")));
            }
            m
        }
        None => 0,
    };
    if u32::try_from(n).is_err() {
        return Err(header.error(format!("{n} points do not fit 32-bit indices")));
    }
    let needed = 4usize.saturating_add(attrs).saturating_add(markers);
    let mut positions = Vec::with_capacity(capacity(n, input.len()));
    let mut first_index = 0u64;
    for i in 0..n {
        let mut line = lines.expect(|| format!("the file ends after {i} of {n} points"))?;
        if line.remaining() < needed {
            return Err(line.error(format!(
                "expected {needed} values for point {i} (number, x y z, {attrs} attributes, {markers} markers), found {}",
                line.remaining()
            )));
        }
        let number_token = line.expect("the point number")?;
        let number = number_token.u64("the point number")?;
        if i == 0 {
            if number > 1 {
                return Err(number_token.error(format!(
                    "the first point is numbered {number}; numbering must start at 0 or 1"
                )));
            }
            first_index = number;
        } else if number != first_index + i as u64 {
            return Err(number_token.error(format!(
                "expected point number {}, found {number} (points must be numbered consecutively)",
                first_index + i as u64
            )));
        }
        let mut xyz = [0.0; 3];
        for (k, c) in xyz.iter_mut().enumerate() {
            *c = line
                .expect("a coordinate")?
                .finite_f64(format_args!("coordinate {} of point {number}", k + 1))?;
        }
        positions.push(DVec3::from_array(xyz));
    }
    Ok(NodeFile {
        positions,
        first_index,
    })
}

/// Parses an `.ele` file whose indices refer to `nodes`.
pub fn parse_ele(input: &[u8], nodes: &NodeFile) -> Result<Vec<[u32; 4]>> {
    let text = text::decode(ELE, input)?;
    let vertex_count = nodes.positions.len();
    let mut lines = Lines::new(ELE, text, Some('#'));
    let mut header = lines
        .expect(|| "the file is empty (expected the header 'n nodes_per_tet attrs')".into())?;
    let m = header
        .expect("the number of tetrahedra")?
        .usize("the number of tetrahedra")?;
    let k_token = header.expect("the number of nodes per tetrahedron")?;
    let k = k_token.usize("the number of nodes per tetrahedron")?;
    if k != 4 && k != 10 {
        return Err(k_token.error(format!("expected 4 or 10 nodes per tetrahedron, found {k}")));
    }
    let attrs = match header.token() {
        Some(t) => t.usize("the number of attributes")?,
        None => 0,
    };
    let mut tets = Vec::with_capacity(capacity(m, input.len()));
    for t in 0..m {
        let mut line = lines.expect(|| format!("the file ends after {t} of {m} tetrahedra"))?;
        let needed = (1 + k).saturating_add(attrs);
        if line.remaining() < needed {
            return Err(line.error(format!(
                "expected {needed} values for tetrahedron {t} (number, {k} nodes, {attrs} attributes), found {}",
                line.remaining()
            )));
        }
        line.expect("the tetrahedron number")?
            .u64("the tetrahedron number")?;
        let mut tet = [0u32; 4];
        for j in 0..k {
            let index = line.expect("a node index")?.index(
                nodes.first_index,
                vertex_count,
                format_args!("tetrahedron {t}"),
            )?;
            if let Some(slot) = tet.get_mut(j) {
                *slot = index;
            }
        }
        check_distinct(&line.here(), &tet, format_args!("tetrahedron {t}"))?;
        tets.push(tet);
    }
    Ok(tets)
}

/// Parses a `.node` and an `.ele` file into a tet mesh.
pub fn parse(node: &[u8], ele: &[u8]) -> Result<TetMesh> {
    let nodes = parse_node(node)?;
    let tets = parse_ele(ele, &nodes)?;
    TetMesh::new(nodes.positions, tets)
}

/// The `.node` and `.ele` paths of a pair named by `path`: `x.node`, `x.ele`, or `x`
/// without one of these extensions (`mesh.1` gives `mesh.1.node` and `mesh.1.ele`).
pub fn pair_paths(path: &Path) -> (PathBuf, PathBuf) {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("node") | Some("ele") => (path.with_extension("node"), path.with_extension("ele")),
        _ => {
            let with = |suffix: &str| {
                let mut s = OsString::from(path.as_os_str());
                s.push(suffix);
                PathBuf::from(s)
            };
            (with(".node"), with(".ele"))
        }
    }
}

/// Reads a TetGen pair named by `path` (see [`pair_paths`]).
pub fn read(path: &Path) -> Result<TetMesh> {
    let (node, ele) = pair_paths(path);
    parse(&read_bytes(&node)?, &read_bytes(&ele)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    const NODES: &str = "# points\n4 3 0 1\n1 0 0 0 0\n2 1 0 0 0\n3 0 1 0 0\n4 0 0 1 1\n";

    #[test]
    fn one_based_pair_and_second_order() {
        let m = parse(NODES.as_bytes(), b"1 4 0\n1 1 2 3 4\n").unwrap();
        assert_eq!(m.tets(), &[[0, 1, 2, 3]]);
        let m = parse(NODES.as_bytes(), b"1 10 1\n 7 1 2 3 4 1 2 3 4 1 2 5.5\n").unwrap();
        assert_eq!(m.tets(), &[[0, 1, 2, 3]]);
        let err = parse(NODES.as_bytes(), b"1 4 0\n1 0 1 2 3\n").unwrap_err();
        assert!(matches!(&err, Error::Parse { line: 2, .. }), "{err}");
        assert!(parse(NODES.as_bytes(), b"1 3 0\n1 1 2 3\n").is_err());
    }

    #[test]
    fn pair_paths_keep_dotted_stems() {
        let (n, e) = pair_paths(Path::new("dir/mesh.1"));
        assert_eq!(n, Path::new("dir/mesh.1.node"));
        assert_eq!(e, Path::new("dir/mesh.1.ele"));
        let (n, e) = pair_paths(Path::new("a.ele"));
        assert_eq!(
            (n.as_path(), e.as_path()),
            (Path::new("a.node"), Path::new("a.ele"))
        );
    }
}
