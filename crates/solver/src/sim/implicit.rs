//! Implicit (backward) Euler with Newton's method and PCG on the force Jacobians
//! (Baraff and Witkin 1998, "Large steps in cloth simulation").
//!
//! A step of `h` solves for the new velocities `v'` of the free particles
//!
//! ```text
//! g(v') = M (v' - v) - h F(x + h v', v') = 0,          x' = x + h v'.
//! ```
//!
//! Newton's method linearizes `F` around the current iterate; each iteration solves
//!
//! ```text
//! (M - h dF/dv - h^2 dF/dx) dv = -g(v'),               v' <- v' + dv
//! ```
//!
//! with Jacobi-preconditioned conjugate gradients ([`crate::linalg::Pcg`]) to a relative
//! residual of `1e-4` (an inexact Newton method). One
//! iteration from `v' = v` is exactly Baraff and Witkin's linearized step; more
//! iterations converge to the backward Euler solution (first order, dissipative:
//! numerical damping grows with `h omega`). The stiffness part uses the clamped spring
//! Jacobian ([`super::Springs::stiffness_block_definite`]) so the matrix is symmetric
//! positive definite (springs with zero damping keep it so); the iteration stops when
//! `|g| <= tolerance |g_0|` or after [`super::MassSpringStepOptions::iterations`] iterations.
//! Pinned particles keep the velocity their handle gave them (their rows are the
//! identity and their columns are dropped).
//!
//! The matrix has one 3x3 block per particle and one per spring end pair; its pattern
//! is built once, so an iteration only rewrites values.

use glam::{DMat3, DVec3};
use nalgebra_sparse::{CsrMatrix, pattern::SparsityPattern};

use super::integrators::MassSpringStepOptions;
use super::system::MassSpringSystem;
use crate::error::{Error, Result};
use crate::linalg::{Pcg, PcgOptions};

/// Relative residual the PCG solve inside each Newton iteration stops at.
const INNER_TOLERANCE: f64 = 1e-4;
/// Cap on the PCG iterations of one Newton iteration (an unconverged solve still gives a
/// descent direction; the next Newton iteration continues from it).
const MAX_PCG_ITERATIONS: usize = 100;

/// The backward Euler solver's matrix pattern and work vectors.
#[derive(Debug)]
pub struct ImplicitEuler {
    matrix: CsrMatrix<f64>,
    /// Value index of the first entry of every scalar row.
    row_start: Vec<usize>,
    /// `1 / sqrt(J_kk)`: the symmetric Jacobi scaling applied before PCG.
    scale: Vec<f64>,
    /// Block slot of the diagonal block of each particle in its own block row.
    diagonal_slot: Vec<usize>,
    /// Block slots `(slot of j in row i, slot of i in row j)` of each spring.
    spring_slots: Vec<(usize, usize)>,
    pcg: Pcg,
    x_trial: Vec<DVec3>,
    v_new: Vec<DVec3>,
    force: Vec<DVec3>,
    residual: Vec<f64>,
    delta: Vec<f64>,
}

impl ImplicitEuler {
    /// Builds the block pattern of `system`'s Jacobian.
    pub fn new(system: &MassSpringSystem) -> Result<Self> {
        let n = system.len();
        let springs = &system.springs;
        let mut neighbours: Vec<Vec<u32>> = (0..n as u32).map(|i| vec![i]).collect();
        for &[i, j] in &springs.ends {
            neighbours[i as usize].push(j);
            neighbours[j as usize].push(i);
        }
        for list in &mut neighbours {
            list.sort_unstable();
            list.dedup();
        }
        let mut offsets = Vec::with_capacity(3 * n + 1);
        let mut columns = Vec::new();
        let mut row_start = Vec::with_capacity(3 * n);
        offsets.push(0);
        for list in &neighbours {
            for _a in 0..3 {
                row_start.push(columns.len());
                for &j in list {
                    for b in 0..3 {
                        columns.push(3 * j as usize + b);
                    }
                }
                offsets.push(columns.len());
            }
        }
        let slot = |i: u32, j: u32| -> usize {
            neighbours[i as usize]
                .binary_search(&j)
                .expect("every spring end pair is in the pattern")
        };
        let diagonal_slot = (0..n as u32).map(|i| slot(i, i)).collect();
        let spring_slots = springs
            .ends
            .iter()
            .map(|&[i, j]| (slot(i, j), slot(j, i)))
            .collect();
        let nnz = columns.len();
        let pattern = SparsityPattern::try_from_offsets_and_indices(3 * n, 3 * n, offsets, columns)
            .map_err(|e| Error::LinearAlgebra(format!("implicit Euler pattern: {e}")))?;
        let mut matrix = CsrMatrix::try_from_pattern_and_values(pattern, vec![0.0; nnz])
            .map_err(|e| Error::LinearAlgebra(format!("implicit Euler matrix: {e}")))?;
        // An identity start so the preconditioner can be set up; it is refreshed per solve.
        for i in 0..3 * n {
            let k = row_start[i] + 3 * diagonal_slot_of(&neighbours, i / 3) + i % 3;
            matrix.values_mut()[k] = 1.0;
        }
        let pcg = Pcg::new(&matrix)?;
        let zeros = vec![DVec3::ZERO; n];
        Ok(ImplicitEuler {
            matrix,
            scale: vec![1.0; 3 * n],
            row_start,
            diagonal_slot,
            spring_slots,
            pcg,
            x_trial: zeros.clone(),
            v_new: zeros.clone(),
            force: zeros,
            residual: vec![0.0; 3 * n],
            delta: vec![0.0; 3 * n],
        })
    }

    /// Adds `block` at block position (row particle `i`, block slot `slot`).
    fn add_block(&mut self, i: usize, slot: usize, block: DMat3) {
        let values = self.matrix.values_mut();
        for a in 0..3 {
            let base = self.row_start[3 * i + a] + 3 * slot;
            for b in 0..3 {
                values[base + b] += block.col(b)[a];
            }
        }
    }

    /// Writes `M - h dF/dv - h^2 dF/dx` at the state `(x_trial, v_new)`.
    fn assemble(&mut self, system: &MassSpringSystem, h: f64) {
        self.matrix.values_mut().fill(0.0);
        let w = &system.particles.inv_mass;
        let drag = system.environment.drag;
        let springs = &system.springs;
        for i in 0..system.len() {
            let diagonal = if w[i] > 0.0 {
                DMat3::from_diagonal(DVec3::splat(1.0 / w[i] + h * drag))
            } else {
                DMat3::IDENTITY
            };
            self.add_block(i, self.diagonal_slot[i], diagonal);
        }
        for s in 0..springs.len() {
            let [i, j] = springs.ends[s];
            let (i, j) = (i as usize, j as usize);
            // -h dF_i/dv_i - h^2 dF_i/dx_i; the off-diagonal blocks are its negative.
            let block = -h * springs.damping_block(s, &self.x_trial)
                - h * h * springs.stiffness_block_definite(s, &self.x_trial);
            let (free_i, free_j) = (w[i] > 0.0, w[j] > 0.0);
            if free_i {
                self.add_block(i, self.diagonal_slot[i], block);
            }
            if free_j {
                self.add_block(j, self.diagonal_slot[j], block);
            }
            if free_i && free_j {
                let (sij, sji) = self.spring_slots[s];
                self.add_block(i, sij, -block);
                self.add_block(j, sji, -block);
            }
        }
    }

    /// Replaces `J` by `D J D` with `D = diag(J)^-1/2`, so its diagonal is 1. CG on the
    /// scaled system `(D J D) y = D b`, `dv = D y`, is Jacobi-preconditioned CG on
    /// `J dv = b`; the [`Pcg`] set up once on a unit diagonal then stays valid and no
    /// solve allocates.
    fn scale_to_unit_diagonal(&mut self) {
        let n3 = self.scale.len();
        for k in 0..n3 {
            let slot = self.diagonal_slot[k / 3];
            let d = self.matrix.values()[self.row_start[k] + 3 * slot + k % 3];
            // The matrix is M + PSD terms: d >= m > 0 for free rows, 1 for pinned ones.
            self.scale[k] = 1.0 / d.sqrt();
        }
        let scale = &self.scale;
        let (offsets, columns, values) = self.matrix.csr_data_mut();
        for row in 0..n3 {
            for e in offsets[row]..offsets[row + 1] {
                values[e] *= scale[row] * scale[columns[e]];
            }
        }
    }

    /// `g(v') = M (v' - v) - h F(x + h v', v')` at `v_new`, into `residual`; returns `|g|`.
    fn residual(&mut self, system: &mut MassSpringSystem, h: f64) -> f64 {
        let p = &system.particles;
        for i in 0..p.len() {
            self.x_trial[i] = p.pos[i] + h * self.v_new[i];
        }
        system.forces(&self.x_trial, &self.v_new, &mut self.force);
        let p = &system.particles;
        let mut norm2 = 0.0;
        for i in 0..p.len() {
            let g = if p.inv_mass[i] > 0.0 {
                (self.v_new[i] - p.vel[i]) / p.inv_mass[i] - h * self.force[i]
            } else {
                DVec3::ZERO
            };
            // Newton solves J dv = -g.
            self.residual[3 * i] = -g.x;
            self.residual[3 * i + 1] = -g.y;
            self.residual[3 * i + 2] = -g.z;
            norm2 += g.length_squared();
        }
        norm2.sqrt()
    }

    /// One backward Euler substep of `h`.
    pub(crate) fn substep(
        &mut self,
        system: &mut MassSpringSystem,
        h: f64,
        settings: &MassSpringStepOptions,
    ) -> Result<()> {
        self.v_new.copy_from_slice(&system.particles.vel);
        // Inexact Newton (Dembo, Eisenstat and Steihaug 1982): each linear solve only
        // needs to cut the residual by a fixed factor; the outer iteration still reaches
        // `settings.tolerance`, with a few more, far cheaper, iterations.
        let options = PcgOptions {
            tolerance: settings.tolerance.max(INNER_TOLERANCE),
            max_iterations: MAX_PCG_ITERATIONS,
        };
        let mut first = None;
        for _ in 0..settings.iterations {
            let norm = self.residual(system, h);
            let g0 = *first.get_or_insert(norm);
            if norm == 0.0 || norm <= settings.tolerance * g0 {
                break;
            }
            self.assemble(system, h);
            self.scale_to_unit_diagonal();
            for (r, d) in self.residual.iter_mut().zip(&self.scale) {
                *r *= d;
            }
            self.delta.fill(0.0);
            self.pcg
                .solve(&self.matrix, &self.residual, &mut self.delta, &options)?;
            for i in 0..self.v_new.len() {
                self.v_new[i] += DVec3::new(
                    self.scale[3 * i] * self.delta[3 * i],
                    self.scale[3 * i + 1] * self.delta[3 * i + 1],
                    self.scale[3 * i + 2] * self.delta[3 * i + 2],
                );
            }
        }
        let p = &mut system.particles;
        for i in 0..p.len() {
            p.vel[i] = self.v_new[i];
            p.pos[i] += h * self.v_new[i];
        }
        Ok(())
    }
}

fn diagonal_slot_of(neighbours: &[Vec<u32>], i: usize) -> usize {
    neighbours[i]
        .binary_search(&(i as u32))
        .expect("every particle's own block is in its row")
}
