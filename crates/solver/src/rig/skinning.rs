//! Real-time skinning in f32: linear blend and dual quaternion skinning over
//! fixed-width [`Influences`], positions and normals, in parallel blocks.
//!
//! # Linear blend skinning
//!
//! With the skinning matrices `M_b = [A_b | t_b]` of a palette (for glTF:
//! `M_b = W(joint b) * IBM_b`), `p' = sum_b w_b M_b p`. Normals transform with the
//! inverse transpose of the blended 3x3 `A = sum_b w_b A_b`. The cofactor matrix
//! `cof A = det(A) A^-T` has the same direction for `det A > 0` and needs no division,
//! so `n' = normalize(cof(A) n)` with `cof(A) = [a1 x a2, a2 x a0, a0 x a1]` (columns
//! `a_i` of `A`); it stays defined when `A` is singular.
//!
//! # Dual quaternion skinning
//!
//! Kavan, Collins, Zara and O'Sullivan 2008 ("Geometric skinning with approximate dual
//! quaternion blending"). Each bone's rigid motion is a unit dual quaternion
//! `q_b = r_b + eps d_b`, `d_b = (t_b, 0) r_b / 2`; a vertex blends
//! `q = sum_b s_b w_b q_b` with `s_b = sign(r_b . r_p)`, divides by `|r|` and applies the
//! rigid motion of the result:
//! `p' = p + 2 r_v x (r_v x p + r_w p) + 2 (r_w d_v - d_w r_v + r_v x d_v)`.
//!
//! The hemisphere pivot `p` is the vertex's lowest-numbered joint of positive weight, as
//! in the f64 path ([`super::dual_quaternion`]) and the GPU kernel, so that vertices
//! with the same joints share it (the SIMD kernels skin them together). Any of the
//! vertex's joints gives the same motion when every pair of its bones is rotated by less
//! than 90 degrees relative to each other (their quaternions, flipped into any one's
//! hemisphere, are then within 90 degrees of each other), and with two bones always:
//! flipping the pivot flips the whole blend, and `q` and `-q` are the same motion.
//!
//! Bone matrices with scale or shear are handled by the paper's two-phase method: the
//! 3x3 part is split by the polar decomposition `A_b = R_b S_b` (`S_b` symmetric), the
//! vertex first goes through the linearly blended `S = sum_b w_b S_b`, then through the
//! blended dual quaternion of the rigid parts `(R_b, t_b)`. For rigid palettes `S_b = I`
//! and the first phase is skipped. A bone matrix with a reflection (`det A_b < 0`) has no
//! dual quaternion and is refused.
//!
//! # Bone palettes
//!
//! Both methods take their bone transforms the same way: one [`BonePalette`], sized once
//! for the skin's joints and filled once per frame from the skinning matrices
//! ([`BonePalette::set_matrices`], the `&[Mat4]` that [`crate::gpu::skinning`] uploads
//! too), then passed by reference to [`linear_blend_skin`], [`dual_quaternion_skin`] and
//! their `_normals` variants. Filling it does the per-joint work of both methods (the
//! affine copy for LBS; the polar split, the dual quaternion and the hemisphere tables
//! for DQS), so the per-vertex kernels read ready-made entries and nothing is converted
//! per vertex or allocated per frame. A palette that only ever feeds LBS is made with
//! [`BonePalette::linear_only`]: it skips the dual quaternion work (and so accepts
//! reflections), and DQS refuses it with an error.

use glam::{Affine3A, DMat3, DMat4, DQuat, DVec3, Mat3A, Mat4, Quat, Vec3, Vec3A, Vec4};
use rayon::prelude::*;

use super::Influences;
use crate::error::{Error, Result};
use crate::linalg::rotation::closest_rotation;

/// Vertices per parallel task: a chunk of the SIMD kernels' lane groups.
const VERTICES_PER_TASK: usize = super::lane_groups::CHUNK;

/// `|S - I|` (largest entry) above which a bone counts as scaled.
const SCALE_TOLERANCE: f32 = 1e-6;

fn check(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what,
            expected,
            got,
        })
    }
}

fn check_common(rest: usize, influences: &Influences, joints: usize, out: usize) -> Result<()> {
    check(
        "rest positions (one per influenced vertex)",
        influences.vertex_count(),
        rest,
    )?;
    check(
        "palette (one entry per joint)",
        influences.joint_count(),
        joints,
    )?;
    check("output positions", rest, out)
}

/// Runs `kernel(first_vertex, out_block, out_normal_block)` over parallel blocks.
fn for_blocks(
    out: &mut [Vec3],
    normals: Option<&mut [Vec3]>,
    kernel: impl Fn(usize, &mut [Vec3], Option<&mut [Vec3]>) + Sync,
) {
    match normals {
        Some(n) => out
            .par_chunks_mut(VERTICES_PER_TASK)
            .zip(n.par_chunks_mut(VERTICES_PER_TASK))
            .enumerate()
            .for_each(|(c, (o, n))| kernel(c * VERTICES_PER_TASK, o, Some(n))),
        None => out
            .par_chunks_mut(VERTICES_PER_TASK)
            .enumerate()
            .for_each(|(c, o)| kernel(c * VERTICES_PER_TASK, o, None)),
    }
}

/// Linear blend skinning of positions: `out[v] = sum_b w_vb M_b rest[v]`.
pub fn linear_blend_skin(
    rest: &[Vec3],
    influences: &Influences,
    palette: &BonePalette,
    out: &mut [Vec3],
) -> Result<()> {
    let palette = palette.affine.as_slice();
    check_common(rest.len(), influences, palette.len(), out.len())?;
    let width = influences.width();
    let (joints, weights) = (influences.joints(), influences.weights());
    #[cfg(target_arch = "x86_64")]
    if let Some(isa) = super::simd::Isa::best() {
        lbs_grouped(isa, rest, influences, palette, out);
        return Ok(());
    }
    for_blocks(out, None, |first, out, _| match width {
        4 => lbs_positions::<4>(first, rest, joints, weights, palette, out),
        8 => lbs_positions::<8>(first, rest, joints, weights, palette, out),
        _ => lbs_positions_any(width, first, rest, joints, weights, palette, out),
    });
    Ok(())
}

/// Walks a chunk in vertex order: each stretch of lane groups, then the range of single
/// vertices after it (chunk-local), so that memory is read front to back once (two
/// passes, groups then singles, ran at half the speed once the mesh left the caches).
#[cfg(target_arch = "x86_64")]
fn for_segments<'a>(
    chunk: super::lane_groups::ChunkGroups<'a>,
    mut segment: impl FnMut(super::lane_groups::ChunkGroups<'a>, Option<std::ops::Range<usize>>),
) {
    let mut groups = chunk.groups;
    for &(start, end) in chunk.singles {
        let before = groups.partition_point(|g| g.first_vertex < start);
        let (these, later) = groups.split_at(before);
        segment(
            super::lane_groups::ChunkGroups {
                groups: these,
                ..chunk
            },
            Some(usize::from(start)..usize::from(end)),
        );
        groups = later;
    }
    segment(super::lane_groups::ChunkGroups { groups, ..chunk }, None);
}

/// Runs `groups_kernel(groups, chunk_rest, chunk_out)` and
/// `singles_kernel(first, rest, joints, weights, out)` (a range of single vertices from
/// global vertex `first`, with their slots) over every chunk, in vertex order.
#[cfg(target_arch = "x86_64")]
fn skin_grouped(
    rest: &[Vec3],
    influences: &Influences,
    out: &mut [Vec3],
    groups_kernel: impl Fn(super::lane_groups::ChunkGroups<'_>, &[Vec3], &mut [Vec3]) + Sync,
    singles_kernel: impl Fn(usize, &[Vec3], &[u32], &[f32], &mut [Vec3]) + Sync,
) {
    let groups = influences.lane_groups();
    let (width, joints, weights) = (
        influences.width(),
        influences.joints(),
        influences.weights(),
    );
    for_blocks(out, None, |first, out, _| {
        let chunk = groups.chunk(first / VERTICES_PER_TASK);
        let chunk_rest = &rest[first..first + out.len()];
        for_segments(chunk, |groups, singles| {
            groups_kernel(groups, chunk_rest, out);
            if let Some(local) = singles {
                let (a, b) = (first + local.start, first + local.end);
                let slots = a * width..b * width;
                let (js, ws) = (&joints[slots.clone()], &weights[slots]);
                singles_kernel(a, &rest[a..b], js, ws, &mut out[local]);
            }
        });
    });
}

/// LBS positions by the SIMD kernels of `isa`: the influences' lane groups and, one at
/// a time, the vertices outside them, in vertex order.
#[cfg(target_arch = "x86_64")]
fn lbs_grouped(
    isa: super::simd::Isa,
    rest: &[Vec3],
    influences: &Influences,
    palette: &[Affine3A],
    out: &mut [Vec3],
) {
    use super::simd::{lbs_chunk, lbs_singles};
    let (width, joints, weights) = (
        influences.width(),
        influences.joints(),
        influences.weights(),
    );
    skin_grouped(
        rest,
        influences,
        out,
        |groups, r, o| lbs_chunk(isa, groups, palette, r, o),
        |first, r, js, ws, o| match width {
            4 => lbs_singles::<4>(isa, r, js, ws, palette, o),
            8 => lbs_singles::<8>(isa, r, js, ws, palette, o),
            _ => lbs_positions_any(width, first, rest, joints, weights, palette, o),
        },
    );
}

/// Rigid DQS positions by the SIMD kernels of `isa`, as [`lbs_grouped`]; the vertices
/// outside groups take the portable loop where the palette has no hemisphere table.
#[cfg(target_arch = "x86_64")]
fn dqs_grouped(
    isa: super::simd::Isa,
    rest: &[Vec3],
    influences: &Influences,
    palette: &BonePalette,
    out: &mut [Vec3],
) {
    use super::simd::{DualTables, Hemispheres, dqs_chunk, dqs_singles};
    let (width, joints, weights) = (
        influences.width(),
        influences.joints(),
        influences.weights(),
    );
    let hemispheres = if !palette.oriented.is_empty() {
        Some(Hemispheres::Oriented {
            oriented: &palette.oriented,
        })
    } else if !palette.signs.is_empty() {
        Some(Hemispheres::Signs {
            packed: &palette.packed,
            signs: &palette.signs,
        })
    } else {
        None
    };
    let bones = palette.len();
    let tables = DualTables {
        real: &palette.real,
        packed: &palette.packed,
        oriented: &palette.oriented,
    };
    skin_grouped(
        rest,
        influences,
        out,
        |groups, r, o| dqs_chunk(isa, groups, tables, r, o),
        |first, r, js, ws, o| match (width, hemispheres) {
            (4, Some(h)) => dqs_singles::<4>(isa, r, js, ws, bones, h, o),
            (8, Some(h)) => dqs_singles::<8>(isa, r, js, ws, bones, h, o),
            _ => dqs_positions_any(width, first, rest, joints, weights, palette, o),
        },
    );
}

/// One block of LBS positions with `K` slots per vertex (the compiler unrolls `K`).
fn lbs_positions<const K: usize>(
    first: usize,
    rest: &[Vec3],
    joints: &[u32],
    weights: &[f32],
    palette: &[Affine3A],
    out: &mut [Vec3],
) {
    let rest = &rest[first..first + out.len()];
    let joints = joints[first * K..(first + out.len()) * K].chunks_exact(K);
    let weights = weights[first * K..(first + out.len()) * K].chunks_exact(K);
    for (((o, &p), js), ws) in out.iter_mut().zip(rest).zip(joints).zip(weights) {
        let mut acc = Vec3A::ZERO;
        for k in 0..K {
            let m = &palette[js[k] as usize];
            let moved = m.matrix3.x_axis * p.x
                + m.matrix3.y_axis * p.y
                + m.matrix3.z_axis * p.z
                + m.translation;
            acc += moved * ws[k];
        }
        *o = acc.into();
    }
}

fn lbs_positions_any(
    width: usize,
    first: usize,
    rest: &[Vec3],
    joints: &[u32],
    weights: &[f32],
    palette: &[Affine3A],
    out: &mut [Vec3],
) {
    for (i, o) in out.iter_mut().enumerate() {
        let v = first + i;
        let p = Vec3A::from(rest[v]);
        let mut acc = Vec3A::ZERO;
        for k in v * width..(v + 1) * width {
            acc += palette[joints[k] as usize].transform_point3a(p) * weights[k];
        }
        *o = acc.into();
    }
}

/// The cofactor matrix `det(A) A^-T` of a 3x3 (see the module documentation).
#[inline]
pub(crate) fn cofactor(a: &Mat3A) -> Mat3A {
    Mat3A::from_cols(
        a.y_axis.cross(a.z_axis),
        a.z_axis.cross(a.x_axis),
        a.x_axis.cross(a.y_axis),
    )
}

/// Linear blend skinning of positions and normals (normals by the cofactor of the
/// blended matrix, normalized; a zero normal stays zero).
pub fn linear_blend_skin_normals(
    rest: &[Vec3],
    rest_normals: &[Vec3],
    influences: &Influences,
    palette: &BonePalette,
    out: &mut [Vec3],
    out_normals: &mut [Vec3],
) -> Result<()> {
    let palette = palette.affine.as_slice();
    check_common(rest.len(), influences, palette.len(), out.len())?;
    check("rest normals", rest.len(), rest_normals.len())?;
    check("output normals", rest.len(), out_normals.len())?;
    let width = influences.width();
    let (joints, weights) = (influences.joints(), influences.weights());
    for_blocks(out, Some(out_normals), |first, out, normals| {
        let Some(normals) = normals else { return };
        for (i, (o, on)) in out.iter_mut().zip(normals.iter_mut()).enumerate() {
            let v = first + i;
            let mut m = Affine3A::ZERO;
            for k in v * width..(v + 1) * width {
                let b = &palette[joints[k] as usize];
                let w = weights[k];
                m.matrix3.x_axis += b.matrix3.x_axis * w;
                m.matrix3.y_axis += b.matrix3.y_axis * w;
                m.matrix3.z_axis += b.matrix3.z_axis * w;
                m.translation += b.translation * w;
            }
            *o = m.transform_point3(rest[v]);
            *on = (cofactor(&m.matrix3) * Vec3A::from(rest_normals[v]))
                .normalize_or_zero()
                .into();
        }
    });
    Ok(())
}

/// The rigid part and the scale/shear of a bone matrix `M = [A | t]`, in f64:
/// `A = R S` with `R` the rotation nearest to `A` (polar decomposition, via
/// [`closest_rotation`]) and `S = R^T A`, so `M x = R (S x) + t` exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoneSplit {
    /// Unit quaternion of `R`.
    pub rotation: DQuat,
    /// The translation `t`.
    pub translation: DVec3,
    /// `S = R^T A` (symmetric positive definite when `det A > 0`).
    pub scale: DMat3,
}

impl BoneSplit {
    /// Splits `matrix` (an affine bone matrix; its last row is ignored).
    ///
    /// Errors: [`Error::NonFinite`] (`what = "bone matrix"`) for a NaN or infinite entry.
    pub fn from_matrix(matrix: Mat4) -> Result<Self> {
        let m = matrix.as_dmat4();
        if !m.is_finite() {
            return Err(Error::NonFinite {
                what: "bone matrix",
                index: 0,
            });
        }
        Ok(Self::from_dmat4(m))
    }

    pub(crate) fn from_dmat4(m: DMat4) -> Self {
        let a = DMat3::from_cols(
            m.x_axis.truncate(),
            m.y_axis.truncate(),
            m.z_axis.truncate(),
        );
        let r = closest_rotation(a);
        BoneSplit {
            rotation: DQuat::from_mat3(&r).normalize(),
            translation: m.w_axis.truncate(),
            scale: r.transpose() * a,
        }
    }

    /// The dual part `d = (t, 0) r / 2` of the unit dual quaternion `r + eps d` of the
    /// rigid part (Kavan et al. 2008).
    pub fn dual(&self) -> DQuat {
        let t = DQuat::from_xyzw(
            self.translation.x,
            self.translation.y,
            self.translation.z,
            0.0,
        );
        t * self.rotation * 0.5
    }
}

/// Renamed to [`BonePalette`], which now feeds both skinning methods.
#[deprecated(since = "0.2.0", note = "renamed to `BonePalette`")]
pub type DualQuatPalette = BonePalette;

/// The per-frame bone transforms of both skinning methods (see the module
/// documentation, "Bone palettes"): each joint's skinning matrix as an affine transform
/// (what linear blend skinning reads) and, unless the palette was made with
/// [`BonePalette::linear_only`], its rigid part as a unit dual quaternion (real and dual
/// parts as `x y z w`) with, for the two-phase method, its symmetric scale/shear factor
/// (what dual quaternion skinning reads). Sized once; updating allocates nothing.
#[derive(Clone, Debug, PartialEq)]
pub struct BonePalette {
    /// `M_b` of every joint (linear blend skinning).
    affine: Vec<Affine3A>,
    /// Whether the dual quaternion form below is kept (empty vectors otherwise).
    dual_quaternions: bool,
    real: Vec<Vec4>,
    dual: Vec<Vec4>,
    scale: Vec<Mat3A>,
    scaled: bool,
    /// `(r, d)` of each bone as eight floats (the SIMD kernels' layout).
    packed: Vec<[f32; 8]>,
    /// `oriented[i * n + j] = sign(r_i . r_j) (r_j, d_j)`: bone `j`'s dual quaternion in
    /// the hemisphere of pivot bone `i`, for palettes of at most
    /// [`ORIENTED_TABLE_BONES`] bones (empty above), so that the SIMD blend loads it
    /// without a sign lookup.
    oriented: Vec<[f32; 8]>,
    /// `signs[i * n + j] = sign(r_i . r_j)`, the same hemispheres as signs only, for
    /// palettes of more than [`ORIENTED_TABLE_BONES`] and at most [`SIGN_TABLE_BONES`]
    /// bones (empty otherwise).
    signs: Vec<f32>,
}

/// Largest palette with a table of hemisphere signs (its size grows as bones^2).
pub(crate) const SIGN_TABLE_BONES: usize = 512;

/// Largest palette with a table of oriented dual quaternions (32 bytes per pair of
/// bones: 512 KiB at 128 bones, rewritten every frame).
pub(crate) const ORIENTED_TABLE_BONES: usize = 128;

impl BonePalette {
    /// A palette of `joints` identity transforms for both methods: [`set_matrices`]
    /// fills the affine form and splits every matrix into its dual quaternion and
    /// scale (a reflection is then an error).
    ///
    /// [`set_matrices`]: BonePalette::set_matrices
    pub fn new(joints: usize) -> Self {
        let mut packed = [0.0f32; 8];
        packed[3] = 1.0;
        BonePalette {
            affine: vec![Affine3A::IDENTITY; joints],
            dual_quaternions: true,
            real: vec![Vec4::W; joints],
            dual: vec![Vec4::ZERO; joints],
            scale: vec![Mat3A::IDENTITY; joints],
            scaled: false,
            packed: vec![packed; joints],
            oriented: if joints <= ORIENTED_TABLE_BONES {
                vec![packed; joints * joints]
            } else {
                Vec::new()
            },
            signs: if joints > ORIENTED_TABLE_BONES && joints <= SIGN_TABLE_BONES {
                vec![1.0; joints * joints]
            } else {
                Vec::new()
            },
        }
    }

    /// A palette of `joints` identity transforms for linear blend skinning only: it keeps
    /// no dual quaternions, so [`BonePalette::set_matrices`] costs a copy per joint and
    /// accepts any affine matrix (reflections included), and [`dual_quaternion_skin`]
    /// refuses it.
    pub fn linear_only(joints: usize) -> Self {
        BonePalette {
            affine: vec![Affine3A::IDENTITY; joints],
            dual_quaternions: false,
            real: Vec::new(),
            dual: Vec::new(),
            scale: Vec::new(),
            scaled: false,
            packed: Vec::new(),
            oriented: Vec::new(),
            signs: Vec::new(),
        }
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.affine.len()
    }

    /// Whether the palette has no joints.
    pub fn is_empty(&self) -> bool {
        self.affine.is_empty()
    }

    /// Whether the palette keeps the dual quaternion form (made by [`BonePalette::new`],
    /// not [`BonePalette::linear_only`]).
    pub fn has_dual_quaternions(&self) -> bool {
        self.dual_quaternions
    }

    /// The skinning matrices as affine transforms (what linear blend skinning blends).
    pub fn affine(&self) -> &[Affine3A] {
        &self.affine
    }

    /// Whether any joint has scale or shear (the two-phase path runs).
    pub fn is_scaled(&self) -> bool {
        self.scaled
    }

    /// Sets joint `b` to the rigid motion `x -> rotation * x + translation` (the
    /// rotation normalized).
    pub fn set_rigid(&mut self, b: usize, rotation: Quat, translation: Vec3) -> Result<()> {
        let len = self.affine.len();
        if b >= len {
            return Err(Error::invalid_parameter(
                "joint",
                format!("joint {b} is out of range ({len} joints)"),
            ));
        }
        let q = rotation.normalize();
        if !q.is_finite() || !translation.is_finite() {
            return Err(Error::NonFinite {
                what: "bone transform",
                index: b,
            });
        }
        self.affine[b] = Affine3A::from_rotation_translation(q, translation);
        if self.dual_quaternions {
            self.set_dual(b, q, translation);
        }
        Ok(())
    }

    /// The dual quaternion form of joint `b` (in range) from the unit quaternion `q` and
    /// the translation, with the hemisphere tables.
    fn set_dual(&mut self, b: usize, q: Quat, translation: Vec3) {
        let len = self.real.len();
        let (r, d, s) = (&mut self.real[b], &mut self.dual[b], &mut self.scale[b]);
        let t = Quat::from_xyzw(translation.x, translation.y, translation.z, 0.0);
        *r = Vec4::from(q);
        *d = Vec4::from(t * q) * 0.5;
        *s = Mat3A::IDENTITY;
        let (r, d) = (*r, *d);
        self.packed[b][..4].copy_from_slice(&r.to_array());
        self.packed[b][4..].copy_from_slice(&d.to_array());
        if !self.oriented.is_empty() {
            let mine = self.packed[b];
            for (j, other) in self.real.iter().enumerate() {
                let sign = if other.dot(r) < 0.0 { -1.0 } else { 1.0 };
                self.oriented[b * len + j] = self.packed[j].map(|v| sign * v);
                self.oriented[j * len + b] = mine.map(|v| sign * v);
            }
        }
        if !self.signs.is_empty() {
            for (j, other) in self.real.iter().enumerate() {
                let sign = if other.dot(r) < 0.0 { -1.0 } else { 1.0 };
                self.signs[b * len + j] = sign;
                self.signs[j * len + b] = sign;
            }
        }
    }

    /// Sets every joint from its skinning matrix (affine; the last row is ignored): the
    /// affine form, and unless the palette is [`BonePalette::linear_only`] the dual
    /// quaternion of its rigid part with scale and shear split off for the two-phase
    /// method. Allocation-free; the per-joint work is done here, once per frame, never
    /// per vertex.
    ///
    /// Errors: the wrong number of matrices, non-finite entries, and (with the dual
    /// quaternion form) a matrix with a reflection or a singular 3x3 part.
    pub fn set_matrices(&mut self, matrices: &[Mat4]) -> Result<()> {
        check("skinning matrices", self.affine.len(), matrices.len())?;
        self.scaled = false;
        for (b, m) in matrices.iter().enumerate() {
            if !m.is_finite() {
                return Err(Error::NonFinite {
                    what: "skinning matrix",
                    index: b,
                });
            }
            self.affine[b] = Affine3A::from_mat4(*m);
            if !self.dual_quaternions {
                continue;
            }
            let split = BoneSplit::from_matrix(*m)?;
            let det = split.scale.determinant();
            if det <= 0.0 || !det.is_finite() {
                return Err(Error::invalid_parameter(
                    "skinning matrices",
                    format!(
                        "joint {b}: the 3x3 part has determinant {det}; dual quaternions cannot represent a reflection or a collapse (use linear blend skinning)"
                    ),
                ));
            }
            let (q, t) = (
                split.rotation.as_quat().normalize(),
                split.translation.as_vec3(),
            );
            if !q.is_finite() || !t.is_finite() {
                return Err(Error::NonFinite {
                    what: "bone transform",
                    index: b,
                });
            }
            self.set_dual(b, q, t);
            // Symmetrize: the polar factor is symmetric up to rounding.
            let s = Mat3A::from(((split.scale + split.scale.transpose()) * 0.5).as_mat3());
            let deviation = (s - Mat3A::IDENTITY)
                .to_cols_array()
                .iter()
                .fold(0.0f32, |acc, x| acc.max(x.abs()));
            if deviation > SCALE_TOLERANCE {
                self.scaled = true;
            }
            self.scale[b] = s;
        }
        Ok(())
    }

    /// An error unless the palette keeps the dual quaternion form.
    fn check_dual_quaternions(&self) -> Result<()> {
        if self.dual_quaternions {
            Ok(())
        } else {
            Err(Error::invalid_parameter(
                "palette",
                "made with BonePalette::linear_only, it keeps no dual quaternions; make it with BonePalette::new for dual quaternion skinning",
            ))
        }
    }

    /// Sets every joint from its skinning matrix.
    #[deprecated(since = "0.2.0", note = "renamed to `set_matrices`")]
    pub fn set_from_matrices(&mut self, matrices: &[Mat4]) -> Result<()> {
        self.set_matrices(matrices)
    }
}

/// The hemisphere pivot of a vertex: its lowest-numbered joint of non-zero weight (its
/// first slot's joint if none has one), as on the f64 path.
#[inline]
pub(crate) fn pivot_joint(joints: &[u32], weights: &[f32]) -> usize {
    let lowest = joints
        .iter()
        .zip(weights)
        .filter(|&(_, &w)| w != 0.0)
        .map(|(&j, _)| j)
        .min();
    lowest.or(joints.first().copied()).unwrap_or(0) as usize
}

/// The blended, normalized dual quaternion of one vertex and (two-phase) its blended
/// scale matrix.
#[inline]
fn blend_dual(
    joints: &[u32],
    weights: &[f32],
    palette: &BonePalette,
    scaled: bool,
) -> (Vec4, Vec4, Mat3A) {
    let pivot = palette.real[pivot_joint(joints, weights)];
    let mut real = Vec4::ZERO;
    let mut dual = Vec4::ZERO;
    let mut scale = Mat3A::ZERO;
    for (&j, &w) in joints.iter().zip(weights) {
        let j = j as usize;
        let r = palette.real[j];
        let s = if r.dot(pivot) < 0.0 { -w } else { w };
        real += r * s;
        dual += palette.dual[j] * s;
        if scaled {
            let m = &palette.scale[j];
            scale.x_axis += m.x_axis * w;
            scale.y_axis += m.y_axis * w;
            scale.z_axis += m.z_axis * w;
        }
    }
    let inv = real.length_recip();
    (real * inv, dual * inv, scale)
}

/// Applies the unit dual quaternion `(r, d)` to a point.
#[inline]
fn dual_apply(r: Vec4, d: Vec4, p: Vec3A) -> Vec3A {
    let rv = Vec3A::from_vec4(r);
    let dv = Vec3A::from_vec4(d);
    let rotated = p + 2.0 * rv.cross(rv.cross(p) + r.w * p);
    rotated + 2.0 * (r.w * dv - d.w * rv + rv.cross(dv))
}

/// Rotates a vector by the real part `r` of a unit dual quaternion.
#[inline]
fn rotate(r: Vec4, n: Vec3A) -> Vec3A {
    let rv = Vec3A::from_vec4(r);
    n + 2.0 * rv.cross(rv.cross(n) + r.w * n)
}

/// Dual quaternion skinning of positions (see the module documentation).
pub fn dual_quaternion_skin(
    rest: &[Vec3],
    influences: &Influences,
    palette: &BonePalette,
    out: &mut [Vec3],
) -> Result<()> {
    palette.check_dual_quaternions()?;
    check_common(rest.len(), influences, palette.len(), out.len())?;
    let width = influences.width();
    let (joints, weights) = (influences.joints(), influences.weights());
    let scaled = palette.scaled;
    #[cfg(target_arch = "x86_64")]
    if let Some(isa) = super::simd::Isa::best()
        && !scaled
    {
        dqs_grouped(isa, rest, influences, palette, out);
        return Ok(());
    }
    for_blocks(out, None, |first, out, _| match (width, scaled) {
        (4, false) => dqs_positions::<4>(first, rest, joints, weights, palette, out),
        (8, false) => dqs_positions::<8>(first, rest, joints, weights, palette, out),
        (_, false) => dqs_positions_any(width, first, rest, joints, weights, palette, out),
        (_, true) => {
            for (i, o) in out.iter_mut().enumerate() {
                let v = first + i;
                let range = v * width..(v + 1) * width;
                let (r, d, s) = blend_dual(&joints[range.clone()], &weights[range], palette, true);
                *o = dual_apply(r, d, s * Vec3A::from(rest[v])).into();
            }
        }
    });
    Ok(())
}

/// Rigid DQS positions of the vertices `first..first + out.len()`, any width.
fn dqs_positions_any(
    width: usize,
    first: usize,
    rest: &[Vec3],
    joints: &[u32],
    weights: &[f32],
    palette: &BonePalette,
    out: &mut [Vec3],
) {
    for (i, o) in out.iter_mut().enumerate() {
        let v = first + i;
        let range = v * width..(v + 1) * width;
        let (r, d, _) = blend_dual(&joints[range.clone()], &weights[range], palette, false);
        *o = dual_apply(r, d, Vec3A::from(rest[v])).into();
    }
}

/// One block of rigid DQS positions with `K` slots per vertex.
fn dqs_positions<const K: usize>(
    first: usize,
    rest: &[Vec3],
    joints: &[u32],
    weights: &[f32],
    palette: &BonePalette,
    out: &mut [Vec3],
) {
    let rest = &rest[first..first + out.len()];
    let joints = joints[first * K..(first + out.len()) * K].chunks_exact(K);
    let weights = weights[first * K..(first + out.len()) * K].chunks_exact(K);
    for (((o, &p), js), ws) in out.iter_mut().zip(rest).zip(joints).zip(weights) {
        let pivot = palette.real[pivot_joint(js, ws)];
        let mut real = Vec4::ZERO;
        let mut dual = Vec4::ZERO;
        for k in 0..K {
            let j = js[k] as usize;
            let r = palette.real[j];
            let s = if r.dot(pivot) < 0.0 { -ws[k] } else { ws[k] };
            real += r * s;
            dual += palette.dual[j] * s;
        }
        let inv = real.length_recip();
        *o = dual_apply(real * inv, dual * inv, Vec3A::from(p)).into();
    }
}

/// Dual quaternion skinning of positions and normals (normals: through the cofactor of
/// the blended scale matrix in the two-phase case, then rotated; normalized).
pub fn dual_quaternion_skin_normals(
    rest: &[Vec3],
    rest_normals: &[Vec3],
    influences: &Influences,
    palette: &BonePalette,
    out: &mut [Vec3],
    out_normals: &mut [Vec3],
) -> Result<()> {
    palette.check_dual_quaternions()?;
    check_common(rest.len(), influences, palette.len(), out.len())?;
    check("rest normals", rest.len(), rest_normals.len())?;
    check("output normals", rest.len(), out_normals.len())?;
    let width = influences.width();
    let (joints, weights) = (influences.joints(), influences.weights());
    let scaled = palette.scaled;
    for_blocks(out, Some(out_normals), |first, out, normals| {
        let Some(normals) = normals else { return };
        for (i, (o, on)) in out.iter_mut().zip(normals.iter_mut()).enumerate() {
            let v = first + i;
            let range = v * width..(v + 1) * width;
            let (r, d, s) = blend_dual(&joints[range.clone()], &weights[range], palette, scaled);
            let (p, n) = (Vec3A::from(rest[v]), Vec3A::from(rest_normals[v]));
            let (p, n) = if scaled {
                (s * p, cofactor(&s) * n)
            } else {
                (p, n)
            };
            *o = dual_apply(r, d, p).into();
            *on = rotate(r, n).normalize_or_zero().into();
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::{self, BoneTransform, SkinWeights};
    use glam::{DQuat, DVec3};
    use sinew_geometry::io::gltf_skin::RawInfluences;

    /// A deterministic pseudo-random stream in [0, 1).
    fn stream(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn fixture(width: usize) -> (Vec<DVec3>, SkinWeights, Vec<BoneTransform>) {
        let mut rnd = stream(7);
        let (n, bones) = (300, 70);
        let rest: Vec<DVec3> = (0..n)
            .map(|_| DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5))
            .collect();
        let mut dense = vec![0.0; n * bones];
        for v in 0..n {
            let count = 1 + v % width;
            for k in 0..count {
                dense[v * bones + (v * 7 + k * 13) % bones] += rnd() + 0.05;
            }
            let sum: f64 = dense[v * bones..(v + 1) * bones].iter().sum();
            dense[v * bones..(v + 1) * bones]
                .iter_mut()
                .for_each(|w| *w /= sum);
        }
        let weights = SkinWeights::from_dense(n, bones, &dense).unwrap();
        let transforms = (0..bones)
            .map(|_| BoneTransform {
                rotation: DQuat::from_axis_angle(
                    DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5).normalize(),
                    // Below 1.2 rad every pair of bone quaternions has a positive dot
                    // product, so the hemisphere signs are all +1.
                    1.2 * rnd(),
                ),
                translation: DVec3::new(rnd(), rnd(), rnd()) - 0.5,
            })
            .collect();
        (rest, weights, transforms)
    }

    fn affine(b: &BoneTransform) -> Affine3A {
        Affine3A::from_rotation_translation(b.rotation.as_quat(), b.translation.as_vec3())
    }

    /// A linear-only palette holding exactly `affine` (the round trip through `Mat4`
    /// copies the columns).
    fn lbs_palette(affine: &[Affine3A]) -> BonePalette {
        let mut palette = BonePalette::linear_only(affine.len());
        let matrices: Vec<Mat4> = affine.iter().map(|a| Mat4::from(*a)).collect();
        palette.set_matrices(&matrices).unwrap();
        assert_eq!(palette.affine(), affine);
        palette
    }

    /// The f32 kernels (every width path) agree with the f64 reference path.
    #[test]
    fn f32_paths_match_the_f64_reference() {
        for width in [3, 4, 8] {
            let (rest, weights, bones) = fixture(width);
            let influences = Influences::from_sparse(&weights, width).unwrap();
            let rest32: Vec<Vec3> = rest.iter().map(|p| p.as_vec3()).collect();
            let palette: Vec<Affine3A> = bones.iter().map(affine).collect();
            let mut dq = BonePalette::new(bones.len());
            let matrices: Vec<Mat4> = palette.iter().map(|a| Mat4::from(*a)).collect();
            dq.set_matrices(&matrices).unwrap();
            assert!(!dq.is_scaled());
            let mut expected = vec![DVec3::ZERO; rest.len()];
            let mut out = vec![Vec3::ZERO; rest.len()];
            let normals = vec![Vec3::Y; rest.len()];
            let mut out_n = vec![Vec3::ZERO; rest.len()];
            let mut out2 = vec![Vec3::ZERO; rest.len()];
            rig::linear_blend(&rest, &weights, &bones, &mut expected).unwrap();
            linear_blend_skin(&rest32, &influences, &lbs_palette(&palette), &mut out).unwrap();
            linear_blend_skin_normals(
                &rest32,
                &normals,
                &influences,
                &lbs_palette(&palette),
                &mut out2,
                &mut out_n,
            )
            .unwrap();
            for ((e, o), o2) in expected.iter().zip(&out).zip(&out2) {
                assert!((e.as_vec3() - *o).length() < 2e-6, "LBS width {width}");
                assert!((*o - *o2).length() < 2e-6);
            }
            rig::dual_quaternion(&rest, &weights, &bones, &mut expected).unwrap();
            dual_quaternion_skin(&rest32, &influences, &dq, &mut out).unwrap();
            dual_quaternion_skin_normals(
                &rest32,
                &normals,
                &influences,
                &dq,
                &mut out2,
                &mut out_n,
            )
            .unwrap();
            for ((e, o), o2) in expected.iter().zip(&out).zip(&out2) {
                assert!((e.as_vec3() - *o).length() < 2e-6, "DQS width {width}");
                assert!((*o - *o2).length() < 2e-6);
            }
        }
    }

    /// One rigid bone: normals rotate exactly; a scaled bone's normals follow the inverse
    /// transpose; two-phase DQS reproduces a scaled single-bone transform exactly.
    #[test]
    fn normals_and_two_phase_scale() {
        let w = SkinWeights::from_dense(2, 1, &[1.0, 1.0]).unwrap();
        let influences = Influences::from_sparse(&w, 1).unwrap();
        let rest = [Vec3::new(0.3, -0.2, 0.5), Vec3::new(-1.0, 0.4, 0.1)];
        let normals = [Vec3::new(1.0, 1.0, 0.0).normalize(), Vec3::Z];
        let m = Mat4::from_scale_rotation_translation(
            Vec3::new(2.0, 0.5, 1.0),
            Quat::from_rotation_y(0.7),
            Vec3::new(0.1, 0.2, 0.3),
        );
        let palette = [Affine3A::from_mat4(m)];
        let (mut p, mut n) = ([Vec3::ZERO; 2], [Vec3::ZERO; 2]);
        let lbs = lbs_palette(&palette);
        linear_blend_skin_normals(&rest, &normals, &influences, &lbs, &mut p, &mut n).unwrap();
        let normal_matrix = glam::Mat3::from_mat4(m).inverse().transpose();
        for i in 0..2 {
            assert!((p[i] - m.transform_point3(rest[i])).length() < 1e-6);
            assert!((n[i] - (normal_matrix * normals[i]).normalize()).length() < 1e-6);
        }
        let mut dq = BonePalette::new(1);
        dq.set_matrices(&[m]).unwrap();
        assert!(dq.is_scaled());
        let (mut p2, mut n2) = ([Vec3::ZERO; 2], [Vec3::ZERO; 2]);
        dual_quaternion_skin_normals(&rest, &normals, &influences, &dq, &mut p2, &mut n2).unwrap();
        for i in 0..2 {
            assert!((p2[i] - p[i]).length() < 1e-5, "{:?} {:?}", p2[i], p[i]);
            assert!((n2[i] - n[i]).length() < 1e-5);
        }
        // A reflection is refused.
        let mirror = Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
        assert!(dq.set_matrices(&[mirror]).is_err());
        assert!(dq.set_matrices(&[Mat4::NAN]).is_err());
    }

    /// Three bones where the pivot matters: bone 1 turned by +160 degrees about z, bone 2
    /// by -160 degrees, bone 0 not at all. Bone 1's and bone 2's quaternions are 160
    /// degrees apart (dot product `cos 160`), each 80 degrees from bone 0's. With the
    /// lowest joint (0) as pivot nothing is flipped; with the strongest (1) bone 2 would
    /// be. Every path (f64 from dense weights and from the f32 influences, the dispatched
    /// f32 kernels on a pair of lane groups and on five vertices alone, the portable f32
    /// loop) takes the lowest joint and gives the closed form.
    #[test]
    fn the_pivot_is_the_lowest_joint_on_every_path() {
        let turn = |deg: f64| DQuat::from_rotation_z(deg.to_radians());
        let bones = [
            BoneTransform::IDENTITY,
            BoneTransform {
                rotation: turn(160.0),
                translation: DVec3::new(0.1, 0.0, 0.0),
            },
            BoneTransform {
                rotation: turn(-160.0),
                translation: DVec3::new(0.0, 0.2, 0.0),
            },
        ];
        let n = 21;
        let rest: Vec<DVec3> = (0..n)
            .map(|v| DVec3::new(1.0 + 0.05 * v as f64, 0.3, -0.2))
            .collect();
        let (w0, w1, w2) = (0.2, 0.5, 0.3);
        let dense: Vec<f64> = (0..n).flat_map(|_| [w0, w1, w2]).collect();
        let weights = SkinWeights::from_dense(n, 3, &dense).unwrap();
        // Closed form: blend the dual quaternions with the (signed) weights, normalize,
        // apply `x -> r x r* + t` with `t = 2 d r*`.
        let closed_form = |signed: [f64; 3], p: DVec3| {
            let zero = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
            let (mut r, mut d) = (zero, zero);
            for (b, w) in bones.iter().zip(signed) {
                let t = DQuat::from_xyzw(b.translation.x, b.translation.y, b.translation.z, 0.0);
                r += b.rotation * w;
                d += t * b.rotation * (0.5 * w);
            }
            let inv = 1.0 / r.length();
            let (r, d) = (r * inv, d * inv);
            let t = d * r.conjugate() * 2.0;
            r * p + DVec3::new(t.x, t.y, t.z)
        };
        // Pivot 0 flips nothing: q0 . q1 = q0 . q2 = cos 80 > 0.
        let expected: Vec<DVec3> = rest.iter().map(|&p| closed_form([w0, w1, w2], p)).collect();
        let mut f64_out = vec![DVec3::ZERO; n];
        rig::dual_quaternion(&rest, &weights, &bones, &mut f64_out).unwrap();
        let influences = Influences::from_sparse(&weights, 4).unwrap();
        assert_eq!(
            influences.vertex(0).unwrap().0[0],
            1,
            "slot 0 is the strongest"
        );
        let rest32: Vec<Vec3> = rest.iter().map(|p| p.as_vec3()).collect();
        let mut dq = BonePalette::new(3);
        for (j, b) in bones.iter().enumerate() {
            dq.set_rigid(j, b.rotation.as_quat(), b.translation.as_vec3())
                .unwrap();
        }
        // Sparse weights made back from the (strongest-first) influences.
        let mut round_trip = vec![DVec3::ZERO; n];
        let again = SkinWeights::from_influences(&influences);
        rig::dual_quaternion(&rest, &again, &bones, &mut round_trip).unwrap();
        let mut dispatched = vec![Vec3::NAN; n];
        dual_quaternion_skin(&rest32, &influences, &dq, &mut dispatched).unwrap();
        let mut portable = vec![Vec3::NAN; n];
        let (j, w) = (influences.joints(), influences.weights());
        dqs_positions::<4>(0, &rest32, j, w, &dq, &mut portable);
        for v in 0..n {
            let e = expected[v];
            assert!((f64_out[v] - e).length() < 1e-12, "f64 {v}");
            assert!(
                (round_trip[v] - e).length() < 1e-6,
                "f64 from influences {v}"
            );
            assert!(
                (dispatched[v].as_dvec3() - e).length() < 1e-5,
                "dispatched {v}"
            );
            assert!((portable[v].as_dvec3() - e).length() < 1e-5, "portable {v}");
        }
        // The pivot matters here: pivot 1 (the strongest) would flip bone 2.
        let flipped = closed_form([w0, w1, -w2], rest[0]);
        assert!((flipped - expected[0]).length() > 0.1);
    }

    /// Two bones whose quaternions lie in opposite hemispheres (+0.2 rad about z, and
    /// -0.2 rad written as a 2 pi - 0.2 rad rotation, `w < 0`): a vertex weighted half
    /// and half must not move. Without the hemisphere alignment the blend would turn it
    /// by 180 degrees. Checked on the dispatched path (16 vertices in lane groups, 5
    /// alone) with the oriented table (4 bones), the sign table (130 bones) and no table
    /// (600 bones), and on the portable loops.
    #[test]
    fn opposite_hemispheres_are_aligned_on_every_path() {
        for (bones, (a, b)) in [
            (4usize, (1usize, 2usize)),
            (130, (100, 129)),
            (600, (100, 599)),
        ] {
            let n = 21;
            let rest: Vec<Vec3> = (0..n)
                .map(|v| Vec3::new(1.0 + 0.1 * v as f32, 0.5, -0.2))
                .collect();
            let mut dense = vec![0.0; n * bones];
            for v in 0..n {
                dense[v * bones + a] = 0.5;
                dense[v * bones + b] = 0.5;
            }
            let weights = SkinWeights::from_dense(n, bones, &dense).unwrap();
            let influences = Influences::from_sparse(&weights, 4).unwrap();
            let mut dq = BonePalette::new(bones);
            let tau = std::f32::consts::TAU;
            let minus = Quat::from_axis_angle(Vec3::Z, tau - 0.2);
            assert!(minus.w < 0.0);
            dq.set_rigid(a, Quat::from_axis_angle(Vec3::Z, 0.2), Vec3::ZERO)
                .unwrap();
            dq.set_rigid(b, minus, Vec3::ZERO).unwrap();
            let mut dispatched = vec![Vec3::NAN; n];
            dual_quaternion_skin(&rest, &influences, &dq, &mut dispatched).unwrap();
            let mut portable = vec![Vec3::NAN; n];
            let (j, w) = (influences.joints(), influences.weights());
            dqs_positions::<4>(0, &rest, j, w, &dq, &mut portable);
            for ((p, d), q) in rest.iter().zip(&dispatched).zip(&portable) {
                assert!((*d - *p).length() < 1e-5, "{bones} bones: {d:?} for {p:?}");
                assert!((*q - *p).length() < 1e-5, "{bones} bones: {q:?} for {p:?}");
            }
        }
    }

    /// Influences of `n` vertices whose joints run along a chain of `bones` bones in
    /// blocks (as on a character, so that vertices share their joints); in the second
    /// half every seventh vertex has joints of its own, and a slot of zero weight comes
    /// now and then.
    fn chain_influences(n: usize, width: usize, bones: usize) -> Influences {
        let mut rnd = stream(n as u64 + width as u64);
        let (mut joints, mut weights) = (Vec::new(), Vec::new());
        for v in 0..n {
            let base = v * bones / n;
            for k in 0..width {
                // The first half in runs (full groups and pairs of them).
                let j = if v % 7 == 3 && v > n / 2 {
                    (v * 5 + k * 11) % bones
                } else {
                    (base + k) % bones
                };
                joints.push(j as u32);
                let unused = (v + k) % 9 == 8 && v > n / 2;
                weights.push(if unused { 0.0 } else { rnd() as f32 + 0.05 });
            }
        }
        let raw = RawInfluences {
            slots: width,
            joints,
            weights,
        };
        Influences::from_raw(&raw, bones).unwrap().0
    }

    /// The portable per-vertex loops (used where AVX2/FMA are missing) equal the
    /// dispatching entry points (the grouped SIMD kernels where available): widths 1 to
    /// 9, scattered and shared joints, full and partial groups over several chunks.
    #[test]
    fn portable_and_dispatched_kernels_agree() {
        let mut rnd = stream(3);
        let bones = 40;
        let palette: Vec<Affine3A> = (0..bones)
            .map(|_| {
                Affine3A::from_rotation_translation(
                    Quat::from_axis_angle(
                        Vec3::new(rnd() as f32, rnd() as f32, rnd() as f32 + 0.1).normalize(),
                        3.0 * rnd() as f32,
                    ),
                    Vec3::new(rnd() as f32, rnd() as f32, rnd() as f32),
                )
            })
            .collect();
        let matrices: Vec<Mat4> = palette.iter().map(|a| Mat4::from(*a)).collect();
        let mut dq = BonePalette::new(bones);
        dq.set_matrices(&matrices).unwrap();
        for (n, width) in [
            (300, 1),
            (VERTICES_PER_TASK + 333, 3),
            (2 * VERTICES_PER_TASK + 5, 4),
            (1000, 8),
            (517, 9),
        ] {
            let influences = chain_influences(n, width, bones);
            let rest: Vec<Vec3> = (0..n)
                .map(|_| Vec3::new(rnd() as f32, rnd() as f32, rnd() as f32) - 0.5)
                .collect();
            let (j, w) = (influences.joints(), influences.weights());
            let (mut a, mut b) = (vec![Vec3::NAN; n], vec![Vec3::NAN; n]);
            linear_blend_skin(&rest, &influences, &lbs_palette(&palette), &mut a).unwrap();
            lbs_positions_any(width, 0, &rest, j, w, &palette, &mut b);
            let close =
                |a: &[Vec3], b: &[Vec3]| a.iter().zip(b).all(|(x, y)| (*x - *y).length() < 2e-6);
            assert!(close(&a, &b), "LBS, {n} vertices of width {width}");
            // Every instruction set of this CPU, not only the widest.
            #[cfg(target_arch = "x86_64")]
            for isa in crate::rig::simd::Isa::available() {
                let mut c = vec![Vec3::NAN; n];
                lbs_grouped(isa, &rest, &influences, &palette, &mut c);
                assert!(
                    close(&c, &b),
                    "LBS on {isa:?}, {n} vertices of width {width}"
                );
                dqs_grouped(isa, &rest, &influences, &dq, &mut c);
                let mut portable = vec![Vec3::NAN; n];
                for (v, out) in portable.iter_mut().enumerate() {
                    let range = v * width..(v + 1) * width;
                    let (r, d, _) = blend_dual(&j[range.clone()], &w[range], &dq, false);
                    *out = dual_apply(r, d, Vec3A::from(rest[v])).into();
                }
                assert!(
                    close(&c, &portable),
                    "DQS on {isa:?}, {n} vertices of width {width}"
                );
            }
            if width == 4 || width == 8 {
                match width {
                    4 => lbs_positions::<4>(0, &rest, j, w, &palette, &mut b),
                    _ => lbs_positions::<8>(0, &rest, j, w, &palette, &mut b),
                }
                assert!(close(&a, &b));
            }
            dual_quaternion_skin(&rest, &influences, &dq, &mut a).unwrap();
            for (v, out) in b.iter_mut().enumerate() {
                let range = v * width..(v + 1) * width;
                let (r, d, _) = blend_dual(&j[range.clone()], &w[range], &dq, false);
                *out = dual_apply(r, d, Vec3A::from(rest[v])).into();
            }
            assert!(close(&a, &b), "DQS, {n} vertices of width {width}");
            if width == 4 || width == 8 {
                match width {
                    4 => dqs_positions::<4>(0, &rest, j, w, &dq, &mut b),
                    _ => dqs_positions::<8>(0, &rest, j, w, &dq, &mut b),
                }
                assert!(close(&a, &b));
            }
        }
    }

    #[test]
    fn size_mismatches_are_errors() {
        let w = SkinWeights::from_dense(2, 2, &[1.0, 0.0, 0.5, 0.5]).unwrap();
        let influences = Influences::from_sparse(&w, 2).unwrap();
        let rest = [Vec3::ZERO; 2];
        let mut out = [Vec3::ZERO; 2];
        let one = BonePalette::linear_only(1);
        assert!(linear_blend_skin(&rest, &influences, &one, &mut out).is_err());
        assert!(
            linear_blend_skin(&rest[..1], &influences, &BonePalette::new(2), &mut out).is_err()
        );
        let dq = BonePalette::new(3);
        assert!(dual_quaternion_skin(&rest, &influences, &dq, &mut out).is_err());
    }

    /// One palette type for both methods: a linear-only palette takes a mirror and is
    /// refused by DQS; a full one refuses the mirror; both hold the same affine form.
    #[test]
    fn one_palette_for_both_methods() {
        let w = SkinWeights::from_dense(1, 1, &[1.0]).unwrap();
        let influences = Influences::from_sparse(&w, 1).unwrap();
        let rest = [Vec3::new(0.3, -0.2, 0.5)];
        let mut out = [Vec3::ZERO];
        let mirror = Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
        let mut linear = BonePalette::linear_only(1);
        assert!(!linear.has_dual_quaternions());
        linear.set_matrices(&[mirror]).unwrap();
        linear_blend_skin(&rest, &influences, &linear, &mut out).unwrap();
        assert!((out[0] - Vec3::new(-0.3, -0.2, 0.5)).length() < 1e-6);
        assert!(dual_quaternion_skin(&rest, &influences, &linear, &mut out).is_err());
        let mut both = BonePalette::new(1);
        assert!(both.set_matrices(&[mirror]).is_err());
        let m = Mat4::from_rotation_translation(Quat::from_rotation_z(0.4), Vec3::X);
        both.set_matrices(&[m]).unwrap();
        linear.set_matrices(&[m]).unwrap();
        assert_eq!(both.affine(), linear.affine());
        assert!(linear.set_matrices(&[Mat4::NAN]).is_err());
    }
}
