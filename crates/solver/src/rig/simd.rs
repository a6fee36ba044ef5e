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
//! the palette's per-frame table of signs between bones (see
//! [`super::DualQuatPalette`]) instead of a dot product per influence.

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
        let mut acc_a = _mm256_setzero_ps();
        let mut acc_b = _mm256_setzero_ps();
        for k in 0..K {
            let m: *const f32 = (&palette[js[k] as usize] as *const Affine3A).cast();
            let w = _mm256_set1_ps(ws[k]);
            // SAFETY: an Affine3A is 16 contiguous f32 (four 16-byte columns), `m`
            // points at a live palette entry.
            let (a, b) = unsafe { (_mm256_loadu_ps(m), _mm256_loadu_ps(m.add(8))) };
            acc_a = _mm256_fmadd_ps(w, a, acc_a);
            acc_b = _mm256_fmadd_ps(w, b, acc_b);
        }
        let xy = _mm256_set_m128(_mm_set1_ps(p.y), _mm_set1_ps(p.x));
        let z1 = _mm256_set_m128(_mm_set1_ps(1.0), _mm_set1_ps(p.z));
        let r = _mm256_fmadd_ps(acc_a, xy, _mm256_mul_ps(acc_b, z1));
        let sum = _mm_add_ps(_mm256_castps256_ps128(r), _mm256_extractf128_ps::<1>(r));
        // SAFETY: writes one Vec3.
        unsafe { store3(o, sum) };
    }
}

/// DQS positions (rigid palette) of one block, `K` slots per vertex. `packed` holds each
/// bone's `(r, d)` as eight floats, `signs[i * bones + j] = sign(r_i . r_j)`.
///
/// # Safety
/// The CPU must support AVX2 and FMA. Indices are bounds-checked.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn dqs_positions<const K: usize>(
    rest: &[Vec3],
    joints: &[u32],
    weights: &[f32],
    packed: &[[f32; 8]],
    signs: &[f32],
    out: &mut [Vec3],
) {
    let bones = packed.len();
    let joints = joints.chunks_exact(K);
    let weights = weights.chunks_exact(K);
    for (((o, p), js), ws) in out.iter_mut().zip(rest).zip(joints).zip(weights) {
        let pivot = js[0] as usize;
        let row = &signs[pivot * bones..(pivot + 1) * bones];
        let mut acc = _mm256_setzero_ps();
        for k in 0..K {
            let j = js[k] as usize;
            let w = _mm256_set1_ps(ws[k] * row[j]);
            // SAFETY: `packed[j]` is eight contiguous floats.
            let q = unsafe { _mm256_loadu_ps(packed[j].as_ptr()) };
            acc = _mm256_fmadd_ps(w, q, acc);
        }
        // The formula is quadratic in (r, d), so instead of normalizing both by
        // |r| it divides the quadratic terms by |r|^2 once: no square root.
        let real = _mm256_castps256_ps128(acc);
        let dual = _mm256_extractf128_ps::<1>(acc);
        let scale = 2.0 / _mm_cvtss_f32(_mm_dp_ps::<0xF1>(real, real));
        let r = Vec4::from(real);
        let d = Vec4::from(dual);
        let rv = Vec3A::from_vec4(r);
        let dv = Vec3A::from_vec4(d);
        let p = Vec3A::from(*p);
        let quadratic = rv.cross(rv.cross(p) + r.w * p) + (r.w * dv - d.w * rv + rv.cross(dv));
        *o = (p + scale * quadratic).into();
    }
}
