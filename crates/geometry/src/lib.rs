//! # sinew-geometry
//!
//! Meshes, connectivity, discrete differential operators and file formats: the geometric
//! ground that Sinew's solvers stand on. No GPU and no solvers live here.
//!
//! - [`mesh`]: [`TriMesh`] and [`TetMesh`] with validation, normals and bounds.
//! - [`topology`]: edges, one-rings, face adjacency, boundary loops, components.
//! - [`generate`]: grids, spheres, cylinders, a capsule arm with a bone chain, tet boxes.
//! - [`operators`]: uniform and cotangent Laplacians, lumped mass matrices.
//! - [`io`]: OBJ, OFF, glTF/GLB, Medit, Gmsh, TetGen, Matrix Market, DMAT.

#![warn(missing_docs)]
// Index loops over several parallel arrays read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod error;
pub mod generate;
pub mod io;
pub mod mesh;
pub mod operators;
pub mod topology;

pub use error::{Error, Result};
pub use glam;
pub use mesh::{Aabb, TetMesh, TriMesh, ValidationReport};
pub use nalgebra_sparse;
