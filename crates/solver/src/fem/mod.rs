//! Hyperelastic finite elements on linear tetrahedra.
//!
//! - [`material`]: Lamé parameters from Young's modulus and Poisson's ratio, model names,
//!   and [`Material`], the model chosen at run time.
//! - [`energy`]: the energy densities `psi(F)` with their stress `P(F)`, tangent `dP/dF`
//!   and definiteness-fixed tangent (linear, fixed corotated, StVK, Neo-Hookean, Stable
//!   Neo-Hookean and its simple variant).
//! - [`element`]: rest data of linear tetrahedra (`Dm^-1`, volumes, shape gradients).
//! - [`system`]: assembly of energy, forces and the sparse Hessian on a fixed pattern,
//!   lumped masses, gravity, ground contact, Dirichlet conditions; measures of a
//!   deformed state (`det F` and Green strain per element or vertex, mean displacements).
//! - [`solve`]: Newton's method with an Armijo line search and L-BFGS with a prefactored
//!   initial Hessian (Liu, Bouaziz and Kavan 2017).
//! - [`extension`]: the linear-elastic extension of a prescribed boundary displacement
//!   to the free nodes (prefactored once per fixed set).
//! - [`continuation`]: the load path of a solve whose Dirichlet targets moved: the
//!   extension as initial guess, load steps by bisection where it is infeasible.
//! - [`dynamics`]: implicit Euler as minimization of the incremental potential, and
//!   symplectic Euler for comparison.
//! - [`bar`]: the 1D bar (linear and nonlinear) with its closed-form and quadrature
//!   reference solutions, the max and L2 errors of a FEM solution against them,
//!   convergence studies with observed orders, and the Euler-Bernoulli cantilever.

pub mod bar;
pub mod continuation;
pub mod dynamics;
pub mod element;
pub mod energy;
pub mod extension;
pub mod material;
pub mod solve;
pub mod system;

pub use continuation::LoadPathOptions;
pub use dynamics::{FemIntegrator, FemSimulation, FemStepOptions, FemStepReport};
pub use element::TetElements;
pub use energy::{
    Evaluation, FixedCorotated, Hyperelastic, LinearElastic, Mat9, NeoHookean, StVenantKirchhoff,
    StableNeoHookean, StableNeoHookeanSimple, Undefined,
};
pub use extension::ElasticExtension;
pub use material::{Lame, Material, Model};
pub use solve::{Lbfgs, LbfgsOptions, Newton, NewtonOptions, SolveReport};
pub use system::{FemParams, FemSystem, Fixed, Ground, Inertia, StiffnessDamping, StrainStats};

// The old names, kept for one release: the deprecated aliases of `dynamics`, re-exported
// (the aliases carry the deprecation, so users of these paths are warned too).
#[allow(deprecated)]
pub use dynamics::{Integrator, Simulation, SimulationOptions, StepReport};

#[cfg(test)]
mod tests;
