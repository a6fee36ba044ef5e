//! Conjugate gradients with a Jacobi (diagonal) preconditioner, for symmetric positive
//! definite systems too large or too short-lived to factorize (Shewchuk, "An
//! introduction to the conjugate gradient method without the agonizing pain", 1994).
//!
//! With `M = diag(A)`: `r = b - A x`, `z = M^-1 r`, `p = z`; then repeatedly
//! `alpha = (r.z) / (p.A p)`, `x += alpha p`, `r -= alpha A p`, `z = M^-1 r`,
//! `beta = (r.z)_new / (r.z)_old`, `p = z + beta p`, until `|r| <= tol |b|`.

use nalgebra_sparse::CsrMatrix;
use rayon::prelude::*;

use crate::error::{Error, Result};

/// Stopping rule of [`Pcg::solve`].
#[derive(Clone, Copy, Debug)]
pub struct PcgOptions {
    /// Stop when `|b - A x| <= tolerance * |b|` (Euclidean norms). Default 1e-10.
    pub tolerance: f64,
    /// Stop after this many iterations. Default 1000.
    pub max_iterations: usize,
}

impl Default for PcgOptions {
    fn default() -> Self {
        PcgOptions {
            tolerance: 1e-10,
            max_iterations: 1000,
        }
    }
}

/// What a solve did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PcgReport {
    /// Iterations taken.
    pub iterations: usize,
    /// Final `|b - A x| / |b|` (0 for `b = 0`).
    pub relative_residual: f64,
    /// Whether the tolerance was met.
    pub converged: bool,
}

/// A Jacobi-preconditioned CG solver that owns its work vectors, so repeated solves of
/// the same size do not allocate.
#[derive(Clone, Debug, Default)]
pub struct Pcg {
    inverse_diagonal: Vec<f64>,
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    ap: Vec<f64>,
}

/// Rows per rayon task in the matrix-vector product; below this, serial is faster.
const PARALLEL_ROWS: usize = 16_384;

/// `y = A x`, in parallel for large matrices.
pub(crate) fn multiply_into(a: &CsrMatrix<f64>, x: &[f64], y: &mut [f64]) {
    let (offsets, columns, values) = a.csr_data();
    let row = |i: usize| -> f64 {
        (offsets[i]..offsets[i + 1])
            .map(|k| values[k] * x[columns[k]])
            .sum()
    };
    if y.len() >= 2 * PARALLEL_ROWS {
        y.par_chunks_mut(PARALLEL_ROWS)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, yi) in chunk.iter_mut().enumerate() {
                    *yi = row(c * PARALLEL_ROWS + k);
                }
            });
    } else {
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = row(i);
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Pcg {
    /// Prepares the preconditioner for `a`; fails if a diagonal entry is not positive
    /// (then `a` is not positive definite).
    pub fn new(a: &CsrMatrix<f64>) -> Result<Self> {
        let n = a.nrows();
        if a.ncols() != n {
            return Err(Error::DimensionMismatch {
                what: "matrix columns (a square matrix is required)",
                expected: n,
                got: a.ncols(),
            });
        }
        let mut inverse_diagonal = vec![0.0; n];
        for (i, row) in a.row_iter().enumerate() {
            let d = row
                .col_indices()
                .iter()
                .zip(row.values())
                .find_map(|(&j, &v)| (j == i).then_some(v))
                .unwrap_or(0.0);
            if d.is_nan() || d <= 0.0 || d.is_infinite() {
                return Err(Error::NotPositiveDefinite { pivot: i });
            }
            inverse_diagonal[i] = 1.0 / d;
        }
        Ok(Pcg {
            inverse_diagonal,
            r: vec![0.0; n],
            z: vec![0.0; n],
            p: vec![0.0; n],
            ap: vec![0.0; n],
        })
    }

    /// Solves `A x = b`, starting from the `x` given (a warm start).
    pub fn solve(
        &mut self,
        a: &CsrMatrix<f64>,
        b: &[f64],
        x: &mut [f64],
        options: &PcgOptions,
    ) -> Result<PcgReport> {
        let n = self.inverse_diagonal.len();
        if a.nrows() != n || b.len() != n || x.len() != n {
            return Err(Error::DimensionMismatch {
                what: "PCG system",
                expected: n,
                got: if a.nrows() != n {
                    a.nrows()
                } else {
                    b.len().min(x.len())
                },
            });
        }
        if let Some(index) = b.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "right-hand side",
                index,
            });
        }
        let b_norm = dot(b, b).sqrt();
        multiply_into(a, x, &mut self.ap);
        for i in 0..n {
            self.r[i] = b[i] - self.ap[i];
            self.z[i] = self.inverse_diagonal[i] * self.r[i];
        }
        self.p.copy_from_slice(&self.z);
        let mut rz = dot(&self.r, &self.z);
        let scale = if b_norm > 0.0 { b_norm } else { 1.0 };
        let mut residual = dot(&self.r, &self.r).sqrt() / scale;
        let mut iterations = 0;
        while residual > options.tolerance && iterations < options.max_iterations {
            multiply_into(a, &self.p, &mut self.ap);
            let pap = dot(&self.p, &self.ap);
            if pap.is_nan() || pap <= 0.0 {
                return Err(Error::NotPositiveDefinite { pivot: iterations });
            }
            let alpha = rz / pap;
            for i in 0..n {
                x[i] += alpha * self.p[i];
                self.r[i] -= alpha * self.ap[i];
                self.z[i] = self.inverse_diagonal[i] * self.r[i];
            }
            let rz_new = dot(&self.r, &self.z);
            let beta = rz_new / rz;
            rz = rz_new;
            for i in 0..n {
                self.p[i] = self.z[i] + beta * self.p[i];
            }
            residual = dot(&self.r, &self.r).sqrt() / scale;
            iterations += 1;
        }
        if !residual.is_finite() {
            return Err(Error::NonFinite {
                what: "PCG residual",
                index: iterations,
            });
        }
        Ok(PcgReport {
            iterations,
            relative_residual: residual,
            converged: residual <= options.tolerance,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra_sparse::CooMatrix;

    #[test]
    fn converges_on_a_badly_scaled_spd_system() {
        let n = 300;
        let mut coo = CooMatrix::new(n, n);
        for i in 0..n {
            let s = 1.0 + 100.0 * (i % 7) as f64; // rows of very different scale
            coo.push(i, i, 2.5 * s);
            if i + 1 < n {
                let s2 = 1.0 + 100.0 * ((i + 1) % 7) as f64;
                let off = -(s * s2).sqrt();
                coo.push(i, i + 1, off);
                coo.push(i + 1, i, off);
            }
        }
        let a = CsrMatrix::from(&coo);
        let b: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
        let mut x = vec![0.0; n];
        let mut pcg = Pcg::new(&a).unwrap();
        let report = pcg.solve(&a, &b, &mut x, &PcgOptions::default()).unwrap();
        assert!(report.converged, "{report:?}");
        let mut ax = vec![0.0; n];
        multiply_into(&a, &x, &mut ax);
        let err = ax
            .iter()
            .zip(&b)
            .map(|(p, q)| (p - q).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(err <= 1e-9 * dot(&b, &b).sqrt());
        // Warm start from the solution: zero iterations.
        let again = pcg.solve(&a, &b, &mut x, &PcgOptions::default()).unwrap();
        assert_eq!(again.iterations, 0);
    }

    #[test]
    fn rejects_non_positive_diagonal() {
        let mut coo = CooMatrix::new(2, 2);
        coo.push(0, 0, 1.0);
        coo.push(1, 1, -1.0);
        assert!(matches!(
            Pcg::new(&CsrMatrix::from(&coo)),
            Err(Error::NotPositiveDefinite { pivot: 1 })
        ));
    }
}
