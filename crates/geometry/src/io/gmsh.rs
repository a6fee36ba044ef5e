//! Gmsh meshes (`.msh`), ASCII versions 2.2 and 4.1.
//!
//! # Format
//!
//! A sequence of sections `$Name ... $EndName` of whitespace-separated tokens.
//!
//! ```text
//! $MeshFormat
//! 2.2 0 8                      version, file type (0 = ASCII, 1 = binary), size of a double
//! $EndMeshFormat
//! $Nodes                       version 2.2
//! n
//! tag x y z                    n times; tags are positive and may be sparse
//! $EndNodes
//! $Elements
//! n
//! tag type ntags t1 .. tntags node1 .. nodek    n times; k given by the element type
//! $EndElements
//! ```
//!
//! Version 4.1 groups nodes and elements in entity blocks:
//!
//! ```text
//! $Nodes
//! numBlocks numNodes minTag maxTag
//! dim entity parametric numInBlock   then numInBlock tags, then numInBlock lines
//!                                    x y z [u v w: `dim` parametric values if parametric]
//! $EndNodes
//! $Elements
//! numBlocks numElements minTag maxTag
//! dim entity type numInBlock         then numInBlock lines: tag node1 .. nodek
//! $EndElements
//! ```
//!
//! Element type 2 (3-node triangle) and 4 (4-node tetrahedron) are kept; the other
//! standard types (1 line, 3 quadrangle, 5 hexahedron, 6 prism, 7 pyramid, 8-14 and 16-31
//! higher-order elements, 15 point, 92-93 high-order hexahedra) are skipped by their node
//! counts; an unknown type is an error. Node tags are mapped to dense 0-based indices in
//! file order. `$PhysicalNames`, `$Entities` and other sections are skipped. Binary files
//! and version 4.0 are not supported.

use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;

use super::text::{self, Token, Tokens, capacity, check_distinct};
use super::{MixedMesh, read_bytes};
use crate::error::{Error, Result};

const FORMAT: &str = "Gmsh";

/// The file layout versions this reader understands.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Version {
    /// 2.0, 2.1, 2.2: one node and one element per record.
    V2,
    /// 4.1: entity blocks.
    V4,
}

/// Number of nodes of a Gmsh element type, `None` for a type this reader does not know.
fn nodes_per_element(element_type: u64) -> Option<usize> {
    Some(match element_type {
        1 => 2,
        2 => 3,
        3 => 4,
        4 => 4,
        5 => 8,
        6 => 6,
        7 => 5,
        8 => 3,
        9 => 6,
        10 => 9,
        11 => 10,
        12 => 27,
        13 => 18,
        14 => 14,
        15 => 1,
        16 => 8,
        17 => 20,
        18 => 15,
        19 => 13,
        20 => 9,
        21 => 10,
        22 => 12,
        23 => 15,
        24 => 15,
        25 => 21,
        26 => 4,
        27 => 5,
        28 => 6,
        29 => 20,
        30 => 35,
        31 => 56,
        92 => 64,
        93 => 125,
        _ => return None,
    })
}

/// The message for a binary file, found from the first bytes without decoding the rest.
fn binary_message(input: &[u8]) -> Option<String> {
    let head = String::from_utf8_lossy(input.get(..256).unwrap_or(input));
    let mut words = head.split_whitespace();
    words.find(|w| *w == "$MeshFormat")?;
    let version = words.next()?;
    (words.next()? == "1").then(|| {
        format!("binary .msh (version {version}) is not supported; save the mesh as ASCII")
    })
}

/// The mesh being read.
struct Reader<'a> {
    tokens: Tokens<'a>,
    input_len: usize,
    node_index: HashMap<u64, u32>,
    mesh: MixedMesh,
}

impl<'a> Reader<'a> {
    fn expect(&mut self, what: impl std::fmt::Display) -> Result<Token<'a>> {
        self.tokens.expect(what)
    }

    fn count(&mut self, what: &str) -> Result<usize> {
        self.expect(what)?.usize(what)
    }

    /// The next token must be the section end `end`.
    fn end_section(&mut self, end: &str) -> Result<()> {
        let token = self.expect(end)?;
        if token.text == end {
            Ok(())
        } else {
            Err(token.error(format!(
                "expected {end}, found {} (a count in the section may be wrong)",
                text::show(token.text)
            )))
        }
    }

    /// Adds a node with `tag` at the position read from the next three tokens.
    fn node(&mut self, tag: Token<'a>, xyz: DVec3) -> Result<()> {
        let t = tag.u64("a node tag")?;
        let index = u32::try_from(self.mesh.positions.len())
            .map_err(|_| tag.error("more nodes than 32-bit indices can address"))?;
        if self.node_index.insert(t, index).is_some() {
            return Err(tag.error(format!("node tag {t} appears twice")));
        }
        self.mesh.positions.push(xyz);
        Ok(())
    }

    fn xyz(&mut self, what: impl std::fmt::Display + Copy) -> Result<DVec3> {
        let mut xyz = [0.0; 3];
        for (k, c) in xyz.iter_mut().enumerate() {
            let token = self.expect(format_args!("the coordinates of {what}"))?;
            *c = token.finite_f64(format_args!("coordinate {} of {what}", k + 1))?;
        }
        Ok(DVec3::from_array(xyz))
    }

    fn nodes_v2(&mut self) -> Result<()> {
        let n = self.count("the node count")?;
        self.mesh.positions.reserve(capacity(n, self.input_len));
        for i in 0..n {
            let tag = self.expect(format_args!("node {} of {n}", i + 1))?;
            tag.u64("a node tag")?;
            let p = self.xyz(format_args!("node {}", tag.text))?;
            self.node(tag, p)?;
        }
        self.end_section("$EndNodes")
    }

    fn nodes_v4(&mut self) -> Result<()> {
        let blocks = self.count("the number of node blocks")?;
        let total_token = self.expect("the number of nodes")?;
        let total = total_token.usize("the number of nodes")?;
        self.count("the minimum node tag")?;
        self.count("the maximum node tag")?;
        self.mesh.positions.reserve(capacity(total, self.input_len));
        let mut tags = Vec::new();
        for b in 0..blocks {
            let what = format!("the header of node block {}", b + 1);
            let dim_token = self.expect(&what)?;
            let dim = dim_token.usize("the entity dimension")?;
            if dim > 3 {
                return Err(dim_token.error(format!("entity dimension {dim} is not 0 to 3")));
            }
            self.expect(&what)?.i64("the entity tag")?;
            let parametric = self.expect(&what)?;
            let extra = match parametric.text {
                "0" => 0,
                "1" => dim,
                other => {
                    return Err(parametric.error(format!(
                        "expected 0 or 1 for 'parametric', found {}",
                        text::show(other)
                    )));
                }
            };
            let n = self.count("the number of nodes in the block")?;
            tags.clear();
            for i in 0..n {
                tags.push(self.expect(format_args!(
                    "node tag {} of {n} in block {}",
                    i + 1,
                    b + 1
                ))?);
            }
            for &tag in &tags {
                let p = self.xyz(format_args!("node {}", tag.text))?;
                for _ in 0..extra {
                    self.expect("a parametric coordinate")?
                        .finite_f64("a parametric coordinate")?;
                }
                self.node(tag, p)?;
            }
        }
        if self.mesh.positions.len() != total {
            return Err(total_token.error(format!(
                "the header announces {total} nodes but the blocks hold {}",
                self.mesh.positions.len()
            )));
        }
        self.end_section("$EndNodes")
    }

    /// Reads the nodes of one element of `element_type` and keeps triangles and tets.
    fn element(&mut self, element_type: u64, type_token: Token<'a>, tag: &str) -> Result<()> {
        let Some(k) = nodes_per_element(element_type) else {
            return Err(type_token.error(format!(
                "unknown element type {element_type} (element {tag})"
            )));
        };
        let keep = element_type == 2 || element_type == 4;
        let mut nodes = [0u32; 4];
        let mut first = None;
        for i in 0..k {
            let token = self.expect(format_args!(
                "node {} of {k} of element {tag} (type {element_type})",
                i + 1
            ))?;
            first.get_or_insert(token);
            let t = token.u64(format_args!("a node tag of element {tag}"))?;
            if keep {
                let Some(&index) = self.node_index.get(&t) else {
                    return Err(token.error(format!(
                        "element {tag} refers to node tag {t}, which is not in $Nodes"
                    )));
                };
                if let Some(slot) = nodes.get_mut(i) {
                    *slot = index;
                }
            }
        }
        if let Some(at) = first.filter(|_| keep) {
            let [a, b, c, d] = nodes;
            if element_type == 2 {
                check_distinct(&at, &[a, b, c], format_args!("element {tag}"))?;
                self.mesh.triangles.push([a, b, c]);
            } else {
                check_distinct(&at, &nodes, format_args!("element {tag}"))?;
                self.mesh.tets.push([a, b, c, d]);
            }
        }
        Ok(())
    }

    fn elements_v2(&mut self) -> Result<()> {
        let n = self.count("the element count")?;
        for i in 0..n {
            let tag = self.expect(format_args!("element {} of {n}", i + 1))?;
            tag.u64("an element tag")?;
            let type_token = self.expect(format_args!("the type of element {}", tag.text))?;
            let element_type = type_token.u64(format_args!("the type of element {}", tag.text))?;
            let ntags = self
                .expect(format_args!("the tag count of element {}", tag.text))?
                .u64(format_args!("the tag count of element {}", tag.text))?;
            for _ in 0..ntags {
                self.expect(format_args!("a tag of element {}", tag.text))?
                    .i64(format_args!("a tag of element {}", tag.text))?;
            }
            self.element(element_type, type_token, tag.text)?;
        }
        self.end_section("$EndElements")
    }

    fn elements_v4(&mut self) -> Result<()> {
        let blocks = self.count("the number of element blocks")?;
        self.count("the number of elements")?;
        self.count("the minimum element tag")?;
        self.count("the maximum element tag")?;
        for b in 0..blocks {
            let what = format!("the header of element block {}", b + 1);
            self.expect(&what)?.usize("the entity dimension")?;
            self.expect(&what)?.i64("the entity tag")?;
            let type_token = self.expect(&what)?;
            let element_type = type_token.u64("the element type")?;
            if nodes_per_element(element_type).is_none() {
                return Err(type_token.error(format!(
                    "unknown element type {element_type} (element block {})",
                    b + 1
                )));
            }
            let n = self.count("the number of elements in the block")?;
            for i in 0..n {
                let tag =
                    self.expect(format_args!("element {} of {n} in block {}", i + 1, b + 1))?;
                tag.u64("an element tag")?;
                self.element(element_type, type_token, tag.text)?;
            }
        }
        self.end_section("$EndElements")
    }
}

/// Parses a Gmsh ASCII `.msh` (2.2 or 4.1) into positions, triangles and tetrahedra.
pub fn parse(input: &[u8]) -> Result<MixedMesh> {
    let text = match text::decode(FORMAT, input) {
        Ok(t) => t,
        Err(e) => {
            return Err(match binary_message(input) {
                Some(message) => Error::parse(FORMAT, 2, message),
                None => e,
            });
        }
    };
    let mut r = Reader {
        tokens: Tokens::new(FORMAT, text, None),
        input_len: input.len(),
        node_index: HashMap::new(),
        mesh: MixedMesh::default(),
    };
    let mut version = None;
    let mut has_nodes = false;
    while let Some(section) = r.tokens.next_token() {
        match section.text {
            "$MeshFormat" => {
                let v = r.expect("the format version")?;
                version = Some(match v.text.split('.').next() {
                    Some("2") => Version::V2,
                    _ if v.text == "4.1" => Version::V4,
                    _ => {
                        return Err(v.error(format!(
                            "unsupported .msh version {} (2.2 and 4.1 are supported)",
                            text::show(v.text)
                        )));
                    }
                });
                let file_type = r.expect("the file type")?;
                match file_type.text {
                    "0" => {}
                    "1" => {
                        return Err(file_type.error(format!(
                            "binary .msh (version {}) is not supported; save the mesh as ASCII",
                            v.text
                        )));
                    }
                    other => {
                        return Err(file_type.error(format!(
                            "expected file type 0 (ASCII), found {}",
                            text::show(other)
                        )));
                    }
                }
                r.count("the data size")?;
                r.end_section("$EndMeshFormat")?;
            }
            "$Nodes" | "$Elements" => {
                let Some(v) = version else {
                    return Err(section.error(format!("{} comes before $MeshFormat", section.text)));
                };
                if section.text == "$Nodes" {
                    if has_nodes {
                        return Err(section.error("a second $Nodes section"));
                    }
                    has_nodes = true;
                    match v {
                        Version::V2 => r.nodes_v2()?,
                        Version::V4 => r.nodes_v4()?,
                    }
                } else {
                    if !has_nodes {
                        return Err(section.error("$Elements comes before $Nodes"));
                    }
                    match v {
                        Version::V2 => r.elements_v2()?,
                        Version::V4 => r.elements_v4()?,
                    }
                }
            }
            name if name.starts_with("$End") => {
                return Err(section.error(format!("{} without a section to end", text::show(name))));
            }
            name if name.starts_with('$') && name.len() > 1 => {
                let end = format!("$End{}", &name[1..]);
                loop {
                    match r.tokens.next_token() {
                        Some(t) if t.text == end => break,
                        Some(_) => {}
                        None => {
                            return Err(r.tokens.end_error(format!(
                                "the file ends inside section {name} (no {end})"
                            )));
                        }
                    }
                }
            }
            other => {
                return Err(section.error(format!(
                    "expected a section such as $MeshFormat or $Nodes, found {}",
                    text::show(other)
                )));
            }
        }
    }
    if version.is_none() {
        return Err(r.tokens.end_error("the file has no $MeshFormat section"));
    }
    if !has_nodes {
        return Err(r.tokens.end_error("the file has no $Nodes section"));
    }
    Ok(r.mesh)
}

/// Reads a Gmsh `.msh` file (see [`parse`]).
pub fn read(path: &Path) -> Result<MixedMesh> {
    parse(&read_bytes(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn v2_sparse_tags_and_skipped_elements() {
        let src = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$PhysicalNames\n1\n3 1 \"a b\"\n$EndPhysicalNames\n$Nodes\n4\n10 0 0 0\n20 1 0 0\n30 0 1 0\n7 0 0 1\n$EndNodes\n$Elements\n3\n1 15 2 0 1 10\n2 1 2 0 1 10 20\n3 4 2 0 1 10 20 30 7\n$EndElements\n";
        let m = parse(src.as_bytes()).unwrap();
        assert_eq!(m.tets, vec![[0, 1, 2, 3]]);
        assert!(m.triangles.is_empty());
        let bad = src.replace("10 20 30 7", "10 20 30 8");
        assert!(
            parse(bad.as_bytes())
                .unwrap_err()
                .to_string()
                .contains("node tag 8")
        );
        let binary = src.replace("2.2 0 8", "2.2 1 8");
        assert!(
            parse(binary.as_bytes())
                .unwrap_err()
                .to_string()
                .contains("binary")
        );
    }
}
