//! SIMD skinning kernels for x86-64, chosen at run time (`is_x86_feature_detected!`,
//! see [`Isa`]); [`super::skinning`] falls back to its portable per-vertex loops
//! elsewhere (other CPUs, wasm).
//!
//! The group kernels skin one [`LaneGroup`] at a time: eight consecutive vertices that
//! share their joints (see [`super::lane_groups`]), one per lane of a 256-bit register
//! (AVX2 and FMA), with the rest points transposed into `x`, `y` and `z` registers. With
//! AVX-512F, two paired groups (sixteen vertices) share one 512-bit register. The slot
//! loops and the dual quaternion motion are written once, as macros over the vector
//! operations of [`v8`] and [`v16`]. The vertices outside groups go through per-vertex
//! kernels (at the end of this file), which blend each vertex's palette entries.
//!
//! # Linear blend skinning
//!
//! Per slot `s` of joint `j`, the bone's twelve matrix entries are broadcast and applied
//! to the lanes' points, and the result is accumulated with the slot's weights:
//! `x' += w_s (A_j x + t_j)`: twelve fused multiply-adds per slot for eight (sixteen)
//! vertices, and no per-vertex load of the palette.
//!
//! # Dual quaternion skinning
//!
//! Per slot, the bone's dual quaternion `(r_j, d_j)` is flipped into the pivot's
//! hemisphere (`sign(r_pivot . r_j)`, one dot product per slot of the group; the pivot is
//! the group's first, lowest-numbered joint) and its eight components are accumulated
//! with the slot's weights. The rigid motion of the blend is then applied to the lanes'
//! points. The formula is quadratic in `(r, d)`, so instead of normalizing by `|r|` the
//! quadratic terms are divided by `|r|^2`:
//! `p' = p + 2 / |r|^2 (r_v x (r_v x p + r_w p) + r_w d_v - d_w r_v + r_v x d_v)`.

#![allow(unsafe_code)]

use std::arch::x86_64::*;

use glam::{Affine3A, Vec3, Vec3A, Vec4};

use super::lane_groups::{ChunkGroups, LANES, LaneGroup};

/// Whether the CPU has AVX2 and FMA (cached by the standard library); other modules'
/// AVX2 kernels ask the same.
#[inline]
pub(crate) fn available() -> bool {
    is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
}

/// An instruction set the kernels run on; a value exists only where the CPU has it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Isa(Level);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Level {
    /// AVX2 and FMA: one group (eight vertices) per register.
    Avx2,
    /// AVX-512F as well: two paired groups (sixteen vertices) per register.
    Avx512,
}

impl Isa {
    /// The widest instruction set of this CPU that the kernels use (detection is cached
    /// by the standard library), or `None` without AVX2 and FMA.
    #[inline]
    pub(crate) fn best() -> Option<Isa> {
        Isa::available().last()
    }

    /// Every instruction set of this CPU that the kernels use, narrowest first.
    pub(crate) fn available() -> impl DoubleEndedIterator<Item = Isa> {
        let avx2 = available();
        let avx512 = avx2 && is_x86_feature_detected!("avx512f");
        [(avx2, Level::Avx2), (avx512, Level::Avx512)]
            .into_iter()
            .filter(|&(has, _)| has)
            .map(|(_, level)| Isa(level))
    }
}

/// Eight consecutive points (24 floats, three 256-bit loads) as the lanes of `x`, `y`
/// and `z`: the 128-bit halves are regrouped so that each half holds four whole points
/// `(x0 y0 z0 x1) (y1 z1 x2 y2) (z2 x3 y3 z3)`, which four shuffles per half separate.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn load_points(p: &[Vec3]) -> [__m256; 3] {
    assert!(p.len() >= 8, "eight points");
    let f: *const f32 = p.as_ptr().cast();
    // SAFETY: eight `Vec3` are 24 contiguous floats.
    let (m0, m1, m2) = unsafe {
        (
            _mm256_loadu_ps(f),
            _mm256_loadu_ps(f.add(8)),
            _mm256_loadu_ps(f.add(16)),
        )
    };
    let m03 = _mm256_permute2f128_ps::<0x30>(m0, m1); // x0 y0 z0 x1 | x4 y4 z4 x5
    let m14 = _mm256_permute2f128_ps::<0x21>(m0, m2); // y1 z1 x2 y2 | y5 z5 x6 y6
    let m25 = _mm256_permute2f128_ps::<0x30>(m1, m2); // z2 x3 y3 z3 | z6 x7 y7 z7
    let xy = _mm256_shuffle_ps::<0b10_01_11_10>(m14, m25); // x2 y2 x3 y3
    let yz = _mm256_shuffle_ps::<0b01_00_10_01>(m03, m14); // y0 z0 y1 z1
    let x = _mm256_shuffle_ps::<0b10_00_11_00>(m03, xy);
    let y = _mm256_shuffle_ps::<0b11_01_10_00>(yz, xy);
    let z = _mm256_shuffle_ps::<0b11_00_11_01>(yz, m25);
    [x, y, z]
}

/// The inverse of [`load_points`]: the lanes of `x`, `y`, `z` written as eight
/// consecutive points (three 256-bit stores).
#[target_feature(enable = "avx2,fma")]
#[inline]
fn store_points(out: &mut [Vec3], [x, y, z]: [__m256; 3]) {
    assert!(out.len() >= 8, "eight points");
    let t0 = _mm256_shuffle_ps::<0b10_00_10_00>(x, y); // x0 x2 y0 y2
    let t1 = _mm256_shuffle_ps::<0b11_01_11_01>(y, z); // y1 y3 z1 z3
    let t2 = _mm256_shuffle_ps::<0b11_01_10_00>(z, x); // z0 z2 x1 x3
    let m03 = _mm256_shuffle_ps::<0b10_00_10_00>(t0, t2); // x0 y0 z0 x1
    let m14 = _mm256_shuffle_ps::<0b11_01_10_00>(t1, t0); // y1 z1 x2 y2
    let m25 = _mm256_shuffle_ps::<0b11_01_11_01>(t2, t1); // z2 x3 y3 z3
    let f: *mut f32 = out.as_mut_ptr().cast();
    // SAFETY: eight `Vec3` are 24 contiguous floats.
    unsafe {
        _mm256_storeu_ps(f, _mm256_permute2f128_ps::<0x20>(m03, m14));
        _mm256_storeu_ps(f.add(8), _mm256_permute2f128_ps::<0x30>(m25, m03));
        _mm256_storeu_ps(f.add(16), _mm256_permute2f128_ps::<0x31>(m14, m25));
    }
}

/// `x'_lane = sum_s w_{s,lane} (A_s x_lane + t_s)` over one group's (or pair's) slots,
/// for the lanes' points `[x, y, z]`, with the vector operations of `$v` (see
/// [`lbs_group`] and [`lbs_pair`]).
macro_rules! lbs_slots {
    ($v:ident, $slots:expr, $palette:expr, $weight:expr, $points:expr) => {{
        let [px, py, pz] = $points;
        let mut acc = [$v::zero(); 3];
        for (s, &j) in $slots.iter().enumerate() {
            let m: &[f32; 16] = affine_floats(&$palette[j as usize]);
            let w = $weight(s);
            // Row r of [A | t] applied to the points: t_r + a_r0 x + a_r1 y + a_r2 z
            // (column-major: a_rc = m[4 c + r], t_r = m[12 + r]).
            for (r, acc) in acc.iter_mut().enumerate() {
                let moved = $v::fmadd(
                    $v::splat(m[8 + r]),
                    pz,
                    $v::fmadd(
                        $v::splat(m[4 + r]),
                        py,
                        $v::fmadd($v::splat(m[r]), px, $v::splat(m[12 + r])),
                    ),
                );
                *acc = $v::fmadd(w, moved, *acc);
            }
        }
        acc
    }};
}

/// The blended dual quaternion `(r, d)` of the lanes, as eight component registers
/// `r_x r_y r_z r_w d_x d_y d_z d_w`: each slot's `(r_j, d_j)` flipped into the
/// hemisphere of the first slot's (the pivot's), times the slot's weights.
macro_rules! dqs_slots {
    ($v:ident, $slots:expr, $tables:expr, $weight:expr) => {{
        let tables: DualTables<'_> = $tables;
        let mut acc = [$v::zero(); 8];
        if let Some(&pivot) = $slots.first() {
            let (pivot, bones) = (pivot as usize, tables.packed.len());
            // The pivot's row of the oriented table (bones already in its hemisphere),
            // or a sign from the palette's separate copy of `r_j`, so that the
            // components below are broadcast from memory, not from registers.
            let row = tables.oriented.get(pivot * bones..(pivot + 1) * bones);
            let pivot_real = tables.real[pivot];
            for (s, &j) in $slots.iter().enumerate() {
                let w = $weight(s);
                let (q, w): (&[f32; 8], _) = match row {
                    Some(row) => (&row[j as usize], w),
                    None if tables.real[j as usize].dot(pivot_real) < 0.0 => {
                        (&tables.packed[j as usize], $v::neg(w))
                    }
                    None => (&tables.packed[j as usize], w),
                };
                for (c, acc) in acc.iter_mut().enumerate() {
                    *acc = $v::fmadd(w, $v::splat(q[c]), *acc);
                }
            }
        }
        acc
    }};
}

/// A rigid dual quaternion palette as the group kernels read it: `real[j] = r_j`,
/// `packed[j] = (r_j, d_j)` and, for palettes of up to
/// [`super::skinning::ORIENTED_TABLE_BONES`] bones, `oriented[p * bones + j]`, bone `j`
/// flipped into pivot `p`'s hemisphere (empty otherwise).
#[derive(Clone, Copy)]
pub(crate) struct DualTables<'a> {
    pub real: &'a [Vec4],
    pub packed: &'a [[f32; 8]],
    pub oriented: &'a [[f32; 8]],
}

/// The rigid motion of the blended (unnormalized) dual quaternions applied to the
/// lanes' points: `p + 2 / |r|^2 (r_v x (r_v x p + r_w p) + r_w d_v - d_w r_v + r_v x d_v)`.
macro_rules! dual_motion {
    ($v:ident, $blend:expr, $points:expr) => {{
        let [rx, ry, rz, rw, dx, dy, dz, dw] = $blend;
        let [px, py, pz] = $points;
        let norm2 = $v::fmadd(
            rx,
            rx,
            $v::fmadd(ry, ry, $v::fmadd(rz, rz, $v::mul(rw, rw))),
        );
        let scale = $v::twice_recip(norm2);
        // s = r_v x p + r_w p + d_v, three fused operations per component
        let sx = $v::fnmadd(rz, py, $v::fmadd(ry, pz, $v::fmadd(rw, px, dx)));
        let sy = $v::fnmadd(rx, pz, $v::fmadd(rz, px, $v::fmadd(rw, py, dy)));
        let sz = $v::fnmadd(ry, px, $v::fmadd(rx, py, $v::fmadd(rw, pz, dz)));
        // q = r_v x s + r_w d_v - d_w r_v
        //   = r_v x (r_v x p + r_w p) + r_w d_v - d_w r_v + r_v x d_v
        let qx = $v::fnmadd(
            dw,
            rx,
            $v::fmadd(rw, dx, $v::fmsub(ry, sz, $v::mul(rz, sy))),
        );
        let qy = $v::fnmadd(
            dw,
            ry,
            $v::fmadd(rw, dy, $v::fmsub(rz, sx, $v::mul(rx, sz))),
        );
        let qz = $v::fnmadd(
            dw,
            rz,
            $v::fmadd(rw, dz, $v::fmsub(rx, sy, $v::mul(ry, sx))),
        );
        [
            $v::fmadd(scale, qx, px),
            $v::fmadd(scale, qy, py),
            $v::fmadd(scale, qz, pz),
        ]
    }};
}

/// The 256-bit operations the macros above use.
mod v8 {
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub fn zero() -> __m256 {
        _mm256_setzero_ps()
    }
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub fn splat(x: f32) -> __m256 {
        _mm256_set1_ps(x)
    }
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub fn neg(a: __m256) -> __m256 {
        _mm256_sub_ps(_mm256_setzero_ps(), a)
    }
    /// `2 / a`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub fn twice_recip(a: __m256) -> __m256 {
        _mm256_div_ps(_mm256_set1_ps(2.0), a)
    }
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub fn mul(a: __m256, b: __m256) -> __m256 {
        _mm256_mul_ps(a, b)
    }
    /// `a b + c`
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub fn fmadd(a: __m256, b: __m256, c: __m256) -> __m256 {
        _mm256_fmadd_ps(a, b, c)
    }
    /// `a b - c`
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub fn fmsub(a: __m256, b: __m256, c: __m256) -> __m256 {
        _mm256_fmsub_ps(a, b, c)
    }
    /// `c - a b`
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub fn fnmadd(a: __m256, b: __m256, c: __m256) -> __m256 {
        _mm256_fnmadd_ps(a, b, c)
    }
}

/// The 512-bit operations the macros above use.
mod v16 {
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512f,avx2,fma")]
    #[inline]
    pub fn zero() -> __m512 {
        _mm512_setzero_ps()
    }
    #[target_feature(enable = "avx512f,avx2,fma")]
    #[inline]
    pub fn splat(x: f32) -> __m512 {
        _mm512_set1_ps(x)
    }
    #[target_feature(enable = "avx512f,avx2,fma")]
    #[inline]
    pub fn neg(a: __m512) -> __m512 {
        _mm512_sub_ps(_mm512_setzero_ps(), a)
    }
    /// `2 / a`: the 14-bit reciprocal estimate and one Newton step,
    /// `r' = r (2 - a r)` (relative error about 2^-28, below f32 rounding).
    #[target_feature(enable = "avx512f,avx2,fma")]
    #[inline]
    pub fn twice_recip(a: __m512) -> __m512 {
        let r = _mm512_rcp14_ps(a);
        let two = _mm512_set1_ps(2.0);
        _mm512_mul_ps(two, _mm512_mul_ps(r, _mm512_fnmadd_ps(a, r, two)))
    }
    #[target_feature(enable = "avx512f,avx2,fma")]
    #[inline]
    pub fn mul(a: __m512, b: __m512) -> __m512 {
        _mm512_mul_ps(a, b)
    }
    /// `a b + c`
    #[target_feature(enable = "avx512f,avx2,fma")]
    #[inline]
    pub fn fmadd(a: __m512, b: __m512, c: __m512) -> __m512 {
        _mm512_fmadd_ps(a, b, c)
    }
    /// `a b - c`
    #[target_feature(enable = "avx512f,avx2,fma")]
    #[inline]
    pub fn fmsub(a: __m512, b: __m512, c: __m512) -> __m512 {
        _mm512_fmsub_ps(a, b, c)
    }
    /// `c - a b`
    #[target_feature(enable = "avx512f,avx2,fma")]
    #[inline]
    pub fn fnmadd(a: __m512, b: __m512, c: __m512) -> __m512 {
        _mm512_fnmadd_ps(a, b, c)
    }
}

/// An `Affine3A` as its sixteen floats: the columns `x y z translation`, each padded to
/// four lanes.
#[inline(always)]
fn affine_floats(a: &Affine3A) -> &[f32; 16] {
    const _: () = assert!(std::mem::size_of::<Affine3A>() == 64);
    // SAFETY: Affine3A is four Vec3A (16-byte, four-float) columns with no other fields.
    unsafe { &*(a as *const Affine3A).cast::<[f32; 16]>() }
}

/// A group's weights of slot `s` as one register.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn weights8(weights: &[[f32; LANES]], s: usize) -> __m256 {
    // SAFETY: eight floats.
    unsafe { _mm256_loadu_ps(weights[s].as_ptr()) }
}

/// A pair's weights of slot `s`: the first group's eight lanes, then the second's.
#[target_feature(enable = "avx512f,avx2,fma")]
#[inline]
fn weights16(first: &[[f32; LANES]], second: &[[f32; LANES]], s: usize) -> __m512 {
    let (a, b) = (weights8(first, s), weights8(second, s));
    _mm512_castpd_ps(_mm512_insertf64x4::<1>(
        _mm512_castps_pd(_mm512_castps256_ps512(a)),
        _mm256_castps_pd(b),
    ))
}

/// LBS of one group.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn lbs_group(
    group: &LaneGroup,
    chunk: ChunkGroups<'_>,
    palette: &[Affine3A],
    rest: &[Vec3],
    out: &mut [Vec3],
) {
    let points = load_points(&rest[group.vertices()]);
    let (joints, weights) = chunk.slots(group);
    let acc = lbs_slots!(v8, joints, palette, |s| weights8(weights, s), points);
    store_points(&mut out[group.vertices()], acc);
}

/// DQS (rigid palette) of one group.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn dqs_group(
    group: &LaneGroup,
    chunk: ChunkGroups<'_>,
    tables: DualTables<'_>,
    rest: &[Vec3],
    out: &mut [Vec3],
) {
    let (joints, weights) = chunk.slots(group);
    let q = dqs_slots!(v8, joints, tables, |s| weights8(weights, s));
    let points = load_points(&rest[group.vertices()]);
    store_points(&mut out[group.vertices()], dual_motion!(v8, q, points));
}

/// Sixteen consecutive points (48 floats, three 512-bit loads) as the lanes of `x`, `y`
/// and `z`.
#[target_feature(enable = "avx512f,avx2,fma")]
#[inline]
fn load_points16(p: &[Vec3]) -> [__m512; 3] {
    assert!(p.len() >= 2 * LANES, "sixteen points");
    let f: *const f32 = p.as_ptr().cast();
    // SAFETY: sixteen `Vec3` are 48 contiguous floats.
    let m = unsafe {
        [
            _mm512_loadu_ps(f),
            _mm512_loadu_ps(f.add(16)),
            _mm512_loadu_ps(f.add(32)),
        ]
    };
    // Component c of lane l is float 3 l + c: in the first two registers below 32,
    // else in the third (at index 3 l + c - 32, the low four bits of the index).
    std::array::from_fn(|c| {
        let index = _mm512_add_epi32(
            _mm512_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21, 24, 27, 30, 33, 36, 39, 42, 45),
            _mm512_set1_epi32(c as i32),
        );
        let low = _mm512_permutex2var_ps(m[0], index, m[1]);
        let high: __mmask16 = if c == 2 { 0xFC00 } else { 0xF800 };
        _mm512_mask_permutexvar_ps(low, high, index, m[2])
    })
}

/// The inverse of [`load_points16`].
#[target_feature(enable = "avx512f,avx2,fma")]
#[inline]
fn store_points16(out: &mut [Vec3], [x, y, z]: [__m512; 3]) {
    assert!(out.len() >= 2 * LANES, "sixteen points");
    let f: *mut f32 = out.as_mut_ptr().cast();
    for r in 0..3 {
        // Float 16 r + l is component c = (16 r + l) % 3 of lane (16 r + l) / 3: x and y
        // through a two-register permute (index lane + 16 c), z masked in after.
        let mut index = [0i32; 16];
        let mut from_z: u16 = 0;
        for (l, slot) in index.iter_mut().enumerate() {
            let f = 16 * r + l;
            let (lane, c) = ((f / 3) as i32, f % 3);
            *slot = if c == 1 { lane + 16 } else { lane };
            if c == 2 {
                from_z |= 1 << l;
            }
        }
        // SAFETY: sixteen i32.
        let index = unsafe { _mm512_loadu_si512(index.as_ptr().cast()) };
        let xy = _mm512_permutex2var_ps(x, index, y);
        let v = _mm512_mask_permutexvar_ps(xy, from_z, index, z);
        // SAFETY: sixteen `Vec3` are 48 contiguous floats.
        unsafe { _mm512_storeu_ps(f.add(16 * r), v) };
    }
}

/// LBS of a pair of groups (sixteen consecutive vertices with the same joints).
#[target_feature(enable = "avx512f,avx2,fma")]
#[inline]
fn lbs_pair(
    (first, second): (&LaneGroup, &LaneGroup),
    chunk: ChunkGroups<'_>,
    palette: &[Affine3A],
    rest: &[Vec3],
    out: &mut [Vec3],
) {
    let v = first.vertices().start;
    let points = load_points16(&rest[v..v + 2 * LANES]);
    let (joints, w0) = chunk.slots(first);
    let (_, w1) = chunk.slots(second);
    let acc = lbs_slots!(v16, joints, palette, |s| weights16(w0, w1, s), points);
    store_points16(&mut out[v..v + 2 * LANES], acc);
}

/// DQS (rigid palette) of a pair of groups.
#[target_feature(enable = "avx512f,avx2,fma")]
#[inline]
fn dqs_pair(
    (first, second): (&LaneGroup, &LaneGroup),
    chunk: ChunkGroups<'_>,
    tables: DualTables<'_>,
    rest: &[Vec3],
    out: &mut [Vec3],
) {
    let v = first.vertices().start;
    let (joints, w0) = chunk.slots(first);
    let (_, w1) = chunk.slots(second);
    let q = dqs_slots!(v16, joints, tables, |s| weights16(w0, w1, s));
    let points = load_points16(&rest[v..v + 2 * LANES]);
    store_points16(&mut out[v..v + 2 * LANES], dual_motion!(v16, q, points));
}

/// One step of a 512-bit kernel: a group alone, or a pair of groups.
enum Step<'a> {
    One(&'a LaneGroup),
    Two((&'a LaneGroup, &'a LaneGroup)),
}

/// The chunk's groups, each pair as one step.
fn steps<'a>(groups: &'a [LaneGroup]) -> impl Iterator<Item = Step<'a>> {
    let mut rest = groups;
    std::iter::from_fn(move || match rest {
        [first, second, tail @ ..] if first.pairs_with_next => {
            rest = tail;
            Some(Step::Two((first, second)))
        }
        [first, tail @ ..] => {
            rest = tail;
            Some(Step::One(first))
        }
        [] => None,
    })
}

#[target_feature(enable = "avx2,fma")]
fn lbs_chunk_avx2(chunk: ChunkGroups<'_>, palette: &[Affine3A], rest: &[Vec3], out: &mut [Vec3]) {
    for group in chunk.groups {
        lbs_group(group, chunk, palette, rest, out);
    }
}

#[target_feature(enable = "avx512f,avx2,fma")]
fn lbs_chunk_avx512(chunk: ChunkGroups<'_>, palette: &[Affine3A], rest: &[Vec3], out: &mut [Vec3]) {
    for step in steps(chunk.groups) {
        match step {
            Step::One(group) => lbs_group(group, chunk, palette, rest, out),
            Step::Two(pair) => lbs_pair(pair, chunk, palette, rest, out),
        }
    }
}

#[target_feature(enable = "avx2,fma")]
fn dqs_chunk_avx2(chunk: ChunkGroups<'_>, tables: DualTables<'_>, rest: &[Vec3], out: &mut [Vec3]) {
    for group in chunk.groups {
        dqs_group(group, chunk, tables, rest, out);
    }
}

#[target_feature(enable = "avx512f,avx2,fma")]
fn dqs_chunk_avx512(
    chunk: ChunkGroups<'_>,
    tables: DualTables<'_>,
    rest: &[Vec3],
    out: &mut [Vec3],
) {
    for step in steps(chunk.groups) {
        match step {
            Step::One(group) => dqs_group(group, chunk, tables, rest, out),
            Step::Two(pair) => dqs_pair(pair, chunk, tables, rest, out),
        }
    }
}

/// LBS positions of one chunk's groups, `rest` and `out` being the chunk's vertices:
/// `out[v] = sum_s w_s (A_s rest[v] + t_s)`.
///
/// # Panics
/// If a joint is outside `palette` or a lane's vertex outside `rest` or `out` (checked,
/// never read or written out of bounds).
pub(crate) fn lbs_chunk(
    isa: Isa,
    chunk: ChunkGroups<'_>,
    palette: &[Affine3A],
    rest: &[Vec3],
    out: &mut [Vec3],
) {
    // SAFETY: an `Isa` exists only where its features were detected (`Isa::available`).
    unsafe {
        match isa.0 {
            Level::Avx2 => lbs_chunk_avx2(chunk, palette, rest, out),
            Level::Avx512 => lbs_chunk_avx512(chunk, palette, rest, out),
        }
    }
}

/// DQS positions (rigid palette, see [`DualTables`]) of one chunk's groups, as
/// [`lbs_chunk`] (see the module documentation).
pub(crate) fn dqs_chunk(
    isa: Isa,
    chunk: ChunkGroups<'_>,
    tables: DualTables<'_>,
    rest: &[Vec3],
    out: &mut [Vec3],
) {
    // SAFETY: as in `lbs_chunk`.
    unsafe {
        match isa.0 {
            Level::Avx2 => dqs_chunk_avx2(chunk, tables, rest, out),
            Level::Avx512 => dqs_chunk_avx512(chunk, tables, rest, out),
        }
    }
}

// Per-vertex kernels, for the vertices outside lane groups.

/// Stores the low three lanes of `v` at `out`.
#[inline(always)]
unsafe fn store3(out: &mut Vec3, v: __m128) {
    let mut lanes = [0.0f32; 4];
    // SAFETY: `lanes` holds four floats.
    unsafe { _mm_storeu_ps(lanes.as_mut_ptr(), v) };
    *out = Vec3::new(lanes[0], lanes[1], lanes[2]);
}

/// LBS positions of consecutive vertices one at a time, `K` slots per vertex: each
/// vertex blends its influences' matrices (two fused multiply-adds per influence on the
/// halves `(c0, c1)` and `(c2, t)` of each palette entry) and applies the blend once.
///
/// # Safety
/// The CPU must support AVX2 and FMA ([`available`]). Every joint index must be a valid
/// index of `palette` (checked: an out-of-range index panics rather than reading out of
/// bounds).
#[target_feature(enable = "avx2,fma")]
unsafe fn lbs_vertices<const K: usize>(
    rest: &[Vec3],
    joints: &[u32],
    weights: &[f32],
    palette: &[Affine3A],
    out: &mut [Vec3],
) {
    let joints = joints.chunks_exact(K);
    let weights = weights.chunks_exact(K);
    for (((o, p), js), ws) in out.iter_mut().zip(rest).zip(joints).zip(weights) {
        // Two chains of fused multiply-adds per half (even and odd slots): half the
        // latency from the first influence to the blended matrix.
        let mut acc_a = [_mm256_setzero_ps(); 2];
        let mut acc_b = [_mm256_setzero_ps(); 2];
        for k in 0..K {
            let m: *const f32 = (&palette[js[k] as usize] as *const Affine3A).cast();
            let w = _mm256_set1_ps(ws[k]);
            // SAFETY: an Affine3A is 16 contiguous f32 (four 16-byte columns), `m`
            // points at a live palette entry.
            let (a, b) = unsafe { (_mm256_loadu_ps(m), _mm256_loadu_ps(m.add(8))) };
            acc_a[k % 2] = _mm256_fmadd_ps(w, a, acc_a[k % 2]);
            acc_b[k % 2] = _mm256_fmadd_ps(w, b, acc_b[k % 2]);
        }
        let acc_a = _mm256_add_ps(acc_a[0], acc_a[1]);
        let acc_b = _mm256_add_ps(acc_b[0], acc_b[1]);
        let xy = _mm256_set_m128(_mm_set1_ps(p.y), _mm_set1_ps(p.x));
        let z1 = _mm256_set_m128(_mm_set1_ps(1.0), _mm_set1_ps(p.z));
        let r = _mm256_fmadd_ps(acc_a, xy, _mm256_mul_ps(acc_b, z1));
        let sum = _mm_add_ps(_mm256_castps256_ps128(r), _mm256_extractf128_ps::<1>(r));
        // SAFETY: writes one Vec3.
        unsafe { store3(o, sum) };
    }
}

/// Where the SIMD DQS blend finds each bone's dual quaternion in the pivot's hemisphere
/// (see [`super::BonePalette`]).
#[derive(Clone, Copy)]
pub(crate) enum Hemispheres<'a> {
    /// `oriented[p * bones + j] = sign(r_p . r_j) (r_j, d_j)`: one load per influence.
    Oriented { oriented: &'a [[f32; 8]] },
    /// `packed[j] = (r_j, d_j)` and `signs[p * bones + j] = sign(r_p . r_j)`.
    Signs {
        packed: &'a [[f32; 8]],
        signs: &'a [f32],
    },
}

impl Hemispheres<'_> {
    /// Whether the tables have the sizes of a `bones`-bone palette.
    fn fits(&self, bones: usize) -> bool {
        match self {
            Hemispheres::Oriented { oriented } => oriented.len() == bones * bones,
            Hemispheres::Signs { packed, signs } => {
                packed.len() == bones && signs.len() == bones * bones
            }
        }
    }
}

/// The blended (unnormalized) dual quaternion `(r, d)` of one vertex, as eight lanes:
/// `sum_k w_k s(pivot, j_k) (r, d)_{j_k}`, the pivot being the vertex's
/// lowest-numbered joint of positive weight.
///
/// # Safety
/// Every index in `js` must be below `bones`, and the tables must fit a `bones`-bone
/// palette ([`Hemispheres::fits`]; the caller checks both once per block of vertices).
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn blend_dual<const K: usize>(
    js: &[u32; K],
    ws: &[f32; K],
    hemispheres: Hemispheres<'_>,
    bones: usize,
) -> __m256 {
    let row = super::skinning::pivot_joint(js, ws) * bones;
    // Two chains of fused multiply-adds (even and odd slots) instead of one: half the
    // latency from the first influence to the blend.
    let mut acc = [_mm256_setzero_ps(); 2];
    for k in 0..K {
        let j = js[k] as usize;
        // SAFETY: `j < bones` and `js[0] < bones` (the contract), so `row + j` is inside
        // a `bones * bones` table and `j` inside `packed`; an entry is eight floats.
        let (w, q) = unsafe {
            match hemispheres {
                Hemispheres::Oriented { oriented } => (
                    _mm256_set1_ps(ws[k]),
                    _mm256_loadu_ps(oriented.get_unchecked(row + j).as_ptr()),
                ),
                Hemispheres::Signs { packed, signs } => (
                    _mm256_set1_ps(ws[k] * *signs.get_unchecked(row + j)),
                    _mm256_loadu_ps(packed.get_unchecked(j).as_ptr()),
                ),
            }
        };
        acc[k % 2] = _mm256_fmadd_ps(w, q, acc[k % 2]);
    }
    _mm256_add_ps(acc[0], acc[1])
}

/// Whether every joint index in `js` is below `bones` (one vectorizable pass).
#[inline]
fn all_below(js: &[u32], bones: usize) -> bool {
    js.iter().fold(0u32, |m, &j| m.max(j)) < u32::try_from(bones).unwrap_or(u32::MAX)
}

/// Transposes eight rows of eight lanes into eight columns.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn transpose8(r: [__m256; 8]) -> [__m256; 8] {
    let t0 = _mm256_unpacklo_ps(r[0], r[1]);
    let t1 = _mm256_unpackhi_ps(r[0], r[1]);
    let t2 = _mm256_unpacklo_ps(r[2], r[3]);
    let t3 = _mm256_unpackhi_ps(r[2], r[3]);
    let t4 = _mm256_unpacklo_ps(r[4], r[5]);
    let t5 = _mm256_unpackhi_ps(r[4], r[5]);
    let t6 = _mm256_unpacklo_ps(r[6], r[7]);
    let t7 = _mm256_unpackhi_ps(r[6], r[7]);
    let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
    let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
    let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
    let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
    let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
    let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
    let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
    let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
    [
        _mm256_permute2f128_ps::<0x20>(u0, u4),
        _mm256_permute2f128_ps::<0x20>(u1, u5),
        _mm256_permute2f128_ps::<0x20>(u2, u6),
        _mm256_permute2f128_ps::<0x20>(u3, u7),
        _mm256_permute2f128_ps::<0x31>(u0, u4),
        _mm256_permute2f128_ps::<0x31>(u1, u5),
        _mm256_permute2f128_ps::<0x31>(u2, u6),
        _mm256_permute2f128_ps::<0x31>(u3, u7),
    ]
}

/// DQS positions (rigid palette) of consecutive vertices, `K` slots per vertex, with the
/// hemisphere-aligned dual quaternions of a `bones`-bone palette from `hemispheres`.
///
/// Eight vertices at a time: each blends its dual quaternion in one register (one
/// fused multiply-add per influence), the eight blends are transposed so that each
/// register holds one component of eight vertices, and the rigid motion is applied to
/// the eight vertices at once. The formula is quadratic in `(r, d)`, so instead of
/// normalizing by `|r|` the quadratic terms are divided by `|r|^2`:
/// `p' = p + 2 / |r|^2 (r_v x (r_v x p + r_w p) + r_w d_v - d_w r_v + r_v x d_v)`.
///
/// # Safety
/// The CPU must support AVX2 and FMA. Indices and table sizes are checked (a panic, not
/// an out-of-bounds read).
#[target_feature(enable = "avx2,fma")]
unsafe fn dqs_vertices<const K: usize>(
    rest: &[Vec3],
    joints: &[u32],
    weights: &[f32],
    bones: usize,
    hemispheres: Hemispheres<'_>,
    out: &mut [Vec3],
) {
    assert!(
        hemispheres.fits(bones),
        "hemisphere tables of another palette"
    );
    let n = out.len().min(rest.len());
    let blocks = n / 8;
    // Eight vertices' slots at a time, as fixed-size chunks (no bounds checks inside).
    let joint_blocks = joints[..blocks * 8 * K].chunks_exact(8 * K);
    let weight_blocks = weights[..blocks * 8 * K].chunks_exact(8 * K);
    for (block, (js8, ws8)) in joint_blocks.zip(weight_blocks).enumerate() {
        let first = block * 8;
        assert!(all_below(js8, bones), "joint index out of range");
        let mut rows = [_mm256_setzero_ps(); 8];
        for (i, row) in rows.iter_mut().enumerate() {
            let js: &[u32; K] = js8[i * K..(i + 1) * K].try_into().expect("K slots");
            let ws: &[f32; K] = ws8[i * K..(i + 1) * K].try_into().expect("K slots");
            // SAFETY: every index of the block is below `bones` (asserted above), and the
            // table sizes are asserted at the top.
            *row = unsafe { blend_dual::<K>(js, ws, hemispheres, bones) };
        }
        let [rx, ry, rz, rw, dx, dy, dz, dw] = transpose8(rows);
        let points = load_points(&rest[first..first + 8]);
        let moved = dual_motion!(v8, [rx, ry, rz, rw, dx, dy, dz, dw], points);
        store_points(&mut out[first..first + 8], moved);
    }
    // The last vertices one at a time.
    for v in blocks * 8..n {
        let js: &[u32; K] = joints[v * K..(v + 1) * K].try_into().expect("K slots");
        let ws: &[f32; K] = weights[v * K..(v + 1) * K].try_into().expect("K slots");
        assert!(all_below(js, bones), "joint index out of range");
        // SAFETY: the indices are below `bones` (asserted), the table sizes at the top.
        let acc = unsafe { blend_dual::<K>(js, ws, hemispheres, bones) };
        let real = _mm256_castps256_ps128(acc);
        let dual = _mm256_extractf128_ps::<1>(acc);
        let scale = 2.0 / _mm_cvtss_f32(_mm_dp_ps::<0xF1>(real, real));
        let r = Vec4::from(real);
        let d = Vec4::from(dual);
        let rv = Vec3A::from_vec4(r);
        let dv = Vec3A::from_vec4(d);
        let p = Vec3A::from(rest[v]);
        let quadratic = rv.cross(rv.cross(p) + r.w * p) + (r.w * dv - d.w * rv + rv.cross(dv));
        out[v] = (p + scale * quadratic).into();
    }
}

/// LBS positions of consecutive vertices outside lane groups (`rest`, `out` and the
/// vertices' `K` slots each), one vertex at a time.
///
/// # Panics
/// If a joint is outside `palette` (checked, never read out of bounds).
pub(crate) fn lbs_singles<const K: usize>(
    _isa: Isa,
    rest: &[Vec3],
    joints: &[u32],
    weights: &[f32],
    palette: &[Affine3A],
    out: &mut [Vec3],
) {
    // SAFETY: every `Isa` has AVX2 and FMA.
    unsafe { lbs_vertices::<K>(rest, joints, weights, palette, out) }
}

/// Rigid DQS positions of consecutive vertices outside lane groups, with the palette's
/// hemisphere tables (see [`lbs_singles`]).
///
/// # Panics
/// If a joint is outside the palette or the tables are not a `bones`-bone palette's.
pub(crate) fn dqs_singles<const K: usize>(
    _isa: Isa,
    rest: &[Vec3],
    joints: &[u32],
    weights: &[f32],
    bones: usize,
    hemispheres: Hemispheres<'_>,
    out: &mut [Vec3],
) {
    // SAFETY: every `Isa` has AVX2 and FMA; indices and tables are checked inside.
    unsafe { dqs_vertices::<K>(rest, joints, weights, bones, hemispheres, out) }
}
