//! Sparse linear algebra: a prefactored sparse Cholesky solver and preconditioned
//! conjugate gradients.

mod cholesky;
mod ordering;
mod pcg;

pub use cholesky::{CholeskyOptions, Ordering, SparseCholesky};
pub use ordering::nested_dissection;
pub use pcg::{Pcg, PcgOptions, PcgReport};
