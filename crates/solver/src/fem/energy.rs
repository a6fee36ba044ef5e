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
//! ([`project_isotropic`]). The fully analytic eigensystems of Smith, de Goes and Kim
//! (2019) are not used: the blocks come from the tangent at `diag(sigma)` and are clamped
//! numerically (closed form for the 2x2 blocks). [`project_psd`] clamps a general 9x9.

use glam::{DMat3, DVec3};
use nalgebra::{SMatrix, SymmetricEigen};

use super::material::{Lame, Model};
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
        let k = self.dpdf(f)?;
        if is_positive_definite_shifted(&k, 1e-9 * self.modulus_scale()) {
            return Ok(k);
        }
        project_isotropic(self, f)
    }
}

fn is_positive_definite_shifted(k: &Mat9, delta: f64) -> bool {
    let mut shifted = *k;
    for i in 0..9 {
        shifted[(i, i)] += delta;
    }
    nalgebra::Cholesky::new(shifted).is_some()
}

/// Clamps the symmetric 2x2 matrix `[[a, b], [b, c]]` to its positive part.
fn clamp2(a: f64, b: f64, c: f64) -> (f64, f64, f64) {
    let m = 0.5 * (a + c);
    let r = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let (hi, lo) = (m + r, m - r);
    if lo >= 0.0 {
        return (a, b, c);
    }
    if hi <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    // Keep hi v v^T, v the unit eigenvector of hi (the better conditioned of two forms).
    let (v0, v1) = if (hi - c).abs() >= (hi - a).abs() {
        (hi - c, b)
    } else {
        (b, hi - a)
    };
    let n2 = v0 * v0 + v1 * v1;
    if n2 == 0.0 {
        return (a.max(0.0), 0.0, c.max(0.0));
    }
    (hi * v0 * v0 / n2, hi * v0 * v1 / n2, hi * v1 * v1 / n2)
}

/// The PSD projection of an isotropic energy's tangent in its singular-value frame
/// (Teran, Sifakis, Irving and Fedkiw 2005, "Robust quasistatic finite elements and
/// flesh simulation"): with the signed SVD `F = U diag(sigma) V^T`,
/// `dP/dF(F) = T K^ T^T` where `T = V (x) U` (the orthogonal map
/// `vec(dF^) -> vec(U dF^ V^T)`) and `K^ = dP/dF(diag(sigma))` is block diagonal: a 3x3
/// block on the diagonal entries `(00, 11, 22)` of `dF^` and 2x2 blocks on the pairs
/// `(01, 10)`, `(02, 20)`, `(12, 21)`. Clamping the negative eigenvalues of those blocks
/// (closed form for the 2x2 ones) and rotating back gives the same matrix as clamping the
/// full 9x9, for a fraction of the work.
pub fn project_isotropic<E: Hyperelastic + ?Sized>(
    energy: &E,
    f: DMat3,
) -> Result<Mat9, Undefined> {
    let svd = crate::linalg::svd3(f);
    let khat = energy.dpdf(DMat3::from_diagonal(svd.sigma))?;
    let mut reduced = Mat9::zeros();
    // Column-major vec: entry (a, b) is 3 b + a; diagonal entries 0, 4, 8.
    let diag = [0usize, 4, 8];
    let block = nalgebra::Matrix3::from_fn(|i, j| khat[(diag[i], diag[j])]);
    let eig = nalgebra::SymmetricEigen::new(block);
    let clamped = eig.eigenvectors
        * nalgebra::Matrix3::from_diagonal(&eig.eigenvalues.map(|l| l.max(0.0)))
        * eig.eigenvectors.transpose();
    for i in 0..3 {
        for j in 0..3 {
            reduced[(diag[i], diag[j])] = clamped[(i, j)];
        }
    }
    for (p, q) in [(3usize, 1usize), (6, 2), (7, 5)] {
        let (a, b, c) = clamp2(
            khat[(p, p)],
            0.5 * (khat[(p, q)] + khat[(q, p)]),
            khat[(q, q)],
        );
        reduced[(p, p)] = a;
        reduced[(p, q)] = b;
        reduced[(q, p)] = b;
        reduced[(q, q)] = c;
    }
    // T[(3b + a, 3d + c)] = V[b][d] U[a][c].
    let u = svd.u;
    let v = svd.v;
    let t = Mat9::from_fn(|r, col| {
        let (a, b) = (r % 3, r / 3);
        let (c, d) = (col % 3, col / 3);
        v.col(d)[b] * u.col(c)[a]
    });
    let k = t * reduced * t.transpose();
    Ok((k + k.transpose()) * 0.5)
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
pub fn ddot(a: DMat3, b: DMat3) -> f64 {
    a.x_axis.dot(b.x_axis) + a.y_axis.dot(b.y_axis) + a.z_axis.dot(b.z_axis)
}

/// The cofactor matrix `cof F = dJ/dF = J F^-T`.
pub fn cofactor(f: DMat3) -> DMat3 {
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
    let fv = f.to_cols_array();
    let cv = cofactor(f).to_cols_array();
    let mut k = Mat9::from_fn(|r, c| b * fv[r] * fv[c] + lambda * cv[r] * cv[c]);
    for i in 0..9 {
        k[(i, i)] += a;
    }
    add_det_hessian(&mut k, f, lambda * dj);
    k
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
}

/// One of the six energies, chosen at run time (a scene file's `model`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    /// [`LinearElastic`].
    Linear(LinearElastic),
    /// [`FixedCorotated`].
    FixedCorotated(FixedCorotated),
    /// [`StVenantKirchhoff`].
    Stvk(StVenantKirchhoff),
    /// [`NeoHookean`].
    NeoHookean(NeoHookean),
    /// [`StableNeoHookean`].
    StableNeoHookean(StableNeoHookean),
    /// [`StableNeoHookeanSimple`].
    StableNeoHookeanSimple(StableNeoHookeanSimple),
}

impl Material {
    /// The energy of `model` with the Lamé parameters used as given in its formula.
    pub fn new(model: Model, lame: Lame) -> Result<Self> {
        Ok(match model {
            Model::Linear => Material::Linear(LinearElastic { lame }),
            Model::FixedCorotated => Material::FixedCorotated(FixedCorotated { lame }),
            Model::Stvk => Material::Stvk(StVenantKirchhoff { lame }),
            Model::NeoHookean => Material::NeoHookean(NeoHookean { lame }),
            Model::StableNeoHookean => Material::StableNeoHookean(StableNeoHookean::new(lame)?),
            Model::StableNeoHookeanSimple => {
                Material::StableNeoHookeanSimple(StableNeoHookeanSimple::new(lame)?)
            }
        })
    }

    /// The energy of `model` whose linearization at rest is linear elasticity with
    /// `lame`: the Stable Neo-Hookean energies get the reparametrizations
    /// [`Lame::stable_neo_hookean_mapping`] and [`Lame::stable_neo_hookean_simple_mapping`];
    /// the others linearize to it already.
    pub fn linearizing_to(model: Model, lame: Lame) -> Result<Self> {
        match model {
            Model::StableNeoHookean => Material::new(model, lame.stable_neo_hookean_mapping()),
            Model::StableNeoHookeanSimple => {
                Material::new(model, lame.stable_neo_hookean_simple_mapping())
            }
            _ => Material::new(model, lame),
        }
    }

    /// Which model this is.
    pub fn model(&self) -> Model {
        match self {
            Material::Linear(_) => Model::Linear,
            Material::FixedCorotated(_) => Model::FixedCorotated,
            Material::Stvk(_) => Model::Stvk,
            Material::NeoHookean(_) => Model::NeoHookean,
            Material::StableNeoHookean(_) => Model::StableNeoHookean,
            Material::StableNeoHookeanSimple(_) => Model::StableNeoHookeanSimple,
        }
    }

    fn inner(&self) -> &dyn Hyperelastic {
        match self {
            Material::Linear(m) => m,
            Material::FixedCorotated(m) => m,
            Material::Stvk(m) => m,
            Material::NeoHookean(m) => m,
            Material::StableNeoHookean(m) => m,
            Material::StableNeoHookeanSimple(m) => m,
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
}
