//! Baked vertex animation as glTF 2.0 morph targets, written as the frames arrive: a
//! simulation or a skinned clip becomes a file that Blender, three.js and any other glTF
//! player plays back as a vertex cache.
//!
//! # Encoding
//!
//! One mesh of one triangle primitive on one node, and one animation:
//!
//! - the base mesh (`POSITION`, optionally `NORMAL`, the triangles) is frame 0;
//! - every frame `k >= 1` pushed after it is morph target `k - 1`, whose `POSITION` holds
//!   the displacements `d_k = p_k - p_0` from the base (glTF 2.0 section 3.7.2.2: the
//!   rendered position is `p_0 + sum_j w_j d_j`), with `min` and `max` as section
//!   3.6.2.5 requires of every `POSITION` accessor, morph targets included; a bake with
//!   normals adds each frame's `NORMAL` displacements `n_k - n_0`;
//! - the animation has one sampler and one channel, `LINEAR`, on the node's `weights`
//!   (section 3.11): key `k` at time `t_k = k * interval` holds the one-hot vector
//!   `w_j = [j == k - 1]` (all zeros at key 0). Between keys `k` and `k + 1` the player
//!   blends linearly (section 3.11, Appendix C: `w = (1 - s) w_k + s w_{k+1}`,
//!   `s = (t - t_k) / (t_{k+1} - t_k)`), so the rendered mesh is
//!   `(1 - s) p_k + s p_{k+1}`: exactly the linear interpolation of the two frames.
//!
//! # The weights output: a sparse accessor
//!
//! With `K` keys and `T = K - 1` targets the sampler output has `K * T` floats, all zero
//! but `T` ones (at flat index `k * T + k - 1` for key `k >= 1`). It is written as a
//! sparse accessor without a buffer view (section 3.6.2.3: such an accessor is
//! initialized with zeros, then the `T` sparse values replace the elements their
//! strictly increasing indices name): `8 T` bytes (unsigned short or int indices and
//! float ones) instead of `4 K T` bytes, which for a bake of 2000 frames would be 16 MB
//! of zeros, and nothing of size `K^2` is ever held or written. three.js `GLTFLoader`
//! (`loadAccessor`) builds the zero array and applies the sparse values when
//! `bufferView` is undefined, the Khronos glTF Validator accepts it, and Sinew's reader
//! ([`super::gltf_skin`]) does too, for up to 2^25 output elements (5792 keys; beyond
//! that its zero-initialized accessor limit refuses the file, while other players still
//! load it).
//!
//! # In memory
//!
//! [`vertex_animation_document`] gives the same encoding as a [`GltfDocument`], for frames
//! already in memory at any increasing key times (the app's recordings, where a browser
//! has no file system to stream to). Its weights output is dense (`4 K^2` bytes: a
//! document has no sparse accessors), which is fine for the few hundred frames of a
//! recording; long bakes go through [`VertexAnimationWriter`].
//!
//! # Streaming and memory
//!
//! [`VertexAnimationWriter::begin`] opens the output (an unwritable path is an
//! [`Error::Io`] naming it) and the file the buffer body goes to: for `.glb`, a temporary
//! file beside the output (`.NAME.PID.bake`, same folder, so the final copy stays on one
//! file system); for `.gltf`, the `.bin` beside it, which is the final buffer. The base
//! mesh is written at once; [`VertexAnimationWriter::push_frame`] writes each frame's
//! displacements as it comes. [`VertexAnimationWriter::finish`] appends the key times and
//! the sparse weights, then writes the JSON (and for GLB the 12-byte header, the JSON
//! chunk, the BIN chunk header, and copies the body over from the temporary file,
//! which the kernel does without a user-space buffer on Linux), and removes the
//! temporary file.
//!
//! What is held in memory: the base mesh (positions, normals, triangles), one frame's
//! encoded bytes (reused), the `min` / `max` of every target (24 bytes a frame) and, at
//! `finish`, the JSON document (a few hundred bytes a frame). Never the frames
//! themselves: a bake of thousands of frames holds each frame once, while it is pushed.
//!
//! # Failure
//!
//! A frame is checked (length, finite values) before a byte of it is written, so a
//! rejected frame leaves the writer as it was. Finishing writes the frames pushed so
//! far, so a bake that fails part way finishes with what it has and leaves a valid file;
//! dropping an unfinished writer does the same (best effort, errors ignored), so an early
//! return through `?` still leaves a valid file. The temporary file is removed in every
//! case. An I/O error while writing a frame leaves the frames before it: the body is cut
//! back to the last whole frame before finishing. An error while finishing (the disk
//! full, say) removes the output rather than leave it half written, and names the file.
//!
//! # Determinism
//!
//! The same mesh, interval, options and frames give the same bytes: no time stamps, no
//! hash-map order, and the temporary file's name is not written.
//!
//! ```no_run
//! use glam::Vec3;
//! use sinew_geometry::io::gltf_bake::{BakeMesh, BakeOptions, VertexAnimationWriter};
//! let base = BakeMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]]);
//! let mut w = VertexAnimationWriter::begin("wave.glb".as_ref(), base, 1.0 / 30.0, BakeOptions::default())?;
//! for k in 1..30 {
//!     let z = (k as f32 * 0.2).sin();
//!     w.push_frame(&[Vec3::ZERO, Vec3::X, Vec3::new(0.0, 1.0, z)])?;
//! }
//! let report = w.finish()?;
//! assert_eq!(report.keys, 30);
//! # Ok::<(), sinew_geometry::Error>(())
//! ```

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use glam::Vec3;
use gltf_json as json;
use json::accessor::{ComponentType, GenericComponentType, IndexComponentType, Type};
use json::animation::{Interpolation, Property};
use json::buffer::Target;
use json::mesh::Semantic;
use json::validation::{Checked, USize64};
use json::{Index, Value};

use super::gltf_write::{GENERATOR, GltfDocument, percent_encode};
use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// The mesh whose vertices a bake animates: frame 0 of the animation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BakeMesh {
    /// Vertex positions of frame 0 (every later frame has as many, in the same order).
    pub positions: Vec<Vec3>,
    /// Triangles, indices into `positions` (vertices that no triangle uses are kept).
    pub triangles: Vec<[u32; 3]>,
    /// Unit normals of frame 0; when given, every frame must come with its normals
    /// ([`VertexAnimationWriter::push_frame_with_normals`]). Without them no `NORMAL`
    /// is written and players shade the moving mesh flat (three.js does), which is right
    /// for any deformation.
    pub normals: Option<Vec<Vec3>>,
}

impl BakeMesh {
    /// A mesh of positions and triangles, without normals.
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Self {
        BakeMesh {
            positions,
            triangles,
            normals: None,
        }
    }
}

/// Names written into the file.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeOptions {
    /// The node's and the mesh's name. Default `"baked"`.
    pub mesh_name: String,
    /// The animation's name. Default `"bake"`.
    pub animation_name: String,
    /// Frames the caller expects to push (a hint; default 0). The writer reserves its
    /// per-frame bookkeeping (24 bytes a frame) for them, so that
    /// [`VertexAnimationWriter::push_frame`] allocates nothing up to that count; more
    /// frames are still taken.
    pub expected_frames: usize,
}

impl Default for BakeOptions {
    fn default() -> Self {
        BakeOptions {
            mesh_name: "baked".to_string(),
            animation_name: "bake".to_string(),
            expected_frames: 0,
        }
    }
}

/// What [`VertexAnimationWriter::finish`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeReport {
    /// The file written (`.glb`, or the `.gltf` document).
    pub path: PathBuf,
    /// The buffer beside a `.gltf` document (`None` for GLB).
    pub bin_path: Option<PathBuf>,
    /// Animation keys: the base frame and every frame pushed.
    pub keys: usize,
    /// Vertices per frame.
    pub vertices: usize,
    /// Time of the last key (s): `(keys - 1) * interval`.
    pub duration: f64,
    /// Bytes written: the GLB, or the `.gltf` and its `.bin` together.
    pub bytes: u64,
}

/// Where the buffer body goes.
#[derive(Debug)]
enum Container {
    /// GLB: the body goes to a temporary file, copied after the JSON at the end.
    Glb { temp_path: PathBuf },
    /// `.gltf`: the body is the `.bin` itself.
    Gltf { bin_path: PathBuf, bin_uri: String },
}

/// Minimum and maximum of one accessor's VEC3 values.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    lo: [f32; 3],
    hi: [f32; 3],
}

impl Bounds {
    fn empty() -> Self {
        Bounds {
            lo: [f32::INFINITY; 3],
            hi: [f32::NEG_INFINITY; 3],
        }
    }

    fn add(&mut self, v: [f32; 3]) {
        for c in 0..3 {
            self.lo[c] = self.lo[c].min(v[c]);
            self.hi[c] = self.hi[c].max(v[c]);
        }
    }
}

/// The largest GLB (glTF 2.0 section 4.4: lengths are 32-bit).
const GLB_LIMIT: u64 = u32::MAX as u64;

/// A generous bound on the JSON bytes per key (two accessors, bounds and the frame's
/// share of the sampler), for the size check of [`VertexAnimationWriter::push_frame`].
const JSON_BYTES_PER_KEY: u64 = 1024;

/// A streaming writer of baked vertex animation (see the module documentation).
#[derive(Debug)]
pub struct VertexAnimationWriter {
    path: PathBuf,
    container: Container,
    /// The final output, opened (created) by `begin`.
    out: Option<File>,
    /// The buffer body: the temporary file or the `.bin`.
    body: Option<BufWriter<File>>,
    base: BakeMesh,
    interval: f64,
    options: BakeOptions,
    /// Bytes of the base part of the body: positions, normals, indices (padded to 4).
    head_len: u64,
    /// Bytes per frame in the body: `12 n`, or `24 n` with normals.
    frame_len: u64,
    /// Bounds of each target's position displacements (one per frame pushed).
    bounds: Vec<Bounds>,
    /// Bounds of the base positions.
    base_bounds: Bounds,
    /// One frame's encoded bytes, reused.
    scratch: Vec<u8>,
    /// Set once a frame's write failed: the body is cut back to the whole frames.
    broken: bool,
    finished: bool,
}

fn gltf_err(message: impl Into<String>) -> Error {
    Error::Gltf(message.into())
}

fn push_vec3(out: &mut Vec<u8>, v: [f32; 3]) {
    for c in v {
        out.extend_from_slice(&c.to_le_bytes());
    }
}

/// Writes `v` as three little-endian f32 into the 12 bytes of `out`.
#[inline]
fn encode_vec3(out: &mut [u8], v: Vec3) {
    out[0..4].copy_from_slice(&v.x.to_le_bytes());
    out[4..8].copy_from_slice(&v.y.to_le_bytes());
    out[8..12].copy_from_slice(&v.z.to_le_bytes());
}

fn pad4(out: &mut Vec<u8>) {
    while !out.len().is_multiple_of(4) {
        out.push(0);
    }
}

impl VertexAnimationWriter {
    /// Starts a bake into `path` (`.glb` or `.gltf`, chosen by the extension) of `mesh`
    /// animated with one key every `interval` seconds, and writes the base mesh.
    ///
    /// Errors: [`Error::UnsupportedFormat`] for another extension;
    /// [`Error::InvalidParameter`] for an interval that is not positive and finite, an
    /// empty mesh, a triangle out of range, non-finite positions or normals, or normals
    /// of the wrong count; [`Error::Io`] naming `path` (or the `.bin` beside it) when it
    /// cannot be created.
    pub fn begin(path: &Path, mesh: BakeMesh, interval: f64, options: BakeOptions) -> Result<Self> {
        if !(interval.is_finite() && interval > 0.0) {
            return Err(Error::invalid_parameter(
                "interval",
                format!("the frame interval must be positive and finite, got {interval}"),
            ));
        }
        let n = mesh.positions.len();
        if n == 0 {
            return Err(Error::invalid_parameter("mesh", "the mesh has no vertices"));
        }
        if mesh.triangles.is_empty() {
            return Err(Error::invalid_parameter(
                "mesh",
                "the mesh has no triangles (glTF draws triangle primitives)",
            ));
        }
        if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid_parameter(
                "mesh",
                format!("vertex {v} of the base mesh has a non-finite position"),
            ));
        }
        if let Some((t, i)) = mesh
            .triangles
            .iter()
            .enumerate()
            .find_map(|(t, tri)| tri.iter().find(|&&i| i as usize >= n).map(|&i| (t, i)))
        {
            return Err(Error::invalid_parameter(
                "mesh",
                format!("triangle {t} refers to vertex {i}, but there are {n} vertices"),
            ));
        }
        if let Some(normals) = &mesh.normals {
            if normals.len() != n {
                return Err(Error::invalid_parameter(
                    "mesh",
                    format!("{} normals for {n} vertices", normals.len()),
                ));
            }
            if let Some(v) = normals.iter().position(|p| !p.is_finite()) {
                return Err(Error::invalid_parameter(
                    "mesh",
                    format!("vertex {v} of the base mesh has a non-finite normal"),
                ));
            }
        }
        let container = match super::extension(path).as_str() {
            "glb" => {
                let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("bake");
                let temp_name = format!(".{name}.{}.bake", std::process::id());
                Container::Glb {
                    temp_path: path.with_file_name(temp_name),
                }
            }
            "gltf" => {
                let bin_path = path.with_extension("bin");
                let bin_uri = bin_path
                    .file_name()
                    .and_then(|n| n.to_str())
                    .map(percent_encode)
                    .ok_or_else(|| {
                        Error::invalid_parameter(
                            "path",
                            format!("{}: the file name is not valid UTF-8", path.display()),
                        )
                    })?;
                Container::Gltf { bin_path, bin_uri }
            }
            other => {
                return Err(Error::UnsupportedFormat(format!(
                    "{}: unknown glTF extension '{other}' (expected glb or gltf)",
                    path.display()
                )));
            }
        };
        let out = File::create(path).map_err(|e| Error::io(path, e))?;
        let body_path = match &container {
            Container::Glb { temp_path } => temp_path.clone(),
            Container::Gltf { bin_path, .. } => bin_path.clone(),
        };
        let body = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&body_path)
            .map_err(|e| {
                let _ = std::fs::remove_file(path);
                Error::io(&body_path, e)
            })?;
        let mut base_bounds = Bounds::empty();
        let mut head = Vec::with_capacity(n * 24 + mesh.triangles.len() * 12 + 4);
        for p in &mesh.positions {
            base_bounds.add(p.to_array());
            push_vec3(&mut head, p.to_array());
        }
        if let Some(normals) = &mesh.normals {
            for v in normals {
                push_vec3(&mut head, v.to_array());
            }
        }
        let wide = n > 65535;
        for &i in mesh.triangles.iter().flatten() {
            if wide {
                head.extend_from_slice(&i.to_le_bytes());
            } else {
                head.extend_from_slice(&(i as u16).to_le_bytes());
            }
        }
        pad4(&mut head);
        let frame_len = if mesh.normals.is_some() { 24 } else { 12 } * n as u64;
        let reserve = options.expected_frames;
        let mut writer = VertexAnimationWriter {
            path: path.to_path_buf(),
            container,
            out: Some(out),
            body: Some(BufWriter::with_capacity(1 << 20, body)),
            base: mesh,
            interval,
            options,
            head_len: head.len() as u64,
            frame_len,
            bounds: Vec::with_capacity(reserve),
            base_bounds,
            scratch: Vec::with_capacity(frame_len as usize),
            broken: false,
            finished: false,
        };
        let written = match writer.body.as_mut() {
            Some(b) => b.write_all(&head),
            None => Ok(()),
        };
        if let Err(e) = written {
            let err = Error::io(writer.body_path(), e);
            writer.discard();
            return Err(err);
        }
        Ok(writer)
    }

    fn body_path(&self) -> PathBuf {
        match &self.container {
            Container::Glb { temp_path } => temp_path.clone(),
            Container::Gltf { bin_path, .. } => bin_path.clone(),
        }
    }

    /// Removes everything `begin` created (a failed `begin`).
    fn discard(&mut self) {
        self.finished = true;
        self.body = None;
        self.out = None;
        let _ = std::fs::remove_file(self.body_path());
        let _ = std::fs::remove_file(&self.path);
    }

    /// Number of keys so far: the base frame and every frame pushed.
    pub fn keys(&self) -> usize {
        1 + self.bounds.len()
    }

    /// Vertices per frame.
    pub fn vertex_count(&self) -> usize {
        self.base.positions.len()
    }

    /// The next frame (key `keys()`, at `keys() * interval`): one position per vertex of
    /// the base mesh, in its order. Only for a bake without normals.
    ///
    /// Errors: [`Error::InvalidParameter`] for a wrong count or a non-finite position
    /// (naming the vertex; nothing is written, the bake can still finish with the frames
    /// before), or a bake whose base mesh has normals; [`Error::Gltf`] when the GLB would
    /// pass 4 GiB; [`Error::Io`] naming the body file when writing fails (later frames
    /// are refused; finishing keeps the frames before).
    pub fn push_frame(&mut self, positions: &[Vec3]) -> Result<()> {
        if self.base.normals.is_some() {
            return Err(Error::invalid_parameter(
                "normals",
                "the base mesh has normals, so every frame needs them (push_frame_with_normals)",
            ));
        }
        self.push(positions, None)
    }

    /// [`VertexAnimationWriter::push_frame`] with the frame's unit normals, for a bake
    /// whose base mesh has normals.
    pub fn push_frame_with_normals(&mut self, positions: &[Vec3], normals: &[Vec3]) -> Result<()> {
        if self.base.normals.is_none() {
            return Err(Error::invalid_parameter(
                "normals",
                "the base mesh has no normals, so frames cannot have them (push_frame)",
            ));
        }
        self.push(positions, Some(normals))
    }

    fn push(&mut self, positions: &[Vec3], normals: Option<&[Vec3]>) -> Result<()> {
        let key = self.keys();
        let n = self.base.positions.len();
        if self.finished || self.broken {
            return Err(gltf_err(format!(
                "frame {key}: the bake is {} and takes no more frames",
                if self.finished {
                    "finished"
                } else {
                    "stopped by a write error"
                }
            )));
        }
        if positions.len() != n {
            return Err(Error::invalid_parameter(
                "positions",
                format!(
                    "frame {key} has {} positions, but the mesh has {n} vertices",
                    positions.len()
                ),
            ));
        }
        if let Some(v) = positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid_parameter(
                "positions",
                format!("frame {key}: vertex {v} has a non-finite position"),
            ));
        }
        if let Some(normals) = normals {
            if normals.len() != n {
                return Err(Error::invalid_parameter(
                    "normals",
                    format!(
                        "frame {key} has {} normals, but the mesh has {n} vertices",
                        normals.len()
                    ),
                ));
            }
            if let Some(v) = normals.iter().position(|p| !p.is_finite()) {
                return Err(Error::invalid_parameter(
                    "normals",
                    format!("frame {key}: vertex {v} has a non-finite normal"),
                ));
            }
        }
        let frames = self.bounds.len() as u64 + 1;
        let projected = 12
            + 8
            + 8
            + 4096
            + JSON_BYTES_PER_KEY * (frames + 1)
            + self.head_len
            + self.frame_len * frames
            + 12 * (frames + 1);
        if matches!(self.container, Container::Glb { .. }) && projected > GLB_LIMIT {
            return Err(gltf_err(format!(
                "frame {key}: the GLB would pass 4 GiB, the format's limit (write .gltf, or fewer frames)"
            )));
        }
        // Encoded in place into the reused buffer (sized once, so no allocation), with
        // the bounds taken in the same pass.
        self.scratch.resize(self.frame_len as usize, 0);
        let (pos_bytes, normal_bytes) = self.scratch.split_at_mut(12 * n);
        let mut lo = Vec3::INFINITY;
        let mut hi = Vec3::NEG_INFINITY;
        for ((out, p), b) in pos_bytes
            .chunks_exact_mut(12)
            .zip(positions)
            .zip(&self.base.positions)
        {
            let d = *p - *b;
            lo = lo.min(d);
            hi = hi.max(d);
            encode_vec3(out, d);
        }
        let bounds = Bounds {
            lo: lo.to_array(),
            hi: hi.to_array(),
        };
        if let (Some(normals), Some(base)) = (normals, &self.base.normals) {
            for ((out, v), b) in normal_bytes.chunks_exact_mut(12).zip(normals).zip(base) {
                encode_vec3(out, *v - *b);
            }
        }
        let result = match self.body.as_mut() {
            Some(body) => body.write_all(&self.scratch),
            None => Ok(()),
        };
        if let Err(e) = result {
            self.broken = true;
            return Err(Error::io(self.body_path(), e));
        }
        self.bounds.push(bounds);
        Ok(())
    }

    /// Writes the file with every frame pushed so far and removes the temporary file.
    ///
    /// Errors: [`Error::Io`] naming the file that could not be written. The temporary
    /// file is removed either way.
    pub fn finish(mut self) -> Result<BakeReport> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<BakeReport> {
        if self.finished {
            return Err(gltf_err("the bake is already finished"));
        }
        self.finished = true;
        let result = self.write_out();
        if let Container::Glb { temp_path } = &self.container {
            let _ = std::fs::remove_file(temp_path);
        }
        if result.is_err() {
            // No half-written file: what could not be finished is removed.
            self.out = None;
            let _ = std::fs::remove_file(&self.path);
        }
        result
    }

    fn write_out(&mut self) -> Result<BakeReport> {
        let body_path = self.body_path();
        let io = |e: std::io::Error| Error::io(&body_path, e);
        let mut body = self
            .body
            .take()
            .ok_or_else(|| gltf_err("the bake has no body file"))?;
        body.flush().map_err(io)?;
        let mut body = body.into_inner().map_err(|e| io(e.into_error()))?;
        let targets = self.bounds.len();
        let keys = targets + 1;
        let deltas_len = self.frame_len * targets as u64;
        let frames_end = self.head_len + deltas_len;
        // Cut a partly written frame (a write error) back to the whole frames.
        body.set_len(frames_end).map_err(io)?;
        body.seek(SeekFrom::End(0)).map_err(io)?;

        // The tail: key times, then the sparse weights' indices and values.
        let mut tail = Vec::new();
        let mut times = Vec::with_capacity(keys);
        for k in 0..keys {
            let t = (k as f64 * self.interval) as f32;
            if let Some(&last) = times.last()
                && t <= last
            {
                return Err(gltf_err(format!(
                    "key {k}: the time {t} s does not increase in f32 (interval {} s is too small for {keys} keys)",
                    self.interval
                )));
            }
            times.push(t);
            tail.extend_from_slice(&t.to_le_bytes());
        }
        let times_len = tail.len() as u64;
        let max_index = (targets as u64) * (targets as u64 + 1);
        let wide = max_index > 65535;
        if max_index > u64::from(u32::MAX) {
            return Err(gltf_err(format!(
                "{keys} keys need sparse weight indices beyond 32 bits"
            )));
        }
        let indices_at = tail.len() as u64;
        for k in 1..=targets as u64 {
            let flat = k * targets as u64 + k - 1;
            if wide {
                tail.extend_from_slice(&(flat as u32).to_le_bytes());
            } else {
                tail.extend_from_slice(&(flat as u16).to_le_bytes());
            }
        }
        let indices_len = tail.len() as u64 - indices_at;
        pad4(&mut tail);
        let values_at = tail.len() as u64;
        for _ in 0..targets {
            tail.extend_from_slice(&1.0f32.to_le_bytes());
        }
        let values_len = tail.len() as u64 - values_at;
        body.write_all(&tail).map_err(io)?;
        let bin_len = frames_end + tail.len() as u64;
        let tail_at = frames_end;

        let json = self.document(
            bin_len,
            deltas_len,
            [
                (tail_at, times_len),
                (tail_at + indices_at, indices_len),
                (tail_at + values_at, values_len),
            ],
            &times,
            wide,
        )?;
        let mut out = self
            .out
            .take()
            .ok_or_else(|| gltf_err("the bake has no output file"))?;
        let path = self.path.clone();
        let out_err = |e: std::io::Error| Error::io(&path, e);
        let (bytes, bin_path) = match &self.container {
            Container::Gltf { bin_path, .. } => {
                body.sync_data().ok();
                drop(body);
                out.write_all(&json).map_err(out_err)?;
                (json.len() as u64 + bin_len, Some(bin_path.clone()))
            }
            Container::Glb { .. } => {
                let mut json = json;
                while !json.len().is_multiple_of(4) {
                    json.push(b' ');
                }
                let total = 12 + 8 + json.len() as u64 + 8 + bin_len;
                if total > GLB_LIMIT {
                    return Err(gltf_err(format!(
                        "{}: the GLB would be {total} bytes, beyond the format's 4 GiB",
                        self.path.display()
                    )));
                }
                let mut header = Vec::with_capacity(28 + json.len());
                header.extend_from_slice(b"glTF");
                header.extend_from_slice(&2u32.to_le_bytes());
                header.extend_from_slice(&(total as u32).to_le_bytes());
                header.extend_from_slice(&(json.len() as u32).to_le_bytes());
                header.extend_from_slice(b"JSON");
                header.extend_from_slice(&json);
                header.extend_from_slice(&(bin_len as u32).to_le_bytes());
                header.extend_from_slice(b"BIN\0");
                out.write_all(&header).map_err(out_err)?;
                body.seek(SeekFrom::Start(0)).map_err(io)?;
                let mut limited = std::io::Read::take(&mut body, bin_len);
                let copied = std::io::copy(&mut limited, &mut out).map_err(out_err)?;
                if copied != bin_len {
                    return Err(gltf_err(format!(
                        "{}: copied {copied} of {bin_len} buffer bytes",
                        body_path.display()
                    )));
                }
                (total, None)
            }
        };
        out.flush().map_err(out_err)?;
        Ok(BakeReport {
            path: self.path.clone(),
            bin_path,
            keys,
            vertices: self.base.positions.len(),
            duration: targets as f64 * self.interval,
            bytes,
        })
    }

    /// The JSON document. `tail` gives offset and length of the key times, the sparse
    /// indices and the sparse values in the buffer.
    fn document(
        &self,
        bin_len: u64,
        deltas_len: u64,
        tail: [(u64, u64); 3],
        times: &[f32],
        wide_sparse: bool,
    ) -> Result<Vec<u8>> {
        let n = self.base.positions.len() as u64;
        let targets = self.bounds.len();
        let mut root = json::Root {
            asset: json::Asset {
                generator: Some(GENERATOR.to_string()),
                version: "2.0".to_string(),
                ..Default::default()
            },
            ..Default::default()
        };
        let view = |root: &mut json::Root,
                    offset: u64,
                    length: u64,
                    stride: Option<usize>,
                    target: Option<Target>| {
            root.push(json::buffer::View {
                buffer: Index::new(0),
                byte_length: USize64(length),
                byte_offset: Some(USize64(offset)),
                byte_stride: stride.map(json::buffer::Stride),
                name: None,
                target: target.map(Checked::Valid),
                extensions: None,
                extras: Default::default(),
            })
        };
        let bounds_value = |v: [f32; 3]| {
            Some(Value::Array(
                v.iter().map(|&x| Value::from(f64::from(x))).collect(),
            ))
        };
        #[allow(clippy::too_many_arguments)]
        fn accessor(
            root: &mut json::Root,
            view: Option<Index<json::buffer::View>>,
            offset: u64,
            count: u64,
            component: ComponentType,
            type_: Type,
            min: Option<Value>,
            max: Option<Value>,
        ) -> Index<json::Accessor> {
            root.push(json::Accessor {
                buffer_view: view,
                byte_offset: view.map(|_| USize64(offset)).filter(|o| o.0 != 0),
                count: USize64(count),
                component_type: Checked::Valid(GenericComponentType(component)),
                extensions: None,
                extras: Default::default(),
                type_: Checked::Valid(type_),
                min,
                max,
                name: None,
                normalized: false,
                sparse: None,
            })
        }

        let mut offset = 0u64;
        let pos_view = view(&mut root, offset, 12 * n, None, Some(Target::ArrayBuffer));
        offset += 12 * n;
        let position = accessor(
            &mut root,
            Some(pos_view),
            0,
            n,
            ComponentType::F32,
            Type::Vec3,
            bounds_value(self.base_bounds.lo),
            bounds_value(self.base_bounds.hi),
        );
        let mut attributes = std::collections::BTreeMap::new();
        attributes.insert(Checked::Valid(Semantic::Positions), position);
        if self.base.normals.is_some() {
            let v = view(&mut root, offset, 12 * n, None, Some(Target::ArrayBuffer));
            offset += 12 * n;
            let a = accessor(
                &mut root,
                Some(v),
                0,
                n,
                ComponentType::F32,
                Type::Vec3,
                None,
                None,
            );
            attributes.insert(Checked::Valid(Semantic::Normals), a);
        }
        let index_count = 3 * self.base.triangles.len() as u64;
        let (index_type, index_size) = if n > 65535 {
            (ComponentType::U32, 4)
        } else {
            (ComponentType::U16, 2)
        };
        let iv = view(
            &mut root,
            offset,
            index_count * index_size,
            None,
            Some(Target::ElementArrayBuffer),
        );
        let indices = accessor(
            &mut root,
            Some(iv),
            0,
            index_count,
            index_type,
            Type::Scalar,
            None,
            None,
        );
        let mut morph_targets = Vec::with_capacity(targets);
        if targets > 0 {
            // One view for every frame's displacements; several vertex attributes share
            // it, so it has a byteStride (glTF 2.0 section 3.6.2.4).
            let dv = view(
                &mut root,
                self.head_len,
                deltas_len,
                Some(12),
                Some(Target::ArrayBuffer),
            );
            for (k, b) in self.bounds.iter().enumerate() {
                let at = k as u64 * self.frame_len;
                let positions = accessor(
                    &mut root,
                    Some(dv),
                    at,
                    n,
                    ComponentType::F32,
                    Type::Vec3,
                    bounds_value(b.lo),
                    bounds_value(b.hi),
                );
                let normals = self.base.normals.is_some().then(|| {
                    accessor(
                        &mut root,
                        Some(dv),
                        at + 12 * n,
                        n,
                        ComponentType::F32,
                        Type::Vec3,
                        None,
                        None,
                    )
                });
                morph_targets.push(json::mesh::MorphTarget {
                    positions: Some(positions),
                    normals,
                    tangents: None,
                });
            }
        }
        let mesh = root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: Some(self.options.mesh_name.clone()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: Some(indices),
                material: None,
                mode: Checked::Valid(json::mesh::Mode::Triangles),
                targets: (targets > 0).then_some(morph_targets),
            }],
            weights: None,
        });
        let node = root.push(json::Node {
            mesh: Some(mesh),
            name: Some(self.options.mesh_name.clone()),
            ..Default::default()
        });
        if targets > 0 {
            let [(t_at, t_len), (i_at, i_len), (v_at, v_len)] = tail;
            let tv = view(&mut root, t_at, t_len, None, None);
            let input = accessor(
                &mut root,
                Some(tv),
                0,
                times.len() as u64,
                ComponentType::F32,
                Type::Scalar,
                Some(Value::Array(vec![Value::from(f64::from(times[0]))])),
                Some(Value::Array(vec![Value::from(f64::from(
                    times[times.len() - 1],
                ))])),
            );
            let siv = view(&mut root, i_at, i_len, None, None);
            let svv = view(&mut root, v_at, v_len, None, None);
            let output = root.push(json::Accessor {
                buffer_view: None,
                byte_offset: None,
                count: USize64((times.len() * targets) as u64),
                component_type: Checked::Valid(GenericComponentType(ComponentType::F32)),
                extensions: None,
                extras: Default::default(),
                type_: Checked::Valid(Type::Scalar),
                min: None,
                max: None,
                name: None,
                normalized: false,
                sparse: Some(json::accessor::sparse::Sparse {
                    count: USize64(targets as u64),
                    indices: json::accessor::sparse::Indices {
                        buffer_view: siv,
                        byte_offset: USize64(0),
                        component_type: Checked::Valid(IndexComponentType(if wide_sparse {
                            ComponentType::U32
                        } else {
                            ComponentType::U16
                        })),
                        extensions: None,
                        extras: Default::default(),
                    },
                    values: json::accessor::sparse::Values {
                        buffer_view: svv,
                        byte_offset: USize64(0),
                        extensions: None,
                        extras: Default::default(),
                    },
                    extensions: None,
                    extras: Default::default(),
                }),
            });
            root.push(json::Animation {
                extensions: None,
                extras: Default::default(),
                channels: vec![json::animation::Channel {
                    sampler: Index::new(0),
                    target: json::animation::Target {
                        extensions: None,
                        extras: Default::default(),
                        node,
                        path: Checked::Valid(Property::MorphTargetWeights),
                    },
                    extensions: None,
                    extras: Default::default(),
                }],
                name: Some(self.options.animation_name.clone()),
                samplers: vec![json::animation::Sampler {
                    extensions: None,
                    extras: Default::default(),
                    input,
                    interpolation: Checked::Valid(Interpolation::Linear),
                    output,
                }],
            });
        }
        let scene = root.push(json::Scene {
            extensions: None,
            extras: Default::default(),
            name: None,
            nodes: vec![node],
        });
        root.scene = Some(scene);
        let uri = match &self.container {
            Container::Gltf { bin_uri, .. } => Some(bin_uri.clone()),
            Container::Glb { .. } => None,
        };
        root.push(json::Buffer {
            byte_length: USize64(bin_len),
            name: None,
            uri,
            extensions: None,
            extras: Default::default(),
        });
        root.to_vec()
            .map_err(|e| gltf_err(format!("the document could not be serialized: {e}")))
    }
}

impl Drop for VertexAnimationWriter {
    /// An unfinished bake is finished with the frames pushed so far (errors ignored),
    /// so that the file is valid; the temporary file is removed.
    fn drop(&mut self) {
        if !self.finished {
            let _ = self.finish_inner();
        }
    }
}

/// The vertex animation of `frames` at key `times` as a document (see "In memory" in
/// the module documentation): one node `name` drawing the first frame with `triangles`
/// (normals area-weighted), one morph target per later frame, and one LINEAR weights
/// channel with the one-hot keys. Needs two frames or more, all of one length, and
/// strictly increasing times, one per frame.
pub fn vertex_animation_document(
    name: &str,
    frames: &[&[Vec3]],
    triangles: &[[u32; 3]],
    times: &[f32],
) -> Result<GltfDocument> {
    use super::gltf_skin::MorphTarget;
    use super::gltf_write::{
        ChannelPath, DocumentAnimation, DocumentChannel, KeyInterpolation, KeySampler,
    };
    if frames.len() < 2 || frames.len() != times.len() {
        return Err(Error::invalid_parameter(
            "frames",
            format!(
                "a vertex animation needs two frames or more and one time per frame (got {} frames, {} times)",
                frames.len(),
                times.len()
            ),
        ));
    }
    let base = frames[0];
    if let Some(k) = frames.iter().position(|f| f.len() != base.len()) {
        return Err(Error::invalid_parameter(
            "frames",
            format!(
                "frame {k} has {} vertices, frame 0 has {}",
                frames[k].len(),
                base.len()
            ),
        ));
    }
    let mesh = TriMesh::new(
        base.iter().map(|p| p.as_dvec3()).collect(),
        triangles.to_vec(),
    )?;
    let mut document = GltfDocument::from_tri_mesh(&mesh, name)?;
    let targets: Vec<MorphTarget> = frames[1..]
        .iter()
        .map(|frame| MorphTarget {
            positions: Some(frame.iter().zip(base).map(|(p, b)| *p - *b).collect()),
            normals: None,
        })
        .collect();
    let m = targets.len();
    let primitive = document.meshes[0]
        .primitives
        .first_mut()
        .ok_or_else(|| Error::Gltf("the mesh document has no primitive".into()))?;
    primitive.targets = targets;
    document.meshes[0].weights = vec![0.0; m];
    let mut values = vec![0.0; times.len() * m];
    for k in 1..times.len() {
        values[k * m + (k - 1)] = 1.0;
    }
    document.animations.push(DocumentAnimation {
        name: name.to_owned(),
        channels: vec![DocumentChannel {
            node: 0,
            path: ChannelPath::Weights,
            sampler: KeySampler {
                interpolation: KeyInterpolation::Linear,
                times: times.to_vec(),
                values,
            },
        }],
    });
    Ok(document)
}
