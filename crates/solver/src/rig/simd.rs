//! AVX2 + FMA kernels for the real-time skinning loops on x86-64, chosen at run time
//! (`is_x86_feature_detected!`); [`super::skinning`] falls back to its portable loops
//! elsewhere (other CPUs, wasm).
//!
//! # Linear blend skinning
//!
//! A palette entry (`Affine3A`, 64 bytes) is the columns `c0 c1 c2 t` of `[A | t]`,
//! each padded to four floats. Two 256-bit registers hold `(c0, c1)` and `(c2, t)`; a
//! vertex accumulates `sum_k w_k (c0, c1)_k` and `sum_k w_k (c2, t)_k` with two fused
//! multiply-adds per influence, then applies the blended matrix once:
//! `(c0 x + c2 z) + (c1 y + t)`, the two 128-bit halves of
//! `(c0, c1) * (x, y) + (c2, t) * (z, 1)`.
//!
//! # Dual quaternion skinning
//!
//! A bone's dual quaternion is one 256-bit register `(r, d)`, so the blend is one
//! fused multiply-add per influence. The hemisphere sign `sign(r_j . r_pivot)` comes from
//! the palette's per-frame tables (see [`super::DualQuatPalette`]) instead of a dot
//! product per influence: for palettes of up to 128 bones a table of every bone's dual
//! quaternion already flipped into every pivot's hemisphere (one load per influence),
//! for larger ones a table of signs.

#![allow(unsafe_code)]

use std::arch::x86_64::*;

use glam::{Affine3A, Vec3, Vec3A, Vec4};

/// Whether the CPU has AVX2 and FMA (cached by the standard library).
#[inline]
pub(crate) fn available() -> bool {
    is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
}

/// Stores the low three lanes of `v` at `out`.
#[inline(always)]
unsafe fn store3(out: &mut Vec3, v: __m128) {
    let mut lanes = [0.0f32; 4];
    // SAFETY: `lanes` holds four floats.
    unsafe { _mm_storeu_ps(lanes.as_mut_ptr(), v) };
    *out = Vec3::new(lanes[0], lanes[1], lanes[2]);
}

/// LBS positions of one block, `K` slots per vertex.
///
/// # Safety
/// The CPU must support AVX2 and FMA ([`available`]). Every joint index must be a valid
/// index of `palette` (checked: an out-of-range index panics rather than reading out of
/// bounds).
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn lbs_positions<const K: usize>(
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
/// (see [`super::DualQuatPalette`]).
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
/// `sum_k w_k s(pivot, j_k) (r, d)_{j_k}`, the pivot being the first slot's joint.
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
    let row = js[0] as usize * bones;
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

/// DQS positions (rigid palette) of one block, `K` slots per vertex, with the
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
pub(crate) unsafe fn dqs_positions<const K: usize>(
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
        let [px, py, pz] = load_points(&rest[first..first + 8]);
        let norm2 = _mm256_fmadd_ps(
            rx,
            rx,
            _mm256_fmadd_ps(ry, ry, _mm256_fmadd_ps(rz, rz, _mm256_mul_ps(rw, rw))),
        );
        let scale = _mm256_div_ps(_mm256_set1_ps(2.0), norm2);
        // a = r_v x p + r_w p
        let ax = _mm256_fmadd_ps(rw, px, _mm256_fmsub_ps(ry, pz, _mm256_mul_ps(rz, py)));
        let ay = _mm256_fmadd_ps(rw, py, _mm256_fmsub_ps(rz, px, _mm256_mul_ps(rx, pz)));
        let az = _mm256_fmadd_ps(rw, pz, _mm256_fmsub_ps(rx, py, _mm256_mul_ps(ry, px)));
        // q = r_v x a + r_w d_v - d_w r_v + r_v x d_v = r_v x (a + d_v) + r_w d_v - d_w r_v
        let (sx, sy, sz) = (
            _mm256_add_ps(ax, dx),
            _mm256_add_ps(ay, dy),
            _mm256_add_ps(az, dz),
        );
        let qx = _mm256_fmsub_ps(ry, sz, _mm256_mul_ps(rz, sy));
        let qy = _mm256_fmsub_ps(rz, sx, _mm256_mul_ps(rx, sz));
        let qz = _mm256_fmsub_ps(rx, sy, _mm256_mul_ps(ry, sx));
        let qx = _mm256_fnmadd_ps(dw, rx, _mm256_fmadd_ps(rw, dx, qx));
        let qy = _mm256_fnmadd_ps(dw, ry, _mm256_fmadd_ps(rw, dy, qy));
        let qz = _mm256_fnmadd_ps(dw, rz, _mm256_fmadd_ps(rw, dz, qz));
        store_points(
            &mut out[first..first + 8],
            [
                _mm256_fmadd_ps(scale, qx, px),
                _mm256_fmadd_ps(scale, qy, py),
                _mm256_fmadd_ps(scale, qz, pz),
            ],
        );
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
