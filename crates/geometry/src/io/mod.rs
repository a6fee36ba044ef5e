//! File formats: readers and writers for meshes and matrices.
//!
//! | module | format | read | write |
//! |---|---|---|---|
//! | [`obj`] | Wavefront OBJ (`.obj`) | [`TriMesh`] | yes |
//! | [`off`] | Object File Format (`.off`, `COFF`, `NOFF`, ...) | [`TriMesh`] | yes |
//! | [`gltf`] | glTF 2.0 (`.gltf`, `.glb`) | [`TriMesh`] (all triangle primitives) | `.gltf` with an embedded buffer |
//! | [`medit`] | Medit ASCII (`.mesh`) | [`MixedMesh`] (triangles and tets) | no |
//! | [`ply`] | Polygon File Format (`.ply`), ASCII and binary (both byte orders) | [`TriMesh`] | yes (all three encodings) |
//! | [`stl`] | STL (`.stl`), ASCII and binary, corners welded into shared vertices | [`TriMesh`] | yes (ASCII and binary) |
//! | [`gmsh`] | Gmsh 2.2 and 4.1 (`.msh`), ASCII and binary (both byte orders) | [`MixedMesh`] | yes (2.2 and 4.1, ASCII and binary) |
//! | [`tetgen`] | TetGen (`.node` + `.ele`) | [`TetMesh`] | no |
//! | [`mtx`] | Matrix Market coordinate (`.mtx`) | `CsrMatrix<f64>` | yes |
//! | [`dmat`] | libigl DMAT, ASCII (`.dmat`) | [`dmat::DenseMatrix`] | yes |
//! | [`bvh`] | Biovision Hierarchy motion (`.bvh`) | [`bvh::Bvh`] (skeleton, clip) | yes |
//! | [`gltf_animation`] | glTF 2.0 animations and skins | [`gltf_animation::GltfAnimation`] | no |
//! | [`gltf_bake`] | glTF 2.0 baked vertex animation (morph targets, one-hot weights), streamed | no | [`gltf_bake::VertexAnimationWriter`] |
//! | [`gltf_write`] | glTF 2.0 (`.glb`, `.gltf` + `.bin`): meshes, nodes, skins, morph targets, animations | (through [`gltf_skin`]) | [`gltf_write::GltfDocument`] |
//!
//! Every reader has a byte-slice entry point (`parse`) beside its file entry point
//! (`read`), returns the crate's [`Result`] and does not panic on any input: text formats
//! report [`Error::Parse`] with the 1-based line and what was expected and found, binary
//! containers [`Error::ParseBinary`] with the byte offset, glTF documents [`Error::Gltf`]
//! naming the mesh and primitive. Coordinates are parsed as f64 (never through f32) and
//! must be finite. Writers take any [`std::io::Write`]; their `write_file` twins create
//! the file and name it in I/O errors.
//!
//! [`read_mesh`] picks the reader from the file extension.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use glam::DVec3;

use crate::error::{Error, Result};
use crate::mesh::{TetMesh, TriMesh};

pub mod bvh;
pub mod dmat;
pub mod gltf;
pub mod gltf_animation;
pub mod gltf_bake;
pub mod gltf_skin;
pub mod gltf_write;
pub mod gmsh;
pub mod medit;
pub mod mtx;
pub mod obj;
pub mod off;
pub mod ply;
pub mod stl;
pub mod tetgen;
mod text;
pub mod tgf;

/// A mesh read from a file: a surface or a volume, depending on the file.
#[derive(Clone, Debug, PartialEq)]
pub enum Mesh {
    /// A triangle surface.
    Tri(TriMesh),
    /// A tetrahedral volume.
    Tet(TetMesh),
}

impl Mesh {
    /// The surface: the triangle mesh itself, or a tet mesh's boundary (over all of the
    /// tet mesh's vertices, so interior vertices stay, unreferenced, and indices match).
    pub fn into_tri_mesh(self) -> TriMesh {
        match self {
            Mesh::Tri(m) => m,
            Mesh::Tet(m) => m.boundary_mesh(),
        }
    }

    /// The tet mesh, or `None` for a surface.
    pub fn into_tet_mesh(self) -> Option<TetMesh> {
        match self {
            Mesh::Tri(_) => None,
            Mesh::Tet(m) => Some(m),
        }
    }
}

/// Positions with the triangles and the tetrahedra of a file that can hold both (Medit,
/// Gmsh). The readers check that every index is in range; whether an element repeats a
/// vertex is checked when converting to [`TriMesh`] or [`TetMesh`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MixedMesh {
    /// Vertex positions, in file order.
    pub positions: Vec<DVec3>,
    /// Triangles (0-based vertex indices).
    pub triangles: Vec<[u32; 3]>,
    /// Tetrahedra (0-based vertex indices).
    pub tets: Vec<[u32; 4]>,
}

impl MixedMesh {
    /// The triangles as a [`TriMesh`] over all positions.
    pub fn tri_mesh(&self) -> Result<TriMesh> {
        TriMesh::new(self.positions.clone(), self.triangles.clone())
    }

    /// The tetrahedra as a [`TetMesh`] over all positions.
    pub fn tet_mesh(&self) -> Result<TetMesh> {
        TetMesh::new(self.positions.clone(), self.tets.clone())
    }

    /// [`Mesh::Tet`] when there are tetrahedra, else [`Mesh::Tri`] with the triangles.
    pub fn into_mesh(self) -> Result<Mesh> {
        if self.tets.is_empty() {
            TriMesh::new(self.positions, self.triangles).map(Mesh::Tri)
        } else {
            TetMesh::new(self.positions, self.tets).map(Mesh::Tet)
        }
    }
}

/// The lowercase extension of `path`, or an empty string.
fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default()
        .to_ascii_lowercase()
}

/// Reads a mesh, choosing the format from the extension: `obj`, `off`, `ply`, `stl`,
/// `gltf`, `glb` give [`Mesh::Tri`] (glTF with node transforms applied, see
/// [`gltf::GltfReadOptions`]; STL welded exactly, see [`stl::StlReadOptions`]); `mesh`
/// (Medit) and `msh` (Gmsh) give [`Mesh::Tet`] when the file has tetrahedra, else
/// [`Mesh::Tri`]; `node` and `ele` read the TetGen pair as [`Mesh::Tet`], and so does any
/// other path `x` for which `x.node` exists (TetGen names such as `mesh.1`).
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    match extension(path).as_str() {
        "obj" => obj::read(path).map(Mesh::Tri),
        "off" => off::read(path).map(Mesh::Tri),
        "ply" => ply::read(path).map(Mesh::Tri),
        "stl" => stl::read(path).map(Mesh::Tri),
        "gltf" | "glb" => gltf::read(path, &gltf::GltfReadOptions::default()).map(Mesh::Tri),
        "mesh" => medit::read(path)?.into_mesh(),
        "msh" => gmsh::read(path)?.into_mesh(),
        "node" | "ele" => tetgen::read(path).map(Mesh::Tet),
        _ if tetgen::pair_paths(path).0.exists() => tetgen::read(path).map(Mesh::Tet),
        other => Err(Error::UnsupportedFormat(format!(
            "{}: unknown mesh extension '{other}' (expected obj, off, ply, stl, gltf, glb, mesh, msh, node or ele)",
            path.display()
        ))),
    }
}

/// Reads a surface: see [`read_mesh`]; a tet mesh gives its boundary triangles (over all
/// of its vertices).
pub fn read_tri_mesh(path: &Path) -> Result<TriMesh> {
    read_mesh(path).map(Mesh::into_tri_mesh)
}

/// Reads a tet mesh: see [`read_mesh`]; a file without tetrahedra is an error.
pub fn read_tet_mesh(path: &Path) -> Result<TetMesh> {
    match read_mesh(path)? {
        Mesh::Tet(m) => Ok(m),
        Mesh::Tri(_) => Err(Error::UnsupportedFormat(format!(
            "{}: the file holds a surface, not tetrahedra",
            path.display()
        ))),
    }
}

/// The whole file, with I/O errors naming the path.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// The path that writers to a stream put in [`Error::Io`] (the `write_file` functions
/// replace it with the file's path).
const STREAM: &str = "<output stream>";

/// Wraps an I/O error of a stream writer.
pub(crate) fn stream_error(e: std::io::Error) -> Error {
    Error::io(STREAM, e)
}

/// Creates `path`, runs `write` on a buffered writer, flushes, and names `path` in I/O
/// errors.
pub(crate) fn with_path(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<()>,
) -> Result<()> {
    let rename = |e: Error| match e {
        Error::Io { source, .. } => Error::io(PathBuf::from(path), source),
        other => other,
    };
    let file = File::create(path).map_err(|e| Error::io(path, e))?;
    let mut w = BufWriter::new(file);
    write(&mut w).map_err(rename)?;
    w.flush().map_err(|e| Error::io(path, e))
}
