//! The AVX2 machinery of the real-time kernels: eight `Vec3A` rows to and from three
//! registers of eight lanes, and the eight-lane instantiation of the shared models
//! ([`F32x8`] and [`Vec3x8`] implement [`Real`] and [`Vector`], so
//! [`crate::sim::model`]'s functions run on eight springs or constraints at once).
//!
//! Everything here is `#[inline(always)]` and meant to be inlined into the
//! `#[target_feature(enable = "avx2")]` kernels, which is where the intrinsics are
//! compiled; a value of [`F32x8`] is only ever made inside such a kernel (by
//! [`F32x8::load`] or [`transpose_in`]), that is, on a CPU with AVX2.

use std::arch::x86_64::*;
use std::ops::{Add, Div, Mul, Neg, Sub};

use super::LANES;
use crate::sim::model::{Real, Vector};

/// Rows `r[0..8]` (x, y, z, pad) as the registers `(x, y, z)` of eight lanes.
#[inline(always)]
pub(super) fn transpose_in(r: [__m128; LANES]) -> [__m256; 3] {
    // SAFETY (all intrinsics here): AVX2 is enabled for the enclosing function, and
    // these are register-only operations.
    unsafe {
        let r04 = _mm256_set_m128(r[4], r[0]);
        let r15 = _mm256_set_m128(r[5], r[1]);
        let r26 = _mm256_set_m128(r[6], r[2]);
        let r37 = _mm256_set_m128(r[7], r[3]);
        let xy01 = _mm256_unpacklo_ps(r04, r15); // x0 x1 y0 y1 | x4 x5 y4 y5
        let zw01 = _mm256_unpackhi_ps(r04, r15); // z0 z1 w0 w1 | ...
        let xy23 = _mm256_unpacklo_ps(r26, r37);
        let zw23 = _mm256_unpackhi_ps(r26, r37);
        let x = _mm256_shuffle_ps::<0b01_00_01_00>(xy01, xy23); // x0 x1 x2 x3 | x4..x7
        let y = _mm256_shuffle_ps::<0b11_10_11_10>(xy01, xy23);
        let z = _mm256_shuffle_ps::<0b01_00_01_00>(zw01, zw23);
        [x, y, z]
    }
}

/// The inverse of [`transpose_in`] (pad lanes zero).
#[inline(always)]
pub(super) fn transpose_out([x, y, z]: [__m256; 3]) -> [__m128; LANES] {
    // SAFETY: as in `transpose_in`.
    unsafe {
        let zero = _mm256_setzero_ps();
        let xy01 = _mm256_unpacklo_ps(x, y); // x0 y0 x1 y1 | x4 y4 x5 y5
        let xy23 = _mm256_unpackhi_ps(x, y); // x2 y2 x3 y3 | x6 y6 x7 y7
        let z01 = _mm256_unpacklo_ps(z, zero); // z0 0 z1 0 | z4 0 z5 0
        let z23 = _mm256_unpackhi_ps(z, zero);
        let r04 = _mm256_shuffle_ps::<0b01_00_01_00>(xy01, z01);
        let r15 = _mm256_shuffle_ps::<0b11_10_11_10>(xy01, z01);
        let r26 = _mm256_shuffle_ps::<0b01_00_01_00>(xy23, z23);
        let r37 = _mm256_shuffle_ps::<0b11_10_11_10>(xy23, z23);
        [
            _mm256_castps256_ps128(r04),
            _mm256_castps256_ps128(r15),
            _mm256_castps256_ps128(r26),
            _mm256_castps256_ps128(r37),
            _mm256_extractf128_ps::<1>(r04),
            _mm256_extractf128_ps::<1>(r15),
            _mm256_extractf128_ps::<1>(r26),
            _mm256_extractf128_ps::<1>(r37),
        ]
    }
}

/// Eight f32 lanes (one AVX register) as a [`Real`]: each operation is the lane-wise
/// IEEE operation, as in one-lane f32 arithmetic.
#[derive(Clone, Copy, Debug)]
pub(super) struct F32x8(pub(super) __m256);

impl F32x8 {
    /// Loads eight floats.
    #[inline(always)]
    pub(super) fn load(v: &[f32; LANES]) -> Self {
        // SAFETY: eight readable floats; AVX is enabled where this is inlined (module
        // documentation).
        F32x8(unsafe { _mm256_loadu_ps(v.as_ptr()) })
    }

    /// Stores the eight lanes.
    #[inline(always)]
    pub(super) fn store(self, out: &mut [f32; LANES]) {
        // SAFETY: as in `load`, eight writable floats.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), self.0) }
    }
}

macro_rules! lanewise {
    ($trait:ident, $method:ident, $intrinsic:ident) => {
        impl $trait for F32x8 {
            type Output = F32x8;
            #[inline(always)]
            fn $method(self, other: F32x8) -> F32x8 {
                // SAFETY: register arithmetic; AVX is enabled where this is inlined.
                F32x8(unsafe { $intrinsic(self.0, other.0) })
            }
        }
    };
}
lanewise!(Add, add, _mm256_add_ps);
lanewise!(Sub, sub, _mm256_sub_ps);
lanewise!(Mul, mul, _mm256_mul_ps);
lanewise!(Div, div, _mm256_div_ps);

impl Neg for F32x8 {
    type Output = F32x8;
    #[inline(always)]
    fn neg(self) -> F32x8 {
        // SAFETY: as above. Flipping the sign bit is f32 negation.
        F32x8(unsafe { _mm256_xor_ps(self.0, _mm256_set1_ps(-0.0)) })
    }
}

impl Real for F32x8 {
    #[inline(always)]
    fn one() -> Self {
        // SAFETY: as above.
        F32x8(unsafe { _mm256_set1_ps(1.0) })
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        // SAFETY: as above; correctly rounded, as `f32::sqrt`.
        F32x8(unsafe { _mm256_sqrt_ps(self.0) })
    }
    #[inline(always)]
    fn where_positive(self, test: Self) -> Self {
        // SAFETY: as above. The ordered comparison is false for NaN, as `test > 0.0`.
        F32x8(unsafe {
            let positive = _mm256_cmp_ps::<_CMP_GT_OQ>(test.0, _mm256_setzero_ps());
            _mm256_and_ps(self.0, positive)
        })
    }
}

/// Eight 3-vectors, coordinate by coordinate, as a [`Vector`].
#[derive(Clone, Copy, Debug)]
pub(super) struct Vec3x8 {
    pub(super) x: F32x8,
    pub(super) y: F32x8,
    pub(super) z: F32x8,
}

impl Vec3x8 {
    /// Eight rows (x, y, z, pad) as lanes.
    #[inline(always)]
    pub(super) fn from_rows(rows: [__m128; LANES]) -> Self {
        let [x, y, z] = transpose_in(rows);
        Vec3x8 {
            x: F32x8(x),
            y: F32x8(y),
            z: F32x8(z),
        }
    }

    /// The lanes as eight rows (pad lanes zero).
    #[inline(always)]
    pub(super) fn to_rows(self) -> [__m128; LANES] {
        transpose_out([self.x.0, self.y.0, self.z.0])
    }
}

impl Add for Vec3x8 {
    type Output = Vec3x8;
    #[inline(always)]
    fn add(self, o: Vec3x8) -> Vec3x8 {
        Vec3x8 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
}

impl Sub for Vec3x8 {
    type Output = Vec3x8;
    #[inline(always)]
    fn sub(self, o: Vec3x8) -> Vec3x8 {
        Vec3x8 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
}

impl Vector for Vec3x8 {
    type Real = F32x8;
    #[inline(always)]
    fn dot(self, o: Self) -> F32x8 {
        (self.x * o.x + self.y * o.y) + self.z * o.z
    }
    #[inline(always)]
    fn scale(self, s: F32x8) -> Self {
        Vec3x8 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
}
