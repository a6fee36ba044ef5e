//! As-rigid-as-possible surface deformation (Sorkine and Alexa 2007, "As-rigid-as-possible
//! surface modeling"; the spokes-and-rims energy of Chao, Pinkall, Sanan and Schroder
//! 2010, "A simple geometric model for elastic deformations", as in libigl).
//!
//! Each vertex `i` owns a set of rest edges `E_i` with cotangent weights `w_ab` and a
//! rotation `R_i`; the energy of deformed positions `x'` is
//!
//! ```text
//! E(x', R) = sum_i sum_{(a,b) in E_i} w_ab || (x'_a - x'_b) - R_i (x_a - x_b) ||^2
//! ```
//!
//! - **spokes**: `E_i` is the one-ring edges `(i, j)`, `w_ij = (cot alpha_ij + cot beta_ij)/2`
//!   (the off-diagonal of the cotangent Laplacian);
//! - **spokes and rims**: `E_i` is every edge of every triangle around `i`, each triangle
//!   edge weighted by half the cotangent of its opposite angle in that triangle. Every
//!   triangle edge then enters three rotations, which makes the energy smoother and the
//!   method converge faster.
//!
//! Alternating minimization, each step never raising `E`:
//!
//! - **local step**: for fixed `x'`, `R_i` is the rotation closest to the covariance
//!   `S_i = sum w_ab e'_ab e_ab^T` (`e` rest and `e'` deformed edge vectors), `U V^T`
//!   from its SVD with the reflection fix (`det R_i = +1`), see
//!   [`crate::linalg::closest_rotation`]; each vertex's SVD starts from its right
//!   singular vectors of the previous step ([`crate::linalg::svd3_from`]), which saves
//!   Jacobi sweeps as the iterations settle; independent per vertex, run in parallel;
//! - **global step**: for fixed `R`, `dE/dx' = 0` is the Poisson system
//!   `-L x' = b(R)` with the handles eliminated, whose matrix does not depend on `R`: it
//!   is factorized once in [`ArapDeformer::new`]. For spokes,
//!   `b_i = sum_j w_ij (R_i + R_j)/2 (x_i - x_j)`; for spokes and rims,
//!   `b_a = sum_t sum_{b in t} w^t_ab (R_t1 + R_t2 + R_t3)/3 (x_a - x_b)` over the triangles
//!   `t` around `a`.
//!
//! Spokes and rims is the safer default: per triangle its terms are the linear finite
//! element Dirichlet energy of the edge residuals, positive semi-definite even where a
//! cotangent is negative (obtuse angles), so `E* >= 0` and rigid motions are its minima.
//! The spokes energy groups the same weights per vertex, which with negative cotangent
//! weights is not bounded below by zero: on meshes with many obtuse triangles its
//! minimizer can be a folded, non-rigid shape even when every handle moves rigidly.
//!
//! The energy reported after each iteration is `E*(x') = min_R E(x', R)`, which the
//! alternation cannot increase. It comes from the next local step at no extra cost:
//! `E* = sum w ||e'||^2 + sum w ||e||^2 - 2 sum_i tr(R_i^T S_i)`.

use glam::{DMat3, DVec3};
use rayon::prelude::*;
use sinew_geometry::TriMesh;
use sinew_geometry::operators;
use sinew_geometry::topology::{self, Csr};

use super::laplacian::outer;
use super::{
    factor_options, loose_vertices, negated, validate_handles, validate_output, validate_targets,
};
use crate::error::{Error, Result};
use crate::linalg::{FixedSolver, NullSpace, svd3_from};

/// Which edges enter each vertex's rotation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ArapEnergy {
    /// The one-ring edges (Sorkine and Alexa 2007).
    Spokes,
    /// The edges of all triangles around the vertex (libigl's default for surfaces).
    #[default]
    SpokesAndRims,
}

/// Options of [`ArapDeformer::new`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ArapOptions {
    /// Energy.
    pub energy: ArapEnergy,
}

/// What [`ArapDeformer::solve`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ArapReport {
    /// `energies[k]` is `E*` of the positions after `k` iterations (`energies[0]`: the
    /// initial guess with the handles moved). Non-increasing up to rounding.
    pub energies: Vec<f64>,
}

/// The per-vertex half of the local step, in parallel: `covariance_of(i)` gives vertex
/// `i`'s covariance `S_i` and its deformed energy `sum w |e'|^2`; the rotation is
/// `U V^T` of `S_i`'s SVD (started from the vertex's previous right singular vectors,
/// which it then updates) and the energy part `sum w |e'|^2 - 2 tr(R^T S_i)`, where
/// `tr(R^T S_i)` is the sum of the signed singular values.
fn fit_vertex_rotations(
    rotations: &mut [DMat3],
    right_vectors: &mut [DMat3],
    vertex_energy: &mut [f64],
    covariance_of: impl Fn(usize) -> (DMat3, f64) + Sync,
) {
    rotations
        .par_chunks_mut(VERTICES_PER_TASK)
        .zip(right_vectors.par_chunks_mut(VERTICES_PER_TASK))
        .zip(vertex_energy.par_chunks_mut(VERTICES_PER_TASK))
        .enumerate()
        .for_each(|(chunk, ((rotations, right), energies))| {
            let first = chunk * VERTICES_PER_TASK;
            for (k, ((r, v), e)) in rotations
                .iter_mut()
                .zip(right.iter_mut())
                .zip(energies.iter_mut())
                .enumerate()
            {
                let (covariance, deformed_energy) = covariance_of(first + k);
                let svd = svd3_from(covariance, *v);
                *v = svd.v;
                *r = svd.u * svd.v.transpose();
                *e = deformed_energy - 2.0 * svd.sigma.element_sum();
            }
        });
}

/// `out[i] = value_of(i)` for every vertex, in parallel blocks.
fn fill_per_vertex(out: &mut [DVec3], value_of: impl Fn(usize) -> DVec3 + Sync) {
    out.par_chunks_mut(VERTICES_PER_TASK)
        .enumerate()
        .for_each(|(chunk, block)| {
            let first = chunk * VERTICES_PER_TASK;
            for (k, o) in block.iter_mut().enumerate() {
                *o = value_of(first + k);
            }
        });
}

/// Rows per parallel task in the per-vertex passes.
const VERTICES_PER_TASK: usize = 2048;

/// As-rigid-as-possible deformation, prefactored for one handle set. See the module
/// documentation.
pub struct ArapDeformer {
    rest: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    handles: Vec<usize>,
    /// Loose vertices (no cotangent weight to any other vertex), held at rest.
    loose: Vec<usize>,
    energy: ArapEnergy,
    solver: FixedSolver,
    /// Spokes: the cotangent Laplacian's off-diagonal pattern and weights.
    neighbors: Csr,
    spoke_weights: Vec<f64>,
    /// Spokes and rims: per triangle, the rest edge opposite each corner
    /// (`x[t[k+2]] - x[t[k+1]]`) and half the cotangent at that corner.
    rest_edges: Vec<[DVec3; 3]>,
    edge_weights: Vec<[f64; 3]>,
    /// The triangles around each vertex and, per incidence, the rest vector that
    /// multiplies the triangle's rotation sum in the right-hand side.
    vertex_faces: Csr,
    incidence_vectors: Vec<DVec3>,
    /// `sum w ||e||^2` over all energy terms (the rest part of `E*`).
    rest_energy: f64,
    /// Workspaces.
    rotations: Vec<DMat3>,
    /// The right singular vectors of each covariance at the last local step: the next
    /// step's SVD starts from them ([`svd3_from`]), which saves Jacobi sweeps.
    right_vectors: Vec<DMat3>,
    triangle_covariance: Vec<(DMat3, f64)>,
    triangle_rotation_sums: Vec<DMat3>,
    vertex_energy: Vec<f64>,
    rhs: Vec<DVec3>,
    targets: Vec<DVec3>,
}

impl std::fmt::Debug for ArapDeformer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ArapDeformer")
            .field("vertices", &self.rest.len())
            .field("handles", &self.handles.len())
            .field("energy", &self.energy)
            .finish()
    }
}

impl ArapDeformer {
    /// Precomputes the weights and factorizes `-L` with the `handles` eliminated.
    ///
    /// Errors: a handle out of range or listed twice, and [`Error::Unconstrained`] when
    /// a connected component has no handle (naming its lowest-numbered vertex).
    ///
    /// Defects of scanned meshes (see [the module overview](super)): a loose vertex (an
    /// unreferenced one, or one on degenerate triangles only) is held at its rest
    /// position and adds nothing to the energy; degenerate triangles carry no weight.
    pub fn new(mesh: &TriMesh, handles: &[usize], options: &ArapOptions) -> Result<Self> {
        let n = mesh.vertex_count();
        validate_handles(handles, n)?;
        let l = operators::cotangent_laplacian(mesh)?;
        let loose = loose_vertices(&l, handles);
        let mut known = handles.to_vec();
        known.extend_from_slice(&loose);
        let solver = FixedSolver::with_options(
            &negated(&l),
            &known,
            NullSpace::ConstantPerComponent,
            &factor_options(mesh),
        )?;
        let rest = mesh.positions().to_vec();
        let triangles = mesh.triangles().to_vec();

        let mut neighbors = Csr {
            offsets: Vec::new(),
            indices: Vec::new(),
        };
        let mut spoke_weights = Vec::new();
        let mut rest_edges = Vec::new();
        let mut edge_weights = Vec::new();
        let mut vertex_faces = Csr {
            offsets: Vec::new(),
            indices: Vec::new(),
        };
        let mut incidence_vectors = Vec::new();
        let mut rest_energy = 0.0;
        match options.energy {
            ArapEnergy::Spokes => {
                let (offsets, columns, values) = l.csr_data();
                neighbors.offsets.push(0);
                for i in 0..n {
                    for e in offsets[i]..offsets[i + 1] {
                        let j = columns[e];
                        if j != i {
                            neighbors.indices.push(j as u32);
                            spoke_weights.push(values[e]);
                            rest_energy += values[e] * (rest[i] - rest[j]).length_squared();
                        }
                    }
                    neighbors.offsets.push(neighbors.indices.len());
                }
            }
            ArapEnergy::SpokesAndRims => {
                let cotangents = operators::corner_cotangents(mesh)?;
                for (tri, cot) in triangles.iter().zip(&cotangents) {
                    let p = tri.map(|v| rest[v as usize]);
                    let edges = [p[2] - p[1], p[0] - p[2], p[1] - p[0]];
                    let weights = cot.map(|c| 0.5 * c);
                    for k in 0..3 {
                        // Each triangle edge enters the three rotations of its triangle.
                        rest_energy += 3.0 * weights[k] * edges[k].length_squared();
                    }
                    rest_edges.push(edges);
                    edge_weights.push(weights);
                }
                vertex_faces = topology::vertex_faces(mesh);
                incidence_vectors.reserve(vertex_faces.indices.len());
                for i in 0..n {
                    for &t in vertex_faces.row(i) {
                        let tri = triangles[t as usize];
                        let k = tri.iter().position(|&v| v as usize == i).unwrap_or(0);
                        let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
                        let w = edge_weights[t as usize];
                        // Edges (i, t[k1]) and (i, t[k2]) are opposite corners k2 and k1.
                        let g = w[k2] / 3.0 * (rest[i] - rest[tri[k1] as usize])
                            + w[k1] / 3.0 * (rest[i] - rest[tri[k2] as usize]);
                        incidence_vectors.push(g);
                    }
                }
            }
        }
        let triangle_count = triangles.len();
        // The known values: handle targets (set per solve), then the loose rest positions.
        let mut targets = vec![DVec3::ZERO; handles.len()];
        targets.extend(loose.iter().map(|&v| rest[v]));
        Ok(ArapDeformer {
            rest,
            triangles,
            handles: handles.to_vec(),
            loose,
            energy: options.energy,
            solver,
            neighbors,
            spoke_weights,
            rest_edges,
            edge_weights,
            vertex_faces,
            incidence_vectors,
            rest_energy,
            rotations: vec![DMat3::IDENTITY; n],
            right_vectors: vec![DMat3::IDENTITY; n],
            triangle_covariance: vec![(DMat3::ZERO, 0.0); triangle_count],
            triangle_rotation_sums: vec![DMat3::ZERO; triangle_count],
            vertex_energy: vec![0.0; n],
            rhs: vec![DVec3::ZERO; n],
            targets,
        })
    }

    /// The handle vertices, in the order their targets are passed to [`Self::solve`].
    pub fn handles(&self) -> &[usize] {
        &self.handles
    }

    /// The rotations of the last local step (one per vertex).
    pub fn rotations(&self) -> &[DMat3] {
        &self.rotations
    }

    /// Runs `iterations` local/global iterations from the initial guess in `positions`
    /// (the rest shape, or the previous frame's answer for a warm start), with handle
    /// `i` at `handle_positions[i]`; writes the result into `positions`. The handle rows
    /// of the initial guess are set to their targets first (as libigl does).
    pub fn solve(
        &mut self,
        handle_positions: &[DVec3],
        iterations: usize,
        positions: &mut [DVec3],
    ) -> Result<ArapReport> {
        let mut report = ArapReport {
            energies: Vec::with_capacity(iterations + 1),
        };
        self.solve_into(handle_positions, iterations, positions, &mut report)?;
        Ok(report)
    }

    /// [`Self::solve`] writing the energies into a report the caller keeps between
    /// frames: allocation-free once its capacity has reached `iterations + 1`.
    pub fn solve_into(
        &mut self,
        handle_positions: &[DVec3],
        iterations: usize,
        positions: &mut [DVec3],
        report: &mut ArapReport,
    ) -> Result<()> {
        report.energies.clear();
        validate_targets(handle_positions, self.handles.len())?;
        validate_output(positions, self.rest.len())?;
        if let Some(index) = positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "initial positions",
                index,
            });
        }
        self.targets[..self.handles.len()].copy_from_slice(handle_positions);
        for (&h, &t) in self.handles.iter().zip(handle_positions) {
            positions[h] = t;
        }
        for &v in &self.loose {
            positions[v] = self.rest[v];
        }
        for _ in 0..iterations {
            report.energies.push(self.local_step(positions));
            self.global_step(positions)?;
        }
        report.energies.push(self.local_step(positions));
        Ok(())
    }

    /// `E*(x)` of the given positions (also updates [`Self::rotations`]).
    pub fn energy(&mut self, positions: &[DVec3]) -> Result<f64> {
        validate_output(positions, self.rest.len())?;
        Ok(self.local_step(positions))
    }

    /// Fits every rotation to `x` and returns `E*(x)`.
    fn local_step(&mut self, x: &[DVec3]) -> f64 {
        match self.energy {
            ArapEnergy::Spokes => self.fit_rotations_spokes(x),
            ArapEnergy::SpokesAndRims => self.fit_rotations_spokes_and_rims(x),
        }
    }

    fn fit_rotations_spokes(&mut self, x: &[DVec3]) -> f64 {
        let rest = &self.rest;
        let neighbors = &self.neighbors;
        let weights = &self.spoke_weights;
        fit_vertex_rotations(
            &mut self.rotations,
            &mut self.right_vectors,
            &mut self.vertex_energy,
            |i| {
                let mut covariance = DMat3::ZERO;
                let mut deformed_energy = 0.0;
                for p in neighbors.offsets[i]..neighbors.offsets[i + 1] {
                    let j = neighbors.indices[p] as usize;
                    let w = weights[p];
                    let deformed = x[i] - x[j];
                    covariance += w * outer(deformed, rest[i] - rest[j]);
                    deformed_energy += w * deformed.length_squared();
                }
                (covariance, deformed_energy)
            },
        );
        self.rest_energy + self.vertex_energy.iter().sum::<f64>()
    }

    fn fit_rotations_spokes_and_rims(&mut self, x: &[DVec3]) -> f64 {
        let triangles = &self.triangles;
        let rest_edges = &self.rest_edges;
        let edge_weights = &self.edge_weights;
        self.triangle_covariance
            .par_iter_mut()
            .enumerate()
            .for_each(|(t, out)| {
                let tri = triangles[t];
                let p = tri.map(|v| x[v as usize]);
                let deformed = [p[2] - p[1], p[0] - p[2], p[1] - p[0]];
                let w = edge_weights[t];
                let e = rest_edges[t];
                let mut covariance = DMat3::ZERO;
                let mut energy = 0.0;
                for k in 0..3 {
                    covariance += w[k] * outer(deformed[k], e[k]);
                    energy += w[k] * deformed[k].length_squared();
                }
                *out = (covariance, energy);
            });
        let faces = &self.vertex_faces;
        let covariances = &self.triangle_covariance;
        fit_vertex_rotations(
            &mut self.rotations,
            &mut self.right_vectors,
            &mut self.vertex_energy,
            |i| {
                let mut covariance = DMat3::ZERO;
                let mut deformed_energy = 0.0;
                for &t in faces.row(i) {
                    let (c, energy) = covariances[t as usize];
                    covariance += c;
                    deformed_energy += energy;
                }
                (covariance, deformed_energy)
            },
        );
        self.rest_energy + self.vertex_energy.iter().sum::<f64>()
    }

    /// Builds `b(R)` and solves `-L x = b` with the handles at their targets.
    fn global_step(&mut self, x: &mut [DVec3]) -> Result<()> {
        let rest = &self.rest;
        let rotations = &self.rotations;
        match self.energy {
            ArapEnergy::Spokes => {
                let neighbors = &self.neighbors;
                let weights = &self.spoke_weights;
                fill_per_vertex(&mut self.rhs, |i| {
                    let mut acc = DVec3::ZERO;
                    for p in neighbors.offsets[i]..neighbors.offsets[i + 1] {
                        let j = neighbors.indices[p] as usize;
                        acc += (0.5 * weights[p])
                            * ((rotations[i] + rotations[j]) * (rest[i] - rest[j]));
                    }
                    acc
                });
            }
            ArapEnergy::SpokesAndRims => {
                let triangles = &self.triangles;
                self.triangle_rotation_sums
                    .par_iter_mut()
                    .enumerate()
                    .for_each(|(t, sum)| {
                        let [a, b, c] = triangles[t];
                        *sum =
                            rotations[a as usize] + rotations[b as usize] + rotations[c as usize];
                    });
                let faces = &self.vertex_faces;
                let sums = &self.triangle_rotation_sums;
                let vectors = &self.incidence_vectors;
                fill_per_vertex(&mut self.rhs, |i| {
                    let mut acc = DVec3::ZERO;
                    for p in faces.offsets[i]..faces.offsets[i + 1] {
                        acc += sums[faces.indices[p] as usize] * vectors[p];
                    }
                    acc
                });
            }
        }
        self.solver.solve_vec3(Some(&self.rhs), &self.targets, x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_geometry::generate;

    fn max_difference(a: &[DVec3], b: &[DVec3]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f64::max)
    }

    #[test]
    fn energy_never_rises_and_handles_are_met() {
        let mesh = generate::cylinder(0.3, 2.0, 16, 20, true).unwrap();
        let n = mesh.vertex_count();
        let bottom: Vec<usize> = (0..n).filter(|&i| mesh.positions()[i].y < 1e-9).collect();
        let top: Vec<usize> = (0..n)
            .filter(|&i| mesh.positions()[i].y > 2.0 - 1e-9)
            .collect();
        let handles: Vec<usize> = bottom.iter().chain(&top).copied().collect();
        let turn = DMat3::from_rotation_z(1.0);
        let targets: Vec<DVec3> = handles
            .iter()
            .map(|&h| {
                let p = mesh.positions()[h];
                if p.y > 1.0 {
                    turn * p + DVec3::new(0.8, -0.5, 0.0)
                } else {
                    p
                }
            })
            .collect();
        for energy in [ArapEnergy::Spokes, ArapEnergy::SpokesAndRims] {
            let mut arap = ArapDeformer::new(&mesh, &handles, &ArapOptions { energy }).unwrap();
            let mut x = mesh.positions().to_vec();
            let report = arap.solve(&targets, 30, &mut x).unwrap();
            assert_eq!(report.energies.len(), 31);
            for pair in report.energies.windows(2) {
                assert!(
                    pair[1] <= pair[0] * (1.0 + 1e-12) + 1e-15,
                    "{energy:?}: {pair:?}"
                );
            }
            assert!(report.energies[30] < 0.5 * report.energies[0]);
            for (&h, &t) in handles.iter().zip(&targets) {
                assert!((x[h] - t).length() < 1e-12);
            }
            for r in arap.rotations() {
                assert!((r.determinant() - 1.0).abs() < 1e-10);
            }
            // Warm start: continuing from the answer changes it less than the first step.
            let before = x.clone();
            arap.solve(&targets, 1, &mut x).unwrap();
            assert!(max_difference(&x, &before) < 0.1);
        }
    }

    /// The energy is the one in the module documentation: check `E*` against a direct
    /// evaluation with the fitted rotations.
    #[test]
    fn reported_energy_matches_a_direct_evaluation() {
        let mesh = generate::icosphere(1.0, 2).unwrap();
        let handles = [0usize, 5, 9];
        let mut x: Vec<DVec3> = mesh
            .positions()
            .iter()
            .map(|p| DVec3::new(p.x * 1.3, p.y * 0.8 + 0.1 * p.x * p.x, p.z))
            .collect();
        let options = ArapOptions::default();
        let mut arap = ArapDeformer::new(&mesh, &handles, &options).unwrap();
        let reported = arap.energy(&x).unwrap();
        let cot = operators::corner_cotangents(&mesh).unwrap();
        let mut direct = 0.0;
        for (tri, c) in mesh.triangles().iter().zip(&cot) {
            for k in 0..3 {
                let (a, b) = (tri[(k + 1) % 3] as usize, tri[(k + 2) % 3] as usize);
                let w = 0.5 * c[k];
                for &i in tri {
                    let r = arap.rotations()[i as usize];
                    let e = (x[b] - x[a]) - r * (mesh.positions()[b] - mesh.positions()[a]);
                    direct += w * e.length_squared();
                }
            }
        }
        assert!(
            (reported - direct).abs() < 1e-10 * direct.abs().max(1.0),
            "{reported} vs {direct}"
        );
        x[0] = DVec3::NAN;
        let mut bad = x.clone();
        assert!(matches!(
            arap.solve(&[DVec3::ZERO; 3], 1, &mut bad),
            Err(Error::NonFinite { .. })
        ));
    }

    #[test]
    fn bad_input_is_rejected() {
        let mesh = generate::icosphere(1.0, 1).unwrap();
        let n = mesh.vertex_count();
        let options = ArapOptions::default();
        assert!(matches!(
            ArapDeformer::new(&mesh, &[n + 1], &options),
            Err(Error::InvalidParameter {
                name: "handles",
                ..
            })
        ));
        assert!(matches!(
            ArapDeformer::new(&mesh, &[2, 4, 2], &options),
            Err(Error::InvalidParameter {
                name: "handles",
                ..
            })
        ));
        assert!(matches!(
            ArapDeformer::new(&mesh, &[], &options),
            Err(Error::Unconstrained { .. })
        ));
        let mut arap = ArapDeformer::new(&mesh, &[0, 1], &options).unwrap();
        let mut x = mesh.positions().to_vec();
        assert!(matches!(
            arap.solve(&[DVec3::ZERO, DVec3::splat(f64::NAN)], 1, &mut x),
            Err(Error::NonFinite {
                what: "handle positions",
                index: 1
            })
        ));
        assert!(matches!(
            arap.solve(&[DVec3::ZERO], 1, &mut x),
            Err(Error::DimensionMismatch { .. })
        ));
    }

    /// A zero-area triangle and a non-manifold fin: every deformer stays finite.
    #[test]
    fn degenerate_and_non_manifold_faces_give_finite_results() {
        let grid = generate::grid(6, 6, 1.0, 1.0).unwrap();
        let mut positions = grid.positions().to_vec();
        let mut triangles = grid.triangles().to_vec();
        // A fin on the edge (7, 8): a third triangle on it, and a sliver with a
        // repeated position (zero area).
        positions.push(DVec3::new(0.3, -0.2, 0.5));
        let fin = positions.len() as u32 - 1;
        triangles.push([7, 8, fin]);
        positions.push(positions[14]);
        let copy = positions.len() as u32 - 1;
        triangles.push([14, 15, copy]);
        let mesh = TriMesh::new(positions, triangles).unwrap();
        let n = mesh.vertex_count();
        let handles: Vec<usize> = vec![0, 5, 30, 35, fin as usize, copy as usize];
        let targets: Vec<DVec3> = handles
            .iter()
            .map(|&h| mesh.positions()[h] + DVec3::new(0.0, 0.0, 0.3))
            .collect();
        let mut x = mesh.positions().to_vec();
        let mut arap = ArapDeformer::new(&mesh, &handles, &ArapOptions::default()).unwrap();
        arap.solve(&targets, 5, &mut x).unwrap();
        assert!(x.iter().all(|p| p.is_finite()));
        for k in 1..=3 {
            let mut h = super::super::harmonic::HarmonicDeformer::new(&mesh, k, &handles).unwrap();
            h.solve(&targets, &mut x).unwrap();
            assert!(x.iter().all(|p| p.is_finite()), "k = {k}");
        }
        let mut editor = super::super::laplacian::LaplacianEditor::new(
            &mesh,
            &handles,
            &super::super::laplacian::LaplacianOptions::default(),
        )
        .unwrap();
        editor.solve_rotation_aware(&targets, 3, &mut x).unwrap();
        assert!(x.iter().all(|p| p.is_finite()));
        assert_eq!(x.len(), n);
    }
}
