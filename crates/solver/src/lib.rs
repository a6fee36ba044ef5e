//! # sinew-solver
//!
//! Solvers over `sinew-geometry`'s meshes: sparse linear algebra, deformation,
//! skinning, inverse kinematics, mass-spring systems and FEM. Each solver is
//! a struct built by a fallible constructor that does the expensive, topology-dependent
//! work once; per-frame calls reuse it without allocating. GPU kernels (WGSL compute) sit
//! in [`gpu`], each beside the CPU twin it is tested against.
//!
//! Precompute, then solve: an as-rigid-as-possible deformation of a sphere with two
//! handles, one held, one pulled up (the factorization is done once, in `new`):
//!
//! ```
//! use sinew_solver::deform::arap::{ArapDeformer, ArapOptions};
//! use sinew_solver::geometry::{generate, glam::DVec3};
//!
//! let sphere = generate::icosphere(1.0, 2)?;
//! let (bottom, top) = (0, 1);
//! let mut arap = ArapDeformer::new(&sphere, &[bottom, top], &ArapOptions::default())?;
//! let targets = [sphere.positions()[bottom], sphere.positions()[top] + DVec3::Y * 0.3];
//! let mut deformed = sphere.positions().to_vec();
//! let report = arap.solve(&targets, 10, &mut deformed)?;
//! assert!(report.energies[10] <= report.energies[0]);
//! assert!((deformed[top] - targets[1]).length() < 1e-12);
//! # Ok::<(), sinew_solver::Error>(())
//! ```

#![warn(missing_docs)]
// Index loops over several parallel arrays read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod deform;
pub mod error;
pub mod fem;
pub mod gpu;
pub mod ik;
pub mod linalg;
pub mod motion;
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
