//! Polygon File Format (PLY, "Stanford triangle format") surfaces: ASCII,
//! `binary_little_endian` and `binary_big_endian`.
//!
//! # Format
//!
//! As specified by Greg Turk's "The PLY Polygon File Format" (the format's own
//! description, distributed with the original Stanford PLY library):
//!
//! ```text
//! ply
//! format ascii 1.0              or binary_little_endian 1.0, binary_big_endian 1.0
//! comment any text              comment and obj_info lines may appear anywhere in the header
//! element vertex 8              an element: its name and count
//! property float x              a scalar property: its type and name
//! property float y
//! property float z
//! property uchar red            extra properties are read past and dropped
//! element face 6
//! property list uchar int vertex_indices   a list: the count's type, the items' type
//! end_header
//! ...data: every element's records in header order, each record's properties in order
//! ```
//!
//! Scalar types are `char uchar short ushort int uint float double` and their sized
//! aliases `int8 uint8 int16 uint16 int32 uint32 float32 float64`. ASCII data is
//! whitespace-separated numbers (a record per line by convention; line breaks are not
//! required where they are). Binary data is the packed values in the given byte order, a
//! list as its count followed by its items.
//!
//! The reader keeps the `vertex` element's `x`, `y`, `z` (any scalar type, read as f64;
//! they must be finite) and the `face` element's `vertex_indices` (or `vertex_index`) list
//! of any integer count and index type; faces with more than three corners are
//! fan-triangulated `(i0, i_j, i_j+1)`. Other properties and other elements (`edge`,
//! `material`, ...) are read past. Anything after the last element is ignored. Header
//! errors are [`Error::Parse`] with the line, ASCII data errors [`Error::Parse`] with the
//! line, binary data errors [`Error::ParseBinary`] with the byte offset.
//!
//! Before reading an element the reader checks that its announced count of records fits
//! in the bytes left (a record takes at least one byte per property in binary and at
//! least one character per property in ASCII), so a header that claims more records
//! than the file could hold is an error, not an allocation.
//!
//! The writer emits `x y z` as `double` (full f64 precision in every encoding) and faces
//! as `list uchar int vertex_indices` (`uint` beyond `i32::MAX` vertices).
//!
//! # Why hand-written
//!
//! The maintained PLY crates parse into generic per-record property maps (a map or a
//! user type per vertex), which costs far more memory and time than the three doubles a
//! vertex needs here, and report errors as I/O errors without the line or byte offset
//! this crate's readers give. This reader streams straight into the mesh, bounds every
//! allocation by the file's size and never panics (it is fuzzed), in a few hundred lines
//! and without a dependency.

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use super::text::{self, fmt_f64};
use super::{read_bytes, stream_error, with_path};
use crate::error::{Error, Result};
use crate::mesh::TriMesh;

const FORMAT: &str = "PLY";

/// Renamed to [`PlyEncoding`].
#[deprecated(since = "0.2.0", note = "renamed to `PlyEncoding`")]
pub type Encoding = PlyEncoding;

/// The data encoding of a PLY file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PlyEncoding {
    /// `format ascii 1.0`.
    #[default]
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
    /// `format binary_big_endian 1.0`.
    BinaryBigEndian,
}

impl PlyEncoding {
    fn keyword(self) -> &'static str {
        match self {
            PlyEncoding::Ascii => "ascii",
            PlyEncoding::BinaryLittleEndian => "binary_little_endian",
            PlyEncoding::BinaryBigEndian => "binary_big_endian",
        }
    }
}

/// A scalar property type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// The range of an integer type.
    fn range(self) -> (i64, i64) {
        match self {
            Scalar::I8 => (i8::MIN.into(), i8::MAX.into()),
            Scalar::U8 => (0, u8::MAX.into()),
            Scalar::I16 => (i16::MIN.into(), i16::MAX.into()),
            Scalar::U16 => (0, u16::MAX.into()),
            Scalar::I32 => (i32::MIN.into(), i32::MAX.into()),
            Scalar::U32 => (0, u32::MAX.into()),
            Scalar::F32 | Scalar::F64 => (i64::MIN, i64::MAX),
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    /// The header line that declared it.
    line: usize,
    properties: Vec<Property>,
}

#[derive(Debug)]
struct Header {
    encoding: PlyEncoding,
    elements: Vec<Element>,
    /// Byte offset of the first byte after `end_header` and its line break.
    body: usize,
    /// Number of header lines (the body's first line is `lines + 1`).
    lines: usize,
}

fn parse_header(input: &[u8]) -> Result<Header> {
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        line_no += 1;
        let rest = input.get(pos..).unwrap_or_default();
        if rest.is_empty() {
            return Err(Error::parse(
                FORMAT,
                line_no,
                if line_no == 1 {
                    "the file is empty (expected 'ply')".to_string()
                } else {
                    "the file ends inside the header (no end_header line)".to_string()
                },
            ));
        }
        let (raw, next) = match rest.iter().position(|&b| b == b'\n') {
            Some(n) => (&rest[..n], pos + n + 1),
            None => (rest, input.len()),
        };
        pos = next;
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let Ok(line) = std::str::from_utf8(raw) else {
            return Err(Error::parse(
                FORMAT,
                line_no,
                "the header line is not text (a binary body must follow end_header)",
            ));
        };
        let mut words = line.split_whitespace();
        let keyword = words.next().unwrap_or_default();
        let err = |message: String| Error::parse(FORMAT, line_no, message);
        if line_no == 1 {
            if line.trim_end() != "ply" {
                return Err(err(format!(
                    "expected the magic line 'ply', found {}",
                    text::show(line)
                )));
            }
            continue;
        }
        match keyword {
            "" | "comment" | "obj_info" => {}
            "format" => {
                if encoding.is_some() {
                    return Err(err("a second format line".into()));
                }
                let e = match words.next() {
                    Some("ascii") => PlyEncoding::Ascii,
                    Some("binary_little_endian") => PlyEncoding::BinaryLittleEndian,
                    Some("binary_big_endian") => PlyEncoding::BinaryBigEndian,
                    other => {
                        return Err(err(format!(
                            "expected ascii, binary_little_endian or binary_big_endian, found {}",
                            text::show(other.unwrap_or_default())
                        )));
                    }
                };
                match words.next() {
                    Some("1.0") | Some("1") => {}
                    other => {
                        return Err(err(format!(
                            "expected the version 1.0, found {}",
                            text::show(other.unwrap_or_default())
                        )));
                    }
                }
                encoding = Some(e);
            }
            "element" => {
                let (Some(name), Some(count), None) = (words.next(), words.next(), words.next())
                else {
                    return Err(err("expected 'element <name> <count>'".into()));
                };
                let count = count.parse::<usize>().map_err(|_| {
                    err(format!(
                        "expected the count of element {name}, found {}",
                        text::show(count)
                    ))
                })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    line: line_no,
                    properties: Vec::new(),
                });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(err("a property before any element".into()));
                };
                let ty = |name: Option<&str>| {
                    let name = name.unwrap_or_default();
                    Scalar::from_name(name)
                        .ok_or_else(|| err(format!("unknown property type {}", text::show(name))))
                };
                let first = words.next();
                let kind = if first == Some("list") {
                    let count = ty(words.next())?;
                    let item = ty(words.next())?;
                    if count.is_float() {
                        return Err(err("a list's count type must be an integer type".into()));
                    }
                    Kind::List { count, item }
                } else {
                    Kind::Scalar(ty(first)?)
                };
                let (Some(name), None) = (words.next(), words.next()) else {
                    return Err(err("expected 'property <type> <name>'".into()));
                };
                element.properties.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            "end_header" => {
                let Some(encoding) = encoding else {
                    return Err(err("end_header before any format line".into()));
                };
                return Ok(Header {
                    encoding,
                    elements,
                    body: pos,
                    lines: line_no,
                });
            }
            other => {
                return Err(err(format!(
                    "expected format, element, property, comment or end_header, found {}",
                    text::show(other)
                )));
            }
        }
    }
}

/// Where the record values come from.
trait Source {
    /// The next value of type `ty` (an integer type's value is exact in f64).
    fn value(&mut self, ty: Scalar, what: &dyn std::fmt::Display) -> Result<f64>;
    /// An error at the current position.
    fn error(&self, message: String) -> Error;
    /// Bytes left in the input.
    fn remaining(&self) -> usize;
    /// Skips `count` records of `bytes` bytes each, where the encoding allows (binary);
    /// `false` when records have to be read value by value.
    fn skip_fixed(&mut self, count: usize, bytes: usize) -> Result<bool>;
}

struct Binary<'a> {
    data: &'a [u8],
    pos: usize,
    /// Where the last value read starts (errors point there).
    last: usize,
    big_endian: bool,
}

impl Binary<'_> {
    fn take<const N: usize>(&mut self, what: &dyn std::fmt::Display) -> Result<[u8; N]> {
        self.last = self.pos;
        let Some(bytes) = self.data.get(self.pos..self.pos.saturating_add(N)) else {
            return Err(self.error(format!("the file ends inside {what}")));
        };
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        if self.big_endian {
            out.reverse();
        }
        self.pos += N;
        Ok(out)
    }
}

impl Source for Binary<'_> {
    fn value(&mut self, ty: Scalar, what: &dyn std::fmt::Display) -> Result<f64> {
        // Bytes are turned little-endian by `take`.
        Ok(match ty {
            Scalar::I8 => i8::from_le_bytes(self.take::<1>(what)?).into(),
            Scalar::U8 => u8::from_le_bytes(self.take::<1>(what)?).into(),
            Scalar::I16 => i16::from_le_bytes(self.take::<2>(what)?).into(),
            Scalar::U16 => u16::from_le_bytes(self.take::<2>(what)?).into(),
            Scalar::I32 => i32::from_le_bytes(self.take::<4>(what)?).into(),
            Scalar::U32 => u32::from_le_bytes(self.take::<4>(what)?).into(),
            Scalar::F32 => f32::from_le_bytes(self.take::<4>(what)?).into(),
            Scalar::F64 => f64::from_le_bytes(self.take::<8>(what)?),
        })
    }

    fn error(&self, message: String) -> Error {
        Error::ParseBinary {
            format: FORMAT,
            offset: self.last,
            message,
        }
    }

    fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    fn skip_fixed(&mut self, count: usize, bytes: usize) -> Result<bool> {
        match count.checked_mul(bytes) {
            Some(n) if n <= self.remaining() => {
                self.pos += n;
                self.last = self.pos;
                Ok(true)
            }
            _ => Err(self.error(format!(
                "{count} records of {bytes} bytes do not fit in the {} bytes left",
                self.remaining()
            ))),
        }
    }
}

struct Ascii<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
}

impl Source for Ascii<'_> {
    fn value(&mut self, ty: Scalar, what: &dyn std::fmt::Display) -> Result<f64> {
        let bytes = self.text.as_bytes();
        while let Some(&b) = bytes.get(self.pos) {
            if b == b'\n' {
                self.line += 1;
            } else if !b.is_ascii_whitespace() {
                break;
            }
            self.pos += 1;
        }
        let start = self.pos;
        while bytes
            .get(self.pos)
            .is_some_and(|b| !b.is_ascii_whitespace())
        {
            self.pos += 1;
        }
        let token = self.text.get(start..self.pos).unwrap_or_default();
        if token.is_empty() {
            return Err(self.error(format!("the file ends before {what}")));
        }
        if ty.is_float() {
            token.parse::<f64>().map_err(|_| {
                self.error(format!(
                    "expected a number for {what}, found {}",
                    text::show(token)
                ))
            })
        } else {
            let (lo, hi) = ty.range();
            match token.parse::<i64>() {
                Ok(v) if (lo..=hi).contains(&v) => Ok(v as f64),
                _ => Err(self.error(format!(
                    "expected an integer from {lo} to {hi} for {what}, found {}",
                    text::show(token)
                ))),
            }
        }
    }

    fn error(&self, message: String) -> Error {
        Error::parse(FORMAT, self.line, message)
    }

    fn remaining(&self) -> usize {
        self.text.len().saturating_sub(self.pos)
    }

    fn skip_fixed(&mut self, _count: usize, _bytes: usize) -> Result<bool> {
        Ok(false)
    }
}

/// The smallest number of bytes a record of `element` takes.
fn min_record(element: &Element, ascii: bool) -> usize {
    element
        .properties
        .iter()
        .map(|p| match (ascii, p.kind) {
            (true, _) => 1,
            (false, Kind::Scalar(s)) => s.size(),
            (false, Kind::List { count, .. }) => count.size(),
        })
        .sum()
}

/// Reads past one property value (a list: its count, then its items).
fn skip_property(src: &mut dyn Source, p: &Property, what: &dyn std::fmt::Display) -> Result<()> {
    match p.kind {
        Kind::Scalar(s) => {
            src.value(s, what)?;
        }
        Kind::List { count, item } => {
            let n = src.value(count, what)?;
            if n < 0.0 {
                return Err(src.error(format!("negative list length {n} in {what}")));
            }
            // Each item takes at least one byte, so this loop ends at the end of the input.
            for _ in 0..n as u64 {
                src.value(item, what)?;
            }
        }
    }
    Ok(())
}

fn read_body(src: &mut dyn Source, header: &Header, ascii: bool) -> Result<TriMesh> {
    let vertex_elements = header
        .elements
        .iter()
        .filter(|e| e.name == "vertex")
        .count();
    if vertex_elements == 0 {
        return Err(Error::parse(
            FORMAT,
            header.lines,
            "the header declares no vertex element",
        ));
    }
    if vertex_elements > 1 {
        return Err(Error::parse(
            FORMAT,
            header.lines,
            "the header declares two vertex elements",
        ));
    }
    let (nv, vertex_line) = header
        .elements
        .iter()
        .find(|e| e.name == "vertex")
        .map_or((0, header.lines), |e| (e.count, e.line));
    if u32::try_from(nv).is_err() {
        return Err(Error::parse(
            FORMAT,
            vertex_line,
            format!("{nv} vertices are more than 32-bit indices can address"),
        ));
    }
    let mut positions: Vec<DVec3> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut corners: Vec<u32> = Vec::new();
    let mut faces_seen = false;
    for element in &header.elements {
        let min = min_record(element, ascii);
        if element.count > 0 && min > 0 {
            let fits = element
                .count
                .checked_mul(min)
                .is_some_and(|n| n <= src.remaining() + usize::from(ascii));
            if !fits {
                return Err(Error::parse(
                    FORMAT,
                    element.line,
                    format!(
                        "element {} claims {} records, more than the {} bytes left can hold",
                        element.name,
                        element.count,
                        src.remaining()
                    ),
                ));
            }
        }
        let header_error = |message: String| Error::parse(FORMAT, element.line, message);
        match element.name.as_str() {
            "vertex" => {
                let mut slots = [usize::MAX; 3];
                for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
                    let Some(i) = element.properties.iter().position(|p| p.name == axis) else {
                        return Err(header_error(format!(
                            "the vertex element has no property {axis}"
                        )));
                    };
                    if matches!(element.properties[i].kind, Kind::List { .. }) {
                        return Err(header_error(format!("vertex property {axis} is a list")));
                    }
                    slots[k] = i;
                }
                positions.reserve(element.count);
                for v in 0..element.count {
                    let mut p = [0.0; 3];
                    for (i, prop) in element.properties.iter().enumerate() {
                        let what = format_args!("property {} of vertex {v}", prop.name);
                        match (slots.iter().position(|&s| s == i), prop.kind) {
                            (Some(k), Kind::Scalar(s)) => {
                                let x = src.value(s, &what)?;
                                if !x.is_finite() {
                                    return Err(src.error(format!(
                                        "coordinate {} of vertex {v} is not finite ({x})",
                                        prop.name
                                    )));
                                }
                                p[k] = x;
                            }
                            _ => skip_property(src, prop, &what)?,
                        }
                    }
                    positions.push(DVec3::from_array(p));
                }
            }
            "face" => {
                if faces_seen {
                    return Err(header_error("a second face element".into()));
                }
                faces_seen = true;
                let Some(list) = element
                    .properties
                    .iter()
                    .position(|p| p.name == "vertex_indices" || p.name == "vertex_index")
                else {
                    return Err(header_error(
                        "the face element has no vertex_indices (or vertex_index) list".into(),
                    ));
                };
                let Kind::List { count, item } = element.properties[list].kind else {
                    return Err(header_error(format!(
                        "face property {} is not a list",
                        element.properties[list].name
                    )));
                };
                if item.is_float() {
                    return Err(header_error(
                        "face vertex indices must have an integer type".into(),
                    ));
                }
                triangles.reserve(element.count);
                for f in 0..element.count {
                    for (i, prop) in element.properties.iter().enumerate() {
                        let what = format_args!("property {} of face {f}", prop.name);
                        if i != list {
                            skip_property(src, prop, &what)?;
                            continue;
                        }
                        let k = src.value(count, &what)?;
                        if k < 3.0 {
                            return Err(src.error(format!(
                                "face {f} has {k} vertices (at least 3 are needed)"
                            )));
                        }
                        corners.clear();
                        for _ in 0..k as u64 {
                            let index = src.value(item, &what)?;
                            if index < 0.0 || index >= nv as f64 {
                                return Err(src.error(format!(
                                    "face {f} refers to vertex {index} but there are {nv} vertices"
                                )));
                            }
                            corners.push(index as u32);
                        }
                        for (j, a) in corners.iter().enumerate() {
                            if corners[j + 1..].contains(a) {
                                return Err(src.error(format!("face {f} repeats vertex {a}")));
                            }
                        }
                        for j in 1..corners.len() - 1 {
                            triangles.push([corners[0], corners[j], corners[j + 1]]);
                        }
                    }
                }
            }
            _ => {
                let fixed: Option<usize> = element
                    .properties
                    .iter()
                    .map(|p| match p.kind {
                        Kind::Scalar(s) => Some(s.size()),
                        Kind::List { .. } => None,
                    })
                    .sum();
                if element.properties.is_empty() {
                    continue;
                }
                if let Some(bytes) = fixed
                    && src.skip_fixed(element.count, bytes)?
                {
                    continue;
                }
                for r in 0..element.count {
                    for prop in &element.properties {
                        let what = format_args!("property {} of {} {r}", prop.name, element.name);
                        skip_property(src, prop, &what)?;
                    }
                }
            }
        }
    }
    TriMesh::new(positions, triangles)
}

/// Parses a PLY file (any of the three encodings) into a triangle mesh.
pub fn parse(input: &[u8]) -> Result<TriMesh> {
    let header = parse_header(input)?;
    let body = input.get(header.body..).unwrap_or_default();
    match header.encoding {
        PlyEncoding::Ascii => {
            let text = std::str::from_utf8(body).map_err(|e| {
                let line = body
                    .get(..e.valid_up_to())
                    .map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count());
                Error::parse(
                    FORMAT,
                    header.lines + 1 + line,
                    "the ASCII data is not text (is the format line right?)",
                )
            })?;
            let mut src = Ascii {
                text,
                pos: 0,
                line: header.lines + 1,
            };
            read_body(&mut src, &header, true)
        }
        PlyEncoding::BinaryLittleEndian | PlyEncoding::BinaryBigEndian => {
            let mut src = Binary {
                data: input,
                pos: header.body,
                last: header.body,
                big_endian: header.encoding == PlyEncoding::BinaryBigEndian,
            };
            read_body(&mut src, &header, false)
        }
    }
}

/// Reads a PLY file (see [`parse`]).
pub fn read(path: &Path) -> Result<TriMesh> {
    parse(&read_bytes(path)?)
}

/// Writes `mesh` as PLY in `encoding`: `x y z` as `double`, faces as
/// `list uchar int vertex_indices` (`uint` indices beyond `i32::MAX` vertices).
pub fn write(w: &mut impl Write, mesh: &TriMesh, encoding: PlyEncoding) -> Result<()> {
    write_io(w, mesh, encoding).map_err(stream_error)
}

fn write_io(w: &mut impl Write, mesh: &TriMesh, encoding: PlyEncoding) -> std::io::Result<()> {
    let wide = mesh.vertex_count() > i32::MAX as usize;
    write!(
        w,
        "ply\nformat {} 1.0\ncomment written by sinew-geometry\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\nelement face {}\n\
         property list uchar {} vertex_indices\nend_header\n",
        encoding.keyword(),
        mesh.vertex_count(),
        mesh.triangle_count(),
        if wide { "uint" } else { "int" }
    )?;
    let big = encoding == PlyEncoding::BinaryBigEndian;
    let f64_bytes = |x: f64| {
        if big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    let u32_bytes = |x: u32| {
        if big {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    match encoding {
        PlyEncoding::Ascii => {
            for p in mesh.positions() {
                writeln!(w, "{} {} {}", fmt_f64(p.x), fmt_f64(p.y), fmt_f64(p.z))?;
            }
            for [a, b, c] in mesh.triangles() {
                writeln!(w, "3 {a} {b} {c}")?;
            }
        }
        PlyEncoding::BinaryLittleEndian | PlyEncoding::BinaryBigEndian => {
            for p in mesh.positions() {
                for c in p.to_array() {
                    w.write_all(&f64_bytes(c))?;
                }
            }
            for t in mesh.triangles() {
                w.write_all(&[3])?;
                for &v in t {
                    w.write_all(&u32_bytes(v))?;
                }
            }
        }
    }
    Ok(())
}

/// Writes `mesh` to a PLY file (see [`write()`]); I/O errors name the path.
pub fn write_file(path: &Path, mesh: &TriMesh, encoding: PlyEncoding) -> Result<()> {
    with_path(path, |w| write(w, mesh, encoding))
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUBE_HEAD: &str = "ply\nformat ascii 1.0\ncomment c\nobj_info o\nelement vertex 4\nproperty float32 x\nproperty uchar red\nproperty float y\nproperty double z\nelement edge 1\nproperty int a\nproperty int b\nelement face 1\nproperty uchar flags\nproperty list uint8 int32 vertex_index\nend_header\n";

    #[test]
    fn ascii_quad_with_extra_properties_and_elements() {
        let src = format!("{CUBE_HEAD}0 7 0 0\n1 7 0 0\n1 7 1 0\n0 7 1 0\n0 1\n9 4 0 1 2 3\n");
        let m = parse(src.as_bytes()).unwrap();
        assert_eq!(m.triangles(), &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.positions()[2], DVec3::new(1.0, 1.0, 0.0));
    }

    #[test]
    fn errors_name_the_place() {
        let src = format!("{CUBE_HEAD}0 7 0 0\n1 7 0 0\n1 7 1 0\n0 7 1 0\n0 1\n9 4 0 1 2 4\n");
        let e = parse(src.as_bytes()).unwrap_err();
        assert!(matches!(e, Error::Parse { line: 22, .. }), "{e}");
        let huge = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        let e = parse(huge.as_bytes()).unwrap_err();
        assert!(e.to_string().contains("claims"), "{e}");
    }
}
