//! `sinew laplacian`: write a mesh file's operators (`sinew info` is in `info.rs`).

use std::path::{Path, PathBuf};

use sinew::geometry::io::{self, Mesh};
use sinew::geometry::operators::{self, MassKind};

use crate::{Failure, LaplacianKind, MassArg};

fn symmetry(symmetric: bool) -> io::mtx::Symmetry {
    if symmetric {
        io::mtx::Symmetry::Symmetric
    } else {
        io::mtx::Symmetry::General
    }
}

pub fn laplacian(
    path: &Path,
    kind: LaplacianKind,
    out: &Path,
    mass: Option<(MassArg, PathBuf)>,
    symmetric: bool,
) -> Result<(), Failure> {
    let mesh = io::read_mesh(path)?;
    let l = match (&mesh, kind) {
        (Mesh::Tri(m), LaplacianKind::Cotan) => operators::cotangent_laplacian(m)?,
        (Mesh::Tri(m), LaplacianKind::Uniform) => operators::uniform_laplacian(m),
        (Mesh::Tet(m), LaplacianKind::Cotan) => operators::tet_cotangent_laplacian(m)?,
        (Mesh::Tet(m), LaplacianKind::Uniform) => operators::tet_uniform_laplacian(m),
    };
    io::mtx::write_file(out, &l, symmetry(symmetric))?;
    eprintln!(
        "wrote {} ({}x{}, {} nonzeros)",
        out.display(),
        l.nrows(),
        l.ncols(),
        l.nnz()
    );
    if let Some((mass_kind, mass_out)) = mass {
        let kind = match mass_kind {
            MassArg::Voronoi => MassKind::Voronoi,
            MassArg::Barycentric => MassKind::Barycentric,
        };
        let m = match &mesh {
            Mesh::Tri(m) => operators::mass_matrix(m, kind)?,
            Mesh::Tet(m) => operators::tet_mass_matrix(m, kind)?,
        };
        io::mtx::write_file(&mass_out, &m, symmetry(symmetric))?;
        eprintln!(
            "wrote {} ({} diagonal entries)",
            mass_out.display(),
            m.nnz()
        );
    }
    Ok(())
}
