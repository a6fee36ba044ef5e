//! The XPBD distance constraint with compliance and damping: the one definition of its
//! projection (Macklin, Muller and Chentanez 2016, "XPBD: position-based simulation of
//! compliant constrained dynamics", equations 18 and 26).
//!
//! A spring of rest length `L`, stiffness `k` and damping `beta` becomes the constraint
//! `C = |x_i - x_j| - L` with compliance `alpha = 1/k`. Over a substep `h`, with
//! `alpha~ = alpha / h^2`, `gamma = alpha beta / h`, `n = (x_i - x_j) / |x_i - x_j|`,
//! inverse masses `w` and `x^n` the positions at the start of the substep, one
//! projection is
//!
//! ```text
//! dlambda = (-C - alpha~ lambda - gamma n.((x_i - x^n_i) - (x_j - x^n_j)))
//!           / ((1 + gamma)(w_i + w_j) + alpha~)
//! lambda += dlambda,  x_i += w_i dlambda n,  x_j -= w_j dlambda n.
//! ```
//!
//! Without damping (`gamma = 0`) this is equation 18, `dlambda = (-C - alpha~ lambda) /
//! (w_i + w_j + alpha~)`. The substep's constants of a constraint are [`Distance`]
//! (the denominator kept as its reciprocal), the projection is [`project`]; a constraint
//! with infinite compliance or two pinned ends (`w_i + w_j = 0`) moves nothing and is
//! left out by the callers.

use super::{Real, Vector, length, recip_or_zero};

/// The constants of one distance constraint over one substep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Distance<S> {
    /// Rest length `L` (m).
    pub rest: S,
    /// `alpha~ = alpha / h^2`.
    pub alpha_tilde: S,
    /// `gamma = alpha beta / h`.
    pub gamma: S,
    /// `1 / ((1 + gamma)(w_i + w_j) + alpha~)`.
    pub inv_denominator: S,
}

impl<S: Real> Distance<S> {
    /// The constants for rest length `rest`, compliance `alpha = 1/k`, damping `beta`,
    /// end inverse masses summing to `w_sum`, and a substep with `inv_h = 1/h` and
    /// `inv_h2 = 1/h^2`.
    #[inline(always)]
    pub fn new(rest: S, compliance: S, damping: S, w_sum: S, inv_h: S, inv_h2: S) -> Self {
        let alpha_tilde = compliance * inv_h2;
        let gamma = compliance * damping * inv_h;
        Distance {
            rest,
            alpha_tilde,
            gamma,
            inv_denominator: S::one() / ((S::one() + gamma) * w_sum + alpha_tilde),
        }
    }
}

/// One XPBD projection of the constraint between `x_i` and `x_j` (module documentation)
/// from the multiplier `lambda`: returns the new `x_i`, the new `x_j` and `dlambda`
/// (the caller adds it to `lambda`). Coincident ends (no direction) give `dlambda = 0`
/// and leave both ends where they are.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn project<V: Vector>(
    xi: V,
    xj: V,
    prev_i: V,
    prev_j: V,
    wi: V::Real,
    wj: V::Real,
    lambda: V::Real,
    constants: &Distance<V::Real>,
) -> (V, V, V::Real) {
    let d = xi - xj;
    let len = length(d);
    let n = d.scale(recip_or_zero(len));
    let damp = constants.gamma * n.dot((xi - prev_i) - (xj - prev_j));
    let dl = (((constants.rest - len) - constants.alpha_tilde * lambda) - damp)
        * constants.inv_denominator;
    let dl = dl.where_positive(len);
    (xi + n.scale(wi * dl), xj - n.scale(wj * dl), dl)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec3, Vec3A};

    fn samples() -> impl Iterator<Item = [DVec3; 4]> {
        (0..20).map(|k| {
            let t = k as f64;
            let xi = DVec3::new(0.3 * t.sin(), 0.2 + 0.1 * t.cos(), 0.05 * t);
            let xj = DVec3::new(-0.4, 0.1 * (2.0 * t).sin(), 0.3 + 0.02 * t);
            let di = DVec3::new(0.01 * t.cos(), -0.02, 0.005 * t.sin());
            [xi, xj, xi - di, xj + 0.5 * di]
        })
    }

    /// The projection's `dlambda` is the formula of equations 18 and 26 (evaluated
    /// directly in f64 from the constraint's definition); a rigid constraint
    /// (`alpha = 0`) is satisfied after one projection; the corrections conserve
    /// momentum and lie along the constraint direction.
    #[test]
    fn projection_is_the_xpbd_update() {
        for [xi, xj, pi, pj] in samples() {
            let (wi, wj, rest) = (2.0, 0.5, 0.35);
            for (compliance, damping) in [(0.0, 0.0), (1e-3, 0.0), (1e-3, 2.0)] {
                let (inv_h, inv_h2) = (60.0, 3600.0);
                let k = Distance::new(rest, compliance, damping, wi + wj, inv_h, inv_h2);
                let lambda = 0.01;
                let (a, b, dl) = project(xi, xj, pi, pj, wi, wj, lambda, &k);
                let n = (xi - xj).normalize();
                let expected_dl = (-(xi.distance(xj) - rest)
                    - k.alpha_tilde * lambda
                    - k.gamma * n.dot((xi - pi) - (xj - pj)))
                    / ((1.0 + k.gamma) * (wi + wj) + k.alpha_tilde);
                assert!((dl - expected_dl).abs() <= 1e-14 * (1.0 + expected_dl.abs()));
                if compliance == 0.0 {
                    let c_new = a.distance(b) - rest;
                    assert!(c_new.abs() < 1e-12, "C after a rigid projection: {c_new}");
                }
                // Momentum: the inverse-mass-weighted corrections cancel.
                let moved = (a - xi) / wi + (b - xj) / wj;
                assert!(moved.length() < 1e-12);
                // Along the constraint direction only.
                assert!((a - xi).cross(n).length() < 1e-12);
            }
        }
        let k = Distance::new(1.0, 0.0, 0.0, 2.0, 60.0, 3600.0);
        let p = DVec3::new(0.1, 0.2, 0.3);
        assert_eq!(project(p, p, p, p, 1.0, 1.0, 0.0, &k), (p, p, 0.0));
    }

    /// The f32 instantiations (`Vec3A`, `Vec3`) agree bit for bit and follow f64 to f32
    /// rounding.
    #[test]
    fn f32_instantiations_follow_f64() {
        for [xi, xj, pi, pj] in samples() {
            let k64 = Distance::new(0.35, 1e-3, 2.0, 2.5, 240.0, 240.0 * 240.0);
            let k32 = Distance::new(0.35f32, 1e-3, 2.0, 2.5, 240.0, 240.0 * 240.0);
            let (a, b, dl) = project(xi, xj, pi, pj, 2.0, 0.5, 0.01, &k64);
            let v = |x: DVec3| x.as_vec3a();
            let (a32, b32, dl32) = project(v(xi), v(xj), v(pi), v(pj), 2.0, 0.5, 0.01, &k32);
            let w = |x: DVec3| x.as_vec3();
            let (a3, b3, dl3) = project(w(xi), w(xj), w(pi), w(pj), 2.0, 0.5, 0.01, &k32);
            assert_eq!((Vec3A::from(a3), Vec3A::from(b3), dl3), (a32, b32, dl32));
            assert!((a32.as_dvec3() - a).length() < 1e-6);
            assert!((b32.as_dvec3() - b).length() < 1e-6);
            assert!((dl32 as f64 - dl).abs() < 1e-5 * (1.0 + dl.abs()));
        }
    }
}
