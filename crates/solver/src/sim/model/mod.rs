//! The force and constraint models of the mass-spring paths, each defined once.
//!
//! - [`spring`]: the Hooke spring with damping along the spring, its energy and its
//!   Jacobians (Baraff and Witkin 1998).
//! - [`distance`]: the XPBD distance constraint with compliance and damping (Macklin,
//!   Muller and Chentanez 2016, equations 18 and 26).
//!
//! Every path evaluates these functions: the f64 integrators of [`super::MassSpringSimulation`]
//! (the reference the others are tested against), the f32 real-time paths of
//! [`super::realtime`] (one lane at a time and eight lanes at a time on AVX2), and the
//! CPU twins of the WGSL kernels in `crate::gpu::springs` (whose WGSL counterparts are
//! in the shaders crate's `shared/springs.wgsl`, written in the same operation order).
//!
//! The functions are generic over a [`Vector`] and its [`Real`] scalar: `DVec3`/`f64`,
//! `Vec3A`/`f32`, `Vec3`/`f32`, and the real-time paths' eight-lane AVX2 registers. Each
//! operation of the traits is one IEEE operation per lane (no fused multiply-add, dot
//! products summed as `(x x' + y y') + z z'`), so an instantiation on eight lanes gives
//! the bits of eight one-lane evaluations. Everything is `#[inline(always)]`: the
//! functions compile into their callers' loops, with no call and no dynamic dispatch.

use std::ops::{Add, Div, Mul, Neg, Sub};

use glam::{DVec3, Vec3, Vec3A};

pub mod distance;
pub mod spring;

/// A floating-point scalar (or a register of lanes of one) that the models compute in.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// 1 (in every lane).
    fn one() -> Self;
    /// The square root (correctly rounded).
    fn sqrt(self) -> Self;
    /// `self` where `test > 0`, else 0 (per lane; 0 also where `test` is NaN).
    fn where_positive(self, test: Self) -> Self;
}

/// A 3-vector of [`Real`]s.
pub trait Vector: Copy + Add<Output = Self> + Sub<Output = Self> {
    /// The scalar type.
    type Real: Real;
    /// The dot product, summed as `(x x' + y y') + z z'`.
    fn dot(self, other: Self) -> Self::Real;
    /// `self` times the scalar `s`.
    fn scale(self, s: Self::Real) -> Self;
}

macro_rules! scalar {
    ($t:ty) => {
        impl Real for $t {
            #[inline(always)]
            fn one() -> Self {
                1.0
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn where_positive(self, test: Self) -> Self {
                if test > 0.0 { self } else { 0.0 }
            }
        }
    };
}
scalar!(f32);
scalar!(f64);

macro_rules! vector {
    ($v:ty, $t:ty) => {
        impl Vector for $v {
            type Real = $t;
            #[inline(always)]
            fn dot(self, o: Self) -> $t {
                (self.x * o.x + self.y * o.y) + self.z * o.z
            }
            #[inline(always)]
            fn scale(self, s: $t) -> Self {
                self * s
            }
        }
    };
}
vector!(DVec3, f64);
vector!(Vec3A, f32);
vector!(Vec3, f32);

/// The length `sqrt(x . x)`.
#[inline(always)]
pub fn length<V: Vector>(x: V) -> V::Real {
    x.dot(x).sqrt()
}

/// `1 / l` for `l > 0`, else 0.
#[inline(always)]
pub fn recip_or_zero<S: Real>(l: S) -> S {
    (S::one() / l).where_positive(l)
}
