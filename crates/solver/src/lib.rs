//! # sinew-solver
//!
//! Solvers over `sinew-geometry`'s meshes: sparse linear algebra now; deformation,
//! skinning, inverse kinematics, mass-spring systems and FEM as they land. Each solver is
//! a struct built by a fallible constructor that does the expensive, topology-dependent
//! work once; per-frame calls reuse it without allocating. GPU kernels (WGSL compute) sit
//! in [`gpu`], each beside the CPU twin it is tested against.

#![warn(missing_docs)]
// Index loops over several parallel arrays read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod deform;
pub mod error;
pub mod fem;
pub mod gpu;
pub mod ik;
pub mod linalg;
mod parallel;
pub mod rig;
pub mod sim;

pub use error::{Error, Result};

/// The switch between the crate's spinning thread paths and plain rayon, for the thread
/// measurements (`examples/threads.rs` of the facade crate). Not part of the supported
/// API.
#[doc(hidden)]
pub mod threads {
    pub use crate::parallel::{Strategy, cores, set_strategy, strategy};
}
pub use sinew_geometry as geometry;
