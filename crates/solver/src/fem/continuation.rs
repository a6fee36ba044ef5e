//! A feasible start for solves whose Dirichlet targets moved: the elastic extension of the
//! prescribed displacement as initial guess, and load stepping where that guess (or the
//! solve from it) fails.
//!
//! When a solve starts, the fixed nodes of the initial guess `x` sit where the boundary
//! was (the rest shape, or the last frame), and the targets `b` of [`FemSystem::fixed`]
//! may be elsewhere: the prescribed displacement is `d_c = b - x_c`. Applying it to the
//! fixed nodes alone (the free nodes staying put) can invert the elements between a moved
//! band and its neighbours before any iteration, where a material such as Neo-Hookean is
//! undefined. Instead the solve follows the load path
//!
//! ```text
//! b(t) = x_c + t d_c,   0 < t_1 < t_2 < ... < t_k = 1,
//! ```
//!
//! solving each load step to convergence before the next (incremental loading, Bathe
//! 1996, "Finite element procedures", §6.1; Wriggers 2008, "Nonlinear finite element
//! methods", §5.1; a natural-parameter continuation, Allgower and Georg 1990, "Numerical
//! continuation methods", §1). The guess of the step from `t_i` to `t_{i+1}` is the
//! converged `x(t_i)` plus the elastic extension of the increment
//! ([`super::extension`]): `x(t_i) + (t_{i+1} - t_i) u`, `u` the extension of `d_c` (the
//! extension is linear in the displacement, so one extension serves every step).
//!
//! Each load step converges to the solver's relative tolerance against the larger of its
//! initial residual and the force scale of the whole load, `||(K u)_c||`: the
//! linearized reaction at the fixed nodes (`K` the rest stiffness, `u` the extension).
//! A step that starts from a good guess (the extension is nearly the solution of a small
//! stretch, and a short step from a converged state is nearly the next one) would
//! otherwise be held to a tolerance below the rounding of its forces.
//!
//! The increments adapt by bisection with cutback: the first try is the whole load
//! (`t_1 = 1`); an attempt whose guess makes the material undefined somewhere (an inverted
//! Neo-Hookean element) or whose minimization does not converge is rejected and retried
//! with half the increment; after an accepted step the increment doubles again (at most up
//! to the rest of the load). The smallest increment is `2^-max_halvings`
//! ([`LoadPathOptions::max_halvings`]). When an attempt at the smallest increment fails:
//!
//! - on infeasibility, no feasible path was found and the solve fails with
//!   [`Error::InfeasibleLoad`], naming the element with the smallest `det F` among those
//!   where the material is undefined and the fraction of the load reached;
//! - on non-convergence alone (a feasible state the iterations could not settle within
//!   their limit), that state is accepted and the rest of the load is stepped for
//!   feasibility only: the solve ends at the targets with `converged: false`, as a solve
//!   without load steps would.
//!
//! A solve whose targets did not move (`d_c = 0`, e.g. every time step after the first
//! with fixed targets) takes none of this: one minimization from `x`, as before.

use glam::DVec3;

use super::extension::ElasticExtension;
use super::solve::SolveReport;
use super::system::FemSystem;
use crate::error::{Error, Result};

/// Options of the load path of [`super::Newton`] and [`super::Lbfgs`] (see the module
/// documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadPathOptions {
    /// Start from the elastic extension of the prescribed displacement (otherwise the free
    /// nodes start where they are and only the fixed nodes move).
    pub extension: bool,
    /// The most halvings of the load increment: the smallest load step is
    /// `2^-max_halvings` of the prescribed displacement. Zero disables load stepping (the
    /// whole load in one step: an infeasible guess is then an error at once).
    pub max_halvings: u32,
}

impl Default for LoadPathOptions {
    fn default() -> Self {
        LoadPathOptions {
            extension: true,
            max_halvings: 12,
        }
    }
}

/// Work buffers and the prefactored extension of a solver's load path.
#[derive(Debug, Default)]
pub(crate) struct LoadPath {
    extension: Option<ElasticExtension>,
    /// Per Dirichlet condition: the boundary at the start of the path and the targets.
    from: Vec<DVec3>,
    to: Vec<DVec3>,
    /// Per node: the prescribed displacement (zero at free nodes), its extension, and the
    /// last converged state.
    jump: Vec<DVec3>,
    direction: Vec<DVec3>,
    base: Vec<DVec3>,
}

/// Why a load step was rejected.
enum Rejection {
    Infeasible { element: usize, det: f64 },
    Unconverged(SolveReport),
}

impl LoadPath {
    /// Minimizes with `inner` (one minimization from the given guess to the system's
    /// current targets, fixed nodes applied by it) along the load path from the fixed
    /// nodes' positions in `x` to the targets; see the module documentation. Leaves the
    /// solution in `x` (on [`Error::InfeasibleLoad`], the state at the fraction reached,
    /// with the targets restored).
    pub(crate) fn solve(
        &mut self,
        system: &mut FemSystem,
        x: &mut [DVec3],
        options: LoadPathOptions,
        mut inner: impl FnMut(&mut FemSystem, &mut [DVec3], f64) -> Result<SolveReport>,
    ) -> Result<SolveReport> {
        let n = system.node_count();
        if x.len() != n {
            return Err(Error::DimensionMismatch {
                what: "positions",
                expected: n,
                got: x.len(),
            });
        }
        let moved = system.fixed().iter().any(|f| x[f.vertex] != f.position);
        if !moved {
            let mut report = inner(system, x, 0.0)?;
            report.load_steps = 1;
            return Ok(report);
        }
        let fixed_count = system.fixed().len();
        self.from.resize(fixed_count, DVec3::ZERO);
        self.to.resize(fixed_count, DVec3::ZERO);
        for (k, f) in system.fixed().iter().enumerate() {
            self.from[k] = x[f.vertex];
            self.to[k] = f.position;
        }
        self.jump.resize(n, DVec3::ZERO);
        self.jump.fill(DVec3::ZERO);
        for (k, f) in system.fixed().iter().enumerate() {
            self.jump[f.vertex] = self.to[k] - self.from[k];
        }
        self.direction.resize(n, DVec3::ZERO);
        let extended = options.extension && self.extend(system)?;
        if !extended {
            self.direction.copy_from_slice(&self.jump);
        }
        let force_scale = match (&self.extension, options.extension) {
            (Some(e), true) if e.fits(system) => e.reaction_norm(&self.direction)?,
            _ => 0.0,
        };
        self.base.resize(n, DVec3::ZERO);
        self.base.copy_from_slice(x);

        let smallest = 0.5f64.powi(options.max_halvings.min(60) as i32);
        let mut report = SolveReport {
            extended,
            ..SolveReport::default()
        };
        let (mut reached, mut increment) = (0.0f64, 1.0f64);
        let mut relaxed = false;
        loop {
            let t = if reached + increment >= 1.0 {
                1.0
            } else {
                reached + increment
            };
            system.set_fixed_between(&self.from, &self.to, t);
            let step = t - reached;
            for ((p, b), d) in x.iter_mut().zip(&self.base).zip(&self.direction) {
                *p = *b + step * *d;
            }
            system.apply_fixed(x);
            let attempt = match system.most_inverted(x)? {
                Some((element, det)) => Err(Rejection::Infeasible { element, det }),
                None => match inner(system, x, force_scale) {
                    Ok(r) if r.converged || relaxed => Ok(r),
                    Ok(r) => Err(Rejection::Unconverged(r)),
                    Err(Error::InvertedElement { element, det }) => {
                        Err(Rejection::Infeasible { element, det })
                    }
                    Err(e) => {
                        system.set_fixed_between(&self.from, &self.to, 1.0);
                        return Err(e);
                    }
                },
            };
            let r = match attempt {
                Ok(r) => r,
                Err(rejection) => {
                    report.rejected_load_steps += 1;
                    if let Rejection::Unconverged(r) = &rejection {
                        report.iterations += r.iterations;
                    }
                    if increment * 0.5 >= smallest {
                        increment *= 0.5;
                        x.copy_from_slice(&self.base);
                        continue;
                    }
                    match rejection {
                        Rejection::Infeasible { element, det } => {
                            x.copy_from_slice(&self.base);
                            system.set_fixed_between(&self.from, &self.to, 1.0);
                            return Err(Error::InfeasibleLoad {
                                element,
                                det,
                                fraction: reached,
                            });
                        }
                        // Feasible but unsettled at the smallest increment: keep it and
                        // step the rest for feasibility only.
                        Rejection::Unconverged(r) => {
                            report.rejected_load_steps -= 1;
                            report.iterations -= r.iterations;
                            relaxed = true;
                            r
                        }
                    }
                }
            };
            if report.load_steps == 0 {
                report.initial_residual = r.initial_residual;
            }
            report.load_steps += 1;
            report.iterations += r.iterations;
            report.converged = r.converged;
            report.residual = r.residual;
            report.energy = r.energy;
            reached = t;
            if t >= 1.0 {
                return Ok(report);
            }
            self.base.copy_from_slice(x);
            increment = if relaxed {
                1.0 - reached
            } else {
                (2.0 * increment).min(1.0 - reached)
            };
        }
    }

    /// Writes the elastic extension of `jump` to `direction`, building the prefactored
    /// extension for `system` first if needed. Returns false (and leaves `direction`
    /// to the caller) when the extension is not finite or implausibly large (more than ten
    /// times the largest prescribed displacement: a nearly singular free block).
    fn extend(&mut self, system: &mut FemSystem) -> Result<bool> {
        if self.extension.as_ref().is_none_or(|e| !e.fits(system)) {
            self.extension = Some(ElasticExtension::new(system)?);
        }
        let Some(extension) = self.extension.as_mut() else {
            return Ok(false);
        };
        extension.extend(&self.jump, &mut self.direction)?;
        let largest = self.jump.iter().map(|d| d.length()).fold(0.0, f64::max);
        Ok(self
            .direction
            .iter()
            .all(|u| u.is_finite() && u.length() <= 10.0 * largest))
    }
}
