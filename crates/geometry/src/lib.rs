//! # sinew-geometry
//!
//! Meshes, connectivity, discrete differential operators and file formats: the geometric
//! ground that Sinew's solvers stand on. No GPU and no solvers live here.
//!
//! - [`mesh`]: [`TriMesh`] and [`TetMesh`] with validation, normals and bounds.
//! - [`topology`]: edges, one-rings, face adjacency, boundary loops, components.
//! - [`defects`](mod@defects): what is wrong with a mesh as scanned (unreferenced and duplicate
//!   vertices, degenerate and duplicate faces, non-manifold edges and vertices, holes,
//!   components, orientation), with the culprits.
//! - [`generate`]: grids, spheres, cylinders, a capsule arm with a bone chain, tet boxes.
//! - [`operators`]: uniform and cotangent Laplacians, lumped mass matrices.
//! - [`aabb_tree`]: an axis-aligned bounding box tree over triangles (segment queries).
//! - [`io`]: OBJ, OFF, glTF/GLB, Medit, Gmsh, TetGen, Matrix Market, DMAT; BVH and glTF
//!   animation.
//! - [`transform`]: translation-rotation-scale transforms of joints and nodes.
//! - [`skeleton`]: joint hierarchies, inverse bind matrices, forward kinematics.
//! - [`curve`]: keyframe tracks, interpolation (step to cubic, easing), extrapolation.
//! - [`clip`]: animation clips, poses, crossfades, additive layers, masks, root motion.
//!
//! A mesh from a file's bytes (here an OFF tetrahedron), its cotangent Laplacian and
//! lumped mass matrix, and the Laplacian's constant null space:
//!
//! ```
//! use sinew_geometry::{io, operators};
//!
//! let off = b"OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
//! let mesh = io::off::parse(off)?;
//! assert_eq!((mesh.vertex_count(), mesh.triangle_count()), (4, 4));
//! let laplacian = operators::cotangent_laplacian(&mesh)?;
//! let mass = operators::mass_matrix(&mesh, operators::MassKind::Voronoi)?;
//! for row in laplacian.row_iter() {
//!     assert!(row.values().iter().sum::<f64>().abs() < 1e-12);
//! }
//! assert_eq!(mass.nrows(), 4);
//! # Ok::<(), sinew_geometry::Error>(())
//! ```

#![warn(missing_docs)]
// Index loops over several parallel arrays read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod aabb_tree;
pub mod clip;
pub mod curve;
pub mod defects;
pub mod error;
pub mod generate;
pub mod io;
pub mod mesh;
pub mod operators;
pub mod skeleton;
pub mod topology;
pub mod transform;

pub use defects::{MeshDefects, defects};
pub use error::{Error, Result};
pub use glam;
pub use mesh::{Aabb, TetMesh, TriMesh, ValidationReport};
pub use nalgebra_sparse;
pub use skeleton::Skeleton;
pub use transform::Transform;

/// The bounding-volume tree under its old name.
#[deprecated(since = "0.2.0", note = "renamed to `aabb_tree`")]
pub mod bvh {
    /// Renamed to [`TriangleAabbTree`](crate::aabb_tree::TriangleAabbTree).
    #[deprecated(since = "0.2.0", note = "renamed to `aabb_tree::TriangleAabbTree`")]
    pub type TriangleBvh = crate::aabb_tree::TriangleAabbTree;
}
