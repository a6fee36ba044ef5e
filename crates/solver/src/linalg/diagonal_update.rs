//! Solves with a factored matrix whose diagonal changed at a few entries, without
//! refactoring it: the Sherman-Morrison-Woodbury identity (Woodbury 1950; Hager 1989,
//! "Updating the inverse of a matrix", SIAM Review 31(2)).
//!
//! For `A` factored and the change `D = U C U^T`, `U = [e_i1 ... e_ir]`,
//! `C = diag(d_1 ... d_r)`:
//!
//! ```text
//! (A + D)^-1 b = p - Z S^-1 U^T p,   p = A^-1 b,   Z = A^-1 U,   S = C^-1 + U^T Z.
//! ```
//!
//! The columns `z_j = A^-1 e_ij` depend only on `A` and the index, so they are computed
//! once (one multi-column solve for all the new ones) and cached until `A` is refactored;
//! a change to a set of indices seen before costs only the `r x r` factorization of the
//! capacitance matrix `S`. `S` is factored by LU with partial pivoting: it is indefinite
//! when some `d_j` are negative (`A + D` stays positive definite, and `S` nonsingular, by
//! the determinant lemma `det(A + D) = det(S) det(C) det(A)`). A solve then costs the one
//! with `A` plus about `2 r n` operations.

use crate::error::{Error, Result};

/// No cached column for an index.
const NONE: usize = usize::MAX;

/// A diagonal change of a factored matrix, applied to its solves; see the module
/// documentation.
#[derive(Clone, Debug)]
pub struct DiagonalUpdate {
    n: usize,
    capacity: usize,
    /// Cached columns `A^-1 e_i`, column-major, one per entry of `cached_index`.
    columns: Vec<f64>,
    cached_index: Vec<usize>,
    /// For each index, its column in `columns`, or `NONE`.
    column_of: Vec<usize>,
    /// The current change: for each term, its cached column, index and `d`.
    terms: Vec<(usize, usize, f64)>,
    /// LU factors of `S` (row-major, `r x r`), the row permutation, and the work vector.
    lu: Vec<f64>,
    pivot: Vec<usize>,
    coefficients: Vec<f64>,
}

impl DiagonalUpdate {
    /// An empty change of an `n x n` matrix that may cache up to `capacity` columns.
    pub fn new(n: usize, capacity: usize) -> Self {
        DiagonalUpdate {
            n,
            capacity,
            columns: Vec::new(),
            cached_index: Vec::new(),
            column_of: vec![NONE; n],
            terms: Vec::new(),
            lu: Vec::new(),
            pivot: Vec::new(),
            coefficients: Vec::new(),
        }
    }

    /// Forgets the change and the cached columns: call after `A` was refactored.
    pub fn reset(&mut self) {
        for &i in &self.cached_index {
            self.column_of[i] = NONE;
        }
        self.cached_index.clear();
        self.columns.clear();
        self.terms.clear();
    }

    /// Number of terms of the current change (`r`).
    pub fn rank(&self) -> usize {
        self.terms.len()
    }

    /// The most columns this update caches.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Number of columns cached now.
    pub fn cached(&self) -> usize {
        self.cached_index.len()
    }

    /// How many of `indices` have no cached column yet (the new solves that
    /// [`DiagonalUpdate::set`] would run for them).
    pub fn missing(&self, indices: impl IntoIterator<Item = usize>) -> usize {
        indices
            .into_iter()
            .filter(|&i| self.column_of.get(i) == Some(&NONE))
            .count()
    }

    /// Replaces the change by `D = sum d e_i e_i^T` over `change` (`(i, d)` pairs,
    /// distinct indices, `d != 0`). The columns not cached yet are computed by
    /// `solve(b, k)`, which must overwrite the `k` columns of `b` (column-major, `n`
    /// rows) with `A^-1 b`: the same solve that the corrected solves start from, so that
    /// the identity holds for the operator actually applied (an f32 solve, say).
    /// Fails on an index out of range, on more columns than the capacity, on a failed
    /// solve, and when `S` is numerically singular (`A + D` not definite, or a `d` that
    /// cancels a diagonal entry); the change is then empty.
    pub fn set(
        &mut self,
        mut solve: impl FnMut(&mut [f64], usize) -> Result<()>,
        change: &[(usize, f64)],
    ) -> Result<()> {
        self.terms.clear();
        if let Some(&(i, _)) = change.iter().find(|&&(i, _)| i >= self.n) {
            return Err(Error::invalid_parameter(
                "diagonal update",
                format!(
                    "index {i} is out of range for a {} x {} matrix",
                    self.n, self.n
                ),
            ));
        }
        let missing = self.missing(change.iter().map(|&(i, _)| i));
        if self.cached() + missing > self.capacity {
            return Err(Error::invalid_parameter(
                "diagonal update",
                "more columns than the update may cache",
            ));
        }
        // Solve the new columns at once, appended to the cache.
        let first = self.cached();
        self.columns.resize((first + missing) * self.n, 0.0);
        for &(i, _) in change {
            if self.column_of[i] == NONE {
                let slot = self.cached_index.len();
                self.column_of[i] = slot;
                self.cached_index.push(i);
                self.columns[slot * self.n + i] = 1.0;
            }
        }
        if missing > 0 {
            let new = &mut self.columns[first * self.n..];
            if let Err(e) = solve(new, missing) {
                self.reset();
                return Err(e);
            }
        }
        self.terms
            .extend(change.iter().map(|&(i, d)| (self.column_of[i], i, d)));
        self.factor_capacitance()
    }

    /// `S = C^-1 + U^T Z`, factored as `P S = L U` in place.
    fn factor_capacitance(&mut self) -> Result<()> {
        let r = self.terms.len();
        self.lu.clear();
        self.lu.resize(r * r, 0.0);
        self.pivot.clear();
        self.pivot.extend(0..r);
        self.coefficients.resize(r, 0.0);
        let mut scale = 0.0f64;
        for (row, &(_, i, d)) in self.terms.iter().enumerate() {
            if d == 0.0 || !d.is_finite() {
                self.terms.clear();
                return Err(Error::invalid_parameter(
                    "diagonal update",
                    "each change must be finite and nonzero",
                ));
            }
            for (col, &(slot, _, _)) in self.terms.iter().enumerate() {
                self.lu[row * r + col] = self.columns[slot * self.n + i];
            }
            // The scale of the terms, not of their sum: a `1/d` that cancels `z_ii`
            // leaves a pivot at rounding level.
            scale = scale.max(self.lu[row * r + row].abs()).max(1.0 / d.abs());
            self.lu[row * r + row] += 1.0 / d;
        }
        for k in 0..r {
            let (p, largest) = (k..r)
                .map(|row| (row, self.lu[row * r + k].abs()))
                .fold((k, -1.0), |best, c| if c.1 > best.1 { c } else { best });
            if largest.is_nan() || largest <= 1e-13 * scale {
                self.terms.clear();
                return Err(Error::NotPositiveDefinite { pivot: k });
            }
            if p != k {
                for col in 0..r {
                    self.lu.swap(k * r + col, p * r + col);
                }
                self.pivot.swap(k, p);
            }
            let diagonal = self.lu[k * r + k];
            for row in k + 1..r {
                let factor = self.lu[row * r + k] / diagonal;
                self.lu[row * r + k] = factor;
                for col in k + 1..r {
                    self.lu[row * r + col] -= factor * self.lu[k * r + col];
                }
            }
        }
        Ok(())
    }

    /// Turns `p = A^-1 b` into `(A + D)^-1 b` in place (`p.len() == n`); nothing to do
    /// for an empty change. Allocation-free.
    pub fn correct(&mut self, p: &mut [f64]) {
        let r = self.terms.len();
        if r == 0 || p.len() != self.n {
            return;
        }
        // c = S^-1 (U^T p): forward substitution on the permuted right-hand side, then
        // backward.
        for k in 0..r {
            let mut v = p[self.terms[self.pivot[k]].1];
            for col in 0..k {
                v -= self.lu[k * r + col] * self.coefficients[col];
            }
            self.coefficients[k] = v;
        }
        for k in (0..r).rev() {
            let mut v = self.coefficients[k];
            for col in k + 1..r {
                v -= self.lu[k * r + col] * self.coefficients[col];
            }
            self.coefficients[k] = v / self.lu[k * r + k];
        }
        for (&(slot, _, _), &c) in self.terms.iter().zip(&self.coefficients) {
            let z = &self.columns[slot * self.n..(slot + 1) * self.n];
            for (pi, zi) in p.iter_mut().zip(z) {
                *pi -= c * zi;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::cholesky::tests::poisson;
    use crate::linalg::{CholeskyOptions, SparseCholesky};
    use nalgebra_sparse::CsrMatrix;

    fn with_diagonal(a: &CsrMatrix<f64>, change: &[(usize, f64)]) -> CsrMatrix<f64> {
        let mut b = a.clone();
        for &(i, d) in change {
            let row = b.row(i);
            let k = row.col_indices().iter().position(|&c| c == i).unwrap();
            let offset = b.row_offsets()[i] + k;
            b.values_mut()[offset] += d;
        }
        b
    }

    fn solve(a: &CsrMatrix<f64>, b: &[f64]) -> Vec<f64> {
        let mut chol = SparseCholesky::with_options(a, &CholeskyOptions::default()).unwrap();
        let mut x = b.to_vec();
        chol.solve_vector_in_place(&mut x).unwrap();
        x
    }

    #[test]
    fn matches_the_refactored_solve_for_additions_and_removals() {
        let n = 60;
        // `A` holds stiffness at 17 and 59 that the change takes away again (the
        // negative terms), next to large additions elsewhere.
        let a = with_diagonal(&poisson(n, 0.5), &[(17, 10.0), (59, 3.0)]);
        let change = [(3, 1e4), (17, -10.0), (18, 40.0), (59, -2.5), (30, 1e6)];
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() + 0.1).collect();
        let expected = solve(&with_diagonal(&a, &change), &b);
        let mut chol = SparseCholesky::with_options(&a, &CholeskyOptions::default()).unwrap();
        let mut update = DiagonalUpdate::new(n, 8);
        update
            .set(|b, k| chol.solve_in_place(b, k), &change)
            .unwrap();
        assert_eq!((update.rank(), update.cached()), (5, 5));
        let mut x = b.clone();
        chol.solve_vector_in_place(&mut x).unwrap();
        update.correct(&mut x);
        let scale = expected.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (u, v) in x.iter().zip(&expected) {
            assert!((u - v).abs() <= 1e-12 * scale, "{u} vs {v}");
        }
        // A second change over cached and new indices solves only the new column, and
        // still equals the refactored solve.
        let change = [(17, -10.0), (4, 7.0), (30, 3.0)];
        assert_eq!(update.missing(change.iter().map(|c| c.0)), 1);
        update
            .set(|b, k| chol.solve_in_place(b, k), &change)
            .unwrap();
        assert_eq!((update.rank(), update.cached()), (3, 6));
        let expected = solve(&with_diagonal(&a, &change), &b);
        let mut x = b.clone();
        chol.solve_vector_in_place(&mut x).unwrap();
        update.correct(&mut x);
        for (u, v) in x.iter().zip(&expected) {
            assert!((u - v).abs() <= 1e-12 * scale, "{u} vs {v}");
        }
        // The empty change leaves the solve alone.
        update.set(|b, k| chol.solve_in_place(b, k), &[]).unwrap();
        let mut x = b.clone();
        chol.solve_vector_in_place(&mut x).unwrap();
        let plain = x.clone();
        update.correct(&mut x);
        assert_eq!(x, plain);
    }

    #[test]
    fn refuses_what_it_cannot_represent() {
        let n = 10;
        let a = poisson(n, 0.0);
        let mut chol = SparseCholesky::with_options(&a, &CholeskyOptions::default()).unwrap();
        let mut update = DiagonalUpdate::new(n, 2);
        assert!(matches!(
            update.set(|b, k| chol.solve_in_place(b, k), &[(10, 1.0)]),
            Err(Error::InvalidParameter { .. })
        ));
        assert!(
            update
                .set(
                    |b, k| chol.solve_in_place(b, k),
                    &[(0, 1.0), (1, 1.0), (2, 1.0)]
                )
                .is_err()
        );
        assert!(
            update
                .set(|b, k| chol.solve_in_place(b, k), &[(0, 0.0)])
                .is_err()
        );
        assert!(
            update
                .set(|b, k| chol.solve_in_place(b, k), &[(0, f64::NAN)])
                .is_err()
        );
        // A removal that makes A + D exactly singular (S = 0) is refused.
        let singular = {
            let mut probe = vec![0.0; n];
            probe[0] = 1.0;
            chol.solve_vector_in_place(&mut probe).unwrap();
            -1.0 / probe[0]
        };
        assert!(matches!(
            update.set(|b, k| chol.solve_in_place(b, k), &[(0, singular)]),
            Err(Error::NotPositiveDefinite { .. })
        ));
        assert_eq!(update.rank(), 0);
    }
}
