//! Projective dynamics for mass-spring systems: the local-global solver of Liu, Bargteil,
//! O'Brien and Kavan 2013 ("Fast simulation of mass-spring systems"), the spring case of
//! Bouaziz, Martin, Liu, Kavan and Pauly 2014 ("Projective dynamics").
//!
//! Backward Euler's positions minimize the incremental potential
//!
//! ```text
//! 1/(2 h^2) |x - y|_M^2 + sum_s 1/2 k_s |x_i - x_j - d_s|^2
//!                       + sum_s c_s/(2h) |(x_i - x_j) - (x^n_i - x^n_j)|^2,
//! y = x^n + h v^n + h^2 M^-1 F_ext,
//! ```
//!
//! over the positions `x` and the auxiliary spring vectors `d_s` with `|d_s| = L_s`
//! (minimizing over `d_s` first gives back the spring energy `1/2 k (l - L)^2`). The last
//! term is the damping: it resists the relative velocity of the ends (in all directions,
//! unlike the spring-axis damping of the explicit schemes) and keeps the matrix constant.
//! Alternate:
//!
//! - **local**: `d_s = L_s (x_i - x_j) / |x_i - x_j|`, per spring;
//! - **global**: `(M/h^2 + sum_s (k_s + c_s/h) A_s A_s^T) x = M y/h^2
//!   + sum_s A_s (k_s d_s + c_s/h (x^n_i - x^n_j))`, with `A_s = e_i - e_j`.
//!
//! The global matrix depends only on the topology, masses and `h`: it is factorized once
//! (pinned particles eliminated as known values, [`crate::linalg::FixedSolver`]) and each
//! iteration is one pair of triangular sweeps over the three coordinates at once.

use glam::DVec3;
use nalgebra_sparse::{CooMatrix, CsrMatrix};
use rayon::prelude::*;

use super::integrators::StepSettings;
use super::system::MassSpringSystem;
use crate::error::Result;
use crate::linalg::{CholeskyOptions, FixedSolver, NullSpace};

/// The prefactored global step and work arrays.
#[derive(Debug)]
pub struct Projective {
    solver: FixedSolver,
    h: f64,
    pinned: Vec<usize>,
    known_values: Vec<DVec3>,
    y: Vec<DVec3>,
    rhs: Vec<DVec3>,
    x: Vec<DVec3>,
    /// `M y / h^2` of the current substep.
    inertia: Vec<DVec3>,
    /// Per-spring `k_s d_s + c_s/h (x^n_i - x^n_j)` of the current iteration.
    terms: Vec<DVec3>,
}

/// Items per parallel task; below twice this, serial.
const ITEMS_PER_TASK: usize = 4096;

/// `out[k] = value(k)`, in parallel blocks for long arrays.
fn fill_parallel(out: &mut [DVec3], value: impl Fn(usize) -> DVec3 + Sync) {
    if out.len() >= 2 * ITEMS_PER_TASK {
        out.par_chunks_mut(ITEMS_PER_TASK)
            .enumerate()
            .for_each(|(c, chunk)| {
                let first = c * ITEMS_PER_TASK;
                for (k, o) in chunk.iter_mut().enumerate() {
                    *o = value(first + k);
                }
            });
    } else {
        for (k, o) in out.iter_mut().enumerate() {
            *o = value(k);
        }
    }
}

impl Projective {
    /// Assembles and factorizes the global matrix of `system` for substeps of `h`.
    pub fn new(system: &MassSpringSystem, h: f64) -> Result<Self> {
        let n = system.len();
        let w = &system.particles.inv_mass;
        let springs = &system.springs;
        let mut coo = CooMatrix::new(n, n);
        for i in 0..n {
            coo.push(
                i,
                i,
                if w[i] > 0.0 {
                    1.0 / (w[i] * h * h)
                } else {
                    1.0
                },
            );
        }
        for s in 0..springs.len() {
            let [i, j] = springs.ends[s];
            let (i, j) = (i as usize, j as usize);
            let k = springs.stiffness[s] + springs.damping[s] / h;
            coo.push(i, i, k);
            coo.push(j, j, k);
            coo.push(i, j, -k);
            coo.push(j, i, -k);
        }
        let a = CsrMatrix::from(&coo);
        let pinned: Vec<usize> = (0..n).filter(|&i| w[i] == 0.0).collect();
        let solver = FixedSolver::with_options(
            &a,
            &pinned,
            NullSpace::Definite,
            // Sequential sweeps: one global solve is short, and a per-iteration thread
            // hand-off costs more than it saves on a small, shared machine.
            &CholeskyOptions {
                solve_threads: 1,
                ..CholeskyOptions::default()
            },
        )?;
        let zeros = vec![DVec3::ZERO; n];
        Ok(Projective {
            solver,
            h,
            known_values: vec![DVec3::ZERO; pinned.len()],
            pinned,
            y: zeros.clone(),
            rhs: zeros.clone(),
            inertia: zeros.clone(),
            terms: vec![DVec3::ZERO; springs.len()],
            x: zeros,
        })
    }

    /// Nonzeros of the Cholesky factor of the global matrix.
    pub fn factor_nnz(&self) -> usize {
        self.solver.cholesky().factor_nnz()
    }

    /// The substep the matrix was factorized for.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// One projective-dynamics substep with `settings.iterations` local-global
    /// iterations.
    pub(crate) fn substep(
        &mut self,
        system: &mut MassSpringSystem,
        h: f64,
        settings: &StepSettings,
    ) -> Result<()> {
        debug_assert!((h - self.h).abs() <= 1e-12 * self.h);
        let env = system.environment;
        let p = &system.particles;
        let n = p.len();
        for i in 0..n {
            let w = p.inv_mass[i];
            let a = if w > 0.0 {
                env.gravity - env.drag * w * (p.vel[i] - env.wind)
            } else {
                DVec3::ZERO
            };
            self.y[i] = p.pos[i] + h * p.vel[i] + h * h * a;
        }
        for (k, &i) in self.pinned.iter().enumerate() {
            self.known_values[k] = self.y[i];
        }
        self.x.copy_from_slice(&self.y);
        let springs = &system.springs;
        let inv_h2 = 1.0 / (h * h);
        for (i, m) in self.inertia.iter_mut().enumerate() {
            let w = p.inv_mass[i];
            *m = if w > 0.0 {
                self.y[i] * (inv_h2 / w)
            } else {
                DVec3::ZERO
            };
        }
        for _ in 0..settings.iterations {
            // Local step per spring (in parallel), then each particle gathers its springs.
            let x = &self.x;
            let term = |s: usize| -> DVec3 {
                let [i, j] = springs.ends[s];
                let (i, j) = (i as usize, j as usize);
                let e = x[i] - x[j];
                let l = e.length();
                let d = if l > 0.0 {
                    e * (springs.rest[s] / l)
                } else {
                    DVec3::ZERO
                };
                springs.stiffness[s] * d + springs.damping[s] / h * (p.pos[i] - p.pos[j])
            };
            fill_parallel(&mut self.terms, term);
            let terms = &self.terms;
            let inertia = &self.inertia;
            fill_parallel(&mut self.rhs, |i| {
                let mut sum = inertia[i];
                for &(s, sign) in springs.incident(i) {
                    sum += sign * terms[s as usize];
                }
                sum
            });
            self.solver
                .solve_vec3(Some(&self.rhs), &self.known_values, &mut self.x)?;
        }
        let p = &mut system.particles;
        for i in 0..n {
            p.vel[i] = (self.x[i] - p.pos[i]) / h;
            p.pos[i] = self.x[i];
        }
        Ok(())
    }
}
