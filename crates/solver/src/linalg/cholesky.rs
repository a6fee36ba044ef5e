//! Sparse Cholesky factorization `P A P^T = L L^T` over faer's supernodal solver.
//!
//! The expensive, pattern-only work (fill-reducing ordering, elimination tree, supernode
//! partition) is done once in [`SparseCholesky::new`]; [`SparseCholesky::refactor`]
//! recomputes only the numeric factor for new values on the same pattern (a Newton step,
//! a changed time step), and [`SparseCholesky::solve_in_place`] solves for any number of
//! right-hand sides without allocating once its workspace has grown to that size.
//!
//! Input is a symmetric `nalgebra_sparse::CsrMatrix<f64>` (both triangles stored, as every
//! Sinew operator returns them). Only the lower triangle of the CSR rows is read: CSR row
//! `i` is CSC column `i` of the transpose, which for a symmetric matrix is the matrix
//! itself, so the CSR arrays are handed to faer as the upper triangle of a CSC matrix
//! without any transposition.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{LltError, LltParams, LltRegularization};
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side, Spec};
use glam::DVec3;
use nalgebra_sparse::CsrMatrix;

use crate::error::{Error, Result};

/// Fill-reducing ordering used by the symbolic analysis.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Ordering {
    /// Approximate minimum degree (faer's AMD).
    #[default]
    Amd,
    /// No reordering (for matrices that are already banded or for tests).
    Identity,
    /// A caller-supplied permutation: `permutation[k]` is the original index eliminated
    /// at step `k` (for instance a nested-dissection order).
    Custom(Vec<usize>),
}

/// Options of [`SparseCholesky::with_options`].
#[derive(Clone, Debug)]
pub struct CholeskyOptions {
    /// Fill-reducing ordering.
    pub ordering: Ordering,
    /// Threads for the numeric factorization and solves: 1 is sequential (fastest for
    /// factors below about a million nonzeros on two cores), 0 uses rayon's pool.
    pub threads: usize,
}

impl Default for CholeskyOptions {
    fn default() -> Self {
        CholeskyOptions {
            ordering: Ordering::Amd,
            threads: 1,
        }
    }
}

fn parallelism(threads: usize) -> Par {
    #[cfg(not(target_arch = "wasm32"))]
    if threads != 1 {
        return Par::rayon(threads);
    }
    let _ = threads; // the browser build has one thread
    Par::Seq
}

/// A sparse symmetric positive definite factorization, analysed once and refactored or
/// solved many times. See the module documentation.
pub struct SparseCholesky {
    n: usize,
    /// Upper triangle in CSC (= lower triangle of the CSR rows): pattern and values.
    upper: SymbolicSparseColMat<usize>,
    upper_values: Vec<f64>,
    /// For each stored upper entry, its index in the input CSR value array.
    source_index: Vec<usize>,
    /// The input CSR pattern, to check that refactor() gets the same one.
    csr_offsets: Vec<usize>,
    csr_columns: Vec<usize>,
    symbolic: SymbolicCholesky<usize>,
    factor_values: Vec<f64>,
    factored: bool,
    par: Par,
    factor_workspace: MemBuffer,
    solve_workspace: MemBuffer,
    solve_columns: usize,
    packed: Vec<f64>,
}

impl std::fmt::Debug for SparseCholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseCholesky")
            .field("n", &self.n)
            .field("nnz_lower", &self.upper_values.len())
            .field("nnz_factor", &self.factor_values.len())
            .finish()
    }
}

fn faer_error(e: impl std::fmt::Debug) -> Error {
    Error::LinearAlgebra(format!("{e:?}"))
}

impl SparseCholesky {
    /// Analyses and factorizes the symmetric positive definite matrix `a` with the
    /// default options (AMD ordering, sequential).
    pub fn new(a: &CsrMatrix<f64>) -> Result<Self> {
        Self::with_options(a, &CholeskyOptions::default())
    }

    /// Analyses the pattern of `a` only (no numeric factorization); call
    /// [`SparseCholesky::refactor`] before solving.
    pub fn analyse(a: &CsrMatrix<f64>, options: &CholeskyOptions) -> Result<Self> {
        let n = a.nrows();
        if a.ncols() != n {
            return Err(Error::DimensionMismatch {
                what: "matrix columns (a square matrix is required)",
                expected: n,
                got: a.ncols(),
            });
        }
        let (offsets, columns, _) = a.csr_data();
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(a.nnz() / 2 + n);
        let mut source_index = Vec::with_capacity(a.nnz() / 2 + n);
        col_ptr.push(0);
        for i in 0..n {
            for k in offsets[i]..offsets[i + 1] {
                // CSR rows come sorted, so these are sorted CSC row indices.
                if columns[k] <= i {
                    row_idx.push(columns[k]);
                    source_index.push(k);
                }
            }
            col_ptr.push(row_idx.len());
        }
        let upper = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let permutation;
        let ordering = match &options.ordering {
            Ordering::Amd => SymmetricOrdering::Amd,
            Ordering::Identity => SymmetricOrdering::Identity,
            Ordering::Custom(fwd) => {
                if fwd.len() != n {
                    return Err(Error::DimensionMismatch {
                        what: "custom ordering",
                        expected: n,
                        got: fwd.len(),
                    });
                }
                let mut inv = vec![usize::MAX; n];
                for (k, &i) in fwd.iter().enumerate() {
                    if i >= n || inv[i] != usize::MAX {
                        return Err(Error::invalid_parameter(
                            "ordering",
                            format!("entry {k} ({i}) is out of range or repeated"),
                        ));
                    }
                    inv[i] = k;
                }
                permutation = faer::perm::Perm::new_checked(
                    fwd.clone().into_boxed_slice(),
                    inv.into_boxed_slice(),
                    n,
                );
                SymmetricOrdering::Custom(permutation.as_ref())
            }
        };
        let symbolic = factorize_symbolic_cholesky(
            upper.as_ref(),
            Side::Upper,
            ordering,
            CholeskySymbolicParams::default(),
        )
        .map_err(faer_error)?;
        let par = parallelism(options.threads);
        let factor_workspace = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Spec::<LltParams, f64>::default()),
        )
        .map_err(faer_error)?;
        let factor_values = vec![0.0; symbolic.len_val()];
        let upper_values = vec![0.0; source_index.len()];
        Ok(SparseCholesky {
            n,
            upper,
            upper_values,
            source_index,
            csr_offsets: offsets.to_vec(),
            csr_columns: columns.to_vec(),
            symbolic,
            factor_values,
            factored: false,
            par,
            factor_workspace,
            solve_workspace: MemBuffer::new(faer::dyn_stack::StackReq::EMPTY),
            solve_columns: 0,
            packed: Vec::new(),
        })
    }

    /// Analyses and factorizes `a` with the given options.
    pub fn with_options(a: &CsrMatrix<f64>, options: &CholeskyOptions) -> Result<Self> {
        let mut this = Self::analyse(a, options)?;
        this.refactor(a)?;
        Ok(this)
    }

    /// Dimension of the matrix.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Number of stored values in the Cholesky factor (fill-in included).
    pub fn factor_nnz(&self) -> usize {
        self.factor_values.len()
    }

    /// Recomputes the numeric factor for new values on the pattern given at
    /// construction. Fails with [`Error::PatternMismatch`] for another pattern and with
    /// [`Error::NotPositiveDefinite`] when a pivot is not positive (the factorization
    /// is then unusable until a successful refactor).
    pub fn refactor(&mut self, a: &CsrMatrix<f64>) -> Result<()> {
        let (offsets, columns, values) = a.csr_data();
        if a.nrows() != self.n || offsets != self.csr_offsets || columns != self.csr_columns {
            return Err(Error::PatternMismatch);
        }
        self.factored = false;
        for (dst, &src) in self.upper_values.iter_mut().zip(&self.source_index) {
            let v = values[src];
            if !v.is_finite() {
                return Err(Error::NonFinite {
                    what: "matrix values",
                    index: src,
                });
            }
            *dst = v;
        }
        let a_upper = SparseColMatRef::new(self.upper.as_ref(), &self.upper_values);
        self.symbolic
            .factorize_numeric_llt(
                &mut self.factor_values,
                a_upper,
                Side::Upper,
                LltRegularization::default(),
                self.par,
                MemStack::new(&mut self.factor_workspace),
                Spec::<LltParams, f64>::default(),
            )
            .map_err(|e| match e {
                LltError::NonPositivePivot { index } => Error::NotPositiveDefinite { pivot: index },
            })?;
        self.factored = true;
        Ok(())
    }

    fn ensure_solve_workspace(&mut self, columns: usize) -> Result<()> {
        if columns > self.solve_columns {
            self.solve_workspace = MemBuffer::try_new(
                self.symbolic
                    .solve_in_place_scratch::<f64>(columns, self.par),
            )
            .map_err(faer_error)?;
            self.solve_columns = columns;
        }
        Ok(())
    }

    /// Solves `A X = B` in place for `columns` right-hand sides stored column-major in
    /// `b` (`b.len() == dim * columns`). Allocation-free once the workspace has served
    /// that many columns.
    pub fn solve_in_place(&mut self, b: &mut [f64], columns: usize) -> Result<()> {
        if b.len() != self.n * columns {
            return Err(Error::DimensionMismatch {
                what: "right-hand side length (dim * columns)",
                expected: self.n * columns,
                got: b.len(),
            });
        }
        if !self.factored {
            return Err(Error::LinearAlgebra(
                "solve called without a successful factorization".into(),
            ));
        }
        self.ensure_solve_workspace(columns)?;
        let rhs = MatMut::from_column_major_slice_mut(b, self.n, columns);
        LltRef::new(&self.symbolic, &self.factor_values).solve_in_place_with_conj(
            Conj::No,
            rhs,
            self.par,
            MemStack::new(&mut self.solve_workspace),
        );
        Ok(())
    }

    /// Solves `A x = b` for one right-hand side in place.
    pub fn solve_vector_in_place(&mut self, b: &mut [f64]) -> Result<()> {
        self.solve_in_place(b, 1)
    }

    /// Solves `A X = B` for a right-hand side of 3-vectors (the x, y and z columns at
    /// once), writing `out`. Allocation-free after the first call.
    pub fn solve_vec3(&mut self, rhs: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        if rhs.len() != self.n || out.len() != self.n {
            return Err(Error::DimensionMismatch {
                what: "3-vector right-hand side",
                expected: self.n,
                got: rhs.len().min(out.len()),
            });
        }
        let mut packed = std::mem::take(&mut self.packed);
        packed.resize(3 * self.n, 0.0);
        for (i, v) in rhs.iter().enumerate() {
            packed[i] = v.x;
            packed[self.n + i] = v.y;
            packed[2 * self.n + i] = v.z;
        }
        let result = self.solve_in_place(&mut packed, 3);
        if result.is_ok() {
            for (i, o) in out.iter_mut().enumerate() {
                *o = DVec3::new(packed[i], packed[self.n + i], packed[2 * self.n + i]);
            }
        }
        self.packed = packed;
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra_sparse::CooMatrix;

    /// The 1D Poisson matrix tridiag(-1, 2, -1) plus `shift` on the diagonal.
    fn poisson(n: usize, shift: f64) -> CsrMatrix<f64> {
        let mut coo = CooMatrix::new(n, n);
        for i in 0..n {
            coo.push(i, i, 2.0 + shift);
            if i + 1 < n {
                coo.push(i, i + 1, -1.0);
                coo.push(i + 1, i, -1.0);
            }
        }
        CsrMatrix::from(&coo)
    }

    fn residual(a: &CsrMatrix<f64>, x: &[f64], b: &[f64]) -> f64 {
        let ax = sinew_geometry::operators::multiply(a, x).unwrap();
        ax.iter()
            .zip(b)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn solves_and_refactors() {
        let n = 200;
        let a = poisson(n, 0.0);
        for ordering in [
            Ordering::Amd,
            Ordering::Identity,
            Ordering::Custom((0..n).rev().collect()),
        ] {
            let mut chol = SparseCholesky::with_options(
                &a,
                &CholeskyOptions {
                    ordering,
                    threads: 1,
                },
            )
            .unwrap();
            let b: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.37).sin()).collect();
            let mut x = b.clone();
            chol.solve_in_place(&mut x, 2).unwrap();
            assert!(residual(&a, &x[..n], &b[..n]) < 1e-10);
            assert!(residual(&a, &x[n..], &b[n..]) < 1e-10);
            // Same pattern, new values.
            let a2 = poisson(n, 0.5);
            chol.refactor(&a2).unwrap();
            let mut y = b[..n].to_vec();
            chol.solve_vector_in_place(&mut y).unwrap();
            assert!(residual(&a2, &y, &b[..n]) < 1e-12);
        }
    }

    #[test]
    fn vec3_solve_matches_scalar_solves() {
        let n = 50;
        let a = poisson(n, 0.1);
        let mut chol = SparseCholesky::new(&a).unwrap();
        let rhs: Vec<DVec3> = (0..n)
            .map(|i| DVec3::new(i as f64, 1.0, -(i as f64).sqrt()))
            .collect();
        let mut out = vec![DVec3::ZERO; n];
        chol.solve_vec3(&rhs, &mut out).unwrap();
        let bx: Vec<f64> = rhs.iter().map(|v| v.x).collect();
        let x: Vec<f64> = out.iter().map(|v| v.x).collect();
        assert!(residual(&a, &x, &bx) < 1e-10);
    }

    #[test]
    fn reports_indefinite_and_pattern_errors() {
        let a = poisson(10, -3.0); // diagonal -1: indefinite
        assert!(matches!(
            SparseCholesky::new(&a),
            Err(Error::NotPositiveDefinite { .. })
        ));
        let mut chol = SparseCholesky::new(&poisson(10, 0.0)).unwrap();
        assert!(matches!(
            chol.refactor(&poisson(11, 0.0)),
            Err(Error::PatternMismatch)
        ));
        let mut nan = poisson(10, 0.0);
        nan.values_mut()[3] = f64::NAN;
        assert!(matches!(chol.refactor(&nan), Err(Error::NonFinite { .. })));
        // A failed refactor leaves no stale factor behind.
        let mut b = vec![1.0; 10];
        assert!(chol.solve_vector_in_place(&mut b).is_err());
        assert!(matches!(
            chol.solve_in_place(&mut [0.0; 7], 1),
            Err(Error::DimensionMismatch { .. })
        ));
    }
}
