//! Hyperelastic energy densities `psi(F)`, their first Piola-Kirchhoff stress
//! `P = dpsi/dF`, the fourth-order tangent `dP/dF` (a 9x9 matrix) and a definiteness-fixed
//! tangent for Newton's method.
//!
//! Notation: `F` the deformation gradient, `J = det F`, `I_C = tr(F^T F) = ||F||^2`,
//! `E = (F^T F - I) / 2` the Green strain, `eps = (F + F^T) / 2 - I` the small strain,
//! `cof F = dJ/dF = J F^-T` (columns `f1 x f2`, `f2 x f0`, `f0 x f1` for the columns
//! `f0, f1, f2` of `F`), `R` the rotation of the polar decomposition `F = R S` (for
//! `det F < 0` the column of the smallest singular value is flipped so that `det R = +1`).
//!
//! | type | `psi(F)` | `P(F)` |
//! |---|---|---|
//! | [`LinearElastic`] | `mu eps:eps + lambda/2 tr(eps)^2` | `2 mu eps + lambda tr(eps) I` |
//! | [`FixedCorotated`] (Stomakhin et al. 2012) | `mu ||F - R||^2 + lambda/2 (J - 1)^2` | `2 mu (F - R) + lambda (J - 1) cof F` |
//! | [`StVenantKirchhoff`] | `mu E:E + lambda/2 tr(E)^2` | `F (2 mu E + lambda tr(E) I)` |
//! | [`NeoHookean`] | `mu/2 (I_C - 3) - mu log J + lambda/2 (log J)^2` (`J > 0`) | `mu (F - F^-T) + lambda log J F^-T` |
//! | [`StableNeoHookean`] (Smith, de Goes, Kim 2018) | `mu/2 (I_C - 3) + lambda/2 (J - alpha)^2 - mu/2 log(I_C + 1)` | `mu (1 - 1/(I_C + 1)) F + lambda (J - alpha) cof F` |
//! | [`StableNeoHookeanSimple`] | `mu/2 (I_C - 3) + lambda/2 (J - alpha)^2`, `alpha = 1 + mu/lambda` | `mu F + lambda (J - alpha) cof F` |
//!
//! For Stable Neo-Hookean `alpha = 1 + 3 mu / (4 lambda)` makes the stress vanish at rest
//! (the energy does not: it is the constant [`Hyperelastic::psi`]`(I)`). The tangents are
//! derived as directional derivatives `dP[dF]`, using `d(cof F)[dF]` = columns
//! `df1 x f2 + f1 x df2`, ..., `d(F^-T)[dF] = -F^-T dF^T F^-T`, `d log J = F^-T : dF`, and
//! for the rotation `dR = R [w]x` with `w = (tr(S) I - S)^-1 axial(R^T dF - dF^T R)`
//! (from `R^T dF - dF^T R = W S + S W`, `W = R^T dR` skew; see e.g. Twigg and Kačić-Alesić
//! 2010, or Kim and Eberle 2022, "Dynamic deformables").
//!
//! Matrices over `F` are indexed by `vec(F)` in column-major order: entry `F_ab` (row `a`,
//! column `b`) is component `3 b + a`, the order of `DMat3::to_cols_array`.
//!
//! Definiteness fix ([`Hyperelastic::projected_dpdf`]): the tangent is returned unchanged
//! when it is positive semi-definite (tested by a 9x9 Cholesky factorization of
//! `dP/dF + delta I` with `delta = 1e-9 (|lambda| + mu)`), otherwise its eigenvalues are
//! clamped at zero (Teran, Sifakis, Irving and Fedkiw 2005; Smith et al. 2018), in the
//! singular-value frame where the 9x9 splits into a 3x3 and three 2x2 blocks
//! ([`project_isotropic`]): each negative eigenpair `(l, vec(U dF^ V^T))` of a block is
//! removed by a rank-one correction. [`project_psd`] clamps a general 9x9.
//!
//! Assembly calls [`Hyperelastic::element_terms`], which gives `psi`, `P` and the element
//! stiffness blocks at once. For the Stable Neo-Hookean energies it contracts the
//! closed-form tangent with the shape gradients directly
//! (`neo_hookean_like_stiffness`) wherever the tangent is confirmed positive definite
//! from its eigenvalues in the singular-value frame (Smith, de Goes and Kim 2019: the
//! twist and flip pairs `a +- s sigma_k` and a 3x3 scaling block), which needs neither
//! the SVD nor the 9x9; where it is not, the negative modes are clamped in closed form
//! too (the SVD, then rank-one stiffness terms per negative mode).

use glam::{DMat3, DVec3};
use nalgebra::{SMatrix, SymmetricEigen};

use super::material::Lame;
// `Material` moved to `super::material`; the old path is kept for one release.
#[doc(hidden)]
pub use super::material::Material;
use super::system::{UPPER_LEN, element_stiffness_upper};
use crate::error::{Error, Result};
use crate::linalg::closest_rotation;

/// A 9x9 matrix over `vec(F)` (column-major), e.g. `dP/dF`.
pub type Mat9 = SMatrix<f64, 9, 9>;

/// The energy or stress is undefined at this `F` (Neo-Hookean with `J <= 0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Undefined {
    /// `det F` where the evaluation failed.
    pub det: f64,
}

/// An isotropic hyperelastic energy density. `psi` never returns NaN for finite `F`:
/// where the energy is undefined it is `+inf` (a line search then backtracks), and the
/// derivatives report [`Undefined`].
pub trait Hyperelastic: Sync {
    /// Strain energy density `psi(F)` (J/m^3); `+inf` where undefined.
    fn psi(&self, f: DMat3) -> f64;
    /// First Piola-Kirchhoff stress `P = dpsi/dF` (Pa).
    fn pk1(&self, f: DMat3) -> Result<DMat3, Undefined>;
    /// The tangent `dP/dF` as a 9x9 matrix over column-major `vec(F)` (symmetric).
    fn dpdf(&self, f: DMat3) -> Result<Mat9, Undefined>;
    /// A scale of the moduli, for the definiteness test (`|lambda| + mu`).
    fn modulus_scale(&self) -> f64;
    /// `dP/dF` made positive semi-definite (see the module documentation): unchanged
    /// when a Cholesky factorization of `dP/dF + delta I` succeeds, otherwise clamped in
    /// the singular-value frame by [`project_isotropic`] (every model here except the
    /// linear one, whose tangent is PSD, is isotropic).
    fn projected_dpdf(&self, f: DMat3) -> Result<Mat9, Undefined> {
        let mut k = self.dpdf(f)?;
        if !is_positive_definite_shifted(&k, 1e-9 * self.modulus_scale()) {
            project_isotropic_in_place(self, f, &mut k)?;
        }
        Ok(k)
    }
    /// `psi(F)` and `P(F)` in one call (the gradient pass); the Stable Neo-Hookean
    /// energies share `I_C`, `J` and `cof F` between the two.
    fn energy_and_stress(&self, f: DMat3) -> Result<(f64, DMat3), Undefined> {
        Ok((self.psi(f), self.pk1(f)?))
    }
    /// `psi`, `P` and the tangent (definiteness-fixed when `projected`) in one call, for
    /// assembly. The default evaluates them one by one; the Stable Neo-Hookean energies
    /// share the invariants `I_C`, `J` and `cof F` between the three.
    fn evaluate(&self, f: DMat3, projected: bool) -> Result<Evaluation, Undefined> {
        Ok(Evaluation {
            psi: self.psi(f),
            pk1: self.pk1(f)?,
            tangent: if projected {
                self.projected_dpdf(f)?
            } else {
                self.dpdf(f)?
            },
        })
    }
    /// One linear tetrahedron's share of the assembly: returns `psi(F)` and `P(F)` and
    /// writes the ten upper 3x3 blocks of its stiffness `W B^T K B` to `out` (`K` the
    /// tangent, definiteness-fixed when `projected`; `g` the shape-function gradients and
    /// `w` the rest volume; layout of `element_stiffness_upper`). The default goes
    /// through the 9x9 tangent; the Stable Neo-Hookean energies contract their
    /// closed-form tangent with the shape gradients directly where it is positive
    /// definite (`neo_hookean_like_stiffness`).
    ///
    /// An assembly hook with the crate's internal block layout: implementations of
    /// other energies keep the default, and callers go through [`super::FemSystem`].
    #[doc(hidden)]
    fn element_terms(
        &self,
        f: DMat3,
        g: &[DVec3; 4],
        w: f64,
        projected: bool,
        out: &mut [f64; UPPER_LEN],
    ) -> Result<(f64, DMat3), Undefined> {
        let e = self.evaluate(f, projected)?;
        element_stiffness_upper(&e.tangent, g, w, out);
        Ok((e.psi, e.pk1))
    }
}

/// Everything assembly needs of one element state: [`Hyperelastic::evaluate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    /// `psi(F)`.
    pub psi: f64,
    /// `P(F)`.
    pub pk1: DMat3,
    /// `dP/dF`, definiteness-fixed when asked for.
    pub tangent: Mat9,
}

/// Whether the symmetric `k + delta I` is positive definite: a Cholesky factorization
/// `L L^T` of the 9x9, written out (about 165 multiply-adds, nine square roots), stopped
/// at the first pivot that is not positive (or NaN).
fn is_positive_definite_shifted(k: &Mat9, delta: f64) -> bool {
    let a = k.as_slice();
    // Row-major lower triangle of L.
    let mut l = [0.0f64; 81];
    for j in 0..9 {
        let lj = 9 * j;
        let mut d = a[lj + j] + delta;
        for p in 0..j {
            d -= l[lj + p] * l[lj + p];
        }
        if !positive(d) {
            return false;
        }
        let pivot = d.sqrt();
        let inv = 1.0 / pivot;
        l[lj + j] = pivot;
        for i in j + 1..9 {
            let li = 9 * i;
            // Column j of the symmetric k (column-major): entries 9 j + i.
            let mut v = a[lj + i];
            for p in 0..j {
                v -= l[li + p] * l[lj + p];
            }
            l[li + j] = v * inv;
        }
    }
    true
}

/// `x > 0`, false for NaN: a pivot test.
#[inline]
fn positive(x: f64) -> bool {
    x > 0.0
}

/// `k += c w w^T` for the 9-vector `w`.
#[inline]
fn add_rank_one(k: &mut Mat9, c: f64, w: &[f64; 9]) {
    let ks = k.as_mut_slice();
    for col in 0..9 {
        let cw = c * w[col];
        for row in 0..9 {
            ks[9 * col + row] += cw * w[row];
        }
    }
}

/// `vec(U M V^T)` (column-major) for the matrix `M = sum_t m_t E_(a_t b_t)`, given as
/// (row, column, coefficient) terms.
#[inline]
fn rotated_basis(u: DMat3, v: DMat3, terms: &[(usize, usize, f64)]) -> [f64; 9] {
    let mut w = [0.0; 9];
    for &(a, b, m) in terms {
        let (ua, vb) = (u.col(a), v.col(b));
        for col in 0..3 {
            for row in 0..3 {
                w[3 * col + row] += m * ua[row] * vb[col];
            }
        }
    }
    w
}

/// The PSD projection of an isotropic energy's tangent in its singular-value frame
/// (Teran, Sifakis, Irving and Fedkiw 2005, "Robust quasistatic finite elements and
/// flesh simulation"): with the signed SVD `F = U diag(sigma) V^T`,
/// `dP/dF(F) = T K^ T^T` where `T = V (x) U` (the orthogonal map
/// `vec(dF^) -> vec(U dF^ V^T)`) and `K^ = dP/dF(diag(sigma))` is block diagonal: a 3x3
/// block on the diagonal entries `(00, 11, 22)` of `dF^` and 2x2 blocks on the pairs
/// `(01, 10)`, `(02, 20)`, `(12, 21)`. The eigenpairs of those blocks (closed form for
/// the 2x2 ones, a 3x3 symmetric eigensolver only where the 3x3 block is indefinite) are
/// eigenpairs `(l, vec(U dF^ V^T))` of the 9x9, so clamping its negative eigenvalues at
/// zero is the sum of rank-one corrections `-l w w^T` over the negative ones: the same
/// matrix as clamping the full 9x9, at the cost of the SVD and a few 9x9 rank-one
/// updates (the eigenvectors are `vec(U (v0 E_ab + v1 E_ba) V^T)` for a 2x2 block, the
/// twist and flip modes of Smith, de Goes and Kim 2019, and `vec(U diag(q) V^T)` for
/// the 3x3 one).
pub fn project_isotropic<E: Hyperelastic + ?Sized>(
    energy: &E,
    f: DMat3,
) -> Result<Mat9, Undefined> {
    let mut k = energy.dpdf(f)?;
    project_isotropic_in_place(energy, f, &mut k)?;
    Ok(k)
}

/// [`project_isotropic`] of the tangent `k = dP/dF(F)` already evaluated.
pub(crate) fn project_isotropic_in_place<E: Hyperelastic + ?Sized>(
    energy: &E,
    f: DMat3,
    k: &mut Mat9,
) -> Result<(), Undefined> {
    let svd = crate::linalg::svd3(f);
    let khat = energy.dpdf(DMat3::from_diagonal(svd.sigma))?;
    let (u, v) = (svd.u, svd.v);
    // Column-major vec: entry (a, b) is 3 b + a; diagonal entries 0, 4, 8.
    let diag = [0usize, 4, 8];
    let block = nalgebra::Matrix3::from_fn(|i, j| khat[(diag[i], diag[j])]);
    if nalgebra::Cholesky::new(block).is_none() {
        let eig = nalgebra::SymmetricEigen::new(block);
        for (l, q) in eig.eigenvalues.iter().zip(eig.eigenvectors.column_iter()) {
            if *l < 0.0 {
                let w = rotated_basis(u, v, &[(0, 0, q[0]), (1, 1, q[1]), (2, 2, q[2])]);
                add_rank_one(k, -l, &w);
            }
        }
    }
    // The pairs (vec index of entry (a, b), of entry (b, a)).
    for (p, q) in [(3usize, 1usize), (6, 2), (7, 5)] {
        let (a, b, c) = (
            khat[(p, p)],
            0.5 * (khat[(p, q)] + khat[(q, p)]),
            khat[(q, q)],
        );
        let m = 0.5 * (a + c);
        let r = (0.25 * (a - c) * (a - c) + b * b).sqrt();
        let (hi, lo) = (m + r, m - r);
        if lo >= 0.0 {
            continue;
        }
        // The unit eigenvector of lo (the better conditioned of two forms); hi's is
        // orthogonal to it.
        let (mut v0, mut v1) = if (lo - c).abs() >= (lo - a).abs() {
            (lo - c, b)
        } else {
            (b, lo - a)
        };
        let n2 = v0 * v0 + v1 * v1;
        if n2 == 0.0 {
            // b = 0 and a = c = lo: the block is lo I.
            (v0, v1) = (1.0, 0.0);
        } else {
            let inv = 1.0 / n2.sqrt();
            (v0, v1) = (v0 * inv, v1 * inv);
        }
        let (row_p, col_p) = (p % 3, p / 3);
        let mode =
            |x0: f64, x1: f64| rotated_basis(u, v, &[(row_p, col_p, x0), (col_p, row_p, x1)]);
        add_rank_one(k, -lo, &mode(v0, v1));
        if hi < 0.0 {
            add_rank_one(k, -hi, &mode(-v1, v0));
        }
    }
    Ok(())
}

/// Makes the symmetric `k` positive semi-definite in place: unchanged when `k + delta I`
/// has a Cholesky factor, otherwise its negative eigenvalues are set to zero.
pub fn project_psd(k: &mut Mat9, delta: f64) {
    let mut shifted = *k;
    for i in 0..9 {
        shifted[(i, i)] += delta;
    }
    if nalgebra::Cholesky::new(shifted).is_some() {
        return;
    }
    let eig = SymmetricEigen::new(*k);
    let mut lambda = eig.eigenvalues;
    for l in lambda.iter_mut() {
        *l = l.max(0.0);
    }
    *k = eig.eigenvectors * Mat9::from_diagonal(&lambda) * eig.eigenvectors.transpose();
}

/// The unit matrix `E_k` of component `k` of column-major `vec(F)`.
fn basis(k: usize) -> DMat3 {
    let mut a = [0.0; 9];
    a[k] = 1.0;
    DMat3::from_cols_array(&a)
}

/// `dP/dF` from its directional derivative `dp(dF)`: column `k` is `vec(dp(E_k))`.
fn tangent_from(dp: impl Fn(DMat3) -> DMat3) -> Mat9 {
    let mut k = Mat9::zeros();
    for c in 0..9 {
        let col = dp(basis(c)).to_cols_array();
        for r in 0..9 {
            k[(r, c)] = col[r];
        }
    }
    // Symmetrize against rounding (the exact tangent of a hyperelastic energy is).
    (k + k.transpose()) * 0.5
}

/// Frobenius inner product `A : B`.
#[inline]
pub(crate) fn ddot(a: DMat3, b: DMat3) -> f64 {
    a.x_axis.dot(b.x_axis) + a.y_axis.dot(b.y_axis) + a.z_axis.dot(b.z_axis)
}

/// The cofactor matrix `cof F = dJ/dF = J F^-T`.
#[inline]
pub(crate) fn cofactor(f: DMat3) -> DMat3 {
    DMat3::from_cols(
        f.y_axis.cross(f.z_axis),
        f.z_axis.cross(f.x_axis),
        f.x_axis.cross(f.y_axis),
    )
}

/// The directional derivative of the cofactor matrix, `d(cof F)[dF]`.
fn cofactor_derivative(f: DMat3, df: DMat3) -> DMat3 {
    DMat3::from_cols(
        df.y_axis.cross(f.z_axis) + f.y_axis.cross(df.z_axis),
        df.z_axis.cross(f.x_axis) + f.z_axis.cross(df.x_axis),
        df.x_axis.cross(f.y_axis) + f.x_axis.cross(df.y_axis),
    )
}

/// Adds `scale * d^2 J / dF^2` to `k`. In 3x3 blocks over the columns `f0, f1, f2` of
/// `F` the Hessian of the determinant is
/// `[[0, -[f2]x, [f1]x], [[f2]x, 0, -[f0]x], [-[f1]x, [f0]x, 0]]` (`[v]x` the cross
/// product matrix): the derivative of `cof F` written out, as in Smith, de Goes and Kim
/// (2018).
fn add_det_hessian(k: &mut Mat9, f: DMat3, scale: f64) {
    let cols = [f.x_axis, f.y_axis, f.z_axis];
    // (block row, block column, column of F in the cross product, sign)
    const BLOCKS: [(usize, usize, usize, f64); 6] = [
        (0, 1, 2, -1.0),
        (0, 2, 1, 1.0),
        (1, 0, 2, 1.0),
        (1, 2, 0, -1.0),
        (2, 0, 1, -1.0),
        (2, 1, 0, 1.0),
    ];
    for (bi, bj, c, sign) in BLOCKS {
        let v = cols[c] * (sign * scale);
        let (r0, c0) = (3 * bi, 3 * bj);
        k[(r0, c0 + 1)] -= v.z;
        k[(r0, c0 + 2)] += v.y;
        k[(r0 + 1, c0)] += v.z;
        k[(r0 + 1, c0 + 2)] -= v.x;
        k[(r0 + 2, c0)] -= v.y;
        k[(r0 + 2, c0 + 1)] += v.x;
    }
}

/// The tangent of `mu/2 I_C + lambda/2 (J - alpha)^2 + g(I_C)` written out:
/// `a I + b vec(F) vec(F)^T + lambda vec(cof F) vec(cof F)^T + lambda (J - alpha) d^2J/dF^2`
/// with the caller's coefficients (Stable Neo-Hookean: `a = mu (1 - 1/(I_C + 1))`,
/// `b = 2 mu / (I_C + 1)^2`; the simple variant: `a = mu`, `b = 0`).
fn neo_hookean_like_tangent(f: DMat3, a: f64, b: f64, lambda: f64, dj: f64) -> Mat9 {
    neo_hookean_like_tangent_with(f, cofactor(f), a, b, lambda, dj)
}

/// [`neo_hookean_like_tangent`] with `cof F` given.
#[inline]
fn neo_hookean_like_tangent_with(
    f: DMat3,
    cof: DMat3,
    a: f64,
    b: f64,
    lambda: f64,
    dj: f64,
) -> Mat9 {
    let fv = f.to_cols_array();
    let cv = cof.to_cols_array();
    let mut k = [0.0f64; 81];
    for c in 0..9 {
        let (bf, lc) = (b * fv[c], lambda * cv[c]);
        for r in 0..9 {
            k[9 * c + r] = bf * fv[r] + lc * cv[r];
        }
        k[10 * c] += a;
    }
    let mut k = Mat9::from_column_slice(&k);
    add_det_hessian(&mut k, f, lambda * dj);
    k
}

/// The element stiffness blocks (layout of [`element_stiffness_upper`]) of the tangent
/// `K = a I + b vec(F) vec(F)^T + lambda vec(cof F) vec(cof F)^T + s d^2J/dF^2`
/// contracted with the shape gradients in closed form, without forming `K`: with
/// `p_i = F g_i`, `q_i = cof(F) g_i` and `r_ij = F (g_i x g_j)`,
///
/// ```text
/// H_ij = W (a (g_i . g_j) I + b p_i p_j^T + lambda q_i q_j^T - s [r_ij]x)
/// ```
///
/// (the last term from `d^2J/dF_am dF_bn = eps_abc eps_mnk F_ck`; `[v]x` the cross
/// product matrix). About 400 multiply-adds against some 750 for forming `K` and
/// contracting it.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn neo_hookean_like_stiffness(
    f: DMat3,
    cof: DMat3,
    a: f64,
    b: f64,
    lambda: f64,
    s: f64,
    g: &[DVec3; 4],
    w: f64,
    out: &mut [f64; UPPER_LEN],
) {
    let p = g.map(|gi| f * gi);
    let q = g.map(|gi| cof * gi);
    let mut block = 0;
    for i in 0..4 {
        let (pi, qi) = (p[i] * (b * w), q[i] * (lambda * w));
        for j in i..4 {
            let (pj, qj) = (p[j], q[j]);
            let d = a * w * g[i].dot(g[j]);
            let r = f * g[i].cross(g[j]) * (s * w);
            let o = &mut out[9 * block..9 * block + 9];
            for row in 0..3 {
                for col in 0..3 {
                    o[3 * row + col] = pi[row] * pj[col] + qi[row] * qj[col];
                }
            }
            o[0] += d;
            o[4] += d;
            o[8] += d;
            o[1] += r.z;
            o[2] -= r.y;
            o[3] -= r.z;
            o[5] += r.x;
            o[6] += r.y;
            o[7] -= r.x;
            block += 1;
        }
    }
}

/// The eigenvalues of the symmetric 3x3 `c`, largest first, in closed form (the
/// trigonometric solution of the characteristic cubic; Smith 1961, "Eigenvalues of a
/// symmetric 3 x 3 matrix").
fn symmetric_eigenvalues3(c: DMat3) -> [f64; 3] {
    let (c00, c11, c22) = (c.x_axis.x, c.y_axis.y, c.z_axis.z);
    let (c01, c02, c12) = (c.y_axis.x, c.z_axis.x, c.z_axis.y);
    let off = c01 * c01 + c02 * c02 + c12 * c12;
    let q = (c00 + c11 + c22) / 3.0;
    let (d0, d1, d2) = (c00 - q, c11 - q, c22 - q);
    let p2 = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off;
    if p2 <= 0.0 {
        return [q; 3];
    }
    let p = (p2 / 6.0).sqrt();
    // det((C - q I) / p) / 2, in [-1, 1] up to rounding.
    let det =
        d0 * (d1 * d2 - c12 * c12) - c01 * (c01 * d2 - c12 * c02) + c02 * (c01 * c12 - d1 * c02);
    let r = (det / (2.0 * p * p * p)).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let largest = q + 2.0 * p * phi.cos();
    let smallest = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    [largest, 3.0 * q - largest - smallest, smallest]
}

/// Whether `a I + b vec(F) vec(F)^T + lambda vec(cof F) vec(cof F)^T + s d^2J/dF^2` has
/// every eigenvalue above `delta`, from its eigenvalues in the singular-value frame
/// (Smith, de Goes and Kim 2019): the twist and flip pairs `a +- s sigma_k` and the 3x3
/// block `a I + b sigma sigma^T + lambda c c^T + s [[0, s2, s1], [s2, 0, s0], [s1, s0,
/// 0]]` on the scaling modes (`c = (s1 s2, s0 s2, s0 s1)`), the singular values from
/// the eigenvalues of `F^T F` (the smallest, signed, as `J / (s0 s1)`). No SVD. Answers
/// false where it cannot tell (a caller then runs the exact test): the margin `delta`
/// covers the rounding of the closed-form singular values.
fn neo_hookean_like_definite(
    f: DMat3,
    j: f64,
    a: f64,
    b: f64,
    lambda: f64,
    s: f64,
    delta: f64,
) -> bool {
    let c = f.transpose() * f;
    // First a bound without the cubic: every eigenvalue is at least
    // a - |s| max(sigma_max, rho(H^)), the b and lambda terms being PSD, with
    // sigma_max^2 <= |C|_F and rho(H^) <= |H^|_F = (2 I_C)^(1/2). Enough in most
    // stretched states; the exact test below decides the rest.
    let ic = c.x_axis.x + c.y_axis.y + c.z_axis.z;
    let c_norm = ddot(c, c).sqrt();
    if positive(a - s.abs() * c_norm.sqrt().max((2.0 * ic).sqrt()) - delta) {
        return true;
    }
    let [e0, e1, _] = symmetric_eigenvalues3(c);
    let (s0, s1) = (e0.max(0.0).sqrt(), e1.max(0.0).sqrt());
    if !positive(s0 * s1) {
        return false;
    }
    let s2 = j / (s0 * s1);
    // Twist and flip: the smallest is a - |s| max |sigma_k| = a - |s| s0.
    if !positive(a - s.abs() * s0 - delta) {
        return false;
    }
    let sigma = [s0, s1, s2];
    let c = [s1 * s2, s0 * s2, s0 * s1];
    let hj = [[0.0, s2, s1], [s2, 0.0, s0], [s1, s0, 0.0]];
    is_definite3(|r, k| {
        let diagonal = if r == k { a - delta } else { 0.0 };
        diagonal + b * sigma[r] * sigma[k] + lambda * c[r] * c[k] + s * hj[r][k]
    })
}

/// Whether the symmetric 3x3 with entries `m(r, k)` is positive definite: its Cholesky
/// factorization written out, stopped at the first pivot that is not positive.
#[inline]
fn is_definite3(m: impl Fn(usize, usize) -> f64) -> bool {
    let l00 = m(0, 0);
    if !positive(l00) {
        return false;
    }
    let l00 = l00.sqrt();
    let (l10, l20) = (m(1, 0) / l00, m(2, 0) / l00);
    let d1 = m(1, 1) - l10 * l10;
    if !positive(d1) {
        return false;
    }
    let l11 = d1.sqrt();
    let l21 = (m(2, 1) - l20 * l10) / l11;
    positive(m(2, 2) - l20 * l20 - l21 * l21)
}

/// The closed-form definiteness test used by the Stable Neo-Hookean element kernels, for
/// tests (`false` for the other energies).
#[cfg(test)]
pub(crate) fn tangent_is_definite(m: &Material, f: DMat3) -> bool {
    let state = match m {
        Material::StableNeoHookean(e) => e.state(f),
        Material::StableNeoHookeanSimple(e) => e.state(f),
        _ => return false,
    };
    let [a, b, lambda, dj] = state.coefficients;
    let delta = 1e-6 * m.modulus_scale();
    neo_hookean_like_definite(f, state.j, a, b, lambda, lambda * dj, delta)
}

/// The three evaluation methods of [`Hyperelastic`] for a Stable Neo-Hookean-like
/// energy with a `state(f) -> NeoHookeanLike` method: energy and stress, the element
/// kernel and the 9x9 route, all from one evaluation of the invariants.
macro_rules! neo_hookean_like_methods {
    () => {
        #[inline]
        fn energy_and_stress(&self, f: DMat3) -> Result<(f64, DMat3), Undefined> {
            let state = self.state(f);
            Ok((state.psi, state.pk1(f)))
        }
        fn element_terms(
            &self,
            f: DMat3,
            g: &[DVec3; 4],
            w: f64,
            projected: bool,
            out: &mut [f64; UPPER_LEN],
        ) -> Result<(f64, DMat3), Undefined> {
            neo_hookean_like_element(self, f, &self.state(f), g, w, projected, out)
        }
        fn evaluate(&self, f: DMat3, projected: bool) -> Result<Evaluation, Undefined> {
            neo_hookean_like_evaluate(self, f, &self.state(f), projected)
        }
    };
}

/// A Stable Neo-Hookean-like energy evaluated at `F`: `cof F`, `J`, `psi(F)` and the
/// coefficients `[a, b, lambda, J - alpha]` of its stress `P = a F + lambda (J - alpha)
/// cof F` and tangent ([`neo_hookean_like_tangent`]), computed once for the energy, the
/// stress and the stiffness.
struct NeoHookeanLike {
    cof: DMat3,
    j: f64,
    psi: f64,
    coefficients: [f64; 4],
}

impl NeoHookeanLike {
    #[inline]
    fn pk1(&self, f: DMat3) -> DMat3 {
        let [a, _, lambda, dj] = self.coefficients;
        f * a + self.cof * (lambda * dj)
    }
}

/// [`Hyperelastic::element_terms`] of a Stable Neo-Hookean-like energy: the stiffness
/// blocks in closed form ([`neo_hookean_like_stiffness`]), plus, when a projection is
/// asked for and [`neo_hookean_like_definite`] cannot confirm the tangent positive
/// definite, the closed-form clamp of its negative modes ([`project_neo_hookean_like`]).
/// The 9x9 tangent is never formed.
fn neo_hookean_like_element<E: Hyperelastic>(
    energy: &E,
    f: DMat3,
    state: &NeoHookeanLike,
    g: &[DVec3; 4],
    w: f64,
    projected: bool,
    out: &mut [f64; UPPER_LEN],
) -> Result<(f64, DMat3), Undefined> {
    let [a, b, lambda, dj] = state.coefficients;
    let s = lambda * dj;
    let scale = energy.modulus_scale();
    neo_hookean_like_stiffness(f, state.cof, a, b, lambda, s, g, w, out);
    if projected && !neo_hookean_like_definite(f, state.j, a, b, lambda, s, 1e-6 * scale) {
        project_neo_hookean_like(f, [a, b, lambda, s], 1e-9 * scale, g, w, out);
    }
    Ok((state.psi, state.pk1(f)))
}

/// The definiteness fix of [`neo_hookean_like_element`] in closed form, added to the
/// stiffness blocks `out` of the unprojected tangent: with the signed SVD
/// `F = U diag(sigma) V^T`, the tangent's eigenpairs are the flip and twist modes
/// `(a -+ s sigma_k, vec(U (E_ij +- E_ji) V^T) / sqrt 2)` for the pairs `(i, j)` with
/// `k` the third index, and the eigenpairs `(l, vec(U diag(q) V^T))` of the 3x3 scaling
/// block of [`neo_hookean_like_definite`] (Smith, de Goes and Kim 2019). Clamping a
/// negative eigenvalue `l` of mode `W` adds `-l W_e (W g_i)(W g_j)^T` to block `(i, j)`.
/// As in [`Hyperelastic::projected_dpdf`], nothing changes when no eigenvalue is below
/// `-delta`.
fn project_neo_hookean_like(
    f: DMat3,
    [a, b, lambda, s]: [f64; 4],
    delta: f64,
    g: &[DVec3; 4],
    w: f64,
    out: &mut [f64; UPPER_LEN],
) {
    let svd = crate::linalg::svd3(f);
    let (u, v) = (svd.u, svd.v);
    let sigma = svd.sigma.to_array();
    let pairs = [(0usize, 1usize, 2usize), (0, 2, 1), (1, 2, 0)];
    // Scaling block, as in `neo_hookean_like_definite`.
    let c = [
        sigma[1] * sigma[2],
        sigma[0] * sigma[2],
        sigma[0] * sigma[1],
    ];
    let hj = [
        [0.0, sigma[2], sigma[1]],
        [sigma[2], 0.0, sigma[0]],
        [sigma[1], sigma[0], 0.0],
    ];
    let entry = |r: usize, k: usize| {
        let diagonal = if r == k { a } else { 0.0 };
        diagonal + b * sigma[r] * sigma[k] + lambda * c[r] * c[k] + s * hj[r][k]
    };
    let scaling_definite = is_definite3(|r, k| entry(r, k) + if r == k { delta } else { 0.0 });
    let twist_flip_min = pairs
        .iter()
        .map(|&(_, _, k)| a - (s * sigma[k]).abs())
        .fold(f64::INFINITY, f64::min);
    if scaling_definite && twist_flip_min >= -delta {
        return;
    }
    // A mode M = U dF^ V^T acts on a shape gradient as M g = U dF^ (V^T g).
    let vg = g.map(|gi| v.transpose() * gi);
    let ucols = [u.x_axis, u.y_axis, u.z_axis];
    let half = std::f64::consts::FRAC_1_SQRT_2;
    for (i, j, k) in pairs {
        for (eigenvalue, sign) in [(a - s * sigma[k], 1.0), (a + s * sigma[k], -1.0)] {
            if eigenvalue < 0.0 {
                // M = (u_i v_j^T + sign u_j v_i^T) / sqrt 2.
                let r = vg.map(|x| (ucols[i] * x[j] + ucols[j] * (sign * x[i])) * half);
                add_mode(out, -eigenvalue * w, &r);
            }
        }
    }
    if !scaling_definite {
        let block = nalgebra::Matrix3::from_fn(entry);
        let eig = nalgebra::SymmetricEigen::new(block);
        for (l, q) in eig.eigenvalues.iter().zip(eig.eigenvectors.column_iter()) {
            if *l < 0.0 {
                // M = U diag(q) V^T.
                let q = DVec3::new(q[0], q[1], q[2]);
                let r = vg.map(|x| u * (q * x));
                add_mode(out, -l * w, &r);
            }
        }
    }
}

/// Adds `c r_i r_j^T` to the upper stiffness blocks `out`, with `r_i = M g_i` for a mode
/// `M`: the element stiffness of the 9x9 term `c vec(M) vec(M)^T`.
fn add_mode(out: &mut [f64; UPPER_LEN], c: f64, r: &[DVec3; 4]) {
    let mut block = 0;
    for i in 0..4 {
        let ri = r[i] * c;
        for rj in &r[i..] {
            let o = &mut out[9 * block..9 * block + 9];
            for row in 0..3 {
                for col in 0..3 {
                    o[3 * row + col] += ri[row] * rj[col];
                }
            }
            block += 1;
        }
    }
}

/// [`Hyperelastic::evaluate`] of a Stable Neo-Hookean-like energy.
fn neo_hookean_like_evaluate<E: Hyperelastic>(
    energy: &E,
    f: DMat3,
    state: &NeoHookeanLike,
    projected: bool,
) -> Result<Evaluation, Undefined> {
    let [a, b, lambda, dj] = state.coefficients;
    let mut tangent = neo_hookean_like_tangent_with(f, state.cof, a, b, lambda, dj);
    if projected && !is_positive_definite_shifted(&tangent, 1e-9 * energy.modulus_scale()) {
        project_isotropic_in_place(energy, f, &mut tangent)?;
    }
    Ok(Evaluation {
        psi: state.psi,
        pk1: state.pk1(f),
        tangent,
    })
}

fn trace(a: DMat3) -> f64 {
    a.x_axis.x + a.y_axis.y + a.z_axis.z
}

/// Small-strain linear elasticity: `psi = mu eps:eps + lambda/2 tr(eps)^2`,
/// `eps = (F + F^T)/2 - I`. Not rotation invariant (the one model here that is not).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearElastic {
    /// Lamé parameters.
    pub lame: Lame,
}

impl Hyperelastic for LinearElastic {
    fn psi(&self, f: DMat3) -> f64 {
        let eps = (f + f.transpose()) * 0.5 - DMat3::IDENTITY;
        let tr = trace(eps);
        self.lame.mu * ddot(eps, eps) + 0.5 * self.lame.lambda * tr * tr
    }
    fn pk1(&self, f: DMat3) -> Result<DMat3, Undefined> {
        let eps = (f + f.transpose()) * 0.5 - DMat3::IDENTITY;
        Ok(eps * (2.0 * self.lame.mu)
            + DMat3::from_diagonal(DVec3::splat(self.lame.lambda * trace(eps))))
    }
    fn dpdf(&self, _f: DMat3) -> Result<Mat9, Undefined> {
        let Lame { lambda, mu } = self.lame;
        Ok(tangent_from(|df| {
            (df + df.transpose()) * mu + DMat3::from_diagonal(DVec3::splat(lambda * trace(df)))
        }))
    }
    fn modulus_scale(&self) -> f64 {
        self.lame.lambda.abs() + self.lame.mu
    }
    /// The tangent is constant and positive semi-definite for valid Lamé parameters
    /// (eigenvalues `2 mu`, `2 mu + 3 lambda` and zero on skew `dF`), so no projection.
    fn projected_dpdf(&self, f: DMat3) -> Result<Mat9, Undefined> {
        self.dpdf(f)
    }
}

/// Fixed corotated elasticity (Stomakhin, Howes, Schroeder and Teran 2012):
/// `psi = mu ||F - R||^2 + lambda/2 (J - 1)^2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedCorotated {
    /// Lamé parameters.
    pub lame: Lame,
}

impl Hyperelastic for FixedCorotated {
    fn psi(&self, f: DMat3) -> f64 {
        let r = closest_rotation(f);
        let d = f - r;
        let j = f.determinant();
        self.lame.mu * ddot(d, d) + 0.5 * self.lame.lambda * (j - 1.0) * (j - 1.0)
    }
    fn pk1(&self, f: DMat3) -> Result<DMat3, Undefined> {
        let r = closest_rotation(f);
        let j = f.determinant();
        Ok((f - r) * (2.0 * self.lame.mu) + cofactor(f) * (self.lame.lambda * (j - 1.0)))
    }
    fn dpdf(&self, f: DMat3) -> Result<Mat9, Undefined> {
        let Lame { lambda, mu } = self.lame;
        let r = closest_rotation(f);
        let s = r.transpose() * f;
        let s = (s + s.transpose()) * 0.5;
        let mut g = DMat3::from_diagonal(DVec3::splat(trace(s))) - s;
        // tr(S) I - S is singular where the two smallest signed singular values cancel
        // (a reflection): R is not differentiable there. Regularize minimally.
        let scale = trace(s).abs().max(1.0);
        if g.determinant().abs() < 1e-12 * scale * scale * scale {
            g += DMat3::from_diagonal(DVec3::splat(1e-6 * scale));
        }
        let g_inv = g.inverse();
        let cof = cofactor(f);
        let j = f.determinant();
        Ok(tangent_from(|df| {
            let a = r.transpose() * df - df.transpose() * r;
            let axial = DVec3::new(a.y_axis.z, a.z_axis.x, a.x_axis.y);
            let w = g_inv * axial;
            let skew = DMat3::from_cols(
                DVec3::new(0.0, w.z, -w.y),
                DVec3::new(-w.z, 0.0, w.x),
                DVec3::new(w.y, -w.x, 0.0),
            );
            let dr = r * skew;
            (df - dr) * (2.0 * mu)
                + cof * (lambda * ddot(cof, df))
                + cofactor_derivative(f, df) * (lambda * (j - 1.0))
        }))
    }
    fn modulus_scale(&self) -> f64 {
        self.lame.lambda.abs() + self.lame.mu
    }
}

/// Saint Venant-Kirchhoff: `psi = mu E:E + lambda/2 tr(E)^2`, `E = (F^T F - I)/2`.
/// Softens and collapses under strong compression (its energy of a flat element is
/// finite), so it is not robust to inversion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StVenantKirchhoff {
    /// Lamé parameters.
    pub lame: Lame,
}

impl StVenantKirchhoff {
    fn second_pk(&self, e: DMat3) -> DMat3 {
        e * (2.0 * self.lame.mu) + DMat3::from_diagonal(DVec3::splat(self.lame.lambda * trace(e)))
    }
}

impl Hyperelastic for StVenantKirchhoff {
    fn psi(&self, f: DMat3) -> f64 {
        let e = (f.transpose() * f - DMat3::IDENTITY) * 0.5;
        let tr = trace(e);
        self.lame.mu * ddot(e, e) + 0.5 * self.lame.lambda * tr * tr
    }
    fn pk1(&self, f: DMat3) -> Result<DMat3, Undefined> {
        let e = (f.transpose() * f - DMat3::IDENTITY) * 0.5;
        Ok(f * self.second_pk(e))
    }
    fn dpdf(&self, f: DMat3) -> Result<Mat9, Undefined> {
        let e = (f.transpose() * f - DMat3::IDENTITY) * 0.5;
        let s = self.second_pk(e);
        Ok(tangent_from(|df| {
            let de = (df.transpose() * f + f.transpose() * df) * 0.5;
            df * s + f * self.second_pk(de)
        }))
    }
    fn modulus_scale(&self) -> f64 {
        self.lame.lambda.abs() + self.lame.mu
    }
}

/// Compressible Neo-Hookean: `psi = mu/2 (I_C - 3) - mu log J + lambda/2 (log J)^2`,
/// defined for `J > 0` only (`psi = +inf` and [`Undefined`] otherwise).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeoHookean {
    /// Lamé parameters.
    pub lame: Lame,
}

impl Hyperelastic for NeoHookean {
    fn psi(&self, f: DMat3) -> f64 {
        let j = f.determinant();
        if j.is_nan() || j <= 0.0 {
            return f64::INFINITY;
        }
        let log_j = j.ln();
        let ic = ddot(f, f);
        0.5 * self.lame.mu * (ic - 3.0) - self.lame.mu * log_j
            + 0.5 * self.lame.lambda * log_j * log_j
    }
    fn pk1(&self, f: DMat3) -> Result<DMat3, Undefined> {
        let j = f.determinant();
        if j.is_nan() || j <= 0.0 {
            return Err(Undefined { det: j });
        }
        let f_inv_t = cofactor(f) * (1.0 / j);
        Ok((f - f_inv_t) * self.lame.mu + f_inv_t * (self.lame.lambda * j.ln()))
    }
    fn dpdf(&self, f: DMat3) -> Result<Mat9, Undefined> {
        let j = f.determinant();
        if j.is_nan() || j <= 0.0 {
            return Err(Undefined { det: j });
        }
        let Lame { lambda, mu } = self.lame;
        let f_inv_t = cofactor(f) * (1.0 / j);
        let c = mu - lambda * j.ln();
        Ok(tangent_from(|df| {
            df * mu
                + f_inv_t * df.transpose() * f_inv_t * c
                + f_inv_t * (lambda * ddot(f_inv_t, df))
        }))
    }
    fn modulus_scale(&self) -> f64 {
        self.lame.lambda.abs() + self.lame.mu
    }
}

/// Stable Neo-Hookean (Smith, de Goes and Kim 2018, "Stable Neo-Hookean flesh
/// simulation"): `psi = mu/2 (I_C - 3) + lambda/2 (J - alpha)^2 - mu/2 log(I_C + 1)`
/// with `alpha = 1 + 3 mu / (4 lambda)` (requires `lambda > 0`). Defined and smooth for
/// every `F`, inverted and flat ones included.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StableNeoHookean {
    /// Lamé parameters as used in the formula (see [`Lame::stable_neo_hookean_mapping`]
    /// for the ones that linearize to given moduli).
    pub lame: Lame,
    /// The rest volume ratio `alpha = 1 + 3 mu / (4 lambda)`.
    pub alpha: f64,
}

impl StableNeoHookean {
    /// The energy with the paper's `alpha`; `lambda` must be positive.
    pub fn new(lame: Lame) -> Result<Self> {
        if lame.lambda.is_nan() || lame.lambda <= 0.0 {
            return Err(Error::invalid_parameter(
                "lambda",
                format!(
                    "Stable Neo-Hookean needs lambda > 0 (poisson_ratio > 0), got {}",
                    lame.lambda
                ),
            ));
        }
        Ok(StableNeoHookean {
            lame,
            alpha: 1.0 + 0.75 * lame.mu / lame.lambda,
        })
    }
}

impl Hyperelastic for StableNeoHookean {
    fn psi(&self, f: DMat3) -> f64 {
        let ic = ddot(f, f);
        let dj = f.determinant() - self.alpha;
        0.5 * self.lame.mu * (ic - 3.0) + 0.5 * self.lame.lambda * dj * dj
            - 0.5 * self.lame.mu * (ic + 1.0).ln()
    }
    fn pk1(&self, f: DMat3) -> Result<DMat3, Undefined> {
        let ic = ddot(f, f);
        let dj = f.determinant() - self.alpha;
        Ok(f * (self.lame.mu * (1.0 - 1.0 / (ic + 1.0))) + cofactor(f) * (self.lame.lambda * dj))
    }
    fn dpdf(&self, f: DMat3) -> Result<Mat9, Undefined> {
        let Lame { lambda, mu } = self.lame;
        let ic = ddot(f, f);
        let dj = f.determinant() - self.alpha;
        // dP[dF] = a dF + b (F:dF) F + lambda (cof:dF) cof + lambda (J - alpha) dcof[dF].
        let a = mu * (1.0 - 1.0 / (ic + 1.0));
        let b = 2.0 * mu / ((ic + 1.0) * (ic + 1.0));
        Ok(neo_hookean_like_tangent(f, a, b, lambda, dj))
    }
    fn modulus_scale(&self) -> f64 {
        self.lame.lambda.abs() + self.lame.mu
    }
    neo_hookean_like_methods!();
}

impl StableNeoHookean {
    /// The invariants and tangent coefficients at `F` (see [`NeoHookeanLike`]).
    #[inline]
    fn state(&self, f: DMat3) -> NeoHookeanLike {
        let Lame { lambda, mu } = self.lame;
        let ic = ddot(f, f);
        let cof = cofactor(f);
        // The same operations as `DMat3::determinant`: z . (x cross y).
        let j = f.z_axis.dot(cof.z_axis);
        let dj = j - self.alpha;
        let inv = 1.0 / (ic + 1.0);
        NeoHookeanLike {
            cof,
            j,
            psi: 0.5 * mu * (ic - 3.0) + 0.5 * lambda * dj * dj - 0.5 * mu * (ic + 1.0).ln(),
            coefficients: [mu * (1.0 - inv), 2.0 * mu * inv * inv, lambda, dj],
        }
    }
}

/// The simple Stable Neo-Hookean energy (Smith et al. 2018, the variant without the log
/// term):
/// `psi = mu/2 (I_C - 3) + lambda/2 (J - alpha)^2` with `alpha = 1 + mu / lambda`
/// (requires `lambda > 0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StableNeoHookeanSimple {
    /// Lamé parameters as used in the formula.
    pub lame: Lame,
    /// `alpha = 1 + mu / lambda`.
    pub alpha: f64,
}

impl StableNeoHookeanSimple {
    /// The energy with `alpha = 1 + mu / lambda`; `lambda` must be positive.
    pub fn new(lame: Lame) -> Result<Self> {
        if lame.lambda.is_nan() || lame.lambda <= 0.0 {
            return Err(Error::invalid_parameter(
                "lambda",
                format!(
                    "Stable Neo-Hookean needs lambda > 0 (poisson_ratio > 0), got {}",
                    lame.lambda
                ),
            ));
        }
        Ok(StableNeoHookeanSimple {
            lame,
            alpha: 1.0 + lame.mu / lame.lambda,
        })
    }
}

impl Hyperelastic for StableNeoHookeanSimple {
    fn psi(&self, f: DMat3) -> f64 {
        let dj = f.determinant() - self.alpha;
        0.5 * self.lame.mu * (ddot(f, f) - 3.0) + 0.5 * self.lame.lambda * dj * dj
    }
    fn pk1(&self, f: DMat3) -> Result<DMat3, Undefined> {
        let dj = f.determinant() - self.alpha;
        Ok(f * self.lame.mu + cofactor(f) * (self.lame.lambda * dj))
    }
    fn dpdf(&self, f: DMat3) -> Result<Mat9, Undefined> {
        let Lame { lambda, mu } = self.lame;
        let dj = f.determinant() - self.alpha;
        Ok(neo_hookean_like_tangent(f, mu, 0.0, lambda, dj))
    }
    fn modulus_scale(&self) -> f64 {
        self.lame.lambda.abs() + self.lame.mu
    }
    neo_hookean_like_methods!();
}

impl StableNeoHookeanSimple {
    /// The invariants and tangent coefficients at `F` (see [`NeoHookeanLike`]).
    #[inline]
    fn state(&self, f: DMat3) -> NeoHookeanLike {
        let Lame { lambda, mu } = self.lame;
        let cof = cofactor(f);
        let j = f.z_axis.dot(cof.z_axis);
        let dj = j - self.alpha;
        NeoHookeanLike {
            cof,
            j,
            psi: 0.5 * mu * (ddot(f, f) - 3.0) + 0.5 * lambda * dj * dj,
            coefficients: [mu, 0.0, lambda, dj],
        }
    }
}

impl Hyperelastic for Material {
    fn psi(&self, f: DMat3) -> f64 {
        self.inner().psi(f)
    }
    fn pk1(&self, f: DMat3) -> Result<DMat3, Undefined> {
        self.inner().pk1(f)
    }
    fn dpdf(&self, f: DMat3) -> Result<Mat9, Undefined> {
        self.inner().dpdf(f)
    }
    fn modulus_scale(&self) -> f64 {
        self.inner().modulus_scale()
    }
    fn projected_dpdf(&self, f: DMat3) -> Result<Mat9, Undefined> {
        self.inner().projected_dpdf(f)
    }
    fn evaluate(&self, f: DMat3, projected: bool) -> Result<Evaluation, Undefined> {
        self.inner().evaluate(f, projected)
    }
    #[inline]
    fn energy_and_stress(&self, f: DMat3) -> Result<(f64, DMat3), Undefined> {
        match self {
            Material::Linear(m) => m.energy_and_stress(f),
            Material::FixedCorotated(m) => m.energy_and_stress(f),
            Material::Stvk(m) => m.energy_and_stress(f),
            Material::NeoHookean(m) => m.energy_and_stress(f),
            Material::StableNeoHookean(m) => m.energy_and_stress(f),
            Material::StableNeoHookeanSimple(m) => m.energy_and_stress(f),
        }
    }
    fn element_terms(
        &self,
        f: DMat3,
        g: &[DVec3; 4],
        w: f64,
        projected: bool,
        out: &mut [f64; UPPER_LEN],
    ) -> Result<(f64, DMat3), Undefined> {
        // A match rather than `inner()`: the call is then static and inlines.
        match self {
            Material::Linear(m) => m.element_terms(f, g, w, projected, out),
            Material::FixedCorotated(m) => m.element_terms(f, g, w, projected, out),
            Material::Stvk(m) => m.element_terms(f, g, w, projected, out),
            Material::NeoHookean(m) => m.element_terms(f, g, w, projected, out),
            Material::StableNeoHookean(m) => m.element_terms(f, g, w, projected, out),
            Material::StableNeoHookeanSimple(m) => m.element_terms(f, g, w, projected, out),
        }
    }
}
