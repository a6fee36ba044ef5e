//! 3x3 singular value decomposition and rotation fitting in f64.
//!
//! [`svd3`] computes the *signed* SVD `A = U diag(s) V^T` with `U` and `V` proper
//! rotations (`det = +1`), `s0 >= s1 >= |s2|` and `s2 < 0` exactly when `det A < 0`. The
//! method follows McAdams, Selle, Tamstorf, Teran and Sifakis (2011), "Computing the
//! singular value decomposition of 3x3 matrices with minimal branching" in its structure:
//! Jacobi rotations find `V`, the columns of `B = A V` are sorted by length, and a Givens
//! QR factorization `B = U R` gives `U` (orthogonal even when `B` has a zero column) and
//! the signed singular values on the diagonal of `R`. Unlike that paper (single
//! precision, Jacobi on `A^T A`), the Jacobi rotations here are one-sided (Hestenes
//! 1958) on the columns of `A` itself, which keeps small singular values accurate.
//!
//! [`closest_rotation`] is the rotation `R = U V^T` of the signed SVD: the orthogonal
//! matrix with `det R = +1` nearest to `A` in the Frobenius norm, i.e. the maximizer of
//! `tr(R^T A)` over rotations. For `det A < 0` this is the "reflection fix" of Sorkine
//! and Alexa (2007) (flip the singular vector of the smallest singular value) and of
//! Arun, Huang and Blostein (1987) / Umeyama (1991) for rigid registration.

use glam::{DMat3, DVec3};

/// The signed SVD of a 3x3 matrix: `a = u * diag(sigma) * v^T`, `u` and `v` rotations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Svd3 {
    /// Left singular vectors (columns), a rotation.
    pub u: DMat3,
    /// Signed singular values, `sigma.x >= sigma.y >= |sigma.z|`.
    pub sigma: DVec3,
    /// Right singular vectors (columns), a rotation.
    pub v: DMat3,
}

/// One-sided (Hestenes) Jacobi: rotates pairs of the columns `b` until they are mutually
/// orthogonal, accumulating the rotations in the columns `v`, so that `b_in v = b_out`.
/// Working on the columns of `A` rather than on `A^T A` keeps the small singular values
/// accurate (the normal matrix would square the condition number).
///
/// Convergence is quadratic: once every pair's cosine `|b_p . b_q| / (|b_p| |b_q|)` is
/// below 1e-8 at the start of a sweep, that sweep leaves them near 1e-16, so it is the
/// last one (no extra sweep just to observe convergence).
fn orthogonalize_columns(b: &mut [DVec3; 3], v: &mut [DVec3; 3]) {
    const PAIRS: [(usize, usize); 3] = [(0, 1), (0, 2), (1, 2)];
    for _sweep in 0..30 {
        let mut largest_cosine: f64 = 0.0;
        for (p, q) in PAIRS {
            let alpha = b[p].length_squared();
            let beta = b[q].length_squared();
            let gamma = b[p].dot(b[q]);
            let scale = (alpha * beta).sqrt();
            if gamma == 0.0 || gamma.abs() <= 1e-15 * scale {
                continue;
            }
            largest_cosine = largest_cosine.max(gamma.abs() / scale);
            // The rotation that makes columns p and q orthogonal:
            // cot(2 theta) = (beta - alpha) / (2 gamma), t = tan(theta).
            let zeta = (beta - alpha) / (2.0 * gamma);
            let t = if zeta.abs() > 1e150 {
                0.5 / zeta
            } else {
                zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt())
            };
            let c = 1.0 / (1.0 + t * t).sqrt();
            let sn = c * t;
            let (bp, bq) = (b[p], b[q]);
            b[p] = c * bp - sn * bq;
            b[q] = sn * bp + c * bq;
            let (vp, vq) = (v[p], v[q]);
            v[p] = c * vp - sn * vq;
            v[q] = sn * vp + c * vq;
        }
        if largest_cosine < 1e-8 {
            return;
        }
    }
}

/// Signed SVD of `a`; see the module documentation. Total for finite input: the zero
/// matrix gives `u = v = I`, `sigma = 0`.
pub fn svd3(a: DMat3) -> Svd3 {
    svd3_from(a, DMat3::IDENTITY)
}

/// [`svd3`] with the Jacobi rotations started from the rotation `v0` instead of the
/// identity: `A v0` is rotated until its columns are orthogonal. When `v0` is close to
/// the answer (the right singular vectors of a nearby matrix, as in the next iteration
/// of a local/global solver) the columns start nearly orthogonal and fewer sweeps are
/// needed. The result is the same decomposition, to rounding. `v0` must be a rotation.
pub fn svd3_from(a: DMat3, v0: DMat3) -> Svd3 {
    // B = A V with orthogonal columns, then sort the columns of B (and V) by
    // decreasing length, keeping det V = 1.
    let start = a * v0;
    let mut b = [start.x_axis, start.y_axis, start.z_axis];
    let mut v = [v0.x_axis, v0.y_axis, v0.z_axis];
    orthogonalize_columns(&mut b, &mut v);
    let swap_columns = |b: &mut [DVec3; 3], v: &mut [DVec3; 3], i: usize, j: usize| {
        b.swap(i, j);
        v.swap(i, j);
        // An odd permutation flips det V; negating one swapped column restores it.
        b[j] = -b[j];
        v[j] = -v[j];
    };
    if b[0].length_squared() < b[1].length_squared() {
        swap_columns(&mut b, &mut v, 0, 1);
    }
    if b[0].length_squared() < b[2].length_squared() {
        swap_columns(&mut b, &mut v, 0, 2);
    }
    if b[1].length_squared() < b[2].length_squared() {
        swap_columns(&mut b, &mut v, 1, 2);
    }

    // Givens QR: B = U R. Each rotation G zeroes one subdiagonal entry, acting on rows
    // i and j of B (component i and j of every column), and U accumulates G^T.
    let mut u = [DVec3::X, DVec3::Y, DVec3::Z];
    for (i, j, k) in [(0usize, 1usize, 0usize), (0, 2, 0), (1, 2, 1)] {
        let x = b[k][i];
        let y = b[k][j];
        // The entries are column entries of A V, far from overflow for finite input
        // that fits a covariance; hypot's extra care is not needed here.
        let r = (x * x + y * y).sqrt();
        let (c, sn) = if r == 0.0 { (1.0, 0.0) } else { (x / r, y / r) };
        for col in b.iter_mut() {
            let (bi, bj) = (col[i], col[j]);
            col[i] = c * bi + sn * bj;
            col[j] = -sn * bi + c * bj;
        }
        let (ui, uj) = (u[i], u[j]);
        u[i] = c * ui + sn * uj;
        u[j] = -sn * ui + c * uj;
    }
    Svd3 {
        u: DMat3::from_cols(u[0], u[1], u[2]),
        sigma: DVec3::new(b[0].x, b[1].y, b[2].z),
        v: DMat3::from_cols(v[0], v[1], v[2]),
    }
}

/// The rotation nearest to `a` (maximizing `tr(R^T a)` with `det R = +1`): `U V^T` of the
/// signed SVD. See the module documentation.
///
/// For `det a > 0` (the common case in rotation fitting: a stretched rotation) the answer
/// is the orthogonal factor of the polar decomposition `a = Q H`, computed by Higham's
/// scaled Newton iteration `X <- (g X + X^-T / g) / 2`, `g = (|X^-1|_F / |X|_F)^(1/2)`
/// (Higham 1986, "Computing the polar decomposition with applications"), which
/// converges quadratically and costs a few cofactor matrices. Singular, nearly singular
/// or reflecting matrices go through [`svd3`] instead.
pub fn closest_rotation(a: DMat3) -> DMat3 {
    let norm2 = a.x_axis.length_squared() + a.y_axis.length_squared() + a.z_axis.length_squared();
    let det = a.determinant();
    // det / |a|^3 is at most 3^(-3/2); below 1e-6 of that the conditioning is poor.
    if det.is_nan() || det <= 1e-7 * norm2 * norm2.sqrt() {
        let svd = svd3(a);
        return svd.u * svd.v.transpose();
    }
    let mut x = a;
    for _ in 0..20 {
        // X^-T = cof(X) / det X, the cofactor matrix column by column.
        let cofactor = DMat3::from_cols(
            x.y_axis.cross(x.z_axis),
            x.z_axis.cross(x.x_axis),
            x.x_axis.cross(x.y_axis),
        );
        let d = x.x_axis.dot(cofactor.x_axis);
        let inverse_transpose = cofactor * (1.0 / d);
        let nx = x.x_axis.length_squared() + x.y_axis.length_squared() + x.z_axis.length_squared();
        let ni = inverse_transpose.x_axis.length_squared()
            + inverse_transpose.y_axis.length_squared()
            + inverse_transpose.z_axis.length_squared();
        let g = (ni / nx).sqrt().sqrt();
        let next = (x * g + inverse_transpose * (1.0 / g)) * 0.5;
        let change = (next - x)
            .to_cols_array()
            .iter()
            .map(|v| v * v)
            .sum::<f64>();
        x = next;
        if change <= 1e-30 {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pseudo_random(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    fn random_matrix(seed: &mut u64) -> DMat3 {
        DMat3::from_cols_array(&std::array::from_fn(|_| pseudo_random(seed)))
    }

    fn max_abs(m: DMat3) -> f64 {
        m.to_cols_array().iter().fold(0.0f64, |a, v| a.max(v.abs()))
    }

    fn check(a: DMat3) {
        let svd = svd3(a);
        let scale = max_abs(a).max(1e-300);
        let rebuilt = svd.u * DMat3::from_diagonal(svd.sigma) * svd.v.transpose();
        assert!(
            max_abs(rebuilt - a) <= 1e-13 * scale,
            "{a:?}: {:?}",
            rebuilt - a
        );
        for r in [svd.u, svd.v] {
            assert!(max_abs(r * r.transpose() - DMat3::IDENTITY) < 1e-13);
            assert!((r.determinant() - 1.0).abs() < 1e-13);
        }
        assert!(svd.sigma.x >= svd.sigma.y - 1e-13 * scale);
        assert!(svd.sigma.y >= svd.sigma.z.abs() - 1e-13 * scale);
        assert!(svd.sigma.x >= 0.0 && svd.sigma.y >= 0.0);
        if a.determinant() < -1e-12 * scale * scale * scale {
            assert!(svd.sigma.z < 0.0);
        }
    }

    #[test]
    fn random_matrices_decompose() {
        let mut seed = 7;
        for _ in 0..2000 {
            check(random_matrix(&mut seed));
        }
    }

    #[test]
    fn degenerate_and_structured_matrices_decompose() {
        let mut seed = 11;
        let r = closest_rotation(random_matrix(&mut seed));
        let cases = [
            DMat3::ZERO,
            DMat3::IDENTITY,
            -DMat3::IDENTITY,
            DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0)),
            DMat3::from_diagonal(DVec3::new(3.0, 3.0, 3.0)) * r,
            // Rank one and rank two.
            DMat3::from_cols(
                DVec3::new(1.0, 2.0, 3.0),
                DVec3::new(2.0, 4.0, 6.0),
                DVec3::ZERO,
            ),
            DMat3::from_cols(DVec3::X, DVec3::Y, DVec3::ZERO) * r,
            // Nearly singular and badly scaled.
            DMat3::from_diagonal(DVec3::new(1e6, 1.0, 1e-9)) * r,
            r * DMat3::from_diagonal(DVec3::new(2.0, 2.0, 1e-300)),
        ];
        for a in cases {
            check(a);
        }
    }

    /// The closest rotation beats random rotations at `tr(R^T A)`, and for `det A < 0`
    /// it is not the (improper) orthogonal polar factor.
    /// Warm-started decompositions equal cold ones (up to the signs and order that the
    /// sorted signed SVD fixes) in the rotation they give.
    #[test]
    fn warm_start_gives_the_same_rotation() {
        let mut seed = 23;
        for _ in 0..500 {
            let a = random_matrix(&mut seed);
            let near = a + DMat3::from_cols_array(&std::array::from_fn(|_| {
                1e-3 * pseudo_random(&mut seed)
            }));
            let cold = svd3(a);
            for v0 in [svd3(near).v, closest_rotation(random_matrix(&mut seed))] {
                let warm = svd3_from(a, v0);
                let rebuilt = warm.u * DMat3::from_diagonal(warm.sigma) * warm.v.transpose();
                assert!(max_abs(rebuilt - a) <= 1e-13 * max_abs(a));
                assert!((warm.sigma - cold.sigma).abs().max_element() <= 1e-13 * max_abs(a));
                assert!((warm.v.determinant() - 1.0).abs() < 1e-12);
                if cold.sigma.y - cold.sigma.z.abs() > 1e-6 {
                    let r_cold = cold.u * cold.v.transpose();
                    let r_warm = warm.u * warm.v.transpose();
                    assert!(max_abs(r_cold - r_warm) < 1e-9);
                }
            }
        }
    }

    /// The Newton polar path and the SVD path agree wherever both apply.
    #[test]
    fn polar_newton_matches_the_svd() {
        let mut seed = 19;
        let mut newton = 0;
        for _ in 0..2000 {
            let a = random_matrix(&mut seed);
            let svd = svd3(a);
            let reference = svd.u * svd.v.transpose();
            let fast = closest_rotation(a);
            assert!(max_abs(fast - reference) < 1e-10, "{a:?}");
            newton += usize::from(a.determinant() > 0.01);
        }
        assert!(newton > 500);
    }

    #[test]
    fn closest_rotation_maximizes_the_trace() {
        let mut seed = 3;
        for _ in 0..200 {
            let a = random_matrix(&mut seed);
            let best = closest_rotation(a);
            assert!((best.determinant() - 1.0).abs() < 1e-12);
            let score = |r: DMat3| {
                (r.transpose() * a)
                    .to_cols_array()
                    .iter()
                    .step_by(4)
                    .sum::<f64>()
            };
            for _ in 0..20 {
                let other = closest_rotation(random_matrix(&mut seed));
                assert!(score(other) <= score(best) + 1e-12);
            }
        }
        // A reflection's closest rotation is a proper rotation.
        let mirror = DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0));
        let fixed = closest_rotation(mirror * 2.0);
        assert!((fixed.determinant() - 1.0).abs() < 1e-14);
        // Rotations are their own closest rotation.
        let mut seed = 5;
        let r = closest_rotation(random_matrix(&mut seed));
        assert!(max_abs(closest_rotation(r) - r) < 1e-14);
        assert!(max_abs(closest_rotation(r * 4.0) - r) < 1e-14);
    }
}
