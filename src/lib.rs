//! # Sinew
//!
//! A toolkit for character animation and physically-based simulation: this facade
//! re-exports the workspace's crates.
//!
//! - [`geometry`] (`sinew-geometry`): meshes, topology, discrete operators, file formats.
//! - [`solver`] (`sinew-solver`): sparse linear algebra, deformation, rigging, motion,
//!   mass-spring and FEM solvers, and WGSL compute kernels with CPU twins.
//!
//! ```
//! use sinew::prelude::*;
//! let sphere = generate::icosphere(1.0, 2).unwrap();
//! let l = operators::cotangent_laplacian(&sphere).unwrap();
//! assert_eq!(l.nrows(), sphere.vertex_count());
//! ```

#![warn(missing_docs)]

pub use sinew_geometry as geometry;
pub use sinew_solver as solver;

/// The names most programs need.
pub mod prelude {
    pub use sinew_geometry::glam::{DVec3, Vec3};
    pub use sinew_geometry::operators::{self, MassKind};
    pub use sinew_geometry::{Aabb, Skeleton, TetMesh, Transform, TriMesh, generate, io};
    pub use sinew_solver::deform::arap::{ArapDeformer, ArapEnergy, ArapOptions};
    pub use sinew_solver::deform::cage::MeanValueCage;
    pub use sinew_solver::deform::harmonic::HarmonicDeformer;
    pub use sinew_solver::deform::heat::HeatGeodesic;
    pub use sinew_solver::deform::laplacian::{LaplacianEditor, LaplacianOptions};
    pub use sinew_solver::linalg::{FixedSolver, Pcg, PcgOptions, SparseCholesky};
}
