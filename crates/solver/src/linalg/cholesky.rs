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
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side, Spec};
use glam::{DVec3, Vec3A};
use nalgebra_sparse::CsrMatrix;
use sinew_geometry::topology::Csr;

use crate::error::{Error, Result};
use crate::parallel::{Join, RayonJoin};

/// Fill-reducing ordering used by the symbolic analysis.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Ordering {
    /// Approximate minimum degree (faer's AMD).
    #[default]
    Amd,
    /// No reordering (for matrices that are already banded or for tests).
    Identity,
    /// A caller-supplied permutation: `permutation[k]` is the original index eliminated
    /// at step `k` (for instance a nested-dissection order).
    Custom(Vec<usize>),
    /// Geometric nested dissection ([`super::nested_dissection`]) of the matrix's own
    /// graph, from one position per unknown (mesh vertices): the better order for large
    /// meshes, and one whose elimination tree forks evenly at the top, which the
    /// two-thread sweeps of [`SparseCholesky::solve_vec3`] use.
    Geometric(Vec<DVec3>),
}

/// Options of [`SparseCholesky::with_options`].
#[derive(Clone, Debug)]
pub struct CholeskyOptions {
    /// Fill-reducing ordering.
    pub ordering: Ordering,
    /// Threads for the numeric factorization and solves: 1 is sequential (fastest for
    /// factors below about a million nonzeros on two cores), 0 uses rayon's pool.
    pub threads: usize,
    /// Storage of the factor.
    pub layout: FactorLayout,
    /// Threads for [`SparseCholesky::solve_vec3`]: 1 is sequential, anything else
    /// splits the supernodal sweeps over two threads where the elimination tree forks
    /// (the solve is memory-bound, so two threads pay even on two cores).
    pub solve_threads: usize,
}

impl Default for CholeskyOptions {
    fn default() -> Self {
        CholeskyOptions {
            ordering: Ordering::Amd,
            threads: 1,
            layout: FactorLayout::Auto,
            solve_threads: 2,
        }
    }
}

/// How the Cholesky factor is stored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FactorLayout {
    /// faer's choice from the estimated flop count per nonzero: simplicial for sparse
    /// factors, supernodal (dense blocks, BLAS-3 factorization) when there is enough fill.
    #[default]
    Auto,
    /// Always supernodal.
    Supernodal,
    /// Always simplicial (one sparse column at a time).
    Simplicial,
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
    /// Interleaved 3-column workspace of [`SparseCholesky::solve_vec3`], permuted order.
    permuted: Vec<DVec3>,
    /// The two-thread split of the supernodal sweeps (`None`: sequential).
    sweep_split: Option<SweepSplit>,
    sweep_workspace: SweepWorkspace<DVec3>,
    /// The factor rounded to f32 for [`SparseCholesky::solve_vec3_f32`], made on its
    /// first call after each factorization (empty until then).
    factor_values_f32: Vec<f32>,
    factor_f32_current: bool,
    permuted_f32: Vec<Vec3A>,
    sweep_workspace_f32: SweepWorkspace<Vec3A>,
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
        let geometric;
        let requested = match &options.ordering {
            Ordering::Geometric(points) => {
                if points.len() != n {
                    return Err(Error::DimensionMismatch {
                        what: "ordering positions",
                        expected: n,
                        got: points.len(),
                    });
                }
                // The graph of the matrix itself (off-diagonal pattern, both triangles).
                let mut adjacency = Csr {
                    offsets: Vec::with_capacity(n + 1),
                    indices: Vec::with_capacity(a.nnz()),
                };
                adjacency.offsets.push(0);
                for i in 0..n {
                    adjacency.indices.extend(
                        columns[offsets[i]..offsets[i + 1]]
                            .iter()
                            .filter(|&&j| j != i)
                            .map(|&j| j as u32),
                    );
                    adjacency.offsets.push(adjacency.indices.len());
                }
                geometric = Ordering::Custom(super::nested_dissection(points, &adjacency));
                &geometric
            }
            other => other,
        };
        let ordering = match requested {
            Ordering::Amd | Ordering::Geometric(_) => SymmetricOrdering::Amd,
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
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: match options.layout {
                    FactorLayout::Auto => SupernodalThreshold::AUTO,
                    FactorLayout::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
                    FactorLayout::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
                },
                ..CholeskySymbolicParams::default()
            },
        )
        .map_err(faer_error)?;
        let par = parallelism(options.threads);
        let factor_workspace = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Spec::<LltParams, f64>::default()),
        )
        .map_err(faer_error)?;
        let factor_values = vec![0.0; symbolic.len_val()];
        // Two threads for the sweeps only when the options ask for more than one and
        // the tree forks; the browser build has one thread.
        let sweep_split = match symbolic.raw() {
            SymbolicCholeskyRaw::Supernodal(sym)
                if options.solve_threads != 1 && !cfg!(target_arch = "wasm32") =>
            {
                SweepSplit::plan(sym)
            }
            _ => None,
        };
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
            permuted: Vec::new(),
            sweep_split,
            sweep_workspace: SweepWorkspace::default(),
            factor_values_f32: Vec::new(),
            factor_f32_current: false,
            permuted_f32: Vec::new(),
            sweep_workspace_f32: SweepWorkspace::default(),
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

    /// Floating-point operations of one numeric factorization, counted from the
    /// symbolic structure: a column with `c` entries below and on the diagonal costs
    /// about `c^2` (its outer-product update of the trailing columns). Callers weigh
    /// it against [`SparseCholesky::solve_flops`] to choose between refactoring and
    /// updating a solve.
    pub fn factor_flops(&self) -> f64 {
        match self.symbolic.raw() {
            SymbolicCholeskyRaw::Supernodal(sym) => (0..sym.n_supernodes())
                .map(|s| {
                    let supernode = sym.supernode(s);
                    let width = sym.supernode_end()[s] - sym.supernode_begin()[s];
                    let rows = width + supernode.pattern().len();
                    (0..width).map(|k| ((rows - k) as f64).powi(2)).sum::<f64>()
                })
                .sum(),
            SymbolicCholeskyRaw::Simplicial(sym) => sym
                .col_ptr()
                .windows(2)
                .map(|w| ((w[1] - w[0]) as f64).powi(2))
                .sum(),
        }
    }

    /// Floating-point operations of one single-column solve: a multiply and an add per
    /// factor entry in each of the two triangular sweeps.
    pub fn solve_flops(&self) -> f64 {
        4.0 * self.factor_values.len() as f64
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
        self.factor_f32_current = false;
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

    /// Checks a `columns`-column right-hand side of length `len` and the factorization,
    /// and grows the solve workspace (shared by the f64 and f32 solves) to `columns`.
    fn prepare_solve(&mut self, len: usize, columns: usize) -> Result<()> {
        if len != self.n * columns {
            return Err(Error::DimensionMismatch {
                what: "right-hand side length (dim * columns)",
                expected: self.n * columns,
                got: len,
            });
        }
        if !self.factored {
            return Err(Error::LinearAlgebra(
                "solve called without a successful factorization".into(),
            ));
        }
        if columns > self.solve_columns {
            let f64_scratch = self
                .symbolic
                .solve_in_place_scratch::<f64>(columns, self.par);
            let f32_scratch = self
                .symbolic
                .solve_in_place_scratch::<f32>(columns, self.par);
            self.solve_workspace =
                MemBuffer::try_new(f64_scratch.or(f32_scratch)).map_err(faer_error)?;
            self.solve_columns = columns;
        }
        Ok(())
    }

    /// Solves `A X = B` in place for `columns` right-hand sides stored column-major in
    /// `b` (`b.len() == dim * columns`). Allocation-free once the workspace has served
    /// that many columns.
    pub fn solve_in_place(&mut self, b: &mut [f64], columns: usize) -> Result<()> {
        self.prepare_solve(b.len(), columns)?;
        faer_solve(
            &self.symbolic,
            &self.factor_values,
            b,
            columns,
            self.par,
            &mut self.solve_workspace,
        );
        Ok(())
    }

    /// [`SparseCholesky::solve_in_place`] in single precision, with the factor rounded
    /// to f32 (once per factorization, on the first f32 solve). Half the memory traffic
    /// of the f64 solve, which bounds a solve once the factor leaves the caches. It is
    /// the solve with the nearby matrix `L32 L32^T` (up to the f32 rounding of the
    /// sweeps): for an approximate inverse, such as the initial Hessian of a
    /// quasi-Newton method, or a correction refined in f64.
    pub fn solve_in_place_f32(&mut self, b: &mut [f32], columns: usize) -> Result<()> {
        self.prepare_solve(b.len(), columns)?;
        self.round_factor_to_f32();
        faer_solve(
            &self.symbolic,
            &self.factor_values_f32,
            b,
            columns,
            self.par,
            &mut self.solve_workspace,
        );
        Ok(())
    }

    /// Makes `factor_values_f32` the current factor rounded to f32.
    fn round_factor_to_f32(&mut self) {
        if !self.factor_f32_current {
            self.factor_values_f32.clear();
            self.factor_values_f32
                .extend(self.factor_values.iter().map(|&v| v as f32));
            self.factor_f32_current = true;
        }
    }

    /// Solves `A x = b` for one right-hand side in place.
    pub fn solve_vector_in_place(&mut self, b: &mut [f64]) -> Result<()> {
        self.solve_in_place(b, 1)
    }

    /// Solves `A X = B` for a right-hand side of 3-vectors (the x, y and z columns at
    /// once), writing `out`. `rhs` and `out` may not alias; allocation-free after the
    /// first call.
    ///
    /// This is the hot call of every prefactored deformer (a Laplacian-editing drag, an
    /// ARAP global step), so it does not go through faer's general `k`-column solve:
    /// the three columns are stored interleaved (one `DVec3` per row) and each factor
    /// value is read once per triangular sweep and applied to all three, which halves
    /// the memory traffic of the column-at-a-time sweeps. The sweeps read faer's factor
    /// directly (supernodal blocks or simplicial columns) in the permuted order.
    pub fn solve_vec3(&mut self, rhs: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        self.check_vec3_solve(rhs.len(), out.len())?;
        permuted_solve_vec3(
            &self.symbolic,
            &self.factor_values,
            self.sweep_split,
            &mut self.sweep_workspace,
            &mut self.permuted,
            rhs,
            out,
            &RayonJoin,
        );
        Ok(())
    }

    /// The length and factorization checks of the three-column solves.
    fn check_vec3_solve(&self, rhs_len: usize, out_len: usize) -> Result<()> {
        if rhs_len != self.n || out_len != self.n {
            return Err(Error::DimensionMismatch {
                what: "3-vector right-hand side",
                expected: self.n,
                got: if rhs_len != self.n { rhs_len } else { out_len },
            });
        }
        if !self.factored {
            return Err(Error::LinearAlgebra(
                "solve called without a successful factorization".into(),
            ));
        }
        Ok(())
    }

    /// [`SparseCholesky::solve_vec3`] in single precision: the factor rounded to f32
    /// (once per factorization, on the first call) and the sweeps on four-lane `Vec3A`
    /// rows. Half the memory traffic of the f64 sweeps and one SIMD operation per row
    /// update; the result carries f32 rounding times the condition number, so it is
    /// meant for corrections whose size is small next to the solution (mixed-precision
    /// iterative refinement: solve `A d = b - A x` in f32, add `d` in f64), as the
    /// projective-dynamics global step does. Allocation-free after the first call
    /// following a factorization.
    pub fn solve_vec3_f32(&mut self, rhs: &[Vec3A], out: &mut [Vec3A]) -> Result<()> {
        self.solve_vec3_f32_joined(rhs, out, &RayonJoin)
    }

    /// [`SparseCholesky::solve_vec3_f32`] with the two halves of a split sweep run by
    /// `join` (a [`crate::parallel::Pair`] inside an iteration that splits often).
    pub(crate) fn solve_vec3_f32_joined(
        &mut self,
        rhs: &[Vec3A],
        out: &mut [Vec3A],
        join: &impl Join,
    ) -> Result<()> {
        self.check_vec3_solve(rhs.len(), out.len())?;
        self.round_factor_to_f32();
        permuted_solve_vec3(
            &self.symbolic,
            &self.factor_values_f32,
            self.sweep_split,
            &mut self.sweep_workspace_f32,
            &mut self.permuted_f32,
            rhs,
            out,
            join,
        );
        Ok(())
    }
}

impl SparseCholesky {
    /// `times` calls of [`SparseCholesky::solve_vec3_f32`] inside one
    /// `crate::parallel::with_pair` (the split sweeps as the projective-dynamics
    /// iteration runs them: a spinning pair, or `rayon::join` under
    /// `threads::Strategy::Rayon`). For the thread measurements; not part of the
    /// supported API.
    #[doc(hidden)]
    pub fn solve_vec3_f32_paired(
        &mut self,
        rhs: &[Vec3A],
        out: &mut [Vec3A],
        times: usize,
    ) -> Result<()> {
        crate::parallel::with_pair(|pair| {
            (0..times).try_for_each(|_| self.solve_vec3_f32_joined(rhs, out, pair))
        })
    }

    /// Whether the supernodal sweeps of the three-column solves split over two threads
    /// (the elimination tree has a useful fork). For the thread measurements.
    #[doc(hidden)]
    pub fn sweeps_split(&self) -> bool {
        self.sweep_split.is_some()
    }
}

/// faer's supernodal or simplicial solve of `L L^T X = B` in place, `B` column-major
/// with `columns` columns, in the factor's precision (`values`).
fn faer_solve<T: faer::traits::ComplexField>(
    symbolic: &SymbolicCholesky<usize>,
    values: &[T],
    b: &mut [T],
    columns: usize,
    par: Par,
    workspace: &mut MemBuffer,
) {
    let rhs = MatMut::from_column_major_slice_mut(b, symbolic.nrows(), columns);
    LltRef::new(symbolic, values).solve_in_place_with_conj(
        Conj::No,
        rhs,
        par,
        MemStack::new(workspace),
    );
}

/// `A^-1 rhs` into `out` for interleaved rows: permute into `x` (the fill-reducing
/// order), the forward and backward sweeps on the factor `values`, permute back.
#[allow(clippy::too_many_arguments)]
fn permuted_solve_vec3<T: SweepScalar>(
    symbolic: &SymbolicCholesky<usize>,
    values: &[T],
    split: Option<SweepSplit>,
    work: &mut SweepWorkspace<T::Row>,
    x: &mut Vec<T::Row>,
    rhs: &[T::Row],
    out: &mut [T::Row],
    join: &impl Join,
) {
    x.resize(rhs.len(), T::Row::default());
    match symbolic.perm() {
        Some(perm) => {
            let (fwd, _) = perm.arrays();
            for (xi, &f) in x.iter_mut().zip(fwd) {
                *xi = rhs[f];
            }
        }
        None => x.copy_from_slice(rhs),
    }
    match symbolic.raw() {
        SymbolicCholeskyRaw::Supernodal(sym) => {
            supernodal_solve_vec3(sym, values, x, split, work, join)
        }
        SymbolicCholeskyRaw::Simplicial(sym) => simplicial_solve_vec3(sym, values, x),
    }
    match symbolic.perm() {
        Some(perm) => {
            let (fwd, _) = perm.arrays();
            for (xi, &f) in x.iter().zip(fwd) {
                out[f] = *xi;
            }
        }
        None => out.copy_from_slice(x),
    }
}

/// A scalar of the interleaved three-column sweeps and its row type: `f64` with `DVec3`
/// rows ([`SparseCholesky::solve_vec3`]) or `f32` with four-lane `Vec3A` rows
/// ([`SparseCholesky::solve_vec3_f32`]). The sweeps are written once over this trait.
trait SweepScalar: Copy + Send + Sync {
    type Row: Copy
        + Send
        + Sync
        + Default
        + std::ops::AddAssign
        + std::ops::SubAssign
        + std::ops::Add<Output = Self::Row>
        + std::ops::Sub<Output = Self::Row>
        + std::ops::Mul<Self, Output = Self::Row>
        + std::ops::Div<Self, Output = Self::Row>;
}

impl SweepScalar for f64 {
    type Row = DVec3;
}

impl SweepScalar for f32 {
    type Row = Vec3A;
}

type SupernodalSymbolic =
    faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky<usize>;

/// How the supernodal sweeps of [`SparseCholesky::solve_vec3`] are split over two
/// threads. The supernodes come in a postorder of their elimination tree, so a subtree
/// is a contiguous range that ends at its root. Below the first tree node with two or
/// more children (the top separator of a nested-dissection order), its children's
/// subtrees are cut into two groups of about equal work, `a = 0..split` and
/// `b = split..top`; the chain `top..` above them is swept alone. Columns of `a` and
/// `b` only update their own subtree and the top chain, so the two groups run
/// concurrently: in the forward sweep each adds its updates to the top chain into a
/// private buffer, in the backward sweep both only read the finished top chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct SweepSplit {
    /// First supernode of group `b`.
    split: usize,
    /// First supernode of the top chain.
    top: usize,
}

impl SweepSplit {
    /// The split for `sym`, or `None` when the tree has no useful fork (or is not in
    /// postorder, which the sweeps would then not rely on).
    fn plan(sym: &SupernodalSymbolic) -> Option<SweepSplit> {
        let ns = sym.n_supernodes();
        if ns < 2 {
            return None;
        }
        let begin = sym.supernode_begin();
        let end = sym.supernode_end();
        let n = sym.nrows();
        let mut supernode_of_column = vec![0usize; n];
        for s in 0..ns {
            supernode_of_column[begin[s]..end[s]].fill(s);
        }
        let val_ptr = sym.col_ptr_for_val();
        let mut parent = vec![usize::MAX; ns];
        let mut first = (0..ns).collect::<Vec<_>>();
        let mut work = vec![0usize; ns];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); ns + 1];
        for s in 0..ns {
            work[s] += val_ptr[s + 1] - val_ptr[s];
            let p = sym
                .supernode(s)
                .pattern()
                .first()
                .map_or(ns, |&row| supernode_of_column[row]);
            if p <= s {
                return None;
            }
            if p < ns {
                parent[s] = p;
                first[p] = first[p].min(first[s]);
                work[p] += work[s];
            }
            children[p].push(s);
        }
        // Walk down from the (virtual) root while the node has a single child.
        let mut node = ns;
        while children[node].len() == 1 {
            node = children[node][0];
        }
        let kids = &children[node];
        if kids.len() < 2 {
            return None;
        }
        // Postorder: the children's subtrees tile 0..node (or 0..ns for a forest).
        let mut expected = 0;
        for &c in kids {
            if first[c] != expected {
                return None;
            }
            expected = c + 1;
        }
        let total: usize = kids.iter().map(|&c| work[c]).sum();
        let mut best = (usize::MAX, 0);
        let mut acc = 0;
        for (k, &c) in kids.iter().enumerate().take(kids.len() - 1) {
            acc += work[c];
            let imbalance = acc.abs_diff(total - acc);
            if imbalance < best.0 {
                best = (imbalance, k + 1);
            }
        }
        let split = kids[best.1 - 1] + 1;
        // Not worth a thread when one side would get under a tenth of the work.
        let a: usize = kids[..best.1].iter().map(|&c| work[c]).sum();
        if a.min(total - a) * 10 < total {
            return None;
        }
        Some(SweepSplit {
            split,
            top: expected,
        })
    }
}

// The sweep state is passed piece by piece so that the two halves of a split sweep can
// borrow disjoint parts of `x` and their own buffers.
#[allow(clippy::too_many_arguments)]
/// The forward sweep `L y = b` over the supernodes `range`, on the columns held in
/// `x_local` (column `c` at `x_local[c - local_start]`). Updates to columns at or
/// after `top_start` go to `top_updates` (subtracted later) instead.
fn supernodal_forward<T: SweepScalar>(
    sym: &SupernodalSymbolic,
    values: &[T],
    range: std::ops::Range<usize>,
    x_local: &mut [T::Row],
    local_start: usize,
    top_start: usize,
    top_updates: &mut [T::Row],
    below: &mut Vec<T::Row>,
) {
    let begin = sym.supernode_begin();
    let end = sym.supernode_end();
    let val_ptr = sym.col_ptr_for_val();
    for s in range {
        let c0 = begin[s] - local_start;
        let m = end[s] - begin[s];
        let pattern = sym.supernode(s).pattern();
        let r = pattern.len();
        let block = &values[val_ptr[s]..val_ptr[s + 1]];
        let rows = m + r;
        below.clear();
        below.resize(r, T::Row::default());
        let x_diag = &mut x_local[c0..c0 + m];
        // Panels of four columns: each row below a panel is loaded and stored once for
        // the four columns instead of once per column.
        let panels = m / PANEL;
        for panel in 0..panels {
            let j0 = panel * PANEL;
            for jj in j0..j0 + PANEL {
                let col = &block[jj * rows..(jj + 1) * rows];
                let xj = x_diag[jj] / col[jj];
                x_diag[jj] = xj;
                for i in jj + 1..j0 + PANEL {
                    x_diag[i] -= xj * col[i];
                }
            }
            let p: [&[T]; PANEL] =
                std::array::from_fn(|k| &block[(j0 + k) * rows..(j0 + k + 1) * rows]);
            let [x0, x1, x2, x3] = [x_diag[j0], x_diag[j0 + 1], x_diag[j0 + 2], x_diag[j0 + 3]];
            for i in j0 + PANEL..m {
                x_diag[i] -= (x0 * p[0][i] + x1 * p[1][i]) + (x2 * p[2][i] + x3 * p[3][i]);
            }
            for (k, acc) in below.iter_mut().enumerate() {
                let i = m + k;
                *acc += (x0 * p[0][i] + x1 * p[1][i]) + (x2 * p[2][i] + x3 * p[3][i]);
            }
        }
        for j in panels * PANEL..m {
            let col = &block[j * rows..(j + 1) * rows];
            let xj = x_diag[j] / col[j];
            x_diag[j] = xj;
            for i in j + 1..m {
                x_diag[i] -= xj * col[i];
            }
            for (acc, &l) in below.iter_mut().zip(&col[m..]) {
                *acc += xj * l;
            }
        }
        for (&row, &update) in pattern.iter().zip(below.iter()) {
            if row >= top_start {
                top_updates[row - top_start] += update;
            } else {
                x_local[row - local_start] -= update;
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
/// The backward sweep `L^T x = y` over the supernodes `range` (visited in reverse), on
/// the columns in `x_local`; rows at or after `top_start` are read from `x_top`.
fn supernodal_backward<T: SweepScalar>(
    sym: &SupernodalSymbolic,
    values: &[T],
    range: std::ops::Range<usize>,
    x_local: &mut [T::Row],
    local_start: usize,
    top_start: usize,
    x_top: &[T::Row],
    below: &mut Vec<T::Row>,
) {
    let begin = sym.supernode_begin();
    let end = sym.supernode_end();
    let val_ptr = sym.col_ptr_for_val();
    for s in range.rev() {
        let c0 = begin[s] - local_start;
        let m = end[s] - begin[s];
        let pattern = sym.supernode(s).pattern();
        let block = &values[val_ptr[s]..val_ptr[s + 1]];
        let rows = m + pattern.len();
        below.clear();
        below.extend(pattern.iter().map(|&row| {
            if row >= top_start {
                x_top[row - top_start]
            } else {
                x_local[row - local_start]
            }
        }));
        let x_diag = &mut x_local[c0..c0 + m];
        // Panels of four columns from the last one down, then the first m % 4 columns
        // one at a time: a panel's four inner products with the finished rows share
        // each row's load (and are four independent chains of additions).
        let leftover = m % PANEL;
        for panel in (0..m / PANEL).rev() {
            let j0 = leftover + panel * PANEL;
            let p: [&[T]; PANEL] =
                std::array::from_fn(|k| &block[(j0 + k) * rows..(j0 + k + 1) * rows]);
            let mut d = [T::Row::default(); PANEL];
            for i in j0 + PANEL..m {
                let xi = x_diag[i];
                d[0] += xi * p[0][i];
                d[1] += xi * p[1][i];
                d[2] += xi * p[2][i];
                d[3] += xi * p[3][i];
            }
            for (k, &xb) in below.iter().enumerate() {
                let i = m + k;
                d[0] += xb * p[0][i];
                d[1] += xb * p[1][i];
                d[2] += xb * p[2][i];
                d[3] += xb * p[3][i];
            }
            for jj in (j0..j0 + PANEL).rev() {
                let col = p[jj - j0];
                let mut acc = x_diag[jj] - d[jj - j0];
                for i in jj + 1..j0 + PANEL {
                    acc -= x_diag[i] * col[i];
                }
                x_diag[jj] = acc / col[jj];
            }
        }
        for j in (0..leftover).rev() {
            let col = &block[j * rows..(j + 1) * rows];
            let inside = dot(&col[j + 1..m], &x_diag[j + 1..m]);
            let outside = dot(&col[m..], below);
            x_diag[j] = (x_diag[j] - inside - outside) / col[j];
        }
    }
}

/// Columns per panel of the supernodal sweeps.
const PANEL: usize = 4;

/// `sum_k values[k] rows[k]` with four independent accumulators: the backward sweep's
/// inner products would otherwise be one chain of dependent additions, bound by the
/// adder's latency rather than by loads.
#[inline]
fn dot<T: SweepScalar>(values: &[T], rows: &[T::Row]) -> T::Row {
    let mut acc = [T::Row::default(); 4];
    let values_chunks = values.chunks_exact(4);
    let rows_chunks = rows.chunks_exact(4);
    let (values_tail, rows_tail) = (values_chunks.remainder(), rows_chunks.remainder());
    for (v, r) in values_chunks.zip(rows_chunks) {
        acc[0] += r[0] * v[0];
        acc[1] += r[1] * v[1];
        acc[2] += r[2] * v[2];
        acc[3] += r[3] * v[3];
    }
    for (&v, &r) in values_tail.iter().zip(rows_tail) {
        acc[0] += r * v;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// Buffers of the supernodal sweeps: one `below` buffer per thread and the top-chain
/// updates of the two groups.
struct SweepWorkspace<R> {
    below: [Vec<R>; 2],
    top_updates: [Vec<R>; 2],
}

impl<R> Default for SweepWorkspace<R> {
    fn default() -> Self {
        SweepWorkspace {
            below: [Vec::new(), Vec::new()],
            top_updates: [Vec::new(), Vec::new()],
        }
    }
}

/// `L L^T x = b` on faer's supernodal factor, three interleaved columns.
///
/// Supernode `s` owns the consecutive columns `c0..c0+m`; its values are a column-major
/// `(m + r) x m` block whose top `m x m` part is the lower-triangular diagonal block and
/// whose bottom `r` rows belong to the rows listed in its pattern. The off-diagonal part
/// goes through a contiguous buffer (`r` entries): the forward sweep accumulates
/// `L_below x_top` there and scatters it once, the backward sweep gathers `x_below` there
/// once, so each scattered row of `x` is touched once per supernode rather than once per
/// column. With a [`SweepSplit`] the two halves of the tree run on two threads.
fn supernodal_solve_vec3<T: SweepScalar>(
    sym: &SupernodalSymbolic,
    values: &[T],
    x: &mut [T::Row],
    split: Option<SweepSplit>,
    work: &mut SweepWorkspace<T::Row>,
    join: &impl Join,
) {
    let ns = sym.n_supernodes();
    let n = x.len();
    let Some(SweepSplit { split, top }) = split else {
        let [below, _] = &mut work.below;
        supernodal_forward(sym, values, 0..ns, x, 0, n, &mut [], below);
        supernodal_backward(sym, values, 0..ns, x, 0, n, &[], below);
        return;
    };
    let begin = sym.supernode_begin();
    let col_b = begin[split];
    let col_top = if top < ns { begin[top] } else { n };
    let [below_a, below_b] = &mut work.below;
    let [top_a, top_b] = &mut work.top_updates;
    for t in [&mut *top_a, &mut *top_b] {
        t.clear();
        t.resize(n - col_top, T::Row::default());
    }
    {
        let (x_sub, x_top) = x.split_at_mut(col_top);
        let (x_a, x_b) = x_sub.split_at_mut(col_b);
        join.join(
            || supernodal_forward(sym, values, 0..split, x_a, 0, col_top, top_a, below_a),
            || supernodal_forward(sym, values, split..top, x_b, col_b, col_top, top_b, below_b),
        );
        for ((xt, a), b) in x_top.iter_mut().zip(top_a.iter()).zip(top_b.iter()) {
            *xt -= *a + *b;
        }
        supernodal_forward(sym, values, top..ns, x_top, col_top, n, &mut [], below_a);
        supernodal_backward(sym, values, top..ns, x_top, col_top, n, &[], below_a);
    }
    let (x_sub, x_top) = x.split_at_mut(col_top);
    let (x_a, x_b) = x_sub.split_at_mut(col_b);
    let x_top: &[T::Row] = x_top;
    join.join(
        || supernodal_backward(sym, values, 0..split, x_a, 0, col_top, x_top, below_a),
        || supernodal_backward(sym, values, split..top, x_b, col_b, col_top, x_top, below_b),
    );
}

/// `L L^T x = b` on faer's simplicial factor (CSC, the diagonal first in each column),
/// three interleaved columns.
fn simplicial_solve_vec3<T: SweepScalar>(
    sym: &faer::sparse::linalg::cholesky::simplicial::SymbolicSimplicialCholesky<usize>,
    values: &[T],
    x: &mut [T::Row],
) {
    let col_ptr = sym.col_ptr();
    let row_idx = sym.row_idx();
    let n = sym.nrows();
    for j in 0..n {
        let (a, b) = (col_ptr[j], col_ptr[j + 1]);
        let xj = x[j] / values[a];
        x[j] = xj;
        for k in a + 1..b {
            x[row_idx[k]] -= xj * values[k];
        }
    }
    for j in (0..n).rev() {
        let (a, b) = (col_ptr[j], col_ptr[j + 1]);
        let mut acc = x[j];
        for k in a + 1..b {
            acc -= x[row_idx[k]] * values[k];
        }
        x[j] = acc / values[a];
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra_sparse::CooMatrix;

    /// The 1D Poisson matrix tridiag(-1, 2, -1) plus `shift` on the diagonal.
    pub(crate) fn poisson(n: usize, shift: f64) -> CsrMatrix<f64> {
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
                    ..CholeskyOptions::default()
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

    /// The f32 solve agrees with the f64 one to single-precision rounding times the
    /// condition number (about 9 here), on two columns, and follows a refactorization.
    #[test]
    fn single_precision_solves_follow_the_factor() {
        let n = 300;
        let a = poisson(n, 0.5);
        let mut chol = SparseCholesky::new(&a).unwrap();
        let b: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.37).sin()).collect();
        for shift in [0.5, 2.0] {
            let a = poisson(n, shift);
            chol.refactor(&a).unwrap();
            let mut exact = b.clone();
            chol.solve_in_place(&mut exact, 2).unwrap();
            let mut single: Vec<f32> = b.iter().map(|&v| v as f32).collect();
            chol.solve_in_place_f32(&mut single, 2).unwrap();
            let scale = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let worst = exact
                .iter()
                .zip(&single)
                .map(|(e, s)| (e - f64::from(*s)).abs())
                .fold(0.0, f64::max);
            assert!(
                worst <= 1e-5 * scale,
                "shift {shift}: {worst} against {scale}"
            );
            assert!(worst > 0.0, "the f32 solve rounds");
        }
        let mut short = vec![0.0f32; n - 1];
        assert!(matches!(
            chol.solve_in_place_f32(&mut short, 1),
            Err(Error::DimensionMismatch { .. })
        ));
    }

    /// `M - L` (barycentric mass, cotangent Laplacian) of a 30 x 30 grid, its grid and a
    /// three-column right-hand side.
    /// `a` analysed with the given ordering, layout and sweep threads (the other
    /// options at their defaults).
    fn analysed(
        a: &CsrMatrix<f64>,
        ordering: Ordering,
        layout: FactorLayout,
        solve_threads: usize,
    ) -> SparseCholesky {
        let options = CholeskyOptions {
            ordering,
            layout,
            solve_threads,
            ..CholeskyOptions::default()
        };
        SparseCholesky::with_options(a, &options).unwrap()
    }

    fn grid_system() -> (sinew_geometry::TriMesh, CsrMatrix<f64>, Vec<DVec3>) {
        let grid = sinew_geometry::generate::grid(30, 30, 1.0, 1.0).unwrap();
        let l = sinew_geometry::operators::cotangent_laplacian(&grid).unwrap();
        let mass = sinew_geometry::operators::mass_matrix(
            &grid,
            sinew_geometry::operators::MassKind::Barycentric,
        )
        .unwrap();
        let a = &mass - &l;
        let rhs = (0..a.nrows())
            .map(|i| DVec3::new((i as f64).sin(), (0.3 * i as f64).cos(), 1.0))
            .collect();
        (grid, a, rhs)
    }

    /// The interleaved sweeps against faer's own solve, on a supernodal and a simplicial
    /// factor of the same matrix, with and without a permutation.
    #[test]
    fn interleaved_vec3_solve_matches_faer_on_both_layouts() {
        let (grid, a, rhs) = grid_system();
        let n = a.nrows();
        let adjacency = sinew_geometry::topology::vertex_neighbors(&grid);
        let nd = Ordering::Custom(super::super::nested_dissection(
            grid.positions(),
            &adjacency,
        ));
        let mut splits = 0;
        for layout in [FactorLayout::Supernodal, FactorLayout::Simplicial] {
            for (ordering, solve_threads) in [
                (Ordering::Amd, 1),
                (Ordering::Amd, 2),
                (Ordering::Identity, 2),
                (nd.clone(), 1),
                (nd.clone(), 2),
                (Ordering::Geometric(grid.positions().to_vec()), 2),
            ] {
                let mut chol = analysed(&a, ordering, layout, solve_threads);
                splits += usize::from(chol.sweep_split.is_some());
                let supernodal = matches!(chol.symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_));
                assert_eq!(supernodal, layout == FactorLayout::Supernodal);
                let mut out = vec![DVec3::ZERO; n];
                chol.solve_vec3(&rhs, &mut out).unwrap();
                let mut packed: Vec<f64> =
                    (0..3).flat_map(|c| rhs.iter().map(move |v| v[c])).collect();
                chol.solve_in_place(&mut packed, 3).unwrap();
                for i in 0..n {
                    for c in 0..3 {
                        let reference = packed[c * n + i];
                        assert!(
                            (out[i][c] - reference).abs() <= 1e-12 * (1.0 + reference.abs()),
                            "{layout:?} row {i}: {} vs {reference}",
                            out[i][c]
                        );
                    }
                }
            }
        }
        // The nested-dissection supernodal factor forks at its top separator.
        assert!(splits >= 1);
    }

    /// The f32 sweeps: on `M - L` of a 30 x 30 grid (condition number about 7e3) one
    /// f32 solve is within 7e3 x f32 rounding (6e-8), about 4e-4, of the f64 solve, and
    /// mixed-precision iterative refinement (`d = A^-1 (b - A x)` in f32, `x += d` in
    /// f64) reaches the f64 solution to 1e-11 within four corrections, on both layouts
    /// and with the two-thread split.
    #[test]
    fn f32_sweeps_refine_to_the_f64_solution() {
        let (grid, a, rhs) = grid_system();
        let n = a.nrows();
        let multiply = |x: &[DVec3]| -> Vec<DVec3> {
            let mut out = vec![DVec3::ZERO; n];
            for (row, o) in a.row_iter().zip(out.iter_mut()) {
                for (&j, &v) in row.col_indices().iter().zip(row.values()) {
                    *o += v * x[j];
                }
            }
            out
        };
        for layout in [FactorLayout::Supernodal, FactorLayout::Simplicial] {
            for (ordering, solve_threads) in [
                (Ordering::Amd, 1),
                (Ordering::Geometric(grid.positions().to_vec()), 2),
            ] {
                let mut chol = analysed(&a, ordering, layout, solve_threads);
                let mut exact = vec![DVec3::ZERO; n];
                chol.solve_vec3(&rhs, &mut exact).unwrap();
                let scale = exact
                    .iter()
                    .map(|v| v.abs().max_element())
                    .fold(0.0, f64::max);
                let error = |x: &[DVec3]| {
                    x.iter()
                        .zip(&exact)
                        .map(|(p, q)| (*p - *q).abs().max_element())
                        .fold(0.0, f64::max)
                        / scale
                };
                let mut r32: Vec<Vec3A> = rhs.iter().map(|v| v.as_vec3a()).collect();
                let mut d32 = vec![Vec3A::ZERO; n];
                chol.solve_vec3_f32(&r32, &mut d32).unwrap();
                let mut x: Vec<DVec3> = d32.iter().map(|v| v.as_dvec3()).collect();
                let single = error(&x);
                assert!(
                    single < 4e-4,
                    "{layout:?}: one f32 solve is off by {single:e}"
                );
                let mut corrections = 0;
                while error(&x) > 1e-11 {
                    assert!(
                        corrections < 4,
                        "{layout:?}: {} after 4 corrections",
                        error(&x)
                    );
                    let ax = multiply(&x);
                    for ((r, b), p) in r32.iter_mut().zip(&rhs).zip(&ax) {
                        *r = (*b - *p).as_vec3a();
                    }
                    chol.solve_vec3_f32(&r32, &mut d32).unwrap();
                    for (xi, d) in x.iter_mut().zip(&d32) {
                        *xi += d.as_dvec3();
                    }
                    corrections += 1;
                }
                // A refactor invalidates the f32 copy: the next f32 solve uses new values.
                let doubled = &a + &a;
                chol.refactor(&doubled).unwrap();
                let r32: Vec<Vec3A> = rhs.iter().map(|v| v.as_vec3a()).collect();
                chol.solve_vec3_f32(&r32, &mut d32).unwrap();
                let halved: Vec<DVec3> = d32.iter().map(|v| 2.0 * v.as_dvec3()).collect();
                assert!(error(&halved) < 4e-4, "{layout:?}: stale f32 factor");
            }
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
