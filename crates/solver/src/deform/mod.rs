//! Mesh deformation: precompute once per mesh and handle set, then solve per frame.
//!
//! - [`laplacian`]: Laplacian mesh editing (Sorkine et al. 2004), hard or soft handles.
//! - [`arap`]: as-rigid-as-possible deformation (Sorkine and Alexa 2007).
//! - [`harmonic`]: k-harmonic displacement fields (harmonic, biharmonic, triharmonic).
//! - [`cage`]: mean value coordinates and cage deformation (Ju, Schaefer, Warren 2005).
//! - [`harmonic_cage`]: harmonic cage coordinates on a grid (Joshi et al. 2007),
//!   re-exported from [`cage`].
//! - [`heat`]: the heat method for geodesic distance (Crane et al. 2013) and heat-diffusion
//!   weights from handles.
//!
//! # Meshes as scanned
//!
//! Real meshes carry unreferenced vertices, holes, duplicate (coincident) vertices,
//! zero-area faces, non-manifold edges and several components. The handle-based
//! deformers ([`laplacian`], [`arap`], [`harmonic`]) give them these defined results:
//!
//! - a **loose vertex**, one that no nonzero weight of the deformer's operator couples to
//!   another vertex (an unreferenced vertex, or one whose triangles are all degenerate
//!   under the cotangent weights), is **held at its rest position** (it may also be a
//!   handle, and then goes where its handle goes);
//! - a zero-area (degenerate) triangle carries no cotangent weight, so it changes nothing;
//! - coincident (duplicate) vertices are separate vertices: a seam of split vertices can
//!   open, each side deforms with the triangles that use it;
//! - holes (boundary loops) and non-manifold edges need nothing special: the cotangent
//!   weights are summed over every triangle on an edge;
//! - a **connected component with no handle** (other than loose vertices) is refused with
//!   [`Error::Unconstrained`], naming the lowest-numbered vertex of that component: the
//!   system is singular there. Components that each have a handle are solved together
//!   and give exactly what each would give alone.

pub mod arap;
pub mod cage;
pub mod harmonic;
pub mod harmonic_cage;
pub mod heat;
pub mod laplacian;

use glam::DVec3;

use crate::error::{Error, Result};

/// Checks a handle list against a mesh of `vertex_count` vertices: every index in range
/// and listed once. Errors name the parameter `handles` and the offending entry.
pub(crate) fn validate_handles(handles: &[usize], vertex_count: usize) -> Result<()> {
    let mut seen = vec![false; vertex_count];
    for (entry, &h) in handles.iter().enumerate() {
        if h >= vertex_count {
            return Err(Error::invalid_parameter(
                "handles",
                format!(
                    "handle {entry} (vertex {h}) is out of range: the mesh has {vertex_count} vertices"
                ),
            ));
        }
        if seen[h] {
            return Err(Error::invalid_parameter(
                "handles",
                format!("vertex {h} is listed twice (handle {entry})"),
            ));
        }
        seen[h] = true;
    }
    Ok(())
}

/// The loose vertices of a system over a mesh's vertices (see the module
/// documentation): those that are not handles and whose row of `a` has no nonzero
/// off-diagonal entry. They are held at their rest positions.
pub(crate) fn loose_vertices(a: &nalgebra_sparse::CsrMatrix<f64>, handles: &[usize]) -> Vec<usize> {
    let mut is_handle = vec![false; a.nrows()];
    for &h in handles {
        if let Some(flag) = is_handle.get_mut(h) {
            *flag = true;
        }
    }
    let (offsets, columns, values) = a.csr_data();
    (0..a.nrows())
        .filter(|&i| {
            !is_handle[i]
                && (offsets[i]..offsets[i + 1]).all(|e| columns[e] == i || values[e] == 0.0)
        })
        .collect()
}

/// Meshes at least this large are factorized in a geometric nested-dissection order
/// (smaller factor, and an elimination tree that forks evenly for the two-thread
/// solves); smaller ones in AMD order, which is as good there and cheaper to compute.
pub const NESTED_DISSECTION_MIN_VERTICES: usize = 50_000;

/// Factorization options for a system over the vertices of `mesh`.
pub(crate) fn factor_options(mesh: &sinew_geometry::TriMesh) -> crate::linalg::CholeskyOptions {
    let ordering = if mesh.vertex_count() >= NESTED_DISSECTION_MIN_VERTICES {
        crate::linalg::Ordering::Geometric(mesh.positions().to_vec())
    } else {
        crate::linalg::Ordering::Amd
    };
    crate::linalg::CholeskyOptions {
        ordering,
        ..crate::linalg::CholeskyOptions::default()
    }
}

/// Checks per-frame handle targets: one per handle, all finite.
pub(crate) fn validate_targets(targets: &[DVec3], handle_count: usize) -> Result<()> {
    if targets.len() != handle_count {
        return Err(Error::DimensionMismatch {
            what: "handle positions",
            expected: handle_count,
            got: targets.len(),
        });
    }
    if let Some(index) = targets.iter().position(|t| !t.is_finite()) {
        return Err(Error::NonFinite {
            what: "handle positions",
            index,
        });
    }
    Ok(())
}

/// Checks an output buffer length.
pub(crate) fn validate_output(out: &[DVec3], vertex_count: usize) -> Result<()> {
    if out.len() != vertex_count {
        return Err(Error::DimensionMismatch {
            what: "output positions",
            expected: vertex_count,
            got: out.len(),
        });
    }
    Ok(())
}

/// Negates a sparse matrix (our Laplacians are negative semi-definite; the quadratic
/// forms the solvers factorize are positive semi-definite).
pub(crate) fn negated(m: &nalgebra_sparse::CsrMatrix<f64>) -> nalgebra_sparse::CsrMatrix<f64> {
    let mut out = m.clone();
    out.values_mut().iter_mut().for_each(|v| *v = -*v);
    out
}

/// A deformer whose output is affine in the handle positions (harmonic fields,
/// Laplacian editing): `x(u) = c + G u`, with the same scalar `G` for x, y and z.
pub(crate) trait LinearHandleSolve {
    fn vertex_count(&self) -> usize;
    fn handle_count(&self) -> usize;
    /// `c + G u` with `include_constant`, `G u` without.
    fn solve_linear_part(
        &mut self,
        handle_positions: &[DVec3],
        include_constant: bool,
        out: &mut [DVec3],
    ) -> Result<()>;
}

/// The precomputed response of a linear deformer to an affine drag of one handle group.
///
/// With the group's handles at `A p_g + t` (`p_g` their positions when the drag starts)
/// and every other handle fixed, the answer of a deformer that is affine in its handle
/// positions is, per vertex,
///
/// ```text
/// x_i(A, t) = b_i + A phi_i + psi_i t
/// ```
///
/// where `b` is the answer with the group's targets set to zero, `phi_i` stacks the
/// responses to the x, y and z coordinates of `p_g` and `psi` the response to a unit
/// translation. Three solves build it; each frame is then a 3x4 product per vertex
/// (about 7 loads and 3 stores), exact to rounding and independent of the factor size.
/// This is the reduced "handle basis" view of linear variational deformation
/// (Botsch and Sorkine 2008; Jacobson et al. 2011 use the same linearity for skinning
/// weights).
#[derive(Clone, Debug)]
pub struct AffineDrag {
    base: Vec<DVec3>,
    linear: Vec<DVec3>,
    translation: Vec<f64>,
}

impl AffineDrag {
    pub(crate) fn new<S: LinearHandleSolve>(
        solver: &mut S,
        group: &[usize],
        handle_positions: &[DVec3],
    ) -> Result<Self> {
        let handles = solver.handle_count();
        validate_targets(handle_positions, handles)?;
        if group.is_empty() {
            return Err(Error::invalid_parameter(
                "group",
                "the dragged group is empty",
            ));
        }
        let mut in_group = vec![false; handles];
        for (entry, &g) in group.iter().enumerate() {
            if g >= handles {
                return Err(Error::invalid_parameter(
                    "group",
                    format!("entry {entry} is handle {g}, but there are {handles} handles"),
                ));
            }
            if in_group[g] {
                return Err(Error::invalid_parameter(
                    "group",
                    format!("handle {g} is listed twice (entry {entry})"),
                ));
            }
            in_group[g] = true;
        }
        let n = solver.vertex_count();
        let mut targets = handle_positions.to_vec();
        for &g in group {
            targets[g] = DVec3::ZERO;
        }
        let mut base = vec![DVec3::ZERO; n];
        solver.solve_linear_part(&targets, true, &mut base)?;
        targets.iter_mut().for_each(|t| *t = DVec3::ZERO);
        for &g in group {
            targets[g] = handle_positions[g];
        }
        let mut linear = vec![DVec3::ZERO; n];
        solver.solve_linear_part(&targets, false, &mut linear)?;
        for &g in group {
            targets[g] = DVec3::ONE;
        }
        let mut unit = vec![DVec3::ZERO; n];
        solver.solve_linear_part(&targets, false, &mut unit)?;
        Ok(AffineDrag {
            base,
            linear,
            translation: unit.iter().map(|u| u.x).collect(),
        })
    }

    /// Positions with the group moved by `transform`. Allocation-free; the identity
    /// gives the answer for the positions the drag started from.
    pub fn apply(&self, transform: &glam::DAffine3, out: &mut [DVec3]) -> Result<()> {
        validate_output(out, self.base.len())?;
        if !transform.is_finite() {
            return Err(Error::NonFinite {
                what: "drag transform",
                index: 0,
            });
        }
        let a = transform.matrix3;
        let t = transform.translation;
        for (((o, &b), &phi), &psi) in out
            .iter_mut()
            .zip(&self.base)
            .zip(&self.linear)
            .zip(&self.translation)
        {
            *o = b + a * phi + psi * t;
        }
        Ok(())
    }
}
