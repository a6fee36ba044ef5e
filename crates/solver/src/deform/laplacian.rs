//! Laplacian mesh editing (Sorkine, Cohen-Or, Lipman, Alexa, Rossl, Seidel 2004,
//! "Laplacian surface editing"; Lipman et al. 2004, "Differential coordinates for
//! interactive mesh editing").
//!
//! The rest shape is encoded by its differential coordinates `delta = L v` (uniform or
//! cotangent `L`). An edit asks for positions `x` whose differential coordinates stay
//! close to `delta` while the handles go where the user puts them:
//!
//! - **hard handles**: `min ||L x - delta||^2` subject to `x_h = u_h` (the handle rows
//!   are eliminated; the normal equations are `(L^T L)_uu x_u = (L^T delta)_u - (L^T L)_uk u`);
//! - **soft handles**: the stacked least-squares system `[L; w S] x = [delta; w u]` of the
//!   lecture, `S` selecting the handle rows, with normal equations
//!   `(L^T L + w^2 S^T S) x = L^T delta + w^2 S^T u`.
//!
//! Either system depends only on the mesh, the weights and the handle set, so it is
//! factorized once in [`LaplacianEditor::new`]; moving handles only re-solves.
//!
//! Plain differential coordinates do not rotate with the surface, so large rotations
//! shear details. [`LaplacianEditor::solve_rotation_aware`] re-estimates a rotation per
//! vertex from the current solution (the closest rotation to the one-ring covariance,
//! as in Sorkine and Alexa 2007), rotates `delta_i` by it and re-solves, a few times.
//!
//! A drag of one handle group by an affine map is linear in the map's 12 numbers:
//! [`LaplacianEditor::affine_drag`] precomputes the response to them (three solves) so
//! that each frame of the drag is a per-vertex 3x4 product, independent of the factor.

use glam::{DMat3, DVec3};
use nalgebra_sparse::CsrMatrix;
use sinew_geometry::TriMesh;
use sinew_geometry::operators;

use super::{
    AffineDrag, LinearHandleSolve, factor_options, loose_vertices, validate_handles,
    validate_output, validate_targets,
};
use crate::error::{Error, Result};
use crate::linalg::{FixedSolver, NullSpace, SparseCholesky, closest_rotation};

/// Which Laplacian encodes the differential coordinates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LaplacianWeights {
    /// Graph Laplacian (`L_ij = 1` per edge): `delta_i` is the vector from the
    /// centroid of the one-ring to the vertex; depends on the connectivity only.
    Uniform,
    /// Cotangent Laplacian: `delta_i` approximates the mean-curvature normal times the
    /// vertex area; depends on the geometry, insensitive to the sampling.
    #[default]
    Cotangent,
}

/// How handle positions enter the least-squares problem.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum HandleConstraints {
    /// Handles are met exactly (their rows are eliminated).
    #[default]
    Hard,
    /// Handles are weighted least-squares rows of weight `weight` (relative to the
    /// differential-coordinate rows); larger is stiffer. Must be positive and finite.
    Soft {
        /// Weight `w` of the handle rows.
        weight: f64,
    },
}

/// Options of [`LaplacianEditor::new`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LaplacianOptions {
    /// Laplacian weights.
    pub weights: LaplacianWeights,
    /// Hard or soft handles.
    pub constraints: HandleConstraints,
}

enum System {
    Hard(Box<FixedSolver>),
    Soft {
        cholesky: Box<SparseCholesky>,
        weight: f64,
    },
}

/// Laplacian mesh editing, prefactored for one handle set. See the module documentation.
pub struct LaplacianEditor {
    rest: Vec<DVec3>,
    handles: Vec<usize>,
    /// Loose vertices (no nonzero weight to any other vertex), held at rest.
    loose: Vec<usize>,
    /// Known values of the hard system: the handle targets, then the loose rest positions.
    known_values: Vec<DVec3>,
    laplacian: CsrMatrix<f64>,
    delta: Vec<DVec3>,
    system: System,
    /// Workspaces (vertex-sized): rotated coordinates, right-hand side, solution.
    rotated: Vec<DVec3>,
    rhs: Vec<DVec3>,
    solution: Vec<DVec3>,
}

impl std::fmt::Debug for LaplacianEditor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LaplacianEditor")
            .field("vertices", &self.rest.len())
            .field("handles", &self.handles.len())
            .finish()
    }
}

impl LaplacianEditor {
    /// Builds the Laplacian and the differential coordinates of `mesh`, and factorizes
    /// the normal equations for the vertex indices in `handles`.
    ///
    /// Errors: a handle out of range or listed twice, a non-positive soft weight, and
    /// [`Error::Unconstrained`] when a connected component has no handle (naming its
    /// lowest-numbered vertex).
    ///
    /// Defects of scanned meshes (see [the module overview](super)): a loose vertex (an
    /// unreferenced one, or with cotangent weights one on degenerate triangles only) is
    /// held at its rest position; zero-area triangles change nothing with cotangent
    /// weights (with uniform weights their edges are edges of the graph like any other).
    pub fn new(mesh: &TriMesh, handles: &[usize], options: &LaplacianOptions) -> Result<Self> {
        let n = mesh.vertex_count();
        validate_handles(handles, n)?;
        let laplacian = match options.weights {
            LaplacianWeights::Uniform => operators::uniform_laplacian(mesh),
            LaplacianWeights::Cotangent => operators::cotangent_laplacian(mesh)?,
        };
        let rest = mesh.positions().to_vec();
        let mut delta = vec![DVec3::ZERO; n];
        crate::linalg::multiply_vec3(&laplacian, &rest, &mut delta);
        let loose = loose_vertices(&laplacian, handles);
        let mut known = handles.to_vec();
        known.extend_from_slice(&loose);
        // L is symmetric, so L^T L = L L.
        let normal = &laplacian * &laplacian;
        let system = match options.constraints {
            HandleConstraints::Hard => System::Hard(Box::new(FixedSolver::with_options(
                &normal,
                &known,
                NullSpace::ConstantPerComponent,
                &factor_options(mesh),
            )?)),
            HandleConstraints::Soft { weight } => {
                if !(weight.is_finite() && weight > 0.0) {
                    return Err(Error::invalid_parameter(
                        "weight",
                        format!("the soft handle weight must be positive and finite, got {weight}"),
                    ));
                }
                // Components without a handle would leave L^T L singular there.
                FixedSolver::check_components(&normal, &known)?;
                let mut diagonal = vec![0.0; n];
                for &h in handles {
                    diagonal[h] = weight * weight;
                }
                // A loose vertex's row is otherwise empty: `x_v = rest_v` exactly.
                for &v in &loose {
                    diagonal[v] = 1.0;
                }
                let a = &normal + &operators::diagonal_matrix(&diagonal);
                System::Soft {
                    cholesky: Box::new(SparseCholesky::with_options(&a, &factor_options(mesh))?),
                    weight,
                }
            }
        };
        let mut known_values = vec![DVec3::ZERO; handles.len()];
        known_values.extend(loose.iter().map(|&v| rest[v]));
        Ok(LaplacianEditor {
            rest,
            handles: handles.to_vec(),
            loose,
            known_values,
            laplacian,
            delta,
            system,
            rotated: vec![DVec3::ZERO; n],
            rhs: vec![DVec3::ZERO; n],
            solution: vec![DVec3::ZERO; n],
        })
    }

    /// The handle vertices, in the order their targets are passed to the solves.
    pub fn handles(&self) -> &[usize] {
        &self.handles
    }

    /// The differential coordinates `delta = L v` of the rest shape.
    pub fn differential_coordinates(&self) -> &[DVec3] {
        &self.delta
    }

    /// Positions whose differential coordinates are closest to the rest shape's, with
    /// handle `i` at `handle_positions[i]` (exactly, or in the least-squares sense for
    /// soft handles). Allocation-free.
    pub fn solve(&mut self, handle_positions: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        validate_targets(handle_positions, self.handles.len())?;
        validate_output(out, self.rest.len())?;
        let delta = std::mem::take(&mut self.delta);
        let result = self.solve_with(&delta, handle_positions, true, out);
        self.delta = delta;
        result
    }

    /// The rotation-aware variant: `iterations` rounds of (fit a rotation `R_i` per
    /// vertex to its one-ring, from rest to the current solution; solve with the rotated
    /// coordinates `R_i delta_i`), starting from [`Self::solve`]'s answer. `iterations = 0`
    /// is [`Self::solve`].
    pub fn solve_rotation_aware(
        &mut self,
        handle_positions: &[DVec3],
        iterations: usize,
        out: &mut [DVec3],
    ) -> Result<()> {
        self.solve(handle_positions, out)?;
        for _ in 0..iterations {
            self.rotate_coordinates(out);
            let rotated = std::mem::take(&mut self.rotated);
            let result = self.solve_with(&rotated, handle_positions, true, out);
            self.rotated = rotated;
            result?;
        }
        Ok(())
    }

    /// `rotated_i = R_i delta_i`, `R_i` the rotation closest to the covariance of the
    /// one-ring edge vectors (deformed times rest^T, weighted by the magnitudes of the
    /// off-diagonal Laplacian weights).
    fn rotate_coordinates(&mut self, x: &[DVec3]) {
        let (offsets, columns, values) = self.laplacian.csr_data();
        for i in 0..self.rest.len() {
            let mut covariance = DMat3::ZERO;
            for e in offsets[i]..offsets[i + 1] {
                let j = columns[e];
                if j != i {
                    covariance += values[e].abs() * outer(x[i] - x[j], self.rest[i] - self.rest[j]);
                }
            }
            self.rotated[i] = closest_rotation(covariance) * self.delta[i];
        }
    }

    /// Precomputes the response to an affine drag of the handles at entries `group` of
    /// the handle list (positions into [`Self::handles`]), the other handles staying at
    /// `handle_positions`; the group's own entries of `handle_positions` are its
    /// positions before the drag. See [`AffineDrag`].
    pub fn affine_drag(
        &mut self,
        group: &[usize],
        handle_positions: &[DVec3],
    ) -> Result<AffineDrag> {
        AffineDrag::new(self, group, handle_positions)
    }

    fn solve_with(
        &mut self,
        delta: &[DVec3],
        handle_positions: &[DVec3],
        include_delta: bool,
        out: &mut [DVec3],
    ) -> Result<()> {
        if include_delta {
            crate::linalg::multiply_vec3(&self.laplacian, delta, &mut self.rhs);
        } else {
            self.rhs.iter_mut().for_each(|r| *r = DVec3::ZERO);
        }
        // Loose vertices sit at rest: a constant, so zero in the linear part alone.
        let h = self.handles.len();
        self.known_values[..h].copy_from_slice(handle_positions);
        for (value, &v) in self.known_values[h..].iter_mut().zip(&self.loose) {
            *value = if include_delta {
                self.rest[v]
            } else {
                DVec3::ZERO
            };
        }
        match &mut self.system {
            System::Hard(solver) => solver.solve_vec3(Some(&self.rhs), &self.known_values, out),
            System::Soft { cholesky, weight } => {
                let w2 = *weight * *weight;
                for (&h, &u) in self.handles.iter().zip(handle_positions) {
                    self.rhs[h] += w2 * u;
                }
                for (&v, &value) in self.loose.iter().zip(&self.known_values[h..]) {
                    self.rhs[v] += value;
                }
                cholesky.solve_vec3(&self.rhs, &mut self.solution)?;
                out.copy_from_slice(&self.solution);
                Ok(())
            }
        }
    }
}

impl LinearHandleSolve for LaplacianEditor {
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
        let delta = std::mem::take(&mut self.delta);
        let result = self.solve_with(&delta, handle_positions, include_constant, out);
        self.delta = delta;
        result
    }
}

/// `a b^T`.
pub(crate) fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_geometry::generate;

    fn editors(mesh: &TriMesh, handles: &[usize]) -> Vec<LaplacianEditor> {
        let mut out = Vec::new();
        for weights in [LaplacianWeights::Uniform, LaplacianWeights::Cotangent] {
            for constraints in [
                HandleConstraints::Hard,
                HandleConstraints::Soft { weight: 10.0 },
            ] {
                let options = LaplacianOptions {
                    weights,
                    constraints,
                };
                out.push(LaplacianEditor::new(mesh, handles, &options).unwrap());
            }
        }
        out
    }

    #[test]
    fn unmoved_handles_return_the_rest_shape() {
        let mesh = generate::icosphere(1.0, 3).unwrap();
        let handles: Vec<usize> = (0..mesh.vertex_count()).step_by(37).collect();
        let targets: Vec<DVec3> = handles.iter().map(|&h| mesh.positions()[h]).collect();
        for mut editor in editors(&mesh, &handles) {
            let mut out = vec![DVec3::ZERO; mesh.vertex_count()];
            editor.solve(&targets, &mut out).unwrap();
            for (o, p) in out.iter().zip(mesh.positions()) {
                assert!((*o - *p).length() < 1e-9);
            }
            editor.solve_rotation_aware(&targets, 3, &mut out).unwrap();
            for (o, p) in out.iter().zip(mesh.positions()) {
                assert!((*o - *p).length() < 1e-9);
            }
        }
    }

    /// Hard handles are met exactly, and the free rows satisfy the normal equations.
    #[test]
    fn hard_handles_are_met_and_the_residual_is_stationary() {
        let mesh = generate::grid(15, 12, 1.5, 1.0).unwrap();
        let n = mesh.vertex_count();
        let handles: Vec<usize> = vec![0, 14, n - 15, n - 1, 90];
        let mut targets: Vec<DVec3> = handles.iter().map(|&h| mesh.positions()[h]).collect();
        targets[4] += DVec3::new(0.0, 0.0, 0.4);
        let options = LaplacianOptions::default();
        let mut editor = LaplacianEditor::new(&mesh, &handles, &options).unwrap();
        let mut x = vec![DVec3::ZERO; n];
        editor.solve(&targets, &mut x).unwrap();
        for (&h, &t) in handles.iter().zip(&targets) {
            assert_eq!(x[h], t);
        }
        // Gradient of ||L x - delta||^2 on the free rows: L^T (L x - delta) = 0.
        let l = operators::cotangent_laplacian(&mesh).unwrap();
        let mut lx = vec![DVec3::ZERO; n];
        crate::linalg::multiply_vec3(&l, &x, &mut lx);
        let residual: Vec<DVec3> = lx
            .iter()
            .zip(editor.differential_coordinates())
            .map(|(a, b)| *a - *b)
            .collect();
        let mut gradient = vec![DVec3::ZERO; n];
        crate::linalg::multiply_vec3(&l, &residual, &mut gradient);
        for i in 0..n {
            if !handles.contains(&i) {
                assert!(gradient[i].length() < 1e-10, "vertex {i}: {}", gradient[i]);
            }
        }
        // Soft handles approach the hard answer as the weight grows.
        let mut previous = f64::INFINITY;
        for weight in [1.0, 10.0, 100.0, 1000.0] {
            let options = LaplacianOptions {
                constraints: HandleConstraints::Soft { weight },
                ..LaplacianOptions::default()
            };
            let mut soft = LaplacianEditor::new(&mesh, &handles, &options).unwrap();
            let mut y = vec![DVec3::ZERO; n];
            soft.solve(&targets, &mut y).unwrap();
            let gap = x
                .iter()
                .zip(&y)
                .map(|(a, b)| (*a - *b).length())
                .fold(0.0, f64::max);
            assert!(gap < previous, "weight {weight}: {gap} >= {previous}");
            previous = gap;
        }
        assert!(previous < 1e-3);
    }

    /// Translating every handle translates the mesh (L annihilates constants); rotating
    /// every handle rotates it only with the rotation-aware variant.
    #[test]
    fn rigid_handle_motions() {
        let mesh = generate::icosphere(1.0, 3).unwrap();
        let n = mesh.vertex_count();
        let handles: Vec<usize> = (0..n).step_by(29).collect();
        let shift = DVec3::new(0.3, -1.0, 2.0);
        let rotation = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 1.1);
        for mut editor in editors(&mesh, &handles) {
            let targets: Vec<DVec3> = handles
                .iter()
                .map(|&h| mesh.positions()[h] + shift)
                .collect();
            let mut out = vec![DVec3::ZERO; n];
            editor.solve(&targets, &mut out).unwrap();
            for (o, p) in out.iter().zip(mesh.positions()) {
                assert!((*o - (*p + shift)).length() < 1e-8);
            }
            let targets: Vec<DVec3> = handles
                .iter()
                .map(|&h| rotation * mesh.positions()[h])
                .collect();
            editor.solve(&targets, &mut out).unwrap();
            let plain = max_error(&out, &mesh, rotation);
            editor.solve_rotation_aware(&targets, 20, &mut out).unwrap();
            let aware = max_error(&out, &mesh, rotation);
            assert!(
                aware < 0.1 * plain,
                "rotation-aware {aware} vs plain {plain}"
            );
        }
    }

    fn max_error(out: &[DVec3], mesh: &TriMesh, rotation: DMat3) -> f64 {
        out.iter()
            .zip(mesh.positions())
            .map(|(o, p)| (*o - rotation * *p).length())
            .fold(0.0, f64::max)
    }

    #[test]
    fn affine_drag_equals_a_full_solve() {
        let mesh = generate::grid(20, 20, 1.0, 1.0).unwrap();
        let n = mesh.vertex_count();
        let handles: Vec<usize> = vec![0, 1, 2, 19, 380, 399, 189, 190, 210];
        let rest_targets: Vec<DVec3> = handles.iter().map(|&h| mesh.positions()[h]).collect();
        let group = [6usize, 7, 8];
        let transform = glam::DAffine3::from_scale_rotation_translation(
            DVec3::new(1.2, 0.9, 1.0),
            glam::DQuat::from_rotation_z(0.4),
            DVec3::new(0.1, 0.2, 0.5),
        );
        for mut editor in editors(&mesh, &handles) {
            let drag = editor.affine_drag(&group, &rest_targets).unwrap();
            let mut fast = vec![DVec3::ZERO; n];
            drag.apply(&transform, &mut fast).unwrap();
            let mut targets = rest_targets.clone();
            for &g in &group {
                targets[g] = transform.transform_point3(rest_targets[g]);
            }
            let mut full = vec![DVec3::ZERO; n];
            editor.solve(&targets, &mut full).unwrap();
            for (a, b) in fast.iter().zip(&full) {
                assert!((*a - *b).length() < 1e-9);
            }
        }
    }

    #[test]
    fn bad_input_is_rejected() {
        let mesh = generate::icosphere(1.0, 2).unwrap();
        let n = mesh.vertex_count();
        let options = LaplacianOptions::default();
        assert!(matches!(
            LaplacianEditor::new(&mesh, &[n], &options),
            Err(Error::InvalidParameter {
                name: "handles",
                ..
            })
        ));
        assert!(matches!(
            LaplacianEditor::new(&mesh, &[3, 3], &options),
            Err(Error::InvalidParameter {
                name: "handles",
                ..
            })
        ));
        assert!(matches!(
            LaplacianEditor::new(&mesh, &[], &options),
            Err(Error::Unconstrained { .. })
        ));
        let soft = LaplacianOptions {
            constraints: HandleConstraints::Soft { weight: -1.0 },
            ..options
        };
        assert!(matches!(
            LaplacianEditor::new(&mesh, &[0], &soft),
            Err(Error::InvalidParameter { name: "weight", .. })
        ));
        let soft = LaplacianOptions {
            constraints: HandleConstraints::Soft { weight: 1.0 },
            ..options
        };
        assert!(matches!(
            LaplacianEditor::new(&mesh, &[], &soft),
            Err(Error::Unconstrained { .. })
        ));
        let mut editor = LaplacianEditor::new(&mesh, &[0, 5], &options).unwrap();
        let mut out = vec![DVec3::ZERO; n];
        assert!(matches!(
            editor.solve(&[DVec3::ZERO, DVec3::new(f64::NAN, 0.0, 0.0)], &mut out),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(
            editor.solve(&[DVec3::ZERO], &mut out),
            Err(Error::DimensionMismatch { .. })
        ));
    }
}
