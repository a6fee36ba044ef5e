//! Inverse kinematics on joint chains, and a procedural walk cycle that uses it.
//!
//! - [`chain`]: [`Chain`], joints with rest offsets and rotations, hinge and ball joints
//!   with per-angle limits, effectors, forward kinematics and the Jacobian; built by hand
//!   or from a [`sinew_geometry::Skeleton`] path. All IK math is f64 (`DVec3`, `DQuat`).
//! - [`two_bone`]: analytic two-bone IK with a pole vector (law of cosines, evaluated in
//!   Kahan's stable form).
//! - [`ccd`]: cyclic coordinate descent (Wang and Chen 1991; Welman 1993).
//! - [`fabrik`]: forward and backward reaching IK (Aristidou and Lasenby 2011).
//! - [`jacobian`]: damped least squares / Levenberg-Marquardt on the chain Jacobian
//!   (Buss 2004; Nakamura and Hanafusa 1986; Wampler 1986), with limits, adaptive damping,
//!   several weighted effectors, and Newton steps (the full Hessian) where the target is
//!   out of reach.
//! - [`walk`]: a procedural walk from hip, knee and ankle angle curves on a generated
//!   biped, with the stance foot planted by two-bone IK.
//!
//! Every solver is built once for a chain (preallocating its workspace) and then called
//! per frame without allocating, warm-started from the chain's current angles. Every
//! solve returns an [`IkStatus`]: converged, or unreachable with the closest pose the
//! solver found left in the chain, with the iteration count and the residual.

pub mod ccd;
pub mod chain;
pub mod fabrik;
pub mod jacobian;
pub mod two_bone;
pub mod walk;

pub use ccd::CcdSolver;
pub use chain::{Chain, Effector, Frame, JointKind, JointSpec, Limit};
pub use fabrik::FabrikSolver;
pub use jacobian::{DlsParams, DlsSolver, DlsStep};
pub use two_bone::{TwoBoneIk, TwoBonePositions, two_bone_positions};

use glam::DVec3;

use crate::error::{Error, Result};

/// The outcome of a solve. In both cases the chain holds the pose the solver ended with
/// (for [`IkStatus::Unreachable`], the closest one it found).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IkStatus {
    /// The residual fell to the tolerance.
    Converged {
        /// Iterations used (1 for the analytic two-bone solver).
        iterations: usize,
        /// Final residual (metres; see each solver for its definition).
        residual: f64,
    },
    /// The target is out of reach, or the budget ran out, or the solver stalled at a
    /// local minimum above the tolerance.
    Unreachable {
        /// Iterations used.
        iterations: usize,
        /// Final residual (metres).
        residual: f64,
    },
}

impl IkStatus {
    /// Whether the solve converged.
    pub fn is_converged(&self) -> bool {
        matches!(self, IkStatus::Converged { .. })
    }

    /// Iterations used.
    pub fn iterations(&self) -> usize {
        match *self {
            IkStatus::Converged { iterations, .. } | IkStatus::Unreachable { iterations, .. } => {
                iterations
            }
        }
    }

    /// Final residual (metres).
    pub fn residual(&self) -> f64 {
        match *self {
            IkStatus::Converged { residual, .. } | IkStatus::Unreachable { residual, .. } => {
                residual
            }
        }
    }

    pub(crate) fn from_residual(residual: f64, tolerance: f64, iterations: usize) -> IkStatus {
        if residual <= tolerance {
            IkStatus::Converged {
                iterations,
                residual,
            }
        } else {
            IkStatus::Unreachable {
                iterations,
                residual,
            }
        }
    }
}

/// Stopping rule of the iterative position solvers ([`CcdSolver`], [`FabrikSolver`]) and
/// the tolerance of [`TwoBoneIk`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkParams {
    /// Converged when the effector is within this distance of its target (metres, > 0).
    pub tolerance: f64,
    /// Iteration budget (sweeps over the chain; >= 1).
    pub max_iterations: usize,
}

impl Default for IkParams {
    fn default() -> Self {
        IkParams {
            tolerance: 1e-6,
            max_iterations: 100,
        }
    }
}

impl IkParams {
    pub(crate) fn check(&self) -> Result<()> {
        check_tolerance(self.tolerance)?;
        if self.max_iterations == 0 {
            return Err(Error::invalid_parameter(
                "max_iterations",
                "the iteration budget must be at least 1",
            ));
        }
        Ok(())
    }
}

pub(crate) fn check_tolerance(tolerance: f64) -> Result<()> {
    if !(tolerance > 0.0 && tolerance.is_finite()) {
        return Err(Error::invalid_parameter(
            "tolerance",
            format!("must be positive and finite (got {tolerance})"),
        ));
    }
    Ok(())
}

pub(crate) fn check_point(p: DVec3, what: &'static str, index: usize) -> Result<()> {
    if p.is_finite() {
        Ok(())
    } else {
        Err(Error::NonFinite { what, index })
    }
}

pub(crate) fn check_effector(chain: &Chain, effector: usize) -> Result<()> {
    if effector >= chain.effector_count() {
        return Err(Error::invalid_parameter(
            "effector",
            format!(
                "effector {effector} does not exist (the chain has {})",
                chain.effector_count()
            ),
        ));
    }
    Ok(())
}

/// A target of [`DlsSolver`]: where an effector should go and how much it counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Target position (metres, world frame).
    pub position: DVec3,
    /// Weight `w >= 0` of the effector's squared error; 0 ignores the effector.
    pub weight: f64,
}

impl Target {
    /// A target of weight 1.
    pub fn new(position: DVec3) -> Self {
        Target {
            position,
            weight: 1.0,
        }
    }

    /// A target with a weight.
    pub fn weighted(position: DVec3, weight: f64) -> Self {
        Target { position, weight }
    }
}
