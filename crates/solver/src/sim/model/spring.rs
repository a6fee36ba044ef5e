//! The Hooke spring with damping along the spring: the one definition of its force,
//! energy and Jacobians.
//!
//! A spring joins particles `i` and `j` with rest length `L`, stiffness `k` (N/m) and
//! damping `c` (N s/m). With `x_ij = x_i - x_j`, `l = |x_ij|`, `d = x_ij / l` and
//! `v_ij = v_i - v_j`, the force on `i` is (the force on `j` is its negative)
//!
//! ```text
//! F_i = -k (l - L) d - c (v_ij . d) d  =  -(k (l - L) + c (v_ij . x_ij) / l) / l  x_ij,
//! ```
//!
//! evaluated in the second form ([`force_factor`] is the scalar in front of `x_ij`),
//! and the stored energy is `E = 1/2 k (l - L)^2`. The Jacobians (Baraff and Witkin 1998,
//! "Large steps in cloth simulation", section 4) are
//!
//! ```text
//! dF_i/dx_i = -k [ d d^T + (1 - L/l) (I - d d^T) ]      (= -dF_i/dx_j)
//! dF_i/dv_i = -c d d^T                                   (= -dF_i/dv_j)
//! ```
//!
//! where `dF/dx` leaves out the derivative of the damping term's direction, as Baraff and
//! Witkin do. The stiffness block is indefinite for a compressed spring (`l < L`); its
//! definite variant clamps `1 - L/l` at zero (Choi and Ko 2002, "Stable but responsive
//! cloth"), which keeps an implicit integrator's system positive definite.

use glam::{DMat3, DVec3};

use super::{Real, Vector, length, recip_or_zero};

/// The factor `s = -(k (l - L) + c (v . x) / l) / l` with `F_i = s x` for the spring
/// vector `x = x_i - x_j` and relative velocity `v = v_i - v_j` (module documentation);
/// 0 for coincident ends (`l = 0`). The factor is the same from either end (`x` and `v`
/// both change sign), so the two ends feel exactly opposite forces.
#[inline(always)]
pub fn force_factor<V: Vector>(x: V, v: V, rest: V::Real, k: V::Real, c: V::Real) -> V::Real {
    let len = length(x);
    let inv = recip_or_zero(len);
    let along = v.dot(x);
    -(k * (len - rest) + c * along * inv) * inv
}

/// The force `F_i` on end `i` (module documentation): [`force_factor`] times `x`.
#[inline(always)]
pub fn force<V: Vector>(x: V, v: V, rest: V::Real, k: V::Real, c: V::Real) -> V {
    x.scale(force_factor(x, v, rest, k, c))
}

/// The elastic energy `1/2 k (l - L)^2` of a spring of length `len` (J).
#[inline(always)]
pub fn energy<S: Real>(len: S, rest: S, k: S) -> S {
    let stretch = len - rest;
    let half = S::one() / (S::one() + S::one());
    half * k * stretch * stretch
}

/// The stiffness Jacobian `dF_i/dx_i` for the spring vector `x = x_i - x_j` (module
/// documentation); with `definite`, `1 - L/l` is clamped at zero so that `-block` is
/// positive semi-definite (Choi and Ko 2002). For `l = 0` it is `-k I`.
#[inline]
pub fn stiffness_jacobian(x: DVec3, rest: f64, k: f64, definite: bool) -> DMat3 {
    let l = x.length();
    if l <= 0.0 {
        return DMat3::from_diagonal(DVec3::splat(-k));
    }
    let d = x / l;
    let ddt = outer(d, d);
    let mut ratio = 1.0 - rest / l;
    if definite {
        ratio = ratio.max(0.0);
    }
    -k * (ddt + ratio * (DMat3::IDENTITY - ddt))
}

/// The damping Jacobian `dF_i/dv_i = -c d d^T` for the spring vector `x` (0 for `l = 0`).
#[inline]
pub fn damping_jacobian(x: DVec3, c: f64) -> DMat3 {
    let d = x.normalize_or_zero();
    -c * outer(d, d)
}

/// The outer product `a b^T`.
#[inline]
pub(crate) fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;

    fn samples() -> impl Iterator<Item = (DVec3, DVec3, f64, f64, f64)> {
        // Stretched, compressed, nearly aligned and oblique springs, moving ends.
        (0..24).map(|k| {
            let t = k as f64;
            let x = DVec3::new(
                0.9 * (0.7 * t).sin(),
                0.6 * (1.3 * t).cos(),
                0.4 + 0.3 * (0.4 * t).sin(),
            );
            let v = DVec3::new((0.5 * t).cos(), -0.3 * t.sin(), 0.2 * (2.0 * t).cos());
            (x, v, 0.3 + 0.05 * t, 10.0 + 7.0 * t, 0.1 * (k % 5) as f64)
        })
    }

    /// `F = -dE/dx_i + damping`: the elastic part is minus the gradient of the energy
    /// (central differences in f64), the damping part is `-c (v . d) d`.
    #[test]
    fn force_is_minus_the_energy_gradient_plus_damping() {
        for (x, v, rest, k, c) in samples() {
            let f = force(x, v, rest, k, c);
            let e = |x: DVec3| energy(length(x), rest, k);
            let eps = 1e-6;
            let grad = DVec3::new(
                e(x + DVec3::X * eps) - e(x - DVec3::X * eps),
                e(x + DVec3::Y * eps) - e(x - DVec3::Y * eps),
                e(x + DVec3::Z * eps) - e(x - DVec3::Z * eps),
            ) / (2.0 * eps);
            let d = x.normalize();
            let expected = -grad - c * v.dot(d) * d;
            let err = (f - expected).length();
            assert!(err <= 1e-7 * (1.0 + expected.length()), "{f} vs {expected}");
            // The undamped force is minus the gradient alone.
            let elastic = force(x, v, rest, k, 0.0);
            assert!((elastic + grad).length() <= 1e-7 * (1.0 + grad.length()));
            // Exactly opposite from the other end.
            assert_eq!(force(-x, -v, rest, k, c), -f);
        }
        assert_eq!(force(DVec3::ZERO, DVec3::X, 0.5, 10.0, 1.0), DVec3::ZERO);
    }

    /// The Jacobians are the derivatives of the force by central differences: in `x`
    /// (undamped, exactly the stiffness block) and in `v` (the damping block).
    #[test]
    fn jacobians_are_the_force_derivatives() {
        for (x, v, rest, k, c) in samples() {
            let kx = stiffness_jacobian(x, rest, k, false);
            let cv = damping_jacobian(x, c);
            let eps = 1e-6;
            for axis in 0..3 {
                let mut e = DVec3::ZERO;
                e[axis] = eps;
                let dx =
                    (force(x + e, v, rest, k, 0.0) - force(x - e, v, rest, k, 0.0)) / (2.0 * eps);
                let dv =
                    (force(x, v + e, rest, 0.0, c) - force(x, v - e, rest, 0.0, c)) / (2.0 * eps);
                assert!(
                    (kx.col(axis) - dx).length() <= 1e-6 * (1.0 + k),
                    "{axis}: {kx} {dx}"
                );
                assert!(
                    (cv.col(axis) - dv).length() <= 1e-6 * (1.0 + c),
                    "{axis}: {cv} {dv}"
                );
            }
            // The definite block: the exact one when stretched, clamped when compressed.
            let definite = stiffness_jacobian(x, rest, k, true);
            if x.length() >= rest {
                assert_eq!(definite, kx);
            } else {
                let d = x.normalize();
                assert!((definite - (-k * outer(d, d))).abs_diff_eq(DMat3::ZERO, 1e-9 * k));
            }
        }
    }

    /// The f32 instantiations (`Vec3A`, `Vec3`) follow the f64 one to f32 rounding, and
    /// agree with each other bit for bit.
    #[test]
    fn f32_instantiations_follow_f64() {
        for (x, v, rest, k, c) in samples() {
            let reference = force(x, v, rest, k, c);
            let (r, k32, c32) = (rest as f32, k as f32, c as f32);
            let a = force(x.as_vec3a(), v.as_vec3a(), r, k32, c32);
            let b = force(x.as_vec3(), v.as_vec3(), r, k32, c32);
            assert_eq!(Vec3A::from(b), a);
            let err = (a.as_dvec3() - reference).length();
            assert!(
                err <= 1e-5 * (1.0 + reference.length()),
                "{a} vs {reference}"
            );
            let e32 = energy(length(x.as_vec3a()), r, k32) as f64;
            let e64 = energy(length(x), rest, k);
            assert!((e32 - e64).abs() <= 1e-5 * (1.0 + e64));
        }
    }
}
