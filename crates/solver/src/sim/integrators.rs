//! Time integration: seven schemes on one [`MassSpringSystem`], selected by
//! [`MassSpringIntegrator`], stepped by a [`MassSpringSimulation`].
//!
//! With `a(x, v) = M^-1 F(x, v)` and a (sub)step `h`:
//!
//! - **explicit (forward) Euler**: `x' = x + h v`, `v' = v + h a(x, v)`. First order;
//!   on an undamped oscillator it gains energy every step (amplification
//!   `|1 + i omega h| > 1`).
//! - **symplectic (semi-implicit) Euler**: `v' = v + h a(x, v)`, `x' = x + h v'`. First
//!   order, symplectic: energy stays bounded (oscillates by `O(h)`) for `h < 2/omega`.
//! - **position Verlet** (Stormer-Verlet in drift-kick-drift form):
//!   `x* = x + h/2 v`, `v' = v + h a(x*, v)`, `x' = x* + h/2 v'`. Second order,
//!   symplectic, time-reversible, one force evaluation per step (Hairer, Lubich and
//!   Wanner 2003, "Geometric numerical integration illustrated by the Stormer-Verlet
//!   method").
//! - **RK4**: the classical fourth-order Runge-Kutta method on `(x, v)`.
//! - **implicit (backward) Euler**: `v' = v + h a(x + h v', v')`, solved by Newton with
//!   PCG on the force Jacobians (Baraff and Witkin 1998); see [`super::implicit`].
//! - **XPBD**: position-based distance constraints with compliance `1/k`, substeps
//!   (Macklin, Muller and Chentanez 2016; Macklin et al. 2019); see [`super::xpbd`].
//! - **projective dynamics**: the local-global solve of fast mass-spring systems with a
//!   prefactored global matrix (Liu et al. 2013; Bouaziz et al. 2014); see
//!   [`super::projective`].
//!
//! Every step reports the kinetic, potential and total energy. The four explicit
//! schemes watch for blow-up: a non-finite state, or a total energy that has moved away
//! from its initial value by more than [`MassSpringStepOptions::blowup_factor`] times the system's
//! energy scale, stops the run with [`Error::Unstable`], which names the estimated
//! critical time step `2 / omega_max` ([`MassSpringSystem::critical_time_step`]).

use glam::DVec3;

use super::implicit::ImplicitEuler;
use super::projective::Projective;
use super::system::{Energy, MassSpringSystem};
use super::xpbd::Xpbd;
use crate::error::{Error, Result};

/// A time-integration scheme (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MassSpringIntegrator {
    /// Forward Euler.
    ExplicitEuler,
    /// Semi-implicit (symplectic) Euler.
    SymplecticEuler,
    /// Position (Stormer-) Verlet.
    Verlet,
    /// Classical Runge-Kutta of order 4.
    Rk4,
    /// Backward Euler, Newton + PCG.
    ImplicitEuler,
    /// Extended position-based dynamics.
    Xpbd,
    /// Projective dynamics (local-global, prefactored).
    Projective,
}

impl MassSpringIntegrator {
    /// Every scheme, in the order of the module documentation.
    pub const ALL: [MassSpringIntegrator; 7] = [
        MassSpringIntegrator::ExplicitEuler,
        MassSpringIntegrator::SymplecticEuler,
        MassSpringIntegrator::Verlet,
        MassSpringIntegrator::Rk4,
        MassSpringIntegrator::ImplicitEuler,
        MassSpringIntegrator::Xpbd,
        MassSpringIntegrator::Projective,
    ];

    /// The scheme's name in scene files (`explicit-euler`, `symplectic-euler`, `verlet`,
    /// `rk4`, `implicit-euler`, `xpbd`, `projective`).
    pub fn name(self) -> &'static str {
        match self {
            MassSpringIntegrator::ExplicitEuler => "explicit-euler",
            MassSpringIntegrator::SymplecticEuler => "symplectic-euler",
            MassSpringIntegrator::Verlet => "verlet",
            MassSpringIntegrator::Rk4 => "rk4",
            MassSpringIntegrator::ImplicitEuler => "implicit-euler",
            MassSpringIntegrator::Xpbd => "xpbd",
            MassSpringIntegrator::Projective => "projective",
        }
    }

    /// The scheme named `name` (see [`MassSpringIntegrator::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        MassSpringIntegrator::ALL
            .into_iter()
            .find(|i| i.name() == name)
    }

    /// Whether the scheme is explicit (conditionally stable, watched for blow-up).
    pub fn is_explicit(self) -> bool {
        matches!(
            self,
            MassSpringIntegrator::ExplicitEuler
                | MassSpringIntegrator::SymplecticEuler
                | MassSpringIntegrator::Verlet
                | MassSpringIntegrator::Rk4
        )
    }
}

/// Step options of a [`MassSpringSimulation`] (the counterpart of `fem::FemStepOptions`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassSpringStepOptions {
    /// Time advanced by one [`MassSpringSimulation::step`] (s). Default 1/60.
    pub dt: f64,
    /// Substeps per step (each advances `dt / substeps`). Default 1.
    pub substeps: usize,
    /// Iterations per substep: Newton iterations (implicit Euler), constraint sweeps
    /// (XPBD), local-global iterations (projective dynamics). Default 10.
    pub iterations: usize,
    /// Relative tolerance of implicit Euler's Newton iteration and its PCG solves.
    /// Default 1e-10.
    pub tolerance: f64,
    /// Blow-up threshold of the explicit schemes, in units of the system's energy scale.
    /// Default 1000.
    pub blowup_factor: f64,
}

impl Default for MassSpringStepOptions {
    fn default() -> Self {
        MassSpringStepOptions {
            dt: 1.0 / 60.0,
            substeps: 1,
            iterations: 10,
            tolerance: 1e-10,
            blowup_factor: 1000.0,
        }
    }
}

impl MassSpringStepOptions {
    /// Checks the ranges; errors name the field (`dt`, `substeps`, `iterations`,
    /// `tolerance`, `blowup_factor`).
    pub fn validate(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(Error::invalid_parameter(
                "dt",
                format!("must be positive and finite, got {}", self.dt),
            ));
        }
        if self.substeps == 0 {
            return Err(Error::invalid_parameter("substeps", "must be at least 1"));
        }
        if self.iterations == 0 {
            return Err(Error::invalid_parameter("iterations", "must be at least 1"));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::invalid_parameter(
                "tolerance",
                format!("must be positive, got {}", self.tolerance),
            ));
        }
        if !(self.blowup_factor.is_finite() && self.blowup_factor > 0.0) {
            return Err(Error::invalid_parameter(
                "blowup_factor",
                format!("must be positive, got {}", self.blowup_factor),
            ));
        }
        Ok(())
    }

    /// The substep `dt / substeps`.
    pub fn h(&self) -> f64 {
        self.dt / self.substeps as f64
    }
}

/// What one [`MassSpringSimulation::step`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassSpringStepReport {
    /// Simulated time after the step (s).
    pub time: f64,
    /// Energy after the step.
    pub energy: Energy,
    /// Largest `|l - L| / L` over the structural springs after the step.
    pub max_strain: f64,
    /// Whether every position and velocity is finite.
    pub finite: bool,
}

/// Work arrays of the explicit schemes, allocated once.
#[derive(Debug, Default)]
struct Work {
    acc: Vec<DVec3>,
    x1: Vec<DVec3>,
    v1: Vec<DVec3>,
    kx: [Vec<DVec3>; 4],
    kv: [Vec<DVec3>; 4],
}

/// The scheme-specific solver a [`MassSpringSimulation`] owns.
#[derive(Debug)]
enum Scheme {
    Explicit,
    Implicit(Box<ImplicitEuler>),
    Xpbd(Box<Xpbd>),
    Projective(Box<Projective>),
}

/// Steps a [`MassSpringSystem`] with one [`MassSpringIntegrator`]. The constructor does the
/// topology-dependent work (the implicit solver's matrix pattern, XPBD's constraint
/// colouring, projective dynamics' factorization); [`MassSpringSimulation::step`] allocates nothing.
#[derive(Debug)]
pub struct MassSpringSimulation {
    /// The system; its state (positions, velocities) may be edited between steps, its
    /// topology and masses not (for projective dynamics the factorization depends on
    /// them).
    pub system: MassSpringSystem,
    integrator: MassSpringIntegrator,
    settings: MassSpringStepOptions,
    time: f64,
    steps: usize,
    initial_energy: f64,
    energy_scale: f64,
    work: Work,
    scheme: Scheme,
}

impl MassSpringSimulation {
    /// A simulator for `system` with `integrator` and `settings` (checked).
    pub fn new(
        system: MassSpringSystem,
        integrator: MassSpringIntegrator,
        settings: MassSpringStepOptions,
    ) -> Result<Self> {
        settings.validate()?;
        let n = system.len();
        let zeros = || vec![DVec3::ZERO; n];
        let work = if integrator.is_explicit() {
            Work {
                acc: zeros(),
                x1: zeros(),
                v1: zeros(),
                kx: if integrator == MassSpringIntegrator::Rk4 {
                    [zeros(), zeros(), zeros(), zeros()]
                } else {
                    Default::default()
                },
                kv: if integrator == MassSpringIntegrator::Rk4 {
                    [zeros(), zeros(), zeros(), zeros()]
                } else {
                    Default::default()
                },
            }
        } else {
            Work::default()
        };
        let scheme = match integrator {
            MassSpringIntegrator::ImplicitEuler => {
                Scheme::Implicit(Box::new(ImplicitEuler::new(&system)?))
            }
            MassSpringIntegrator::Xpbd => Scheme::Xpbd(Box::new(Xpbd::new(&system)?)),
            MassSpringIntegrator::Projective => {
                Scheme::Projective(Box::new(Projective::new(&system, settings.h())?))
            }
            _ => Scheme::Explicit,
        };
        let mut sim = MassSpringSimulation {
            system,
            integrator,
            settings,
            time: 0.0,
            steps: 0,
            initial_energy: 0.0,
            energy_scale: 0.0,
            work,
            scheme,
        };
        sim.reset_energy_reference();
        Ok(sim)
    }

    /// Takes the current state as the reference of the blow-up check: its total energy,
    /// and an energy scale `|E_kin| + |E_springs| + sum m |g| (extent + 1 m)` (with the
    /// bounding-box diagonal as the extent), so that free fall through the scene and
    /// ordinary swinging stay far below the threshold.
    pub fn reset_energy_reference(&mut self) {
        let e = self.system.energy();
        let p = &self.system.particles;
        let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
        for x in &p.pos {
            lo = lo.min(*x);
            hi = hi.max(*x);
        }
        let extent = if p.is_empty() {
            0.0
        } else {
            (hi - lo).length()
        };
        let g = self.system.environment.gravity.length();
        let weight: f64 = p
            .inv_mass
            .iter()
            .filter(|&&w| w > 0.0)
            .map(|&w| g / w)
            .sum();
        let elastic = self.system.springs.energy(&p.pos);
        self.initial_energy = e.total;
        self.energy_scale = e.kinetic + elastic + weight * (extent + 1.0) + f64::MIN_POSITIVE;
    }

    /// The scheme.
    pub fn integrator(&self) -> MassSpringIntegrator {
        self.integrator
    }

    /// The step options.
    pub fn options(&self) -> &MassSpringStepOptions {
        &self.settings
    }

    /// The step options.
    #[deprecated(since = "0.2.0", note = "renamed to `options`")]
    pub fn settings(&self) -> &MassSpringStepOptions {
        self.options()
    }

    /// The system (also the public field [`MassSpringSimulation::system`]).
    pub fn system(&self) -> &MassSpringSystem {
        &self.system
    }

    /// The system, mutable: its state may be edited between steps (see the field).
    pub fn system_mut(&mut self) -> &mut MassSpringSystem {
        &mut self.system
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Advances the state by `dt` (in `substeps` substeps) and reports the energy.
    ///
    /// Errors: [`Error::Unstable`] from the explicit schemes when the state blows up (see
    /// the module documentation); the state is then left as the failing step made it.
    /// Linear-algebra failures of the implicit schemes.
    pub fn step(&mut self) -> Result<MassSpringStepReport> {
        let h = self.settings.h();
        for _ in 0..self.settings.substeps {
            self.system.drive_handles(self.time, h);
            self.system
                .particles
                .prev_pos
                .copy_from_slice(&self.system.particles.pos);
            match &mut self.scheme {
                Scheme::Explicit => self.explicit_substep(h),
                Scheme::Implicit(solver) => solver.substep(&mut self.system, h, &self.settings)?,
                Scheme::Xpbd(solver) => solver.substep(&mut self.system, h, &self.settings),
                Scheme::Projective(solver) => {
                    solver.substep(&mut self.system, h, &self.settings)?
                }
            }
            self.system.resolve_contacts();
            self.time += h;
            self.system.settle_handles(self.time);
        }
        self.steps += 1;
        let (energy, max_strain) = self.system.energy_and_max_strain();
        let finite = self.system.particles.is_finite() && energy.total.is_finite();
        if self.integrator.is_explicit() {
            let reason = if !finite {
                Some("the state is no longer finite")
            } else if (energy.total - self.initial_energy).abs()
                > self.settings.blowup_factor * self.energy_scale
            {
                Some("the total energy grew past the blow-up threshold")
            } else {
                None
            };
            if let Some(reason) = reason {
                return Err(Error::Unstable {
                    integrator: self.integrator.name(),
                    step: self.steps,
                    time: self.time,
                    dt: h,
                    dt_critical: self.system.critical_time_step(),
                    reason,
                });
            }
        }
        Ok(MassSpringStepReport {
            time: self.time,
            energy,
            max_strain,
            finite,
        })
    }

    fn explicit_substep(&mut self, h: f64) {
        let sys = &mut self.system;
        let w = &mut self.work;
        match self.integrator {
            MassSpringIntegrator::ExplicitEuler => sys.euler_substep(h, false),
            MassSpringIntegrator::SymplecticEuler => sys.euler_substep(h, true),
            MassSpringIntegrator::Verlet => {
                let p = &sys.particles;
                for i in 0..p.pos.len() {
                    w.x1[i] = p.pos[i] + 0.5 * h * p.vel[i];
                }
                sys.accelerations_with_velocity(&w.x1, &mut w.acc);
                let p = &mut sys.particles;
                for i in 0..p.pos.len() {
                    p.vel[i] += h * w.acc[i];
                    p.pos[i] = w.x1[i] + 0.5 * h * p.vel[i];
                }
            }
            MassSpringIntegrator::Rk4 => {
                // Stage s evaluates the derivative at (x + c_s h kx_{s-1}, v + c_s h kv_{s-1}).
                let n = sys.len();
                let c = [0.0, 0.5, 0.5, 1.0];
                for s in 0..4 {
                    for i in 0..n {
                        let (dx, dv) = if s == 0 {
                            (DVec3::ZERO, DVec3::ZERO)
                        } else {
                            (w.kx[s - 1][i], w.kv[s - 1][i])
                        };
                        w.x1[i] = sys.particles.pos[i] + c[s] * h * dx;
                        w.v1[i] = sys.particles.vel[i] + c[s] * h * dv;
                    }
                    w.kx[s].copy_from_slice(&w.v1);
                    sys.accelerations(&w.x1, &w.v1, &mut w.kv[s]);
                }
                let p = &mut sys.particles;
                for i in 0..n {
                    p.pos[i] +=
                        h / 6.0 * (w.kx[0][i] + 2.0 * w.kx[1][i] + 2.0 * w.kx[2][i] + w.kx[3][i]);
                    p.vel[i] +=
                        h / 6.0 * (w.kv[0][i] + 2.0 * w.kv[1][i] + 2.0 * w.kv[2][i] + w.kv[3][i]);
                }
            }
            _ => unreachable!("explicit_substep is only called for the explicit schemes"),
        }
    }
}
