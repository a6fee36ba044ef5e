//! Sparse linear algebra: a prefactored sparse Cholesky solver (with low-rank diagonal
//! updates of its solves), quadratic minimization
//! with fixed values, preconditioned conjugate gradients and 3x3 rotation fitting.

mod cholesky;
mod diagonal_update;
mod fixed;
mod ordering;
mod pcg;
pub mod rotation;

pub use cholesky::{CholeskyOptions, FactorLayout, Ordering, SparseCholesky};
pub use diagonal_update::DiagonalUpdate;
pub use fixed::{FixedSolver, NullSpace};
pub use ordering::nested_dissection;
pub use pcg::{Pcg, PcgOptions, PcgReport};
pub use rotation::{Svd3, closest_rotation, svd3, svd3_from};

/// `y = A x` for a sparse `A` acting on 3-vectors (each coordinate alike), without
/// allocating.
pub(crate) fn multiply_vec3(
    a: &nalgebra_sparse::CsrMatrix<f64>,
    x: &[glam::DVec3],
    y: &mut [glam::DVec3],
) {
    let (offsets, columns, values) = a.csr_data();
    for (i, yi) in y.iter_mut().enumerate() {
        let mut acc = glam::DVec3::ZERO;
        for e in offsets[i]..offsets[i + 1] {
            acc += values[e] * x[columns[e]];
        }
        *yi = acc;
    }
}
