//! Mass-spring systems and cloth: particles, Hooke springs with damping, gravity, drag
//! and wind, contact with planes, spheres and capsules, pins and animated handles, and
//! seven time integrators on one system model.
//!
//! - [`Particles`]: structure-of-arrays state (`pos`, `prev_pos`, `vel`, `inv_mass`,
//!   inverse mass 0 = pinned), f64 throughout so convergence orders and equilibria can be
//!   checked to tight tolerances.
//! - [`model`]: the spring and constraint models, each defined once (the Hooke spring
//!   with damping and its Jacobians, the XPBD distance constraint), generic over f32 and
//!   f64; every integrator below, the real-time paths and the GPU kernels' CPU twins
//!   evaluate them.
//! - [`Springs`]: Hooke springs, their forces gathered per particle from a CSR
//!   incidence list, their energy and analytic Jacobians.
//! - [`MassSpringSystem`]: particles, springs, [`Environment`] (gravity, drag, wind),
//!   [`Collider`]s and [`Handle`]s; forces, energies and the critical time step.
//! - Builders: [`rope`], [`cloth_grid`], [`cloth_from_mesh`], [`tet_springs`].
//! - [`MassSpringSimulation`]: steps a system with a [`MassSpringIntegrator`] (explicit Euler, symplectic
//!   Euler, Verlet, RK4, implicit Euler, XPBD, projective dynamics), reporting energy
//!   and stopping explicit schemes that blow up with [`crate::Error::Unstable`].
//! - [`realtime`]: f32 stepping paths for real-time cloth, symplectic Euler springs
//!   ([`realtime::ExplicitClothF32`]) and XPBD ([`realtime::XpbdF32`]), checked against
//!   the f64 integrators.
//!
//! ```
//! use sinew_solver::sim::{ClothParams, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions, cloth_grid};
//! let mut cloth = cloth_grid(8, 8, 1.0, 1.0, &ClothParams::default()).unwrap();
//! cloth.particles.pin(0).unwrap();
//! cloth.particles.pin(7).unwrap();
//! let settings = MassSpringStepOptions { dt: 1.0 / 30.0, ..Default::default() };
//! let mut sim = MassSpringSimulation::new(cloth, MassSpringIntegrator::ImplicitEuler, settings).unwrap();
//! let report = sim.step().unwrap();
//! assert!(report.finite && report.energy.kinetic > 0.0);
//! ```

mod builders;
mod contact;
pub mod implicit;
mod integrators;
pub mod model;
mod particles;
pub mod projective;
pub mod realtime;
mod springs;
mod system;
pub mod xpbd;

pub use builders::{
    ClothParams, cloth_from_mesh, cloth_grid, grid_corner, pin_grid_corners, rope, tet_springs,
};
pub use contact::{CONTACT_PASSES, Collider, Shape, resolve_all};
pub use integrators::{
    MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions, MassSpringStepReport,
};
pub use particles::Particles;
pub use springs::{SpringKind, Springs};
pub use system::{Energy, Environment, Handle, HandleTarget, MassSpringSystem};

/// Renamed to [`MassSpringSimulation`].
#[deprecated(since = "0.2.0", note = "renamed to `MassSpringSimulation`")]
pub type Simulator = MassSpringSimulation;

/// Renamed to [`MassSpringStepOptions`].
#[deprecated(since = "0.2.0", note = "renamed to `MassSpringStepOptions`")]
pub type StepSettings = MassSpringStepOptions;

/// Renamed to [`MassSpringStepReport`].
#[deprecated(since = "0.2.0", note = "renamed to `MassSpringStepReport`")]
pub type StepReport = MassSpringStepReport;

/// Renamed to [`MassSpringIntegrator`].
#[deprecated(since = "0.2.0", note = "renamed to `MassSpringIntegrator`")]
pub type Integrator = MassSpringIntegrator;

/// The cloth the unit tests share.
#[cfg(test)]
pub(crate) mod test_cloth {
    use super::{ClothParams, MassSpringSystem, cloth_grid, pin_grid_corners};

    /// The benchmark cloth (`benches/sim.rs`) at `n x n` particles: 1 m square, stiff
    /// stretch springs, light particles, pinned at the two top corners.
    pub(crate) fn hanging(n: usize) -> MassSpringSystem {
        let params = ClothParams {
            stretch: 1000.0,
            shear: 100.0,
            bend: 1.0,
            damping: 0.1,
            mass: 0.01,
        };
        let mut cloth = cloth_grid(n, n, 1.0, 1.0, &params).unwrap();
        pin_grid_corners(&mut cloth, n, n, &["top-left", "top-right"]).unwrap();
        cloth
    }
}
