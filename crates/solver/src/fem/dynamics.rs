//! Time integration of the FEM system.
//!
//! **Implicit Euler** as an optimization (Martin et al. 2011, "Example-based elastic
//! materials"; Gast et al. 2015, "Optimization integrator for large time steps"): the
//! new positions minimize the incremental potential
//!
//! ```text
//! E(x) = 1/(2 h^2) ||x - x_pred||_M^2 + Psi(x),    x_pred = x_n + h v_n,
//! ```
//!
//! (`Psi` includes `-f_ext . x` and the ground), whose stationarity condition
//! `M (x - x_n - h v_n) / h^2 = -dPsi/dx` is exactly backward Euler; then
//! `v_{n+1} = (x - x_n) / h`. Rayleigh damping `-(a M + beta K) v` is the gradient of a
//! dissipation potential evaluated at `v = (x - x_n) / h` (Kane, Marsden, Ortiz and West
//! 2000, "Variational integrators and the Newmark algorithm for conservative and
//! dissipative mechanical systems"; Gast et al. 2015): the mass-proportional part
//! adds `a/(2h) ||x - x_n||_M^2`, which merges with the inertia term into one weight
//! `c = 1/h^2 + a/h` and target `z = (x_pred / h^2 + a x_n / h) / c`; the
//! stiffness-proportional part adds `beta/(2h) (x - x_n)^T K_n (x - x_n)` with `K_n` the
//! definiteness-fixed elastic stiffness at the step's start (assembled once per step, so
//! the term is a convex quadratic: [`StiffnessDamping`]). The minimization runs by Newton
//! ([`FemIntegrator::ImplicitEuler`]) or L-BFGS ([`FemIntegrator::ImplicitEulerLbfgs`]).
//!
//! **Symplectic Euler** ([`FemIntegrator::SymplecticEuler`]): `v += h M^-1 f(x)`, `x += h v`
//! (with the damping force at `v_n`: mass-proportional implicitly, `-beta K_n v_n`
//! explicitly), for comparison (conditionally stable: `h` below about the shortest
//! element's wave transit time).
//!
//! **Static** ([`FemIntegrator::Static`]): every step solves the equilibrium `dPsi/dx = 0`
//! by Newton, starting from the current positions; velocities stay zero.

use glam::DVec3;

use super::solve::{Lbfgs, LbfgsOptions, Newton, NewtonOptions, SolveReport};
use super::system::{FemSystem, Inertia, StiffnessDamping};
use crate::error::{Error, Result};

/// How [`FemSimulation::step`] advances.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FemIntegrator {
    /// Static equilibrium by Newton, once per step.
    Static,
    /// Implicit Euler, inner solve by Newton.
    ImplicitEuler,
    /// Implicit Euler, inner solve by L-BFGS.
    ImplicitEulerLbfgs,
    /// Explicit symplectic Euler.
    SymplecticEuler,
}

impl FemIntegrator {
    /// Parses the scene names `static`, `implicit-euler`, `lbfgs`, `explicit`; errors
    /// name `field`.
    pub fn parse(name: &str, field: &'static str) -> Result<Self> {
        match name {
            "static" => Ok(FemIntegrator::Static),
            "implicit-euler" | "implicit_euler" => Ok(FemIntegrator::ImplicitEuler),
            "lbfgs" | "l-bfgs" => Ok(FemIntegrator::ImplicitEulerLbfgs),
            "explicit" | "symplectic-euler" => Ok(FemIntegrator::SymplecticEuler),
            other => Err(Error::InvalidParameter {
                name: field,
                message: format!(
                    "unknown integrator `{other}`; expected static, implicit-euler, lbfgs or explicit"
                ),
            }),
        }
    }
}

/// Options of [`FemSimulation::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FemStepOptions {
    /// Time step (s).
    pub dt: f64,
    /// Mass-proportional Rayleigh damping `a` (1/s).
    pub damping: f64,
    /// Stiffness-proportional Rayleigh damping `beta` (s): the damping force
    /// `-beta K v`, which damps the fast (stiff) modes most. Costs an assembly of the
    /// elastic stiffness per step.
    pub stiffness_damping: f64,
    /// Newton options (static and implicit Euler).
    pub newton: NewtonOptions,
    /// L-BFGS options.
    pub lbfgs: LbfgsOptions,
}

impl Default for FemStepOptions {
    fn default() -> Self {
        FemStepOptions {
            dt: 0.01,
            damping: 0.0,
            stiffness_damping: 0.0,
            newton: NewtonOptions::default(),
            lbfgs: LbfgsOptions::default(),
        }
    }
}

/// What one step did.
pub type FemStepReport = SolveReport;

/// A time-stepped FEM body: state, integrator and its solver, all preallocated.
#[derive(Debug)]
pub struct FemSimulation {
    system: FemSystem,
    integrator: FemIntegrator,
    options: FemStepOptions,
    positions: Vec<DVec3>,
    velocities: Vec<DVec3>,
    start: Vec<DVec3>,
    target: Vec<DVec3>,
    force: Vec<DVec3>,
    /// `K_n` of the stiffness damping, on the Hessian pattern (empty without it).
    stiffness: Vec<f64>,
    newton: Option<Newton>,
    lbfgs: Option<Lbfgs>,
    time: f64,
}

impl FemSimulation {
    /// A simulation starting at rest in the rest shape, the fixed nodes included: the
    /// first step moves them to their prescribed positions (for the Newton and L-BFGS
    /// integrators along the load path of [`super::continuation`], which carries the free
    /// nodes with them). Errors name `dt`, `damping` or `stiffness_damping`.
    pub fn new(
        mut system: FemSystem,
        integrator: FemIntegrator,
        options: FemStepOptions,
    ) -> Result<Self> {
        if !(options.dt.is_finite() && options.dt > 0.0) {
            return Err(Error::invalid_parameter(
                "dt",
                format!("the time step must be positive, got {}", options.dt),
            ));
        }
        if !(options.damping.is_finite() && options.damping >= 0.0) {
            return Err(Error::invalid_parameter(
                "damping",
                "damping must be finite and non-negative",
            ));
        }
        if !(options.stiffness_damping.is_finite() && options.stiffness_damping >= 0.0) {
            return Err(Error::invalid_parameter(
                "stiffness_damping",
                "stiffness damping must be finite and non-negative",
            ));
        }
        let n = system.node_count();
        let weight = 1.0 / (options.dt * options.dt) + options.damping / options.dt;
        let newton = match integrator {
            FemIntegrator::Static | FemIntegrator::ImplicitEuler => {
                Some(Newton::new(&system, options.newton)?)
            }
            _ => None,
        };
        let lbfgs = match integrator {
            FemIntegrator::ImplicitEulerLbfgs => Some(Lbfgs::for_time_step(
                &mut system,
                weight,
                options.stiffness_damping / options.dt,
                options.lbfgs,
            )?),
            _ => None,
        };
        // The fixed nodes start at rest too: the first step carries them to their
        // targets along the solver's load path (the targets applied to the rest shape
        // alone can invert the elements next to a moved band).
        let positions = system.rest_positions().to_vec();
        Ok(FemSimulation {
            system,
            integrator,
            options,
            positions,
            velocities: vec![DVec3::ZERO; n],
            start: vec![DVec3::ZERO; n],
            target: vec![DVec3::ZERO; n],
            force: vec![DVec3::ZERO; n],
            stiffness: Vec::new(),
            newton,
            lbfgs,
            time: 0.0,
        })
    }

    /// The system.
    pub fn system(&self) -> &FemSystem {
        &self.system
    }

    /// The system, mutable (to move Dirichlet targets between steps: the next step
    /// reaches the new targets from the old ones along the solver's load path, so a
    /// target that jumps within one step does not invert the elements next to it).
    pub fn system_mut(&mut self) -> &mut FemSystem {
        &mut self.system
    }

    /// Node positions.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// Node positions, mutable (initial conditions).
    pub fn positions_mut(&mut self) -> &mut [DVec3] {
        &mut self.positions
    }

    /// Node velocities.
    pub fn velocities(&self) -> &[DVec3] {
        &self.velocities
    }

    /// Node velocities, mutable (initial conditions).
    pub fn velocities_mut(&mut self) -> &mut [DVec3] {
        &mut self.velocities
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The integrator.
    pub fn integrator(&self) -> FemIntegrator {
        self.integrator
    }

    /// The step options.
    pub fn options(&self) -> &FemStepOptions {
        &self.options
    }

    /// The Newton solver, when the integrator uses one.
    pub fn newton_mut(&mut self) -> Option<&mut Newton> {
        self.newton.as_mut()
    }

    /// The L-BFGS solver, when the integrator uses one.
    pub fn lbfgs_mut(&mut self) -> Option<&mut Lbfgs> {
        self.lbfgs.as_mut()
    }

    /// Kinetic energy `1/2 sum m |v|^2`.
    pub fn kinetic_energy(&self) -> f64 {
        self.velocities
            .iter()
            .zip(self.system.masses())
            .map(|(v, m)| 0.5 * m * v.length_squared())
            .sum()
    }

    /// Potential energy: elastic + gravity + ground (`+inf` where undefined).
    pub fn potential_energy(&self) -> Result<f64> {
        self.system.objective(&self.positions, None)
    }

    /// Advances one time step `dt`. A non-finite state is an error
    /// ([`Error::NonFiniteState`]), never returned silently.
    pub fn step(&mut self) -> Result<FemStepReport> {
        let h = self.options.dt;
        let a = self.options.damping;
        let report = match self.integrator {
            FemIntegrator::Static => {
                let newton = self
                    .newton
                    .as_mut()
                    .ok_or_else(|| Error::LinearAlgebra("no Newton solver".into()))?;
                let r = newton.minimize(&mut self.system, &mut self.positions, None)?;
                self.velocities.fill(DVec3::ZERO);
                r
            }
            FemIntegrator::ImplicitEuler | FemIntegrator::ImplicitEulerLbfgs => {
                self.start.copy_from_slice(&self.positions);
                let weight = 1.0 / (h * h) + a / h;
                for v in 0..self.positions.len() {
                    let predicted = self.start[v] + h * self.velocities[v];
                    self.target[v] = (predicted / (h * h) + self.start[v] * (a / h)) / weight;
                }
                let beta = self.options.stiffness_damping;
                if beta > 0.0 {
                    self.system
                        .stiffness_values(&self.start, &mut self.stiffness)?;
                }
                let inertia = Inertia {
                    target: &self.target,
                    weight,
                    damping: (beta > 0.0).then_some(StiffnessDamping {
                        stiffness: &self.stiffness,
                        start: &self.start,
                        weight: beta / h,
                    }),
                };
                let r = match self.integrator {
                    FemIntegrator::ImplicitEuler => self
                        .newton
                        .as_mut()
                        .ok_or_else(|| Error::LinearAlgebra("no Newton solver".into()))?
                        .minimize(&mut self.system, &mut self.positions, Some(&inertia))?,
                    _ => self
                        .lbfgs
                        .as_mut()
                        .ok_or_else(|| Error::LinearAlgebra("no L-BFGS solver".into()))?
                        .minimize(&mut self.system, &mut self.positions, Some(&inertia))?,
                };
                for v in 0..self.positions.len() {
                    self.velocities[v] = if self.system.is_fixed(v) {
                        DVec3::ZERO
                    } else {
                        (self.positions[v] - self.start[v]) / h
                    };
                }
                r
            }
            FemIntegrator::SymplecticEuler => {
                let energy = self
                    .system
                    .gradient(&self.positions, None, &mut self.force)?;
                let beta = self.options.stiffness_damping;
                if beta > 0.0 {
                    // The damping force -beta K_n v_n joins the gradient as +beta K_n v_n
                    // (the stiffness damping's gradient at `x - start = v`).
                    self.system
                        .stiffness_values(&self.positions, &mut self.stiffness)?;
                    self.target.fill(DVec3::ZERO);
                    let damping = StiffnessDamping {
                        stiffness: &self.stiffness,
                        start: &self.target,
                        weight: beta,
                    };
                    self.system
                        .add_damping(&self.velocities, &damping, &mut self.force);
                }
                let masses = self.system.masses();
                for v in 0..self.positions.len() {
                    if self.system.is_fixed(v) || masses[v] <= 0.0 {
                        self.velocities[v] = DVec3::ZERO;
                        continue;
                    }
                    self.velocities[v] =
                        (self.velocities[v] - h * self.force[v] / masses[v]) / (1.0 + a * h);
                    self.positions[v] += h * self.velocities[v];
                }
                self.system.apply_fixed(&mut self.positions);
                SolveReport {
                    converged: true,
                    energy,
                    load_steps: 1,
                    ..SolveReport::default()
                }
            }
        };
        for (what, values) in [
            ("positions", &self.positions),
            ("velocities", &self.velocities),
        ] {
            if let Some(node) = values.iter().position(|p| !p.is_finite()) {
                return Err(Error::NonFiniteState { what, node });
            }
        }
        self.time += h;
        Ok(report)
    }
}

/// Renamed to [`FemSimulation`].
#[deprecated(since = "0.2.0", note = "renamed to `FemSimulation`")]
pub type Simulation = FemSimulation;

/// Renamed to [`FemStepOptions`].
#[deprecated(since = "0.2.0", note = "renamed to `FemStepOptions`")]
pub type SimulationOptions = FemStepOptions;

/// Renamed to [`FemStepReport`].
#[deprecated(since = "0.2.0", note = "renamed to `FemStepReport`")]
pub type StepReport = FemStepReport;

/// Renamed to [`FemIntegrator`].
#[deprecated(since = "0.2.0", note = "renamed to `FemIntegrator`")]
pub type Integrator = FemIntegrator;
