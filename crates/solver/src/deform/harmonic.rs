//! k-harmonic deformation: smooth displacement fields that interpolate handle motions.
//!
//! The displacement `d` minimizes the discrete k-harmonic energy `1/2 d^T Q_k d` subject
//! to `d_h = target_h - rest_h` at the handles (Botsch and Sorkine 2008, "On linear
//! variational surface deformation methods"; Jacobson, Tosun, Sorkine, Zorin 2010 for
//! the mixed finite-element form). With `L` the cotangent Laplacian (negative
//! semi-definite) and `M` the mixed-Voronoi lumped mass matrix,
//!
//! ```text
//! Q_1 = -L                      (harmonic: membrane-like, C0 at the handles)
//! Q_2 = L M^-1 L                (biharmonic: thin-plate-like, C1)
//! Q_3 = -L M^-1 L M^-1 L        (triharmonic: C2)
//! Q_k = (-L M^-1)^(k-1) (-L)
//! ```
//!
//! Each `Q_k` is symmetric positive semi-definite and annihilates constants, so every
//! connected component needs a handle. The factorization of the free block is done
//! once per handle set; [`HarmonicDeformer::solve`] is one sparse product and two
//! triangular sweeps.

use glam::DVec3;
use nalgebra_sparse::CsrMatrix;
use sinew_geometry::TriMesh;
use sinew_geometry::operators::{self, MassKind};

use super::{
    AffineDrag, LinearHandleSolve, factor_options, loose_vertices, negated, validate_handles,
    validate_output, validate_targets,
};
use crate::error::{Error, Result};
use crate::linalg::{FixedSolver, NullSpace};

/// The k-harmonic operator `Q_k = (-L M^-1)^(k-1) (-L)` from the cotangent Laplacian `l`
/// (negative semi-definite) and the lumped mass diagonal. Vertices of zero mass (only
/// degenerate triangles around them) get `M^-1 = 0` rather than infinity: their rows of
/// `L` vanish too, so they simply drop out of the operator.
pub fn k_harmonic_operator(l: &CsrMatrix<f64>, mass: &[f64], k: u32) -> Result<CsrMatrix<f64>> {
    if k == 0 {
        return Err(Error::invalid_parameter(
            "k",
            "the order must be at least 1",
        ));
    }
    if mass.len() != l.nrows() {
        return Err(Error::DimensionMismatch {
            what: "mass diagonal",
            expected: l.nrows(),
            got: mass.len(),
        });
    }
    let minus_l = negated(l);
    // -L M^-1: scale column j of -L by 1 / m_j.
    let mut minus_l_minv = minus_l.clone();
    {
        let (_, columns, values) = minus_l_minv.csr_data_mut();
        for (v, &j) in values.iter_mut().zip(columns.iter()) {
            let m = mass[j];
            *v = if m > 0.0 { *v / m } else { 0.0 };
        }
    }
    let mut q = minus_l;
    for _ in 1..k {
        q = &minus_l_minv * &q;
    }
    Ok(q)
}

/// Harmonic, biharmonic or triharmonic (any `k >= 1`) handle-based deformation,
/// prefactored for one handle set. See the module documentation.
#[derive(Debug)]
pub struct HarmonicDeformer {
    rest: Vec<DVec3>,
    handles: Vec<usize>,
    solver: FixedSolver,
    /// Displacements of the known vertices: the handles', then zero for every loose
    /// vertex (held at rest).
    handle_displacements: Vec<DVec3>,
    displacement: Vec<DVec3>,
}

impl HarmonicDeformer {
    /// Builds `Q_k` on `mesh` (cotangent Laplacian, Voronoi mass) and factorizes its free
    /// block for the vertex indices in `handles`.
    ///
    /// Errors: `k == 0`, a handle out of range or listed twice, and
    /// [`Error::Unconstrained`] when a connected component has no handle (naming its
    /// lowest-numbered vertex).
    ///
    /// Defects of scanned meshes (see [the module overview](super)): a loose vertex (an
    /// unreferenced one, or one on degenerate triangles only, which has zero mass) keeps
    /// its rest position (zero displacement); degenerate triangles carry no weight.
    pub fn new(mesh: &TriMesh, k: u32, handles: &[usize]) -> Result<Self> {
        validate_handles(handles, mesh.vertex_count())?;
        let l = operators::cotangent_laplacian(mesh)?;
        let mass = operators::mass_diagonal(mesh, MassKind::Voronoi)?;
        let q = k_harmonic_operator(&l, &mass, k)?;
        let loose = loose_vertices(&l, handles);
        let mut known = handles.to_vec();
        known.extend_from_slice(&loose);
        let solver = FixedSolver::with_options(
            &q,
            &known,
            NullSpace::ConstantPerComponent,
            &factor_options(mesh),
        )?;
        Ok(HarmonicDeformer {
            rest: mesh.positions().to_vec(),
            handles: handles.to_vec(),
            solver,
            handle_displacements: vec![DVec3::ZERO; known.len()],
            displacement: vec![DVec3::ZERO; mesh.vertex_count()],
        })
    }

    /// The handle vertices, in the order their targets are passed to [`Self::solve`].
    pub fn handles(&self) -> &[usize] {
        &self.handles
    }

    /// Precomputes the response to an affine drag of the handles at entries `group` of
    /// the handle list, the others staying at `handle_positions` (see [`AffineDrag`]).
    pub fn affine_drag(
        &mut self,
        group: &[usize],
        handle_positions: &[DVec3],
    ) -> Result<AffineDrag> {
        AffineDrag::new(self, group, handle_positions)
    }

    /// Deforms the mesh so that handle `i` lands on `handle_positions[i]`: writes
    /// `rest + d` with `d` the k-harmonic displacement. Allocation-free.
    pub fn solve(&mut self, handle_positions: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        validate_targets(handle_positions, self.handles.len())?;
        validate_output(out, self.rest.len())?;
        for ((d, &h), &target) in self
            .handle_displacements
            .iter_mut()
            .zip(&self.handles)
            .zip(handle_positions)
        {
            *d = target - self.rest[h];
        }
        self.solver
            .solve_vec3(None, &self.handle_displacements, &mut self.displacement)?;
        for ((o, &r), &d) in out.iter_mut().zip(&self.rest).zip(&self.displacement) {
            *o = r + d;
        }
        Ok(())
    }
}

impl LinearHandleSolve for HarmonicDeformer {
    fn vertex_count(&self) -> usize {
        self.rest.len()
    }
    fn handle_count(&self) -> usize {
        self.handles.len()
    }
    fn solve_linear_part(
        &mut self,
        handle_positions: &[DVec3],
        include_constant: bool,
        out: &mut [DVec3],
    ) -> Result<()> {
        if include_constant {
            return self.solve(handle_positions, out);
        }
        // x(u) = rest + D (u - rest_h): the part linear in u is D u (loose rows stay 0).
        validate_targets(handle_positions, self.handles.len())?;
        self.handle_displacements[..self.handles.len()].copy_from_slice(handle_positions);
        self.solver
            .solve_vec3(None, &self.handle_displacements, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_geometry::generate;

    #[test]
    fn unmoved_handles_and_translations() {
        let mesh = generate::icosphere(1.0, 3).unwrap();
        let n = mesh.vertex_count();
        let handles: Vec<usize> = (0..n).step_by(41).collect();
        for k in 1..=3 {
            let mut deformer = HarmonicDeformer::new(&mesh, k, &handles).unwrap();
            let rest: Vec<DVec3> = handles.iter().map(|&h| mesh.positions()[h]).collect();
            let mut out = vec![DVec3::ZERO; n];
            deformer.solve(&rest, &mut out).unwrap();
            for (o, p) in out.iter().zip(mesh.positions()) {
                assert!((*o - *p).length() < 1e-10);
            }
            let shift = DVec3::new(1.0, 2.0, -0.5);
            let moved: Vec<DVec3> = rest.iter().map(|p| *p + shift).collect();
            deformer.solve(&moved, &mut out).unwrap();
            for (o, p) in out.iter().zip(mesh.positions()) {
                assert!((*o - (*p + shift)).length() < 1e-9, "k = {k}");
            }
        }
    }

    /// The displacement is k-harmonic: `(Q_k d)_free = 0`.
    #[test]
    fn free_rows_of_the_operator_vanish() {
        let mesh = generate::grid(16, 16, 1.0, 1.0).unwrap();
        let n = mesh.vertex_count();
        let handles: Vec<usize> = (0..16)
            .chain(n - 16..n)
            .chain([120, 121, 136, 137])
            .collect();
        let mut targets: Vec<DVec3> = handles.iter().map(|&h| mesh.positions()[h]).collect();
        for t in targets.iter_mut().skip(32) {
            t.z += 0.3;
        }
        let l = operators::cotangent_laplacian(&mesh).unwrap();
        let mass = operators::mass_diagonal(&mesh, MassKind::Voronoi).unwrap();
        for k in 1..=3 {
            let q = k_harmonic_operator(&l, &mass, k).unwrap();
            let mut deformer = HarmonicDeformer::new(&mesh, k, &handles).unwrap();
            let mut out = vec![DVec3::ZERO; n];
            deformer.solve(&targets, &mut out).unwrap();
            let dz: Vec<f64> = out
                .iter()
                .zip(mesh.positions())
                .map(|(o, p)| o.z - p.z)
                .collect();
            let qd = operators::multiply(&q, &dz).unwrap();
            let scale = q.values().iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for i in 0..n {
                if !handles.contains(&i) {
                    assert!(qd[i].abs() < 1e-9 * scale, "k = {k}, vertex {i}: {}", qd[i]);
                }
            }
        }
    }

    #[test]
    fn affine_drag_matches_solve() {
        let mesh = generate::icosphere(1.0, 2).unwrap();
        let n = mesh.vertex_count();
        let handles: Vec<usize> = vec![0, 1, 2, 3, 50, 51, 52];
        let rest: Vec<DVec3> = handles.iter().map(|&h| mesh.positions()[h]).collect();
        let transform = glam::DAffine3::from_rotation_translation(
            glam::DQuat::from_rotation_y(0.7),
            DVec3::new(0.0, 0.5, 0.1),
        );
        let mut deformer = HarmonicDeformer::new(&mesh, 2, &handles).unwrap();
        let drag = deformer.affine_drag(&[4, 5, 6], &rest).unwrap();
        let mut fast = vec![DVec3::ZERO; n];
        drag.apply(&transform, &mut fast).unwrap();
        let mut moved = rest.clone();
        for g in 4..7 {
            moved[g] = transform.transform_point3(rest[g]);
        }
        let mut full = vec![DVec3::ZERO; n];
        deformer.solve(&moved, &mut full).unwrap();
        for (a, b) in fast.iter().zip(&full) {
            assert!((*a - *b).length() < 1e-10);
        }
        assert!(matches!(
            deformer.affine_drag(&[7], &rest),
            Err(Error::InvalidParameter { name: "group", .. })
        ));
    }

    #[test]
    fn rejects_bad_handles_and_orders() {
        let mesh = generate::icosphere(1.0, 1).unwrap();
        assert!(matches!(
            HarmonicDeformer::new(&mesh, 0, &[0]),
            Err(Error::InvalidParameter { name: "k", .. })
        ));
        assert!(matches!(
            HarmonicDeformer::new(&mesh, 2, &[]),
            Err(Error::Unconstrained { .. })
        ));
        assert!(matches!(
            HarmonicDeformer::new(&mesh, 2, &[1, 1]),
            Err(Error::InvalidParameter {
                name: "handles",
                ..
            })
        ));
    }
}
