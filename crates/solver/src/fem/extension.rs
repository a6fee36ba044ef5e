//! The linear-elastic extension of a prescribed boundary displacement to the free nodes:
//! the initial guess that carries the interior along when Dirichlet targets move.
//!
//! Given the displacement `d_c` of the fixed (Dirichlet) degrees of freedom, the extension
//! `u` minimizes the linearized elastic energy at the rest shape with `u_c = d_c`:
//!
//! ```text
//! u = argmin 1/2 u^T K u   subject to  u_c = d_c,     i.e.   K_ff u_f = -K_fc d_c,
//! ```
//!
//! with `K = d^2 Psi / dx^2 (X)` the rest stiffness of the system's own material (for every
//! model here the linear-elastic stiffness with the material's Lamé parameters at rest).
//! This is the pseudo-solid ("elastic") mesh motion of moving-boundary finite elements
//! (Johnson and Tezduyar 1994, "Mesh update strategies in parallel finite element
//! computations of flow problems with moving boundaries and interfaces"; Stein, Tezduyar
//! and Benney 2003), the vector analogue of the harmonic extension `L u_f = -L_fc d_c`
//! (which minimizes the Dirichlet energy instead of the elastic one). A displacement that
//! is affine on the boundary (a uniform stretch, a rigid motion of the whole boundary)
//! is extended affinely, so every element keeps its orientation where the boundary's does;
//! a sliver next to a jumping band is carried with its neighbours instead of being
//! crushed by them.
//!
//! `K_ff` depends only on the rest shape, the material and which nodes are fixed, so it is
//! factorized once (the free block of [`FixedSolver`], sparse Cholesky) and every
//! extension afterwards costs one sparse product with `K_fc` and two triangular sweeps,
//! allocating nothing. A free block that is only semi-definite (a body held at one node, a
//! part with no fixed node) is shifted by `1e-10` of the largest diagonal entry so that it
//! factorizes; the rigid motions it leaves free are then set by the shift (and a part with
//! no fixed node, whose right-hand side is zero, does not move).

use glam::DVec3;

use super::system::FemSystem;
use crate::error::{Error, Result};
use crate::linalg::{CholeskyOptions, FixedSolver, NullSpace};

/// The prefactored linear-elastic extension of Dirichlet displacements of one system (its
/// rest shape, material and fixed set); see the module documentation.
#[derive(Debug)]
pub struct ElasticExtension {
    /// The system's layout stamp this extension was built for.
    layout: u64,
    /// `None` when no degree of freedom is free.
    solver: Option<FixedSolver>,
    /// The fixed nodes, in ascending order (each once).
    fixed: Vec<usize>,
    known_values: Vec<f64>,
    /// The rest stiffness `K` (no shift, no Dirichlet rows), for the reaction force.
    stiffness: nalgebra_sparse::CsrMatrix<f64>,
}

impl ElasticExtension {
    /// Assembles the rest stiffness of `system` and factorizes its free block. Overwrites
    /// the system's assembled Hessian values (the next assembly rebuilds them).
    pub fn new(system: &mut FemSystem) -> Result<Self> {
        let n = system.node_count();
        let fixed: Vec<usize> = (0..n).filter(|&v| system.is_fixed(v)).collect();
        let known: Vec<usize> = fixed
            .iter()
            .flat_map(|&v| [3 * v, 3 * v + 1, 3 * v + 2])
            .collect();
        let rest = system.rest_positions().to_vec();
        let mut stiffness = Vec::new();
        system.stiffness_values(&rest, &mut stiffness)?;
        let unshifted = system.hessian_matrix().clone();
        let solver = if fixed.len() == n {
            None
        } else {
            let mut k = unshifted.clone();
            let options = CholeskyOptions::default();
            match FixedSolver::with_options(&k, &known, NullSpace::Definite, &options) {
                Ok(s) => Some(s),
                Err(Error::NotPositiveDefinite { .. }) => {
                    let diagonal = system.diagonal_indices();
                    let scale = diagonal
                        .iter()
                        .map(|&i| stiffness[i].abs())
                        .fold(0.0, f64::max)
                        .max(f64::MIN_POSITIVE);
                    let values = k.values_mut();
                    for &i in diagonal {
                        values[i] += 1e-10 * scale;
                    }
                    Some(FixedSolver::with_options(
                        &k,
                        &known,
                        NullSpace::Definite,
                        &options,
                    )?)
                }
                Err(e) => return Err(e),
            }
        };
        Ok(ElasticExtension {
            layout: system.layout(),
            solver,
            known_values: vec![0.0; known.len()],
            fixed,
            stiffness: unshifted,
        })
    }

    /// Whether this extension was built for `system` (or a clone of it).
    pub fn fits(&self, system: &FemSystem) -> bool {
        self.layout == system.layout()
    }

    /// The norm of the linearized reaction `(K u)_c` at the fixed nodes of the
    /// displacement `u` (one entry per node): the force that holds the boundary where `u`
    /// puts it, to first order (N). Allocation-free.
    pub fn reaction_norm(&self, u: &[DVec3]) -> Result<f64> {
        let n = self.stiffness.nrows() / 3;
        if u.len() != n {
            return Err(Error::DimensionMismatch {
                what: "displacement",
                expected: n,
                got: u.len(),
            });
        }
        let flat: &[f64] = bytemuck::cast_slice(u);
        let (offsets, columns, values) = self.stiffness.csr_data();
        let mut sum = 0.0;
        for &v in &self.fixed {
            for row in 3 * v..3 * v + 3 {
                let ku: f64 = (offsets[row]..offsets[row + 1])
                    .map(|k| values[k] * flat[columns[k]])
                    .sum();
                sum += ku * ku;
            }
        }
        Ok(sum.sqrt())
    }

    /// Writes to `out` (one entry per node) the extension `u` of the displacement that
    /// `jump` (one entry per node) prescribes at the fixed nodes: `u_c = jump_c` there and
    /// `K_ff u_f = -K_fc jump_c` at the free nodes. The free entries of `jump` are
    /// ignored. Allocation-free.
    pub fn extend(&mut self, jump: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        if jump.len() != out.len() {
            return Err(Error::DimensionMismatch {
                what: "extension output",
                expected: jump.len(),
                got: out.len(),
            });
        }
        for (slot, &v) in self.fixed.iter().enumerate() {
            let d = jump.get(v).copied().ok_or(Error::DimensionMismatch {
                what: "prescribed displacement",
                expected: v + 1,
                got: jump.len(),
            })?;
            self.known_values[3 * slot..3 * slot + 3].copy_from_slice(&d.to_array());
        }
        match self.solver.as_mut() {
            Some(solver) => {
                solver.solve_scalar(None, &self.known_values, bytemuck::cast_slice_mut(out))
            }
            None => {
                out.copy_from_slice(jump);
                Ok(())
            }
        }
    }
}
