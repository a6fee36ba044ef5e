//! Quadratic minimization with fixed values: the linear-algebra core of every handle-based
//! deformer (harmonic and biharmonic fields, Laplacian editing, the ARAP global step,
//! heat-diffusion weights).
//!
//! Minimize `E(x) = 1/2 x^T A x - x^T b` over `x` in `R^n` subject to `x_k = g_k` for the
//! known indices `k`. Split the unknowns into free (`u`) and known (`k`) ones; setting the
//! gradient of the free part to zero gives the reduced system
//!
//! ```text
//! A_uu x_u = b_u - A_uk g
//! ```
//!
//! `A_uu` is symmetric positive definite when `A` is positive semi-definite with a null
//! space that every connected component's known values pin down (the negated cotangent
//! Laplacian with at least one handle per component). It is factorized once in
//! [`FixedSolver::new`]; each [`FixedSolver::solve_vec3`] (new known values, new `b`)
//! costs one sparse product with `A_uk` and one pair of triangular sweeps, allocating
//! nothing. This is libigl's `min_quad_with_fixed` without linear equality constraints.

use glam::{DVec3, Vec3A};
use nalgebra_sparse::CsrMatrix;

use super::{CholeskyOptions, Ordering, SparseCholesky};
use crate::error::{Error, Result};
use crate::parallel::{Join, RayonJoin};

/// A prefactored `min 1/2 x^T A x - x^T b` subject to fixed values at given indices.
/// See the module documentation.
#[derive(Debug)]
pub struct FixedSolver {
    n: usize,
    /// Known indices in the order their values are passed.
    known: Vec<usize>,
    /// For every index of `0..n`: its position among the free unknowns, or `usize::MAX`.
    free_slot: Vec<usize>,
    /// Free indices in ascending order: `free[slot]` is the original index.
    free: Vec<usize>,
    /// `A_uk` in CSR with column indices into `known`: one row per free unknown.
    coupling: CsrMatrix<f64>,
    cholesky: SparseCholesky,
    rhs: Vec<DVec3>,
    solution: Vec<DVec3>,
    scalar: Vec<f64>,
    /// Work rows of [`FixedSolver::solve_vec3_f32_sweeps`].
    rhs_f32: Vec<Vec3A>,
    solution_f32: Vec<Vec3A>,
}

/// What [`FixedSolver::with_options`] may assume about the null space of `A`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NullSpace {
    /// `A` annihilates constants on each connected component of its graph (a Laplacian,
    /// a k-harmonic operator): every component must contain a known index, which is
    /// checked before factorizing.
    #[default]
    ConstantPerComponent,
    /// `A` is positive definite by itself (a mass plus a Laplacian, a screened Poisson
    /// operator): no check; known indices are optional.
    Definite,
}

impl FixedSolver {
    /// Eliminates the `known` indices of the symmetric matrix `a` and factorizes the
    /// free block with the default options.
    ///
    /// Errors: a known index out of range or repeated ([`Error::InvalidParameter`] naming
    /// it), a non-square matrix, non-finite entries, and [`Error::Unconstrained`] when a
    /// connected component of `a`'s graph contains no known index (its free block would be
    /// singular: nothing fixes the constant that the operator cannot see).
    pub fn new(a: &CsrMatrix<f64>, known: &[usize]) -> Result<Self> {
        Self::with_options(
            a,
            known,
            NullSpace::ConstantPerComponent,
            &CholeskyOptions::default(),
        )
    }

    /// [`FixedSolver::new`] with an explicit null-space assumption and factorization
    /// options.
    pub fn with_options(
        a: &CsrMatrix<f64>,
        known: &[usize],
        null_space: NullSpace,
        options: &CholeskyOptions,
    ) -> Result<Self> {
        let n = a.nrows();
        if a.ncols() != n {
            return Err(Error::DimensionMismatch {
                what: "matrix columns (a square matrix is required)",
                expected: n,
                got: a.ncols(),
            });
        }
        let mut free_slot = vec![0usize; n];
        const KNOWN: usize = usize::MAX;
        for (position, &k) in known.iter().enumerate() {
            if k >= n {
                return Err(Error::invalid_parameter(
                    "known",
                    format!("index {k} (entry {position}) is out of range for {n} unknowns"),
                ));
            }
            if free_slot[k] == KNOWN {
                return Err(Error::invalid_parameter(
                    "known",
                    format!("index {k} is listed twice (entry {position})"),
                ));
            }
            free_slot[k] = KNOWN;
        }
        if let Some((index, _)) = a.values().iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "matrix values",
                index,
            });
        }
        if null_space == NullSpace::ConstantPerComponent {
            check_every_component_is_pinned(a, &free_slot)?;
        }
        let mut free = Vec::with_capacity(n - known.len());
        for i in 0..n {
            if free_slot[i] != KNOWN {
                free_slot[i] = free.len();
                free.push(i);
            }
        }
        let mut known_slot = vec![usize::MAX; n];
        for (position, &k) in known.iter().enumerate() {
            known_slot[k] = position;
        }

        // Split the rows of the free unknowns into A_uu and A_uk.
        let (offsets, columns, values) = a.csr_data();
        let mut uu_offsets = Vec::with_capacity(free.len() + 1);
        let mut uu_columns = Vec::new();
        let mut uu_values = Vec::new();
        let mut uk_offsets = Vec::with_capacity(free.len() + 1);
        let mut uk_columns = Vec::new();
        let mut uk_values = Vec::new();
        uu_offsets.push(0);
        uk_offsets.push(0);
        for &i in &free {
            let mut coupled: Vec<(usize, f64)> = Vec::new();
            for e in offsets[i]..offsets[i + 1] {
                let j = columns[e];
                if free_slot[j] != KNOWN {
                    uu_columns.push(free_slot[j]);
                    uu_values.push(values[e]);
                } else {
                    coupled.push((known_slot[j], values[e]));
                }
            }
            coupled.sort_unstable_by_key(|&(c, _)| c);
            for (c, v) in coupled {
                uk_columns.push(c);
                uk_values.push(v);
            }
            uu_offsets.push(uu_columns.len());
            uk_offsets.push(uk_columns.len());
        }
        let nu = free.len();
        let a_uu = CsrMatrix::try_from_csr_data(nu, nu, uu_offsets, uu_columns, uu_values)
            .map_err(|e| Error::LinearAlgebra(format!("free block: {e}")))?;
        let coupling =
            CsrMatrix::try_from_csr_data(nu, known.len(), uk_offsets, uk_columns, uk_values)
                .map_err(|e| Error::LinearAlgebra(format!("coupling block: {e}")))?;
        let cholesky = match &options.ordering {
            // Positions are given per unknown of `a`; the factor sees the free ones.
            Ordering::Geometric(points) => {
                if points.len() != n {
                    return Err(Error::DimensionMismatch {
                        what: "ordering positions",
                        expected: n,
                        got: points.len(),
                    });
                }
                let free_options = CholeskyOptions {
                    ordering: Ordering::Geometric(free.iter().map(|&i| points[i]).collect()),
                    ..options.clone()
                };
                SparseCholesky::with_options(&a_uu, &free_options)?
            }
            _ => SparseCholesky::with_options(&a_uu, options)?,
        };
        Ok(FixedSolver {
            n,
            known: known.to_vec(),
            free_slot,
            free,
            coupling,
            cholesky,
            rhs: vec![DVec3::ZERO; nu],
            solution: vec![DVec3::ZERO; nu],
            scalar: Vec::with_capacity(nu),
            rhs_f32: Vec::new(),
            solution_f32: Vec::new(),
        })
    }

    /// Checks that every connected component of `a`'s graph contains one of `known`
    /// (which must be in range): [`Error::Unconstrained`] names a vertex of the first
    /// component that does not.
    pub fn check_components(a: &CsrMatrix<f64>, known: &[usize]) -> Result<()> {
        let mut free_slot = vec![0usize; a.nrows()];
        for &k in known {
            if let Some(slot) = free_slot.get_mut(k) {
                *slot = usize::MAX;
            }
        }
        check_every_component_is_pinned(a, &free_slot)
    }

    /// Number of unknowns, free and known.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// The known indices, in the order their values are passed to the solves.
    pub fn known(&self) -> &[usize] {
        &self.known
    }

    /// The free indices in ascending order.
    pub fn free(&self) -> &[usize] {
        &self.free
    }

    /// Position of index `i` among the free unknowns, `None` for a known index.
    pub fn free_slot(&self, i: usize) -> Option<usize> {
        self.free_slot.get(i).copied().filter(|&s| s != usize::MAX)
    }

    /// The factorization of the free block `A_uu`.
    pub fn cholesky(&self) -> &SparseCholesky {
        &self.cholesky
    }

    /// Checks the lengths of the known values, the output and the right-hand side.
    fn check_lengths(&self, known: usize, out: usize, b: Option<usize>) -> Result<()> {
        for (what, expected, got) in [
            ("known values", self.known.len(), known),
            ("output", self.n, out),
            ("right-hand side", self.n, b.unwrap_or(self.n)),
        ] {
            if got != expected {
                return Err(Error::DimensionMismatch {
                    what,
                    expected,
                    got,
                });
            }
        }
        Ok(())
    }

    /// Minimizes `1/2 x^T A x - x^T b` for three independent columns (x, y, z) with
    /// `x[known[i]] = known_values[i]`, writing all `n` rows of `out` (known rows get
    /// their values). `b` has `n` rows (its known rows are ignored); `None` means
    /// `b = 0`. Allocation-free.
    pub fn solve_vec3(
        &mut self,
        b: Option<&[DVec3]>,
        known_values: &[DVec3],
        out: &mut [DVec3],
    ) -> Result<()> {
        let mut rhs = std::mem::take(&mut self.rhs);
        let assembled = self.assemble_rhs(b, known_values, out.len(), &mut rhs, |v| v);
        self.rhs = rhs;
        assembled?;
        self.cholesky.solve_vec3(&self.rhs, &mut self.solution)?;
        self.scatter_solution(&self.solution, |v| v, known_values, out);
        Ok(())
    }

    /// [`FixedSolver::solve_vec3`] with the triangular sweeps in single precision
    /// ([`SparseCholesky::solve_vec3_f32`]): the right-hand side is assembled in f64,
    /// rounded to f32 for the sweeps, and the result widened back. Its error is f32
    /// rounding times the condition number, relative to the result, so use it for
    /// corrections that are small next to the solution (mixed-precision iterative
    /// refinement: `A d = b - A x` in f32, `x += d` in f64), not for the solution itself.
    /// Allocation-free after the first call following a factorization.
    pub fn solve_vec3_f32_sweeps(
        &mut self,
        b: Option<&[DVec3]>,
        known_values: &[DVec3],
        out: &mut [DVec3],
    ) -> Result<()> {
        self.solve_vec3_f32_sweeps_joined(b, known_values, out, &RayonJoin)
    }

    /// [`FixedSolver::solve_vec3_f32_sweeps`] with the split sweeps run by `join`.
    pub(crate) fn solve_vec3_f32_sweeps_joined(
        &mut self,
        b: Option<&[DVec3]>,
        known_values: &[DVec3],
        out: &mut [DVec3],
        join: &impl Join,
    ) -> Result<()> {
        // One pass builds, rounds and checks the right-hand side and one widens and
        // scatters the result: the projective-dynamics iteration calls this ten times a
        // frame on a few thousand rows, where separate passes for checking, assembling,
        // rounding and scattering were a tenth of the frame.
        let mut rhs = std::mem::take(&mut self.rhs_f32);
        let assembled = self.assemble_rhs(b, known_values, out.len(), &mut rhs, |v| v.as_vec3a());
        self.rhs_f32 = rhs;
        assembled?;
        self.solution_f32.resize(self.rhs_f32.len(), Vec3A::ZERO);
        self.cholesky
            .solve_vec3_f32_joined(&self.rhs_f32, &mut self.solution_f32, join)?;
        self.scatter_solution(&self.solution_f32, |v| v.as_dvec3(), known_values, out);
        Ok(())
    }

    /// Writes `widen(solution[slot])` into the free rows and `known_values` into the
    /// known rows of `out`.
    fn scatter_solution<T: Copy, R: Copy>(
        &self,
        solution: &[R],
        widen: impl Fn(R) -> T,
        known_values: &[T],
        out: &mut [T],
    ) {
        for (&i, &v) in self.free.iter().zip(solution) {
            out[i] = widen(v);
        }
        for (&k, &v) in self.known.iter().zip(known_values) {
            out[k] = v;
        }
    }

    /// Checks the inputs of a solve (lengths, finite values) and writes
    /// `rhs[slot] = row(b_u - A_uk x_k)` over the free unknowns (`rhs` is cleared and
    /// refilled, so it allocates only the first time). The finiteness of `b` is checked
    /// during the assembly; a full pass over `b` runs only to name the first bad entry.
    fn assemble_rhs<T: Row, R>(
        &self,
        b: Option<&[T]>,
        known_values: &[T],
        out_len: usize,
        rhs: &mut Vec<R>,
        row: impl Fn(T) -> R,
    ) -> Result<()> {
        self.check_lengths(known_values.len(), out_len, b.map(<[T]>::len))?;
        check_finite("known values", known_values.iter().map(|v| v.is_finite()))?;
        let (offsets, columns, values) = self.coupling.csr_data();
        rhs.clear();
        let mut finite = true;
        for (slot, &i) in self.free.iter().enumerate() {
            let mut acc = b.map_or(T::ZERO, |b| b[i]);
            finite &= acc.is_finite();
            for e in offsets[slot]..offsets[slot + 1] {
                acc -= known_values[columns[e]].scaled(values[e]);
            }
            rhs.push(row(acc));
        }
        if let Some(b) = b
            && !(finite && self.known.iter().all(|&k| b[k].is_finite()))
        {
            check_finite("right-hand side", b.iter().map(|v| v.is_finite()))?;
        }
        Ok(())
    }

    /// [`FixedSolver::solve_vec3`] for one scalar column.
    pub fn solve_scalar(
        &mut self,
        b: Option<&[f64]>,
        known_values: &[f64],
        out: &mut [f64],
    ) -> Result<()> {
        let mut column = std::mem::take(&mut self.scalar);
        let result = self
            .assemble_rhs(b, known_values, out.len(), &mut column, |v| v)
            .and_then(|()| self.cholesky.solve_vector_in_place(&mut column));
        if result.is_ok() {
            self.scatter_solution(&column, |v| v, known_values, out);
        }
        self.scalar = column;
        result
    }
}

/// One row of a right-hand side: one column (`f64`) or three (`DVec3`).
trait Row: Copy + std::ops::SubAssign {
    const ZERO: Self;
    /// `s * self`.
    fn scaled(self, s: f64) -> Self;
    fn is_finite(self) -> bool;
}

impl Row for f64 {
    const ZERO: Self = 0.0;
    fn scaled(self, s: f64) -> Self {
        s * self
    }
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
}

impl Row for DVec3 {
    const ZERO: Self = DVec3::ZERO;
    fn scaled(self, s: f64) -> Self {
        s * self
    }
    fn is_finite(self) -> bool {
        DVec3::is_finite(self)
    }
}

/// [`Error::NonFinite`] at the first `false`.
fn check_finite(what: &'static str, mut finite: impl Iterator<Item = bool>) -> Result<()> {
    match finite.position(|ok| !ok) {
        Some(index) => Err(Error::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Breadth-first search over the graph of `a`'s nonzeros: every component must contain
/// a known index (`free_slot[i] == usize::MAX`).
fn check_every_component_is_pinned(a: &CsrMatrix<f64>, free_slot: &[usize]) -> Result<()> {
    let n = a.nrows();
    let (offsets, columns, values) = a.csr_data();
    let mut seen = vec![false; n];
    let mut stack = Vec::new();
    for start in 0..n {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let mut pinned = false;
        while let Some(i) = stack.pop() {
            pinned |= free_slot[i] == usize::MAX;
            for e in offsets[i]..offsets[i + 1] {
                let j = columns[e];
                if values[e] != 0.0 && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if !pinned {
            return Err(Error::Unconstrained { vertex: start });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_geometry::generate;
    use sinew_geometry::operators::{self, MassKind};

    fn negated(l: &CsrMatrix<f64>) -> CsrMatrix<f64> {
        let mut a = l.clone();
        a.values_mut().iter_mut().for_each(|v| *v = -*v);
        a
    }

    /// A harmonic function with linear boundary data on a flat grid is that linear
    /// function (the cotangent Laplacian has linear precision on planar meshes).
    #[test]
    fn harmonic_interpolation_reproduces_linear_data() {
        let grid = generate::grid(12, 9, 2.0, 1.5).unwrap();
        let a = negated(&operators::cotangent_laplacian(&grid).unwrap());
        let boundary: Vec<usize> = sinew_geometry::topology::boundary_loops(&grid)
            .concat()
            .into_iter()
            .map(|i| i as usize)
            .collect();
        let linear = |p: DVec3| DVec3::new(2.0 * p.x - p.y + 0.5, p.x + 3.0 * p.y, -p.y);
        let values: Vec<DVec3> = boundary
            .iter()
            .map(|&i| linear(grid.positions()[i]))
            .collect();
        let mut solver = FixedSolver::new(&a, &boundary).unwrap();
        let mut out = vec![DVec3::ZERO; grid.vertex_count()];
        solver.solve_vec3(None, &values, &mut out).unwrap();
        for (i, p) in grid.positions().iter().enumerate() {
            assert!((out[i] - linear(*p)).length() < 1e-10, "vertex {i}");
        }
        let xs: Vec<f64> = values.iter().map(|v| v.x).collect();
        let mut scalar = vec![0.0; grid.vertex_count()];
        solver.solve_scalar(None, &xs, &mut scalar).unwrap();
        for i in 0..grid.vertex_count() {
            assert!((scalar[i] - out[i].x).abs() < 1e-12);
        }
    }

    /// The reduced solve satisfies the full first-order conditions: `(A x - b)_u = 0`.
    #[test]
    fn free_rows_of_the_gradient_vanish() {
        let sphere = generate::icosphere(1.0, 2).unwrap();
        let l = operators::cotangent_laplacian(&sphere).unwrap();
        let m = operators::mass_matrix(&sphere, MassKind::Voronoi).unwrap();
        let a = &m - &l;
        let n = sphere.vertex_count();
        let b: Vec<DVec3> = (0..n)
            .map(|i| DVec3::new((i as f64).sin(), 1.0, (i as f64 * 0.1).cos()))
            .collect();
        let known = [3usize, 17, 40];
        let values = [DVec3::X, DVec3::Y, DVec3::new(0.5, -1.0, 2.0)];
        let mut solver =
            FixedSolver::with_options(&a, &known, NullSpace::Definite, &CholeskyOptions::default())
                .unwrap();
        let mut x = vec![DVec3::ZERO; n];
        solver.solve_vec3(Some(&b), &values, &mut x).unwrap();
        for c in 0..3 {
            let xc: Vec<f64> = x.iter().map(|v| v[c]).collect();
            let ax = operators::multiply(&a, &xc).unwrap();
            for i in 0..n {
                if known.contains(&i) {
                    assert_eq!(
                        xc[i],
                        values[known.iter().position(|&k| k == i).unwrap()][c]
                    );
                } else {
                    assert!((ax[i] - b[i][c]).abs() < 1e-10);
                }
            }
        }
        // A definite system needs no known values at all.
        let mut unpinned =
            FixedSolver::with_options(&a, &[], NullSpace::Definite, &CholeskyOptions::default())
                .unwrap();
        unpinned.solve_vec3(Some(&b), &[], &mut x).unwrap();
    }

    /// A geometric nested-dissection order over the free unknowns gives the same answer.
    #[test]
    fn geometric_ordering_of_the_free_block() {
        let sphere = generate::icosphere(1.0, 3).unwrap();
        let a = negated(&operators::cotangent_laplacian(&sphere).unwrap());
        let known: Vec<usize> = (0..sphere.vertex_count()).step_by(17).collect();
        let values: Vec<DVec3> = known.iter().map(|&k| sphere.positions()[k] * 2.0).collect();
        let n = sphere.vertex_count();
        let mut reference = vec![DVec3::ZERO; n];
        FixedSolver::new(&a, &known)
            .unwrap()
            .solve_vec3(None, &values, &mut reference)
            .unwrap();
        let options = CholeskyOptions {
            ordering: Ordering::Geometric(sphere.positions().to_vec()),
            ..CholeskyOptions::default()
        };
        let mut solver =
            FixedSolver::with_options(&a, &known, NullSpace::ConstantPerComponent, &options)
                .unwrap();
        let mut out = vec![DVec3::ZERO; n];
        solver.solve_vec3(None, &values, &mut out).unwrap();
        for (p, q) in out.iter().zip(&reference) {
            assert!((*p - *q).length() < 1e-12);
        }
        let short = CholeskyOptions {
            ordering: Ordering::Geometric(vec![DVec3::ZERO; 3]),
            ..CholeskyOptions::default()
        };
        assert!(matches!(
            FixedSolver::with_options(&a, &known, NullSpace::ConstantPerComponent, &short),
            Err(Error::DimensionMismatch { .. })
        ));
    }

    #[test]
    fn rejects_bad_known_sets() {
        let sphere = generate::icosphere(1.0, 1).unwrap();
        let a = negated(&operators::cotangent_laplacian(&sphere).unwrap());
        let n = sphere.vertex_count();
        assert!(matches!(
            FixedSolver::new(&a, &[n]),
            Err(Error::InvalidParameter { name: "known", .. })
        ));
        assert!(matches!(
            FixedSolver::new(&a, &[1, 2, 1]),
            Err(Error::InvalidParameter { name: "known", .. })
        ));
        assert!(matches!(
            FixedSolver::new(&a, &[]),
            Err(Error::Unconstrained { .. })
        ));
        let mut solver = FixedSolver::new(&a, &[0]).unwrap();
        let mut out = vec![DVec3::ZERO; n];
        assert!(matches!(
            solver.solve_vec3(None, &[DVec3::NAN], &mut out),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(
            solver.solve_vec3(None, &[DVec3::ZERO, DVec3::ZERO], &mut out),
            Err(Error::DimensionMismatch { .. })
        ));
    }

    /// A non-finite entry of `b`, in a free row or in a known row (which the solve
    /// otherwise ignores), is an error naming its index on every solve path, and `out`
    /// is left as it was.
    #[test]
    fn non_finite_right_hand_sides_are_named() {
        let sphere = generate::icosphere(1.0, 1).unwrap();
        let a = negated(&operators::cotangent_laplacian(&sphere).unwrap());
        let n = sphere.vertex_count();
        let mut solver = FixedSolver::new(&a, &[0]).unwrap();
        for bad in [0, 5] {
            let mut b = vec![DVec3::ONE; n];
            b[bad].y = f64::NAN;
            let mut scalar_b = vec![1.0; n];
            scalar_b[bad] = f64::INFINITY;
            let named = |r: Result<()>| matches!(r, Err(Error::NonFinite { what: "right-hand side", index }) if index == bad);
            let mut out = vec![DVec3::ZERO; n];
            assert!(named(solver.solve_vec3(Some(&b), &[DVec3::ZERO], &mut out)));
            assert!(named(solver.solve_vec3_f32_sweeps(
                Some(&b),
                &[DVec3::ZERO],
                &mut out
            )));
            assert!(out.iter().all(|v| *v == DVec3::ZERO));
            let mut scalar_out = vec![0.0; n];
            assert!(named(solver.solve_scalar(
                Some(&scalar_b),
                &[0.0],
                &mut scalar_out
            )));
            assert!(scalar_out.iter().all(|v| *v == 0.0));
        }
        // The solver still works after the errors.
        let mut out = vec![DVec3::ZERO; n];
        solver
            .solve_vec3(Some(&vec![DVec3::ZERO; n]), &[DVec3::ONE], &mut out)
            .unwrap();
        assert!(out.iter().all(|v| (*v - DVec3::ONE).length() < 1e-9));
    }

    /// Two spheres in one matrix: a known index on only one of them is an error that
    /// names a vertex of the other.
    #[test]
    fn reports_the_unpinned_component() {
        let a1 = generate::icosphere(1.0, 1).unwrap();
        let n1 = a1.vertex_count();
        let mut positions = a1.positions().to_vec();
        positions.extend(
            a1.positions()
                .iter()
                .map(|p| *p + DVec3::new(5.0, 0.0, 0.0)),
        );
        let mut triangles = a1.triangles().to_vec();
        triangles.extend(a1.triangles().iter().map(|t| t.map(|i| i + n1 as u32)));
        let two = sinew_geometry::TriMesh::new(positions, triangles).unwrap();
        let a = negated(&operators::cotangent_laplacian(&two).unwrap());
        match FixedSolver::new(&a, &[0]) {
            Err(Error::Unconstrained { vertex }) => assert!(vertex >= n1),
            other => panic!("expected Unconstrained, got {other:?}"),
        }
        assert!(FixedSolver::new(&a, &[0, n1 + 3]).is_ok());
    }
}
