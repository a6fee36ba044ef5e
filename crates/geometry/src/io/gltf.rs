//! glTF 2.0 meshes (`.gltf` and `.glb`): every triangle primitive merged into one
//! [`TriMesh`], and a writer for `.gltf` with an embedded buffer.
//!
//! # Reading
//!
//! The JSON is deserialised and validated by the `gltf` crate; the container, the buffers
//! and the accessors are read here, with checked arithmetic, so that a corrupt file gives
//! an error and never a panic:
//!
//! - GLB: a 12-byte header (`glTF`, version 2, total length), a `JSON` chunk and an
//!   optional `BIN` chunk, each `length, type, data` (errors: [`Error::ParseBinary`] with
//!   the byte offset). Unknown chunks are ignored.
//! - Buffers: the GLB `BIN` chunk, base64 `data:` URIs, or files relative to the glTF
//!   file (not available to [`parse`], which has no folder). Images are not decoded.
//! - Accessors: element `i` of an accessor starts at byte
//!   `view.byteOffset + accessor.byteOffset + i * stride` of its buffer (stride =
//!   `byteStride` or the element size); everything must lie inside the buffer view and
//!   the view inside its buffer. Float and (normalised) integer components are read
//!   (section 3.6.2.2: a normalised signed value is `max(c / (2^(b-1) - 1), -1)`, an
//!   unsigned one `c / (2^b - 1)`); sparse accessors (section 3.6.2.3) are applied over
//!   their base, or over zeros when they have no buffer view.
//! - Primitives: mode TRIANGLES, TRIANGLE_STRIP (triangle `i` is `v_i, v_{i+1+i%2},
//!   v_{i+2-i%2}`, degenerate ones dropped) and TRIANGLE_FAN (`v_{i+1}, v_{i+2}, v_0`);
//!   points and lines are skipped. Without indices, vertices `0..n` are used in order.
//!
//! With [`GltfReadOptions::apply_node_transforms`], one scene (the one given to
//! [`parse_scene`] / [`read_scene`], else the document's `scene`, else scene 0, else all
//! root nodes; section 3.5.1) is walked and each node's world matrix (`parent * T * R * S`, or its
//! `matrix`) is applied to the positions of its mesh; a mesh used by several nodes appears
//! once per node. Skinned nodes are taken at their bind pose, in mesh coordinates: glTF
//! ignores a skinned mesh node's own transform. Without it, each mesh is taken once, in
//! mesh-index order, in its local coordinates.
//!
//! # Extensions
//!
//! glTF 2.0 section 3.12: an extension in `extensionsRequired` that a reader does not
//! support must make it refuse the file, and one only in `extensionsUsed` may be ignored
//! (the file then still holds everything without it). Every glTF reader of this crate
//! does that: the first unsupported required extension is an
//! [`Error::UnsupportedExtension`] naming it; each unsupported used one is a warning
//! ([`GltfMesh::warnings`], [`super::gltf_animation::GltfAnimation::warnings`],
//! [`super::gltf_skin::GltfScene::warnings`]). Supported are [`SUPPORTED_EXTENSIONS`]:
//! `KHR_mesh_quantization` (positions, normals, texture coordinates and morph
//! displacements as normalised or plain bytes and shorts, read like any accessor; the
//! dequantization is the node transform, applied as any other). Extensions that only
//! concern materials, textures, lights or metadata (`KHR_materials_*`, `KHR_texture_*`,
//! `EXT_texture_*`, `MSFT_texture_*`, `KHR_lights_*`, `EXT_lights_*`, `KHR_xmp*`) cannot
//! change what these readers return, which has none of those, and are accepted.
//!
//! # Writing
//!
//! [`write()`] emits one mesh, one node and one scene, with an embedded base64 buffer
//! holding f32 `POSITION` (with `min`/`max`), f32 unit `NORMAL` (angle-weighted vertex
//! normals; `+Y` where a vertex has no face) and u32 indices.

use std::borrow::Cow;
use std::io::Write;
use std::path::Path;

use ::gltf::json;
use glam::{DMat4, DQuat, DVec3, Vec3};
use json::accessor::{ComponentType, Type};
use json::mesh::{Mode, Semantic};
use json::validation::Checked;

use super::{read_bytes, stream_error, with_path};
use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// Renamed to [`GltfReadOptions`].
#[deprecated(since = "0.2.0", note = "renamed to `GltfReadOptions`")]
pub type ReadOptions = GltfReadOptions;

/// Options of the glTF reader.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GltfReadOptions {
    /// Walk the scene and bake each node's world transform into its mesh's positions
    /// (default `true`); when `false`, take every mesh once at its local coordinates.
    pub apply_node_transforms: bool,
}

impl Default for GltfReadOptions {
    fn default() -> Self {
        GltfReadOptions {
            apply_node_transforms: true,
        }
    }
}

/// Largest element count of an accessor without a buffer view (zeros, maybe with sparse
/// values); larger counts are rejected rather than allocated. A baked vertex animation of
/// `K` keys has a sparse weights output of `K^2` such elements, so this admits bakes of
/// up to 5792 keys (128 MiB of zeros at most).
const MAX_ZERO_ACCESSOR: usize = 1 << 25;

const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

pub(crate) fn gltf_error(message: impl Into<String>) -> Error {
    Error::Gltf(message.into())
}

fn glb_error(offset: usize, message: impl Into<String>) -> Error {
    Error::ParseBinary {
        format: "GLB",
        offset,
        message: message.into(),
    }
}

fn u32_at(data: &[u8], offset: usize) -> Option<u32> {
    let bytes = data.get(offset..offset.checked_add(4)?)?;
    Some(u32::from_le_bytes(bytes.try_into().ok()?))
}

/// Splits a GLB container into its JSON chunk and its optional BIN chunk.
fn split_glb(data: &[u8]) -> Result<(&[u8], Option<&[u8]>)> {
    let version = u32_at(data, 4)
        .ok_or_else(|| glb_error(4, "the file ends inside the 12-byte GLB header"))?;
    if version != 2 {
        return Err(glb_error(
            4,
            format!("expected GLB version 2, found {version}"),
        ));
    }
    let length = u32_at(data, 8)
        .ok_or_else(|| glb_error(8, "the file ends inside the 12-byte GLB header"))?
        as usize;
    if length < 12 || length > data.len() {
        return Err(glb_error(
            8,
            format!(
                "the header gives a total length of {length} bytes, but the file has {} bytes",
                data.len()
            ),
        ));
    }
    let data = &data[..length];
    let mut offset = 12;
    let mut json_chunk = None;
    let mut bin_chunk = None;
    while offset < data.len() {
        let (Some(len), Some(kind)) = (u32_at(data, offset), u32_at(data, offset + 4)) else {
            return Err(glb_error(offset, "the file ends inside a chunk header"));
        };
        let start = offset + 8;
        let end = start
            .checked_add(len as usize)
            .filter(|&e| e <= data.len())
            .ok_or_else(|| {
                glb_error(
                    offset,
                    format!(
                        "chunk of {len} bytes at offset {offset} runs past the end of the file ({} bytes)",
                        data.len()
                    ),
                )
            })?;
        let chunk = &data[start..end];
        match kind {
            CHUNK_JSON if json_chunk.is_none() && offset == 12 => json_chunk = Some(chunk),
            CHUNK_BIN if bin_chunk.is_none() && json_chunk.is_some() => bin_chunk = Some(chunk),
            CHUNK_JSON | CHUNK_BIN => {
                return Err(glb_error(
                    offset,
                    "a JSON chunk must come first and a BIN chunk at most once after it",
                ));
            }
            _ => {}
        }
        offset = end;
    }
    match json_chunk {
        Some(json) => Ok((json, bin_chunk)),
        None => Err(glb_error(12, "the GLB has no JSON chunk")),
    }
}

/// Value of one base64 digit.
fn base64_digit(c: u8) -> Option<u32> {
    Some(match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' | b'-' => 62,
        b'/' | b'_' => 63,
        _ => return None,
    } as u32)
}

/// Decodes standard (or URL-safe) base64, with or without `=` padding.
fn base64_decode(text: &str) -> Option<Vec<u8>> {
    let digits = text.trim_end_matches('=').as_bytes();
    let mut out = Vec::with_capacity(digits.len() / 4 * 3 + 3);
    let mut acc = 0u32;
    let mut bits = 0;
    for &c in digits {
        acc = (acc << 6) | base64_digit(c)?;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    // A single leftover digit (6 bits) cannot end a valid encoding.
    (bits < 6).then_some(out)
}

/// Encodes bytes as standard padded base64.
fn base64_encode(data: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Decodes `%XX` escapes of a relative URI; `None` for a bad escape or non-UTF-8 result.
fn percent_decode(uri: &str) -> Option<String> {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while let Some(&c) = bytes.get(i) {
        if c == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(c);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// The bytes of every buffer of the document.
fn load_buffers<'a>(
    root: &json::Root,
    base: Option<&Path>,
    blob: Option<&'a [u8]>,
) -> Result<Vec<Cow<'a, [u8]>>> {
    let mut out = Vec::with_capacity(root.buffers.len());
    for (i, buffer) in root.buffers.iter().enumerate() {
        let data: Cow<'a, [u8]> = match buffer.uri.as_deref() {
            None => Cow::Borrowed(blob.ok_or_else(|| {
                gltf_error(format!(
                    "buffer {i} has no uri and there is no GLB BIN chunk"
                ))
            })?),
            Some(uri) if uri.starts_with("data:") => {
                let Some((head, payload)) = uri.split_once(',') else {
                    return Err(gltf_error(format!("buffer {i}: data URI without ','")));
                };
                if !head.ends_with(";base64") {
                    return Err(gltf_error(format!(
                        "buffer {i}: only base64 data URIs are supported"
                    )));
                }
                Cow::Owned(base64_decode(payload).ok_or_else(|| {
                    gltf_error(format!("buffer {i}: the data URI is not valid base64"))
                })?)
            }
            Some(uri) => {
                let relative = percent_decode(uri).ok_or_else(|| {
                    gltf_error(format!("buffer {i}: bad %-escape in uri '{uri}'"))
                })?;
                if relative.contains(':') {
                    return Err(gltf_error(format!(
                        "buffer {i}: unsupported uri scheme in '{uri}'"
                    )));
                }
                let Some(base) = base else {
                    return Err(gltf_error(format!(
                        "buffer {i} refers to the external file '{uri}', which cannot be found when reading from bytes (read the file by path)"
                    )));
                };
                Cow::Owned(read_bytes(&base.join(relative))?)
            }
        };
        let declared = buffer.byte_length.0;
        if (data.len() as u64) < declared {
            return Err(gltf_error(format!(
                "buffer {i} declares {declared} bytes but holds {}",
                data.len()
            )));
        }
        out.push(data);
    }
    Ok(out)
}

/// Reads accessors out of the loaded buffers.
pub(crate) struct Data<'a> {
    pub(crate) root: &'a json::Root,
    pub(crate) buffers: &'a [Cow<'a, [u8]>],
}

/// The byte size of a component type.
fn component_size(ty: ComponentType) -> usize {
    match ty {
        ComponentType::I8 | ComponentType::U8 => 1,
        ComponentType::I16 | ComponentType::U16 => 2,
        ComponentType::U32 | ComponentType::F32 => 4,
    }
}

/// One component at the start of `b` as f64, normalised as glTF specifies when asked.
fn component(b: &[u8], ty: ComponentType, normalized: bool) -> Option<f64> {
    let v = match ty {
        ComponentType::I8 => {
            let c = f64::from(i8::from_le_bytes([*b.first()?]));
            if normalized { (c / 127.0).max(-1.0) } else { c }
        }
        ComponentType::U8 => {
            let c = f64::from(*b.first()?);
            if normalized { c / 255.0 } else { c }
        }
        ComponentType::I16 => {
            let c = f64::from(i16::from_le_bytes(b.get(..2)?.try_into().ok()?));
            if normalized {
                (c / 32767.0).max(-1.0)
            } else {
                c
            }
        }
        ComponentType::U16 => {
            let c = f64::from(u16::from_le_bytes(b.get(..2)?.try_into().ok()?));
            if normalized { c / 65535.0 } else { c }
        }
        ComponentType::U32 => {
            let c = f64::from(u32::from_le_bytes(b.get(..4)?.try_into().ok()?));
            if normalized {
                c / f64::from(u32::MAX)
            } else {
                c
            }
        }
        ComponentType::F32 => f64::from(f32::from_le_bytes(b.get(..4)?.try_into().ok()?)),
    };
    Some(v)
}

impl<'a> Data<'a> {
    /// The bytes of buffer view `index`.
    fn view(&self, index: usize, what: &str) -> Result<(&'a [u8], Option<usize>)> {
        let view = self
            .root
            .buffer_views
            .get(index)
            .ok_or_else(|| gltf_error(format!("{what}: buffer view {index} does not exist")))?;
        let b = view.buffer.value();
        let buffer = self
            .buffers
            .get(b)
            .ok_or_else(|| gltf_error(format!("{what}: buffer {b} does not exist")))?;
        let start = view.byte_offset.map_or(0, |o| o.0);
        let len = view.byte_length.0;
        let bytes = usize::try_from(start)
            .ok()
            .zip(usize::try_from(len).ok())
            .and_then(|(s, l)| Some(s..s.checked_add(l)?))
            .and_then(|range| buffer.get(range))
            .ok_or_else(|| {
                gltf_error(format!(
                    "{what}: buffer view {index} (bytes {start}..{}) lies outside buffer {b} of {} bytes",
                    start.saturating_add(len),
                    buffer.len()
                ))
            })?;
        let stride = view.byte_stride.map(|s| s.0).filter(|&s| s > 0);
        Ok((bytes, stride))
    }

    /// The values of accessor `index` (`count * components` of them, element by element),
    /// which must have type `ty` (SCALAR, VEC2, VEC3, VEC4, or MAT4 with float components).
    pub(crate) fn accessor(&self, index: usize, ty: Type, what: &str) -> Result<Vec<f64>> {
        let acc = self
            .root
            .accessors
            .get(index)
            .ok_or_else(|| gltf_error(format!("{what}: accessor {index} does not exist")))?;
        let what = format!("{what} (accessor {index})");
        let found_ty = match acc.type_ {
            Checked::Valid(t) => t,
            Checked::Invalid => return Err(gltf_error(format!("{what}: invalid type"))),
        };
        if found_ty != ty {
            return Err(gltf_error(format!(
                "{what}: expected type {ty:?}, found {found_ty:?}"
            )));
        }
        let comp = match acc.component_type {
            Checked::Valid(c) => c.0,
            Checked::Invalid => return Err(gltf_error(format!("{what}: invalid component type"))),
        };
        let n = match ty {
            Type::Scalar => 1,
            Type::Vec2 => 2,
            Type::Vec3 => 3,
            Type::Vec4 => 4,
            // Matrix columns of 1- and 2-byte components are padded to 4 bytes; only float
            // matrices (as inverse bind matrices must be) are read.
            Type::Mat4 if comp == ComponentType::F32 => 16,
            _ => {
                return Err(gltf_error(format!(
                    "{what}: unsupported type {ty:?} with {comp:?} components"
                )));
            }
        };
        let size = component_size(comp);
        let elem = size * n;
        let count = usize::try_from(acc.count.0)
            .map_err(|_| gltf_error(format!("{what}: count {} is too large", acc.count.0)))?;
        let bad = |m: String| gltf_error(format!("{what}: {m}"));

        let mut values = match acc.buffer_view {
            Some(v) => {
                let (bytes, stride) = self.view(v.value(), &what)?;
                let stride = stride.unwrap_or(elem);
                if stride < elem {
                    return Err(bad(format!(
                        "byteStride {stride} is smaller than the element size {elem}"
                    )));
                }
                let offset = acc.byte_offset.map_or(0, |o| o.0);
                let end = (count as u64).checked_sub(1).map_or(Some(0), |last| {
                    last.checked_mul(stride as u64)?
                        .checked_add(offset)?
                        .checked_add(elem as u64)
                });
                let offset = offset as usize;
                match end {
                    Some(end) if end <= bytes.len() as u64 => {}
                    _ => {
                        return Err(bad(format!(
                            "{count} elements of {elem} bytes (stride {stride}, offset {offset}) do not fit the buffer view of {} bytes",
                            bytes.len()
                        )));
                    }
                }
                let mut values = Vec::with_capacity(count * n);
                for i in 0..count {
                    let at = offset + i * stride;
                    for k in 0..n {
                        let b = bytes.get(at + k * size..).unwrap_or_default();
                        let v = component(b, comp, acc.normalized)
                            .ok_or_else(|| bad(format!("element {i} lies outside the view")))?;
                        values.push(v);
                    }
                }
                values
            }
            None => {
                if count > MAX_ZERO_ACCESSOR {
                    return Err(bad(format!(
                        "{count} zero-initialised elements (no bufferView) are more than this reader accepts ({MAX_ZERO_ACCESSOR})"
                    )));
                }
                vec![0.0; count * n]
            }
        };

        if let Some(sparse) = &acc.sparse {
            let s = usize::try_from(sparse.count.0)
                .map_err(|_| bad("the sparse count is too large".into()))?;
            let index_type = match sparse.indices.component_type {
                Checked::Valid(c) => c.0,
                Checked::Invalid => return Err(bad("invalid sparse index type".into())),
            };
            let isize_ = component_size(index_type);
            let (ibytes, _) = self.view(sparse.indices.buffer_view.value(), &what)?;
            let (vbytes, _) = self.view(sparse.values.buffer_view.value(), &what)?;
            let ioff = usize::try_from(sparse.indices.byte_offset.0).unwrap_or(usize::MAX);
            let voff = usize::try_from(sparse.values.byte_offset.0).unwrap_or(usize::MAX);
            let fits = |off: usize, each: usize, len: usize| {
                s.checked_mul(each)
                    .and_then(|b| b.checked_add(off))
                    .is_some_and(|end| end <= len)
            };
            if !fits(ioff, isize_, ibytes.len()) || !fits(voff, elem, vbytes.len()) {
                return Err(bad(format!(
                    "{s} sparse entries do not fit their buffer views"
                )));
            }
            for k in 0..s {
                let target = ibytes
                    .get(ioff + k * isize_..)
                    .and_then(|b| component(b, index_type, false))
                    .ok_or_else(|| bad("sparse index outside its view".into()))?
                    as usize;
                if target >= count {
                    return Err(bad(format!(
                        "sparse entry {k} targets element {target} of {count}"
                    )));
                }
                for c in 0..n {
                    let v = vbytes
                        .get(voff + k * elem + c * size..)
                        .and_then(|b| component(b, comp, acc.normalized))
                        .ok_or_else(|| bad("sparse value outside its view".into()))?;
                    if let Some(slot) = values.get_mut(target * n + c) {
                        *slot = v;
                    }
                }
            }
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("element {} is not finite", i / n)));
        }
        Ok(values)
    }
}

/// Appends the triangles of one primitive, with `transform` applied to its positions.
pub(crate) fn add_primitive(
    data: &Data<'_>,
    (m, p): (usize, usize),
    prim: &json::mesh::Primitive,
    transform: DMat4,
    positions: &mut Vec<DVec3>,
    triangles: &mut Vec<[u32; 3]>,
) -> Result<bool> {
    let what = format!("mesh {m} primitive {p}");
    let mode = match prim.mode {
        Checked::Valid(mode) => mode,
        Checked::Invalid => return Err(gltf_error(format!("{what}: invalid mode"))),
    };
    if !matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    ) {
        return Ok(false);
    }
    let position_accessor = prim
        .attributes
        .iter()
        .find(|(k, _)| matches!(k, Checked::Valid(Semantic::Positions)))
        .map(|(_, a)| a.value())
        .ok_or_else(|| gltf_error(format!("{what} has no POSITION attribute")))?;
    let xyz = data.accessor(position_accessor, Type::Vec3, &format!("{what} POSITION"))?;
    let identity = transform == DMat4::IDENTITY;
    let local: Vec<DVec3> = xyz
        .chunks_exact(3)
        .map(|c| {
            let p = DVec3::new(c[0], c[1], c[2]);
            // Skipping the identity keeps the values bit for bit (-0.0 stays -0.0).
            if identity {
                p
            } else {
                transform.transform_point3(p)
            }
        })
        .collect();
    let n = local.len();
    let indices: Vec<u32> = match prim.indices {
        Some(a) => {
            let raw = data.accessor(a.value(), Type::Scalar, &format!("{what} indices"))?;
            let mut out = Vec::with_capacity(raw.len());
            for (k, &v) in raw.iter().enumerate() {
                if v < 0.0 || v >= n as f64 || v.fract() != 0.0 {
                    return Err(gltf_error(format!(
                        "{what}: index {k} is {v}, but the primitive has {n} vertices"
                    )));
                }
                out.push(v as u32);
            }
            out
        }
        None => {
            let n32 =
                u32::try_from(n).map_err(|_| gltf_error(format!("{what}: too many vertices")))?;
            (0..n32).collect()
        }
    };
    let offset = u32::try_from(positions.len())
        .ok()
        .filter(|o| o.checked_add(n as u32).is_some() && n <= u32::MAX as usize)
        .ok_or_else(|| gltf_error(format!("{what}: more than 2^32 vertices in total")))?;
    let distinct = |t: &[u32; 3]| t[0] != t[1] && t[1] != t[2] && t[0] != t[2];
    let mut add = |t: [u32; 3]| triangles.push(t.map(|i| i + offset));
    match mode {
        Mode::Triangles => {
            if !indices.len().is_multiple_of(3) {
                return Err(gltf_error(format!(
                    "{what}: {} indices are not a multiple of 3",
                    indices.len()
                )));
            }
            for (t, c) in indices.chunks_exact(3).enumerate() {
                let tri = [c[0], c[1], c[2]];
                if !distinct(&tri) {
                    return Err(gltf_error(format!(
                        "{what}: triangle {t} uses a vertex twice ({tri:?})"
                    )));
                }
                add(tri);
            }
        }
        Mode::TriangleStrip => {
            for (i, w) in indices.windows(3).enumerate() {
                let tri = if i % 2 == 0 {
                    [w[0], w[1], w[2]]
                } else {
                    [w[0], w[2], w[1]]
                };
                if distinct(&tri) {
                    add(tri);
                }
            }
        }
        _ => {
            if let Some((&first, rest)) = indices.split_first() {
                for w in rest.windows(2) {
                    let tri = [w[0], w[1], first];
                    if distinct(&tri) {
                        add(tri);
                    }
                }
            }
        }
    }
    positions.extend(local);
    Ok(true)
}

/// The local transform of node `index`: its `matrix`, or `T * R * S`.
fn local_transform(node: &json::scene::Node, index: usize) -> Result<DMat4> {
    if let Some(m) = node.matrix {
        return Ok(DMat4::from_cols_array(&m.map(f64::from)));
    }
    let t = node
        .translation
        .map_or(DVec3::ZERO, |t| DVec3::from_array(t.map(f64::from)));
    let s = node
        .scale
        .map_or(DVec3::ONE, |s| DVec3::from_array(s.map(f64::from)));
    let r = match &node.rotation {
        Some(q) => {
            let [x, y, z, w] = q.0.map(f64::from);
            let q = DQuat::from_xyzw(x, y, z, w);
            let len = q.length();
            if !(len.is_finite() && len > 0.0) {
                return Err(gltf_error(format!(
                    "node {index} has a zero or non-finite rotation"
                )));
            }
            q / len
        }
        None => DQuat::IDENTITY,
    };
    Ok(DMat4::from_scale_rotation_translation(s, r, t))
}

/// The scene to read: `requested` (which must exist), else the document's `scene`, else
/// scene 0; `None` when the document has no scenes (then every root node is read).
pub(crate) fn chosen_scene(root: &json::Root, requested: Option<usize>) -> Result<Option<usize>> {
    if let Some(s) = requested {
        if s >= root.scenes.len() {
            return Err(gltf_error(format!(
                "scene {s} was asked for, but the document has {} scenes",
                root.scenes.len()
            )));
        }
        return Ok(Some(s));
    }
    Ok(root
        .scene
        .map(|s| s.value())
        .or((!root.scenes.is_empty()).then_some(0)))
}

/// The mesh instances to read, as (mesh index, transform) in scene order.
fn instances(root: &json::Root, scene: Option<usize>) -> Result<Vec<(usize, DMat4)>> {
    let roots: Vec<usize> = match scene {
        Some(s) => root
            .scenes
            .get(s)
            .ok_or_else(|| gltf_error(format!("scene {s} does not exist")))?
            .nodes
            .iter()
            .map(|n| n.value())
            .collect(),
        None => {
            let mut is_child = vec![false; root.nodes.len()];
            for node in &root.nodes {
                for c in node.children.iter().flatten() {
                    if let Some(flag) = is_child.get_mut(c.value()) {
                        *flag = true;
                    }
                }
            }
            (0..root.nodes.len()).filter(|&n| !is_child[n]).collect()
        }
    };
    let mut visited = vec![false; root.nodes.len()];
    let mut out = Vec::new();
    let mut stack: Vec<(usize, DMat4)> =
        roots.iter().rev().map(|&n| (n, DMat4::IDENTITY)).collect();
    while let Some((index, parent)) = stack.pop() {
        let node = root
            .nodes
            .get(index)
            .ok_or_else(|| gltf_error(format!("node {index} does not exist")))?;
        let seen = visited
            .get_mut(index)
            .map(|flag| std::mem::replace(flag, true));
        if seen == Some(true) {
            return Err(gltf_error(format!(
                "node {index} is reached twice: glTF nodes must form trees"
            )));
        }
        let world = parent * local_transform(node, index)?;
        if let Some(mesh) = node.mesh {
            let transform = if node.skin.is_some() {
                DMat4::IDENTITY
            } else {
                world
            };
            out.push((mesh.value(), transform));
        }
        for c in node.children.iter().flatten().rev() {
            stack.push((c.value(), world));
        }
    }
    Ok(out)
}

/// Fails for a POSITION attribute naming an accessor that does not exist: `gltf-json`'s
/// validation (1.4) indexes the accessors with it unchecked and would panic.
fn check_position_indices(root: &json::Root) -> Result<()> {
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            for (semantic, index) in &prim.attributes {
                if index.value() >= root.accessors.len() {
                    let name = match semantic {
                        Checked::Valid(Semantic::Positions) => "POSITION",
                        _ => "an attribute",
                    };
                    return Err(gltf_error(format!(
                        "mesh {m} primitive {p}: {name} refers to accessor {}, but there are {} accessors",
                        index.value(),
                        root.accessors.len()
                    )));
                }
            }
        }
    }
    Ok(())
}

/// Extensions these readers implement: `KHR_mesh_quantization` (integer vertex
/// attributes and morph deltas, which the accessor reader reads like any other component
/// type; the dequantization is the node transform, or for skinned meshes the inverse
/// bind matrices, which are applied as usual).
pub const SUPPORTED_EXTENSIONS: &[&str] = &["KHR_mesh_quantization"];

/// Extensions that only change what these readers do not return (materials, textures,
/// lights, metadata): accepted even when required, without a warning.
const NOT_APPLICABLE_PREFIXES: &[&str] = &[
    "KHR_materials_",
    "KHR_texture_",
    "EXT_texture_",
    "MSFT_texture_",
    "KHR_lights_",
    "EXT_lights_",
    "KHR_xmp",
];

/// Whether an extension is implemented ([`SUPPORTED_EXTENSIONS`]) or cannot change what
/// these readers return.
fn extension_accepted(name: &str) -> bool {
    SUPPORTED_EXTENSIONS.contains(&name)
        || NOT_APPLICABLE_PREFIXES.iter().any(|p| name.starts_with(p))
}

/// glTF 2.0 section 3.12 (Specifying Extensions): a client must refuse a file that lists
/// an extension it does not support in `extensionsRequired`, and may ignore one that is
/// only in `extensionsUsed` (the file then has data that does not need it). Returns a
/// warning for each extension that is ignored.
fn check_extensions(root: &json::Root) -> Result<Vec<String>> {
    if let Some(name) = root
        .extensions_required
        .iter()
        .find(|e| !extension_accepted(e))
    {
        return Err(Error::UnsupportedExtension(name.clone()));
    }
    let mut warnings = Vec::new();
    for name in &root.extensions_used {
        if !extension_accepted(name) && !root.extensions_required.contains(name) {
            warnings.push(format!(
                "extension {name} is used but not supported: it is ignored, and the data that does not need it is read"
            ));
        }
    }
    Ok(warnings)
}

/// What [`open`] gives: the validated document, its buffers and its warnings.
pub(crate) struct Opened<'a> {
    pub(crate) root: json::Root,
    pub(crate) buffers: Vec<Cow<'a, [u8]>>,
    /// Extensions that were ignored (see [`check_extensions`]).
    pub(crate) warnings: Vec<String>,
}

/// Splits a GLB (or takes the JSON), deserialises the document, checks its extensions,
/// runs `precheck` on it, validates it and loads its buffers: what every glTF reader of
/// this crate starts with.
pub(crate) fn open<'a>(
    input: &'a [u8],
    base: Option<&Path>,
    precheck: &dyn Fn(&json::Root) -> Result<()>,
) -> Result<Opened<'a>> {
    let (json_bytes, blob) = if input.starts_with(GLB_MAGIC) {
        split_glb(input)?
    } else {
        (input, None)
    };
    let mut root: json::Root = json::deserialize::from_slice(json_bytes)
        .map_err(|e| gltf_error(format!("invalid JSON: {e}")))?;
    let warnings = check_extensions(&root)?;
    check_position_indices(&root)?;
    precheck(&root)?;
    // `gltf`'s validation refuses every required extension it does not implement itself
    // (KHR_mesh_quantization included); they were checked above.
    let required = std::mem::take(&mut root.extensions_required);
    let document = ::gltf::Document::from_json(root).map_err(|e| match e {
        ::gltf::Error::Validation(errors) => {
            let shown: Vec<String> = errors
                .iter()
                .take(5)
                .map(|(path, err)| format!("{path}: {err}"))
                .collect();
            let more = if errors.len() > 5 { "; ..." } else { "" };
            gltf_error(format!("invalid document: {}{more}", shown.join("; ")))
        }
        other => gltf_error(other.to_string()),
    })?;
    let mut root = document.into_json();
    root.extensions_required = required;
    let buffers = load_buffers(&root, base, blob)?;
    Ok(Opened {
        root,
        buffers,
        warnings,
    })
}

fn parse_impl(
    input: &[u8],
    base: Option<&Path>,
    options: &GltfReadOptions,
    scene: Option<usize>,
) -> Result<GltfMesh> {
    let Opened {
        root,
        buffers,
        warnings,
    } = open(input, base, &|_| Ok(()))?;
    let root = &root;
    let data = Data {
        root,
        buffers: &buffers,
    };
    if root.meshes.is_empty() {
        return Err(gltf_error("the document has no meshes"));
    }
    let scene = chosen_scene(root, scene)?;
    let instances = if options.apply_node_transforms {
        instances(root, scene)?
    } else {
        (0..root.meshes.len())
            .map(|m| (m, DMat4::IDENTITY))
            .collect()
    };
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut any = false;
    for (m, transform) in instances {
        let mesh = root
            .meshes
            .get(m)
            .ok_or_else(|| gltf_error(format!("mesh {m} does not exist")))?;
        for (p, prim) in mesh.primitives.iter().enumerate() {
            any |= add_primitive(
                &data,
                (m, p),
                prim,
                transform,
                &mut positions,
                &mut triangles,
            )?;
        }
    }
    if !any {
        return Err(gltf_error(if options.apply_node_transforms {
            "the scene has no triangle mesh primitives"
        } else {
            "the document has no triangle mesh primitives"
        }));
    }
    Ok(GltfMesh {
        mesh: TriMesh::new(positions, triangles)?,
        scene,
        warnings,
    })
}

/// A mesh read by [`parse_scene`] or [`read_scene`], with what the reader has to say.
#[derive(Clone, Debug)]
pub struct GltfMesh {
    /// Every triangle primitive of the scene, merged.
    pub mesh: TriMesh,
    /// The scene that was walked (`None`: the document has none, so every root node was),
    /// when [`GltfReadOptions::apply_node_transforms`] is set.
    pub scene: Option<usize>,
    /// Input that was read but not fully used, e.g. extensions in `extensionsUsed` that
    /// are not supported and were skipped.
    pub warnings: Vec<String>,
}

/// Parses a glTF JSON document or a GLB container from bytes. Buffers must be embedded
/// (GLB `BIN` chunk or data URIs): external files cannot be found without a path.
pub fn parse(input: &[u8], options: &GltfReadOptions) -> Result<TriMesh> {
    parse_impl(input, None, options, None).map(|m| m.mesh)
}

/// Reads a `.gltf` or `.glb` file; external buffers are resolved next to it.
pub fn read(path: &Path, options: &GltfReadOptions) -> Result<TriMesh> {
    read_scene(path, options, None).map(|m| m.mesh)
}

/// [`parse`] of scene `scene` (`None`: the document's `scene`, else scene 0), with the
/// reader's warnings. glTF 2.0 section 3.5.1: a document may hold several scenes; the
/// `scene` property names the one to show when none is asked for.
pub fn parse_scene(
    input: &[u8],
    options: &GltfReadOptions,
    scene: Option<usize>,
) -> Result<GltfMesh> {
    parse_impl(input, None, options, scene)
}

/// [`read`] of scene `scene`, with the reader's warnings (see [`parse_scene`]).
pub fn read_scene(
    path: &Path,
    options: &GltfReadOptions,
    scene: Option<usize>,
) -> Result<GltfMesh> {
    let bytes = read_bytes(path)?;
    parse_impl(
        &bytes,
        Some(path.parent().unwrap_or(Path::new("."))),
        options,
        scene,
    )
}

/// Writes `mesh` as a `.gltf` JSON document with an embedded base64 buffer (see the
/// module documentation). Fails with [`Error::Empty`] for a mesh without triangles and
/// [`Error::InvalidParameter`] when a coordinate does not fit f32.
pub fn write(w: &mut impl Write, mesh: &TriMesh) -> Result<()> {
    if mesh.triangle_count() == 0 {
        return Err(Error::Empty("glTF output needs at least one triangle"));
    }
    let positions: Vec<Vec3> = mesh.positions_f32();
    if let Some(v) = positions.iter().position(|p| !p.is_finite()) {
        return Err(Error::invalid_parameter(
            "mesh",
            format!("vertex {v} does not fit f32 ({:?})", mesh.positions()[v]),
        ));
    }
    let normals: Vec<Vec3> = mesh
        .vertex_normals()
        .iter()
        .map(|n| n.as_vec3().try_normalize().unwrap_or(Vec3::Y))
        .collect();
    let mut min = Vec3::splat(f32::INFINITY);
    let mut max = Vec3::splat(f32::NEG_INFINITY);
    for p in &positions {
        min = min.min(*p);
        max = max.max(*p);
    }
    let n = positions.len();
    let t = mesh.triangle_count();
    let mut bytes = Vec::with_capacity(24 * n + 12 * t);
    for p in positions.iter().chain(&normals) {
        for c in p.to_array() {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    for tri in mesh.triangles() {
        for i in tri {
            bytes.extend_from_slice(&i.to_le_bytes());
        }
    }
    let vec = |v: Vec3| format!("[{},{},{}]", v.x, v.y, v.z);
    let json = format!(
        concat!(
            "{{\"asset\":{{\"version\":\"2.0\",\"generator\":\"sinew-geometry\"}},",
            "\"scene\":0,\"scenes\":[{{\"nodes\":[0]}}],\"nodes\":[{{\"mesh\":0}}],",
            "\"meshes\":[{{\"primitives\":[{{\"attributes\":{{\"POSITION\":0,\"NORMAL\":1}},\"indices\":2,\"mode\":4}}]}}],",
            "\"accessors\":[",
            "{{\"bufferView\":0,\"componentType\":5126,\"count\":{n},\"type\":\"VEC3\",\"min\":{min},\"max\":{max}}},",
            "{{\"bufferView\":1,\"componentType\":5126,\"count\":{n},\"type\":\"VEC3\"}},",
            "{{\"bufferView\":2,\"componentType\":5125,\"count\":{ni},\"type\":\"SCALAR\"}}],",
            "\"bufferViews\":[",
            "{{\"buffer\":0,\"byteOffset\":0,\"byteLength\":{vl},\"target\":34962}},",
            "{{\"buffer\":0,\"byteOffset\":{vl},\"byteLength\":{vl},\"target\":34962}},",
            "{{\"buffer\":0,\"byteOffset\":{io},\"byteLength\":{il},\"target\":34963}}],",
            "\"buffers\":[{{\"byteLength\":{bl},\"uri\":\"data:application/octet-stream;base64,{data}\"}}]}}\n"
        ),
        n = n,
        min = vec(min),
        max = vec(max),
        ni = 3 * t,
        vl = 12 * n,
        io = 24 * n,
        il = 12 * t,
        bl = bytes.len(),
        data = base64_encode(&bytes),
    );
    w.write_all(json.as_bytes()).map_err(stream_error)
}

/// Writes `mesh` to a `.gltf` file (see [`write()`]); I/O errors name the path.
pub fn write_file(path: &Path, mesh: &TriMesh) -> Result<()> {
    with_path(path, |w| write(w, mesh))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trip() {
        for len in 0..10 {
            let data: Vec<u8> = (0..len).map(|i| (i * 37 + 5) as u8).collect();
            assert_eq!(base64_decode(&base64_encode(&data)).unwrap(), data);
        }
        assert_eq!(base64_encode(b"Man"), "TWFu");
        assert_eq!(base64_encode(b"Ma"), "TWE=");
        assert!(base64_decode("T").is_none());
        assert!(base64_decode("T*==").is_none());
    }

    #[test]
    fn percent_escapes() {
        assert_eq!(percent_decode("a%20b.bin").unwrap(), "a b.bin");
        assert!(percent_decode("%FF").is_none());
        assert!(percent_decode("%4").is_none());
    }

    #[test]
    fn short_glb_headers_are_errors() {
        for data in [
            &b"glTF"[..],
            b"glTF\x02\0\0\0\x04\0\0\0",
            b"glTF\x01\0\0\0\x0c\0\0\0",
        ] {
            assert!(matches!(
                parse(data, &GltfReadOptions::default()),
                Err(Error::ParseBinary { .. })
            ));
        }
    }
}
