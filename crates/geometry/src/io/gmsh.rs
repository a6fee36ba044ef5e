//! Gmsh meshes (`.msh`), versions 2.2 and 4.1, ASCII and binary.
//!
//! The layouts follow the Gmsh reference manual's "MSH file format" chapter (version 4.1)
//! and its "Legacy formats" appendix (version 2.2).
//!
//! # ASCII
//!
//! A sequence of sections `$Name ... $EndName` of whitespace-separated tokens.
//!
//! ```text
//! $MeshFormat
//! 2.2 0 8                      version, file type (0 = ASCII, 1 = binary), data size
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
//! # Binary
//!
//! File type 1. The `$MeshFormat` line is followed by the integer 1 written as a 4-byte
//! binary `int`, which tells the byte order: files of either endianness are read (the
//! numbers are byte-swapped when the check reads as `0x01000000`). `int` is 4 bytes and
//! `double` 8 bytes; section names stay ASCII lines and the binary data starts right after
//! the line break that ends the section name (or, in 2.2, the count line).
//!
//! - 2.2 (data size 8 = `sizeof(double)`): `$Nodes` has the ASCII count line `n`, then `n`
//!   records `int tag, double x y z`. `$Elements` has the ASCII count line `n`, then blocks
//!   of a header `int type, int count, int ntags` followed by `count` records
//!   `int tag, int tags[ntags], int nodes[k]`, until the `n` elements are read.
//! - 4.1 (data size 4 or 8 = `sizeof(size_t)`): `$Nodes` is all binary: `size_t
//!   numBlocks numNodes minTag maxTag`, then per block `int dim, int entity, int
//!   parametric, size_t numInBlock`, the `numInBlock` tags (`size_t`), then the
//!   coordinates (`double x y z`, plus `dim` parametric `double`s if parametric).
//!   `$Elements`: `size_t numBlocks numElements minTag maxTag`, then per block `int dim,
//!   int entity, int type, size_t numInBlock` and `numInBlock` records `size_t tag,
//!   size_t nodes[k]`.
//!
//! Every count is checked against the bytes left in the file before anything is
//! allocated for it. Sections the reader does not use (`$PhysicalNames`, `$Entities`,
//! `$NodeData`, ...) are skipped, as Gmsh itself skips them, up to the first line that
//! starts with `$End<Name>`. Binary errors are [`Error::ParseBinary`] with the byte offset
//! and the format name `"Gmsh binary"`.
//!
//! # Both
//!
//! Element type 2 (3-node triangle) and 4 (4-node tetrahedron) are kept; the other
//! standard types (1 line, 3 quadrangle, 5 hexahedron, 6 prism, 7 pyramid, 8-14 and 16-31
//! higher-order elements, 15 point, 92-93 high-order hexahedra) are skipped by their node
//! counts; an unknown type is an error. Node tags, in any order and with gaps, are mapped
//! to dense 0-based indices in file order. Version 4.0 is not supported.
//!
//! The writer ([`write()`]) emits 2.2 or 4.1, ASCII or binary (little-endian), with node
//! tags `1..=n`, an `$Entities` section in 4.1 (one surface and one volume entity without
//! bounding boxes of their own) and triangles and tetrahedra as element types 2 and 4.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use glam::DVec3;

use super::text::{self, Token, Tokens, capacity, check_distinct, fmt_f64};
use super::{MixedMesh, read_bytes, stream_error, with_path};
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

/// Parses a Gmsh `.msh` (2.2 or 4.1, ASCII or binary) into positions, triangles and
/// tetrahedra.
pub fn parse(input: &[u8]) -> Result<MixedMesh> {
    if let Some(header) = binary_header(input)? {
        return parse_binary(input, header);
    }
    let text = text::decode(FORMAT, input)?;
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
                            "binary .msh (version {}) must start with $MeshFormat",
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

// ---------------------------------------------------------------------------------------
// Binary files

/// The name binary errors carry, so that a message always says the file was binary.
const BINARY_FORMAT: &str = "Gmsh binary";

/// The header of a binary file: the version layout, the size of `size_t` (4.1) and the
/// byte offset just after the header line (where the endianness check starts).
struct BinaryHeader {
    version: Version,
    data_size: usize,
    version_text: String,
    after_line: usize,
}

/// Recognises a binary `.msh`: the file starts with `$MeshFormat` and the next line says
/// file type 1. `Ok(None)` for anything else (the text reader then reports what is wrong).
fn binary_header(input: &[u8]) -> Result<Option<BinaryHeader>> {
    let mut c = Bin::new(input);
    match c.section_line() {
        Ok(Some((_, "$MeshFormat"))) => {}
        _ => return Ok(None),
    }
    let (at, line) = match c.line("the format line") {
        Ok(l) => l,
        Err(_) => return Ok(None),
    };
    let words: Vec<&str> = line.split_whitespace().collect();
    if words.len() != 3 || words[1] != "1" {
        return Ok(None);
    }
    let version = if words[0] == "4.1" {
        Version::V4
    } else if words[0].split('.').next() == Some("2") {
        Version::V2
    } else {
        return Err(c.error(
            at,
            format!(
                "unsupported .msh version {} (2.2 and 4.1 are supported)",
                text::show(words[0])
            ),
        ));
    };
    let data_size = match (version, words[2]) {
        (Version::V2, "8") => 8,
        (Version::V4, "8") => 8,
        (Version::V4, "4") => 4,
        (_, other) => {
            return Err(c.error(
                at,
                format!(
                    "unsupported data size {} (version {}: {})",
                    text::show(other),
                    words[0],
                    if version == Version::V2 {
                        "the size of a double must be 8"
                    } else {
                        "the size of size_t must be 4 or 8"
                    }
                ),
            ));
        }
    };
    Ok(Some(BinaryHeader {
        version,
        data_size,
        version_text: words[0].to_string(),
        after_line: c.pos,
    }))
}

/// A cursor over a binary `.msh`: ASCII lines (section names, 2.2 counts) between blocks
/// of fixed-size little- or big-endian numbers.
struct Bin<'a> {
    data: &'a [u8],
    pos: usize,
    big_endian: bool,
    /// Bytes of a `size_t` (4.1 only).
    size_t: usize,
}

impl<'a> Bin<'a> {
    fn new(data: &'a [u8]) -> Self {
        let data = data.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(data);
        Bin {
            data,
            pos: 0,
            big_endian: false,
            size_t: 8,
        }
    }

    fn error(&self, offset: usize, message: impl Into<String>) -> Error {
        Error::ParseBinary {
            format: BINARY_FORMAT,
            offset,
            message: message.into(),
        }
    }

    fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    fn skip_whitespace(&mut self) {
        while let Some(b) = self.data.get(self.pos) {
            if !b.is_ascii_whitespace() {
                break;
            }
            self.pos += 1;
        }
    }

    /// The text up to the end of the line (without `\r\n` or `\n`), and its offset; the
    /// cursor moves past the line break, exactly one, so binary data may follow.
    fn line(&mut self, what: &str) -> Result<(usize, &'a str)> {
        let start = self.pos;
        let rest = self.data.get(start..).unwrap_or_default();
        if rest.is_empty() {
            return Err(self.error(start, format!("the file ends before {what}")));
        }
        let (raw, next) = match rest.iter().position(|&b| b == b'\n') {
            Some(n) => (&rest[..n], start + n + 1),
            None => (rest, self.data.len()),
        };
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let text = std::str::from_utf8(raw).map_err(|_| {
            self.error(start, format!("expected {what} as text, found binary data"))
        })?;
        self.pos = next;
        Ok((start, text.trim()))
    }

    /// The next non-blank line (a section name), or `None` at the end of the file.
    fn section_line(&mut self) -> Result<Option<(usize, &'a str)>> {
        self.skip_whitespace();
        if self.remaining() == 0 {
            return Ok(None);
        }
        self.line("a section name").map(Some)
    }

    fn take<const N: usize>(&mut self, what: impl std::fmt::Display) -> Result<[u8; N]> {
        let start = self.pos;
        match self.data.get(start..start + N) {
            Some(bytes) => {
                self.pos += N;
                let mut out = [0u8; N];
                out.copy_from_slice(bytes);
                if self.big_endian == cfg!(target_endian = "little") {
                    out.reverse();
                }
                Ok(out)
            }
            None => Err(self.error(
                start,
                format!(
                    "the file ends inside {what} ({N} bytes needed, {} left)",
                    self.remaining()
                ),
            )),
        }
    }

    fn i32(&mut self, what: impl std::fmt::Display) -> Result<i32> {
        self.take::<4>(what).map(i32::from_ne_bytes)
    }

    /// A non-negative `int` as a count or tag.
    fn count_i32(&mut self, what: impl std::fmt::Display + Copy) -> Result<usize> {
        let at = self.pos;
        let v = self.i32(what)?;
        usize::try_from(v).map_err(|_| self.error(at, format!("{what} is negative ({v})")))
    }

    fn f64(&mut self, what: impl std::fmt::Display + Copy) -> Result<f64> {
        let at = self.pos;
        let v = f64::from_ne_bytes(self.take::<8>(what)?);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.error(at, format!("{what} is not finite ({v})")))
        }
    }

    /// A `size_t` of the header's data size.
    fn size(&mut self, what: impl std::fmt::Display + Copy) -> Result<u64> {
        if self.size_t == 4 {
            self.take::<4>(what)
                .map(|b| u64::from(u32::from_ne_bytes(b)))
        } else {
            self.take::<8>(what).map(u64::from_ne_bytes)
        }
    }

    fn size_usize(&mut self, what: impl std::fmt::Display + Copy) -> Result<usize> {
        let at = self.pos;
        let v = self.size(what)?;
        usize::try_from(v).map_err(|_| self.error(at, format!("{what} {v} is too large")))
    }

    /// Fails unless `count` records of `record` bytes fit in what is left of the file,
    /// so that no header count can make the reader allocate more than the file holds.
    fn check_fits(&self, at: usize, count: usize, record: usize, what: &str) -> Result<()> {
        match count.checked_mul(record) {
            Some(bytes) if bytes <= self.remaining() => Ok(()),
            _ => Err(self.error(
                at,
                format!(
                    "{count} {what} of {record} bytes do not fit in the {} bytes left in the file",
                    self.remaining()
                ),
            )),
        }
    }

    /// After a section's binary data: blanks, then the line `end`.
    fn end_section(&mut self, end: &str) -> Result<()> {
        self.skip_whitespace();
        let at = self.pos;
        let line = self.line(end).unwrap_or((at, "")).1;
        if line == end {
            Ok(())
        } else {
            Err(self.error(
                at,
                format!(
                    "expected {end}, found {} (a count in the section may be wrong)",
                    text::show(line)
                ),
            ))
        }
    }

    /// Skips a section the reader does not use, as Gmsh does: up to the first line that
    /// starts with `$End<name>`.
    fn skip_section(&mut self, at: usize, name: &str) -> Result<()> {
        let end = format!("$End{name}");
        let mut line_start = self.pos;
        loop {
            let rest = self.data.get(line_start..).unwrap_or_default();
            if rest.starts_with(end.as_bytes()) {
                self.pos = line_start;
                self.line(&end)?;
                return Ok(());
            }
            match rest.iter().position(|&b| b == b'\n') {
                Some(n) => line_start += n + 1,
                None => {
                    return Err(self.error(
                        at,
                        format!("the file ends inside section ${name} (no {end})"),
                    ));
                }
            }
        }
    }
}

/// The mesh being read from a binary file.
struct BinaryReader<'a> {
    c: Bin<'a>,
    node_index: HashMap<u64, u32>,
    mesh: MixedMesh,
}

impl BinaryReader<'_> {
    fn add_node(&mut self, at: usize, tag: u64, p: DVec3) -> Result<()> {
        if tag == 0 {
            return Err(self.c.error(at, "node tag 0 (tags are positive)"));
        }
        let index = u32::try_from(self.mesh.positions.len()).map_err(|_| {
            self.c
                .error(at, "more nodes than 32-bit indices can address")
        })?;
        if self.node_index.insert(tag, index).is_some() {
            return Err(self.c.error(at, format!("node tag {tag} appears twice")));
        }
        self.mesh.positions.push(p);
        Ok(())
    }

    fn xyz(&mut self, tag: u64) -> Result<DVec3> {
        let mut p = [0.0; 3];
        for (k, c) in p.iter_mut().enumerate() {
            *c = self
                .c
                .f64(format_args!("coordinate {} of node {tag}", k + 1))?;
        }
        Ok(DVec3::from_array(p))
    }

    /// Keeps a triangle or a tet given by node tags; other types were only skipped.
    fn keep(&mut self, at: usize, element_type: u64, tag: u64, nodes: &[u64]) -> Result<()> {
        if element_type != 2 && element_type != 4 {
            return Ok(());
        }
        let mut idx = [0u32; 4];
        for (slot, t) in idx.iter_mut().zip(nodes) {
            *slot = *self.node_index.get(t).ok_or_else(|| {
                self.c.error(
                    at,
                    format!("element {tag} refers to node tag {t}, which is not in $Nodes"),
                )
            })?;
        }
        let k = nodes.len();
        let corners = &idx[..k.min(4)];
        for (i, a) in corners.iter().enumerate() {
            if corners[i + 1..].contains(a) {
                return Err(self.c.error(
                    at,
                    format!("element {tag} uses node tag {} twice", nodes[i]),
                ));
            }
        }
        let [a, b, c, d] = idx;
        if element_type == 2 {
            self.mesh.triangles.push([a, b, c]);
        } else {
            self.mesh.tets.push([a, b, c, d]);
        }
        Ok(())
    }

    fn nodes_v2(&mut self) -> Result<()> {
        let (at, line) = self.c.line("the node count")?;
        let n: usize = line.parse().map_err(|_| {
            self.c.error(
                at,
                format!("expected the node count, found {}", text::show(line)),
            )
        })?;
        self.c.check_fits(at, n, 4 + 24, "nodes")?;
        self.mesh.positions.reserve(n);
        self.node_index.reserve(n);
        for i in 0..n {
            let at = self.c.pos;
            let tag = self.c.i32(format_args!("node {} of {n}", i + 1))?;
            let tag = u64::try_from(tag)
                .map_err(|_| self.c.error(at, format!("node tag {tag} is negative")))?;
            let p = self.xyz(tag)?;
            self.add_node(at, tag, p)?;
        }
        self.c.end_section("$EndNodes")
    }

    fn elements_v2(&mut self) -> Result<()> {
        let (at, line) = self.c.line("the element count")?;
        let n: usize = line.parse().map_err(|_| {
            self.c.error(
                at,
                format!("expected the element count, found {}", text::show(line)),
            )
        })?;
        let mut done = 0usize;
        let mut nodes = Vec::new();
        while done < n {
            let at = self.c.pos;
            let element_type = self.c.count_i32("the element type of a block header")?;
            let count = self.c.count_i32("the element count of a block header")?;
            let ntags = self.c.count_i32("the tag count of a block header")?;
            let Some(k) = nodes_per_element(element_type as u64) else {
                return Err(self
                    .c
                    .error(at, format!("unknown element type {element_type}")));
            };
            if count > n - done {
                return Err(self.c.error(
                    at,
                    format!(
                        "a block of {count} elements, but {} of the announced {n} remain",
                        n - done
                    ),
                ));
            }
            let record = (1 + ntags)
                .checked_add(k)
                .and_then(|w| w.checked_mul(4))
                .unwrap_or(usize::MAX);
            self.c.check_fits(at, count, record, "elements")?;
            for _ in 0..count {
                let at = self.c.pos;
                let tag = self.c.i32("an element tag")? as i64 as u64;
                for _ in 0..ntags {
                    self.c.i32(format_args!("a tag of element {tag}"))?;
                }
                nodes.clear();
                for _ in 0..k {
                    let t = self.c.i32(format_args!("a node of element {tag}"))?;
                    nodes.push(u64::try_from(t).unwrap_or(0));
                }
                self.keep(at, element_type as u64, tag, &nodes)?;
            }
            done += count;
        }
        self.c.end_section("$EndElements")
    }

    fn nodes_v4(&mut self) -> Result<()> {
        let at = self.c.pos;
        let blocks = self.c.size_usize("the number of node blocks")?;
        let total = self.c.size_usize("the number of nodes")?;
        self.c.size("the minimum node tag")?;
        self.c.size("the maximum node tag")?;
        let s = self.c.size_t;
        self.c.check_fits(at, total, s + 24, "nodes")?;
        self.c.check_fits(at, blocks, 12 + s, "node blocks")?;
        self.mesh.positions.reserve(total);
        self.node_index.reserve(total);
        let mut tags = Vec::new();
        for b in 0..blocks {
            let header = self.c.pos;
            let dim = self
                .c
                .count_i32(format_args!("the entity dimension of node block {}", b + 1))?;
            if dim > 3 {
                return Err(self
                    .c
                    .error(header, format!("entity dimension {dim} is not 0 to 3")));
            }
            self.c.i32("the entity tag")?;
            let extra = match self.c.i32("the parametric flag")? {
                0 => 0,
                1 => dim,
                other => {
                    return Err(self.c.error(
                        header + 8,
                        format!("expected 0 or 1 for 'parametric', found {other}"),
                    ));
                }
            };
            let n = self.c.size_usize("the number of nodes in the block")?;
            self.c.check_fits(header, n, s + 24 + 8 * extra, "nodes")?;
            if self.mesh.positions.len() + n > total {
                return Err(self.c.error(
                    header,
                    format!(
                        "node block {} goes past the {total} nodes of the header",
                        b + 1
                    ),
                ));
            }
            tags.clear();
            let tags_at = self.c.pos;
            for i in 0..n {
                tags.push(
                    self.c
                        .size(format_args!("node tag {} of block {}", i + 1, b + 1))?,
                );
            }
            for (i, &tag) in tags.iter().enumerate() {
                let p = self.xyz(tag)?;
                for _ in 0..extra {
                    self.c.f64("a parametric coordinate")?;
                }
                self.add_node(tags_at + i * s, tag, p)?;
            }
        }
        if self.mesh.positions.len() != total {
            return Err(self.c.error(
                at,
                format!(
                    "the header announces {total} nodes but the blocks hold {}",
                    self.mesh.positions.len()
                ),
            ));
        }
        self.c.end_section("$EndNodes")
    }

    fn elements_v4(&mut self) -> Result<()> {
        let at = self.c.pos;
        let blocks = self.c.size_usize("the number of element blocks")?;
        let total = self.c.size_usize("the number of elements")?;
        self.c.size("the minimum element tag")?;
        self.c.size("the maximum element tag")?;
        let s = self.c.size_t;
        self.c.check_fits(at, blocks, 12 + s, "element blocks")?;
        self.c.check_fits(at, total, 2 * s, "elements")?;
        let mut seen = 0usize;
        let mut nodes = Vec::new();
        for b in 0..blocks {
            let header = self.c.pos;
            self.c.i32("the entity dimension")?;
            self.c.i32("the entity tag")?;
            let element_type = self.c.count_i32("the element type")?;
            let Some(k) = nodes_per_element(element_type as u64) else {
                return Err(self.c.error(
                    header + 8,
                    format!(
                        "unknown element type {element_type} (element block {})",
                        b + 1
                    ),
                ));
            };
            let n = self.c.size_usize("the number of elements in the block")?;
            self.c.check_fits(header, n, (k + 1) * s, "elements")?;
            seen = seen.saturating_add(n);
            for _ in 0..n {
                let at = self.c.pos;
                let tag = self.c.size("an element tag")?;
                nodes.clear();
                for _ in 0..k {
                    nodes.push(self.c.size(format_args!("a node of element {tag}"))?);
                }
                self.keep(at, element_type as u64, tag, &nodes)?;
            }
        }
        if seen != total {
            return Err(self.c.error(
                at,
                format!("the header announces {total} elements but the blocks hold {seen}"),
            ));
        }
        self.c.end_section("$EndElements")
    }
}

/// Parses a binary `.msh` whose header was recognised.
fn parse_binary(input: &[u8], header: BinaryHeader) -> Result<MixedMesh> {
    let mut r = BinaryReader {
        c: Bin::new(input),
        node_index: HashMap::new(),
        mesh: MixedMesh::default(),
    };
    r.c.pos = header.after_line;
    r.c.size_t = header.data_size;
    let at = r.c.pos;
    let one =
        r.c.take::<4>("the endianness check (the integer 1 in binary)")?;
    r.c.big_endian = if i32::from_ne_bytes(one) == 1 {
        cfg!(target_endian = "big")
    } else if i32::from_ne_bytes(one).swap_bytes() == 1 {
        cfg!(target_endian = "little")
    } else {
        return Err(r.c.error(
            at,
            format!(
                "expected the integer 1 in binary after '{} 1 {}' (the endianness check), found bytes {one:02x?}",
                header.version_text, header.data_size
            ),
        ));
    };
    r.c.end_section("$EndMeshFormat")?;
    let mut has_nodes = false;
    while let Some((at, section)) = r.c.section_line()? {
        match section {
            "$Nodes" => {
                if has_nodes {
                    return Err(r.c.error(at, "a second $Nodes section"));
                }
                has_nodes = true;
                match header.version {
                    Version::V2 => r.nodes_v2()?,
                    Version::V4 => r.nodes_v4()?,
                }
            }
            "$Elements" => {
                if !has_nodes {
                    return Err(r.c.error(at, "$Elements comes before $Nodes"));
                }
                match header.version {
                    Version::V2 => r.elements_v2()?,
                    Version::V4 => r.elements_v4()?,
                }
            }
            "$MeshFormat" => return Err(r.c.error(at, "a second $MeshFormat section")),
            name if name.starts_with("$End") => {
                return Err(r
                    .c
                    .error(at, format!("{} without a section to end", text::show(name))));
            }
            name if name.starts_with('$')
                && name.len() > 1
                && !name.contains(char::is_whitespace) =>
            {
                r.c.skip_section(at, &name[1..])?;
            }
            other => {
                return Err(r.c.error(
                    at,
                    format!(
                        "expected a section such as $Nodes or $Elements, found {}",
                        text::show(other)
                    ),
                ));
            }
        }
    }
    if !has_nodes {
        return Err(r.c.error(r.c.pos, "the file has no $Nodes section"));
    }
    Ok(r.mesh)
}

/// Reads a Gmsh `.msh` file (see [`parse`]).
pub fn read(path: &Path) -> Result<MixedMesh> {
    parse(&read_bytes(path)?)
}

// ---------------------------------------------------------------------------------------
// Writer

/// The `.msh` layout [`write()`] emits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum WriteVersion {
    /// Version 2.2: one record per node and per element.
    V22,
    /// Version 4.1: entity blocks and an `$Entities` section.
    #[default]
    V41,
}

/// How [`write()`] encodes the file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WriteOptions {
    /// The layout version.
    pub version: WriteVersion,
    /// Binary (file type 1, little-endian, 8-byte `size_t`) instead of ASCII.
    pub binary: bool,
}

/// Numbers in ASCII (space-separated, a line per record) or binary (little-endian).
struct Out<'w, W: Write> {
    w: &'w mut W,
    binary: bool,
    /// Whether the current ASCII line already has a value (a space goes before the next).
    open: bool,
}

impl<W: Write> Out<'_, W> {
    fn text(&mut self, s: &str) -> std::io::Result<()> {
        self.w.write_all(s.as_bytes())
    }

    fn ascii_value(&mut self, s: &str) -> std::io::Result<()> {
        if self.open {
            self.w.write_all(b" ")?;
        }
        self.open = true;
        self.w.write_all(s.as_bytes())
    }

    fn int(&mut self, v: i32) -> std::io::Result<()> {
        if self.binary {
            self.w.write_all(&v.to_le_bytes())
        } else {
            self.ascii_value(&v.to_string())
        }
    }

    fn size(&mut self, v: u64) -> std::io::Result<()> {
        if self.binary {
            self.w.write_all(&v.to_le_bytes())
        } else {
            self.ascii_value(&v.to_string())
        }
    }

    fn f64(&mut self, v: f64) -> std::io::Result<()> {
        if self.binary {
            self.w.write_all(&v.to_le_bytes())
        } else {
            self.ascii_value(&fmt_f64(v))
        }
    }

    /// Ends an ASCII record line (nothing in binary).
    fn end_record(&mut self) -> std::io::Result<()> {
        self.open = false;
        if self.binary {
            Ok(())
        } else {
            self.w.write_all(b"\n")
        }
    }

    /// Ends a section's data and writes `$End<name>`.
    fn end_section(&mut self, name: &str) -> std::io::Result<()> {
        self.open = false;
        if self.binary {
            self.w.write_all(b"\n")?;
        }
        writeln!(self.w, "$End{name}")
    }
}

fn write_io<W: Write>(w: &mut W, mesh: &MixedMesh, options: &WriteOptions) -> Result<()> {
    let to_i32 = |v: usize, what: &'static str| {
        i32::try_from(v)
            .map_err(|_| Error::invalid_parameter("mesh", format!("too many {what} for .msh 2.2")))
    };
    let n = mesh.positions.len();
    let (nt, nk) = (mesh.triangles.len(), mesh.tets.len());
    let io = |e| stream_error(e);
    let mut o = Out {
        w,
        binary: options.binary,
        open: false,
    };
    let (version, file_type) = match options.version {
        WriteVersion::V22 => ("2.2", u8::from(options.binary)),
        WriteVersion::V41 => ("4.1", u8::from(options.binary)),
    };
    o.text(&format!("$MeshFormat\n{version} {file_type} 8\n"))
        .map_err(io)?;
    if options.binary {
        o.int(1).map_err(io)?;
        o.text("\n").map_err(io)?;
    }
    o.text("$EndMeshFormat\n").map_err(io)?;
    match options.version {
        WriteVersion::V22 => {
            to_i32(n, "nodes")?;
            to_i32(nt + nk, "elements")?;
            o.text(&format!("$Nodes\n{n}\n")).map_err(io)?;
            for (i, p) in mesh.positions.iter().enumerate() {
                o.int(i as i32 + 1).map_err(io)?;
                for c in p.to_array() {
                    o.f64(c).map_err(io)?;
                }
                o.end_record().map_err(io)?;
            }
            o.end_section("Nodes").map_err(io)?;
            o.text(&format!("$Elements\n{}\n", nt + nk)).map_err(io)?;
            let mut tag = 0i32;
            let blocks: [(i32, i32, Vec<&[u32]>); 2] = [
                (2, 2, mesh.triangles.iter().map(|t| &t[..]).collect()),
                (4, 3, mesh.tets.iter().map(|t| &t[..]).collect()),
            ];
            for (element_type, entity, elements) in blocks {
                if elements.is_empty() {
                    continue;
                }
                if options.binary {
                    o.int(element_type).map_err(io)?;
                    o.int(elements.len() as i32).map_err(io)?;
                    o.int(2).map_err(io)?;
                }
                for e in elements {
                    tag += 1;
                    o.int(tag).map_err(io)?;
                    if !options.binary {
                        o.int(element_type).map_err(io)?;
                        o.int(2).map_err(io)?;
                    }
                    o.int(entity).map_err(io)?;
                    o.int(entity).map_err(io)?;
                    for &v in e {
                        o.int(v as i32 + 1).map_err(io)?;
                    }
                    o.end_record().map_err(io)?;
                }
            }
            o.end_section("Elements").map_err(io)?;
        }
        WriteVersion::V41 => {
            let (lo, hi) = match crate::mesh::Aabb::from_points(&mesh.positions) {
                Some(b) => (b.min, b.max),
                None => (DVec3::ZERO, DVec3::ZERO),
            };
            o.text("$Entities\n").map_err(io)?;
            for v in [0, 0, u64::from(nt > 0), u64::from(nk > 0)] {
                o.size(v).map_err(io)?;
            }
            o.end_record().map_err(io)?;
            for present in [nt > 0, nk > 0] {
                if present {
                    o.int(1).map_err(io)?;
                    for c in lo.to_array().into_iter().chain(hi.to_array()) {
                        o.f64(c).map_err(io)?;
                    }
                    o.size(0).map_err(io)?;
                    o.size(0).map_err(io)?;
                    o.end_record().map_err(io)?;
                }
            }
            o.end_section("Entities").map_err(io)?;
            o.text("$Nodes\n").map_err(io)?;
            let n64 = n as u64;
            for v in [u64::from(n > 0), n64, u64::from(n > 0), n64] {
                o.size(v).map_err(io)?;
            }
            o.end_record().map_err(io)?;
            if n > 0 {
                let dim = if nk > 0 { 3 } else { 2 };
                for v in [dim, 1, 0] {
                    o.int(v).map_err(io)?;
                }
                o.size(n64).map_err(io)?;
                o.end_record().map_err(io)?;
                for i in 1..=n64 {
                    o.size(i).map_err(io)?;
                    o.end_record().map_err(io)?;
                }
                for p in &mesh.positions {
                    for c in p.to_array() {
                        o.f64(c).map_err(io)?;
                    }
                    o.end_record().map_err(io)?;
                }
            }
            o.end_section("Nodes").map_err(io)?;
            o.text("$Elements\n").map_err(io)?;
            let total = (nt + nk) as u64;
            let blocks = u64::from(nt > 0) + u64::from(nk > 0);
            for v in [blocks, total, u64::from(total > 0), total] {
                o.size(v).map_err(io)?;
            }
            o.end_record().map_err(io)?;
            let mut tag = 0u64;
            let groups: [(i32, i32, Vec<&[u32]>); 2] = [
                (2, 2, mesh.triangles.iter().map(|t| &t[..]).collect()),
                (3, 4, mesh.tets.iter().map(|t| &t[..]).collect()),
            ];
            for (dim, element_type, elements) in groups {
                if elements.is_empty() {
                    continue;
                }
                for v in [dim, 1, element_type] {
                    o.int(v).map_err(io)?;
                }
                o.size(elements.len() as u64).map_err(io)?;
                o.end_record().map_err(io)?;
                for e in elements {
                    tag += 1;
                    o.size(tag).map_err(io)?;
                    for &v in e {
                        o.size(u64::from(v) + 1).map_err(io)?;
                    }
                    o.end_record().map_err(io)?;
                }
            }
            o.end_section("Elements").map_err(io)?;
        }
    }
    Ok(())
}

/// Writes `mesh` (its positions, triangles and tetrahedra) as a `.msh` file of the
/// version and encoding in `options`; coordinates keep full f64 precision in both
/// encodings. Version 2.2 fails with [`Error::InvalidParameter`] past `i32::MAX` nodes or
/// elements.
pub fn write(w: &mut impl Write, mesh: &MixedMesh, options: &WriteOptions) -> Result<()> {
    write_io(w, mesh, options)
}

/// Writes `mesh` to a `.msh` file (see [`write()`]); I/O errors name the path.
pub fn write_file(path: &Path, mesh: &MixedMesh, options: &WriteOptions) -> Result<()> {
    with_path(path, |w| write(w, mesh, options))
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
