//! Minimizers of the FEM objective: Newton's method with a backtracking (Armijo) line
//! search, and L-BFGS with a prefactored constant initial Hessian.
//!
//! Both minimize `E(x) = Psi(x) [+ c/2 ||x - z||_M^2]` over the free nodes (fixed nodes
//! sit at their prescribed positions), see [`super::system`]. The residual reported is
//! the Euclidean norm of the free part of the gradient `dE/dx` (a force, N). A solve has
//! converged when the residual is at most `absolute_tolerance` or at most `tolerance`
//! times the residual at the initial guess.
//!
//! **Newton**: solve `H d = -g` with `H` the definiteness-fixed Hessian (Cholesky on the
//! pattern analysed once: only the numeric factorization runs per step), then
//! backtrack `x + a d`, `a = 1, 1/2, ...`, until the Armijo condition
//! `E(x + a d) <= E(x) + c a g.d` holds (Nocedal and Wright 2006, §3.1). Energies that are
//! infinite (an inverted Neo-Hookean element) fail the condition, so the line search
//! never leaves the material's domain.
//!
//! **L-BFGS** (Liu, Bouaziz and Kavan 2017, "Quasi-Newton methods for real-time
//! simulation of hyperelastic materials"): the two-loop recursion (Nocedal and Wright
//! 2006, Algorithm 7.4) over the last `m` pairs `s = x_{k+1} - x_k`,
//! `y = g_{k+1} - g_k`, with the initial inverse Hessian applied by solving with a
//! constant matrix `H0` factorized once: the Hessian of the objective at the rest shape
//! (`K_rest [+ c M]`), in the spirit of the paper's rest-shape Laplacian initialization.
//! Each iteration costs one gradient, two triangular solves and the line search, no
//! Hessian assembly and no factorization.
//!
//! - **Contact.** `H0` carries the ground stiffness `k` on the `y` entry of every node
//!   below the plane, and that set follows the iterates (the history restarts when it
//!   changes: its pairs straddle the kink of the penalty). A change against the set in
//!   the factorization is applied to the solves as a diagonal update
//!   ([`DiagonalUpdate`]: Woodbury's identity with cached columns of `H0^-1`), which
//!   costs one solve per node never seen before instead of a refactorization; the
//!   factorization is redone only when the new columns would cost more than it does
//!   (counted in operations, [`SparseCholesky::factor_flops`]).
//! - **Precision.** `H0^-1` is applied with the factor rounded to f32 by default
//!   ([`LbfgsOptions::single_precision`]): the solve is bound by the factor's memory
//!   traffic, and `H0` only models the Hessian; gradients, pairs and the convergence
//!   test stay in f64.
//! - **Time steps.** A solve that starts where the last one ended (the next implicit
//!   Euler step) takes that iterate's gradient and changes only its inertia term.
//!
//! **Moved Dirichlet targets** (both minimizers): where the fixed nodes of the initial
//! guess are not at their targets, the solve starts from the elastic extension of the
//! prescribed displacement and steps the load where that guess inverts an element or the
//! minimization fails ([`super::continuation`]); the report counts the load steps.

use glam::DVec3;

use super::continuation::{LoadPath, LoadPathOptions};
use super::system::{FemSystem, Inertia};
use crate::error::{Error, Result};
use crate::linalg::{CholeskyOptions, DiagonalUpdate, SparseCholesky};
use crate::parallel::{Join, with_pair_if};

/// What a minimization did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveReport {
    /// Whether the residual met the tolerance.
    pub converged: bool,
    /// Iterations taken (accepted steps), over every load step, rejected ones included.
    pub iterations: usize,
    /// Final residual `||g_free||` (N).
    pub residual: f64,
    /// Residual at the initial guess (with load steps, that of the first accepted one).
    pub initial_residual: f64,
    /// Final objective value.
    pub energy: f64,
    /// Load steps solved ([`super::continuation`]): 1 when the whole prescribed
    /// displacement was taken at once, or when the Dirichlet targets did not move.
    pub load_steps: usize,
    /// Load steps tried and rejected (an infeasible guess, or no convergence), each
    /// retried with half the increment.
    pub rejected_load_steps: usize,
    /// Whether the initial guess came from the elastic extension of the prescribed
    /// displacement ([`super::extension`]): the targets moved and the extension was used.
    pub extended: bool,
}

/// Options of [`Newton`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonOptions {
    /// Maximum Newton iterations.
    pub max_iterations: usize,
    /// Relative tolerance on the residual (against the initial residual).
    pub tolerance: f64,
    /// Absolute tolerance on the residual (N).
    pub absolute_tolerance: f64,
    /// Armijo constant `c` of the sufficient-decrease condition.
    pub armijo: f64,
    /// Maximum halvings of the step in the line search.
    pub max_backtracks: usize,
    /// Use the definiteness-fixed element tangents (otherwise the exact ones, with a
    /// diagonal shift when the factorization fails).
    pub projected: bool,
    /// A constant added to the free diagonal of the Hessian: zero for problems whose
    /// Dirichlet conditions remove the rigid modes, a small positive value (relative to
    /// the stiffness) for floating bodies in a static solve.
    pub regularization: f64,
    /// The load path taken when the Dirichlet targets moved ([`super::continuation`]);
    /// `max_iterations` applies to each load step.
    pub load_path: LoadPathOptions,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            max_iterations: 50,
            tolerance: 1e-8,
            absolute_tolerance: 0.0,
            armijo: 1e-4,
            max_backtracks: 40,
            projected: true,
            regularization: 0.0,
            load_path: LoadPathOptions::default(),
        }
    }
}

fn dot(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p.dot(*q)).sum()
}

fn check_finite(what: &'static str, x: &[DVec3]) -> Result<()> {
    match x.iter().position(|p| !p.is_finite()) {
        Some(node) => Err(Error::NonFiniteState { what, node }),
        None => Ok(()),
    }
}

fn flat(v: &mut [DVec3]) -> &mut [f64] {
    bytemuck::cast_slice_mut(v)
}

fn converged(r: f64, reference: f64, tolerance: f64, absolute: f64) -> bool {
    r <= absolute || r <= tolerance * reference
}

/// Backtracks from `x + direction` (in `trial`) until the Armijo condition holds, or,
/// where energy differences are at the rounding level, the approximate Wolfe conditions
/// of Hager and Zhang (2005): `E(x + a d) <= E(x) + 1e-12 |E(x)|` and
/// `sigma g.d <= g(x + a d).d <= (2 delta - 1) g.d` with `delta = 0.1`, `sigma = 0.9`.
/// Writes the gradient at the accepted point to `trial_gradient` and returns its energy,
/// or `None` when no step length passes. A trial where the material is undefined
/// (an inverted Neo-Hookean element) is rejected like one of infinite energy.
#[allow(clippy::too_many_arguments)]
fn line_search(
    system: &mut FemSystem,
    x: &[DVec3],
    direction: &[DVec3],
    trial: &mut [DVec3],
    trial_gradient: &mut [DVec3],
    inertia: Option<&Inertia>,
    energy: f64,
    slope: f64,
    armijo: f64,
    max_backtracks: usize,
    join: &impl Join,
) -> Result<Option<f64>> {
    let mut a = 1.0;
    for _ in 0..=max_backtracks {
        for ((t, p), d) in trial.iter_mut().zip(x).zip(direction) {
            *t = *p + a * *d;
        }
        // Energy and gradient in one pass over the elements: most trials (the unit step
        // of L-BFGS and of Newton near convergence) are accepted and need the gradient
        // anyway, so a separate energy-only evaluation first would cost a pass per
        // iteration to save one on the rarer rejected trials.
        match system.gradient_joined(trial, inertia, trial_gradient, join) {
            Ok(e) => {
                if !(e.is_finite() && e <= energy + 1e-12 * energy.abs()) {
                    a *= 0.5;
                    continue;
                }
                system.zero_fixed(trial_gradient);
                if e <= energy + armijo * a * slope {
                    return Ok(Some(e));
                }
                let trial_slope = dot(trial_gradient, direction);
                if (0.9 * slope..=(2.0 * 0.1 - 1.0) * slope).contains(&trial_slope) {
                    return Ok(Some(e));
                }
            }
            Err(Error::InvertedElement { .. }) => {}
            Err(other) => return Err(other),
        }
        a *= 0.5;
    }
    Ok(None)
}

/// Elements below which a solve does not start a spinning pair: its assembly passes
/// are then a few microseconds, too short for a split to pay.
const ELEMENTS_TO_PAIR: usize = 64;

/// Newton's method; see the module documentation. Owns the Cholesky factorization whose
/// symbolic analysis is done once for the system's Hessian pattern.
#[derive(Debug)]
pub struct Newton {
    cholesky: SparseCholesky,
    gradient: Vec<DVec3>,
    trial_gradient: Vec<DVec3>,
    direction: Vec<DVec3>,
    trial: Vec<DVec3>,
    path: LoadPath,
    /// Options (may be changed between solves).
    pub options: NewtonOptions,
}

impl Newton {
    /// Analyses the Hessian pattern of `system` (fill-reducing ordering, elimination tree)
    /// and allocates the work vectors.
    pub fn new(system: &FemSystem, options: NewtonOptions) -> Result<Self> {
        let n = system.node_count();
        let cholesky =
            SparseCholesky::analyse(system.hessian_matrix(), &CholeskyOptions::default())?;
        Ok(Newton {
            cholesky,
            gradient: vec![DVec3::ZERO; n],
            trial_gradient: vec![DVec3::ZERO; n],
            direction: vec![DVec3::ZERO; n],
            trial: vec![DVec3::ZERO; n],
            path: LoadPath::default(),
            options,
        })
    }

    /// Minimizes the objective from the initial guess `x`, leaving the minimizer in `x`.
    /// Where the fixed nodes of `x` are not at their targets, the solve follows the load
    /// path of [`super::continuation`] from there (the elastic extension as guess, load
    /// steps where needed), and fails with [`Error::InfeasibleLoad`] only when no
    /// feasible path is found; otherwise it is one minimization from `x`.
    ///
    /// The assembly passes split over two threads through a spinning pair
    /// (`crate::parallel::with_pair`) held for the whole solve, so that a pass does not
    /// wait for a sleeping worker to wake.
    pub fn minimize(
        &mut self,
        system: &mut FemSystem,
        x: &mut [DVec3],
        inertia: Option<&Inertia>,
    ) -> Result<SolveReport> {
        with_pair_if(system.elements().len() >= ELEMENTS_TO_PAIR, |pair| {
            let mut path = std::mem::take(&mut self.path);
            let result = path.solve(
                system,
                x,
                self.options.load_path,
                |system, x, force_scale| {
                    self.minimize_joined(system, x, inertia, force_scale, pair)
                },
            );
            self.path = path;
            result
        })
    }

    /// One minimization from `x` to the current targets; `force_scale` (N) joins the
    /// initial residual and the external forces as the reference of the relative
    /// tolerance (a load step's: see [`super::continuation`]; zero otherwise).
    fn minimize_joined(
        &mut self,
        system: &mut FemSystem,
        x: &mut [DVec3],
        inertia: Option<&Inertia>,
        force_scale: f64,
        join: &impl Join,
    ) -> Result<SolveReport> {
        let o = self.options;
        system.apply_fixed(x);
        check_finite("positions", x)?;
        let mut energy = system.gradient_joined(x, inertia, &mut self.gradient, join)?;
        system.zero_fixed(&mut self.gradient);
        check_finite("gradient", &self.gradient)?;
        let r0 = dot(&self.gradient, &self.gradient).sqrt();
        let reference = r0.max(system.external_force_norm()).max(force_scale);
        let mut report = SolveReport {
            residual: r0,
            initial_residual: r0,
            energy,
            ..SolveReport::default()
        };
        let mut r = r0;
        while !converged(r, reference, o.tolerance, o.absolute_tolerance) {
            if report.iterations >= o.max_iterations {
                report.residual = r;
                report.energy = energy;
                return Ok(report);
            }
            system.hessian_joined(x, inertia, o.projected, join)?;
            if o.regularization > 0.0 {
                system.shift_diagonal(o.regularization);
            }
            self.factor(system)?;
            for (d, g) in self.direction.iter_mut().zip(&self.gradient) {
                *d = -*g;
            }
            self.cholesky
                .solve_vector_in_place(flat(&mut self.direction))?;
            system.zero_fixed(&mut self.direction);
            let mut slope = dot(&self.gradient, &self.direction);
            if slope.is_nan() || slope >= 0.0 {
                // Not a descent direction (cannot happen for a positive definite H
                // except by rounding): fall back to steepest descent.
                for (d, g) in self.direction.iter_mut().zip(&self.gradient) {
                    *d = -*g;
                }
                slope = -r * r;
            }
            let Some(e) = line_search(
                system,
                x,
                &self.direction,
                &mut self.trial,
                &mut self.trial_gradient,
                inertia,
                energy,
                slope,
                o.armijo,
                o.max_backtracks,
                join,
            )?
            else {
                // No decrease is measurable any more (rounding of the energy).
                break;
            };
            x.copy_from_slice(&self.trial);
            check_finite("positions", x)?;
            energy = e;
            std::mem::swap(&mut self.gradient, &mut self.trial_gradient);
            check_finite("gradient", &self.gradient)?;
            r = dot(&self.gradient, &self.gradient).sqrt();
            report.iterations += 1;
        }
        report.converged = converged(r, reference, o.tolerance, o.absolute_tolerance);
        report.residual = r;
        report.energy = energy;
        Ok(report)
    }

    /// Numeric factorization of the assembled Hessian, with growing diagonal shifts
    /// (Nocedal and Wright 2006, §3.4) if it is not positive definite.
    fn factor(&mut self, system: &mut FemSystem) -> Result<()> {
        let mut shift = 0.0;
        let scale = {
            let values = system.hessian_matrix().values();
            system
                .diagonal_indices()
                .iter()
                .map(|&k| values[k].abs())
                .fold(0.0, f64::max)
                .max(f64::MIN_POSITIVE)
        };
        for _ in 0..12 {
            match self.cholesky.refactor(system.hessian_matrix()) {
                Ok(()) => return Ok(()),
                Err(Error::NotPositiveDefinite { .. }) => {
                    let next = if shift == 0.0 {
                        1e-8 * scale
                    } else {
                        shift * 10.0
                    };
                    system.shift_diagonal(next - shift);
                    shift = next;
                }
                Err(e) => return Err(e),
            }
        }
        self.cholesky.refactor(system.hessian_matrix())
    }
}

/// Options of [`Lbfgs`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LbfgsOptions {
    /// Number of correction pairs kept (`m`).
    pub history: usize,
    /// Maximum iterations.
    pub max_iterations: usize,
    /// Relative tolerance on the residual.
    pub tolerance: f64,
    /// Absolute tolerance on the residual (N).
    pub absolute_tolerance: f64,
    /// Armijo constant.
    pub armijo: f64,
    /// Maximum step halvings.
    pub max_backtracks: usize,
    /// A constant added to the free diagonal of `H0` (floating bodies in a static solve).
    pub regularization: f64,
    /// Apply `H0^-1` with its factor rounded to f32
    /// ([`SparseCholesky::solve_in_place_f32`]): half the memory traffic of the solve,
    /// which bounds an iteration once the factor leaves the caches (1.5x to 2x per
    /// iteration on the 10k-tet jelly). `H0` only models the Hessian, and the f32 solve is
    /// the solve with the nearby matrix `L32 L32^T`, so the iterations converge to the
    /// same tolerance, in f64.
    pub single_precision: bool,
    /// The load path taken when the Dirichlet targets moved ([`super::continuation`]);
    /// `max_iterations` applies to each load step.
    pub load_path: LoadPathOptions,
}

impl Default for LbfgsOptions {
    fn default() -> Self {
        LbfgsOptions {
            history: 8,
            max_iterations: 500,
            tolerance: 1e-8,
            absolute_tolerance: 0.0,
            armijo: 1e-4,
            max_backtracks: 40,
            regularization: 0.0,
            single_precision: true,
            load_path: LoadPathOptions::default(),
        }
    }
}

/// L-BFGS with a prefactored initial Hessian; see the module documentation.
#[derive(Debug)]
pub struct Lbfgs {
    cholesky: SparseCholesky,
    /// `H0` as assembled at rest, and the matrix refactored when the contact set changes.
    base_values: Vec<f64>,
    h0: nalgebra_sparse::CsrMatrix<f64>,
    /// The nodes whose ground stiffness is in the factorization of `H0`.
    factored_contact: Vec<bool>,
    /// The nodes in contact now: their difference from `factored_contact` is applied to
    /// the solves by `contact_update`.
    contact: Vec<bool>,
    next_contact: Vec<bool>,
    contact_update: DiagonalUpdate,
    contact_change: Vec<(usize, f64)>,
    /// Right-hand sides rounded to f32 for the solves with `H0` (`single_precision`).
    single: Vec<f32>,
    s: Vec<Vec<DVec3>>,
    y: Vec<Vec<DVec3>>,
    rho: Vec<f64>,
    alpha: Vec<f64>,
    /// Number of stored pairs and the slot of the newest.
    stored: usize,
    newest: usize,
    gradient: Vec<DVec3>,
    previous_gradient: Vec<DVec3>,
    direction: Vec<DVec3>,
    trial: Vec<DVec3>,
    /// The final iterate of the last solve, with its gradient and objective less the
    /// inertia term, and the system's revision then (valid only after a solve that
    /// returned): the next time step starts from that iterate, where only the inertia
    /// term changed, so its gradient needs no pass over the elements.
    last_x: Vec<DVec3>,
    last_gradient: Vec<DVec3>,
    last_energy: f64,
    last_revision: Option<u64>,
    path: LoadPath,
    options: LbfgsOptions,
}

impl Lbfgs {
    /// Factorizes `H0`, the Hessian of the objective at the rest shape with the inertia
    /// weight `inertia_weight` (`1/h^2` for implicit Euler, `None` for a static solve).
    /// The weight is fixed for the life of the solver (a changed time step needs a new
    /// one).
    pub fn new(
        system: &mut FemSystem,
        inertia_weight: Option<f64>,
        options: LbfgsOptions,
    ) -> Result<Self> {
        Self::with_h0(system, inertia_weight, 0.0, options)
    }

    /// [`Lbfgs::new`] for implicit Euler steps with stiffness damping of weight
    /// `damping_weight = beta / h` ([`super::StiffnessDamping`]): `H0` is
    /// `(1 + beta/h) K_rest + c M`, the objective's Hessian at rest with `K_n = K_rest`.
    pub fn for_time_step(
        system: &mut FemSystem,
        inertia_weight: f64,
        damping_weight: f64,
        options: LbfgsOptions,
    ) -> Result<Self> {
        Self::with_h0(system, Some(inertia_weight), damping_weight, options)
    }

    fn with_h0(
        system: &mut FemSystem,
        inertia_weight: Option<f64>,
        damping_weight: f64,
        options: LbfgsOptions,
    ) -> Result<Self> {
        if options.history == 0 {
            return Err(Error::invalid_parameter(
                "history",
                "L-BFGS needs at least one correction pair",
            ));
        }
        let n = system.node_count();
        let rest = system.rest_positions().to_vec();
        let mut stiffness = Vec::new();
        if damping_weight > 0.0 {
            system.stiffness_values(&rest, &mut stiffness)?;
        }
        let inertia = inertia_weight.map(|weight| Inertia {
            target: &rest,
            weight,
            damping: (damping_weight > 0.0).then_some(super::StiffnessDamping {
                stiffness: &stiffness,
                start: &rest,
                weight: damping_weight,
            }),
        });
        // Without the ground: the contact set adds it (for nodes whose rest position is
        // below the plane it would count twice).
        system.hessian_without_ground(&rest, inertia.as_ref(), true)?;
        if options.regularization > 0.0 {
            system.shift_diagonal(options.regularization);
        }
        let h0 = system.hessian_matrix().clone();
        let cholesky = SparseCholesky::with_options(&h0, &CholeskyOptions::default())?;
        // A contact change of rank r adds about 2 r (3n) operations to each solve; keep
        // that under half of the solve itself.
        let max_rank = (cholesky.factor_nnz() / (3 * n).max(1)).clamp(8, MAX_CONTACT_RANK);
        let m = options.history;
        Ok(Lbfgs {
            contact_update: DiagonalUpdate::new(3 * n, max_rank),
            cholesky,
            base_values: h0.values().to_vec(),
            h0,
            factored_contact: vec![false; n],
            contact: vec![false; n],
            next_contact: vec![false; n],
            contact_change: Vec::new(),
            single: Vec::new(),
            s: vec![vec![DVec3::ZERO; n]; m],
            y: vec![vec![DVec3::ZERO; n]; m],
            rho: vec![0.0; m],
            alpha: vec![0.0; m],
            stored: 0,
            newest: 0,
            gradient: vec![DVec3::ZERO; n],
            previous_gradient: vec![DVec3::ZERO; n],
            direction: vec![DVec3::ZERO; n],
            trial: vec![DVec3::ZERO; n],
            last_x: vec![DVec3::ZERO; n],
            last_gradient: vec![DVec3::ZERO; n],
            last_energy: 0.0,
            last_revision: None,
            path: LoadPath::default(),
            options,
        })
    }

    /// The options.
    pub fn options(&self) -> &LbfgsOptions {
        &self.options
    }

    /// Changes the iteration limit and tolerances (the history size and `H0` stay).
    pub fn set_tolerances(
        &mut self,
        max_iterations: usize,
        tolerance: f64,
        absolute_tolerance: f64,
    ) {
        self.options.max_iterations = max_iterations;
        self.options.tolerance = tolerance;
        self.options.absolute_tolerance = absolute_tolerance;
    }

    /// Brings `H0` to the ground stiffness of the nodes below the plane at `x` when that
    /// set changed; returns whether it did. A change whose columns are cached or cheap
    /// to solve goes to the solves as a diagonal update of the factored `H0` (see
    /// [`DiagonalUpdate`]); a larger one refactors `H0` with the new set.
    fn update_contact(&mut self, system: &FemSystem, x: &[DVec3]) -> Result<bool> {
        let Some(ground) = system.ground().filter(|g| g.stiffness > 0.0) else {
            return Ok(false);
        };
        for (v, p) in x.iter().enumerate() {
            self.next_contact[v] = !system.is_fixed(v) && p.y < ground.height;
        }
        if self.next_contact == self.contact {
            return Ok(false);
        }
        std::mem::swap(&mut self.contact, &mut self.next_contact);
        self.contact_change.clear();
        for (v, (&now, &factored)) in self.contact.iter().zip(&self.factored_contact).enumerate() {
            if now != factored {
                let sign = if now { 1.0 } else { -1.0 };
                self.contact_change
                    .push((3 * v + 1, sign * ground.stiffness));
            }
        }
        let update = &mut self.contact_update;
        let missing = update.missing(self.contact_change.iter().map(|c| c.0));
        // New columns cost a solve each; past a refactorization's worth, refactor.
        let affordable = missing as f64 * self.cholesky.solve_flops()
            <= self.cholesky.factor_flops()
            && update.cached() + missing <= update.capacity();
        let (cholesky, single, f32) = (
            &mut self.cholesky,
            &mut self.single,
            self.options.single_precision,
        );
        if affordable
            && update
                .set(
                    |b, k| solve_h0(cholesky, single, f32, b, k),
                    &self.contact_change,
                )
                .is_ok()
        {
            return Ok(true);
        }
        let diagonal = system.diagonal_indices();
        let values = self.h0.values_mut();
        values.copy_from_slice(&self.base_values);
        for (v, &c) in self.contact.iter().enumerate() {
            if c {
                values[diagonal[3 * v + 1]] += ground.stiffness;
            }
        }
        self.factored_contact.copy_from_slice(&self.contact);
        self.contact_update.reset();
        self.cholesky.refactor(&self.h0)?;
        Ok(true)
    }

    /// `direction = -H^-1 gradient` by the two-loop recursion.
    fn two_loop(&mut self, system: &FemSystem) -> Result<()> {
        let m = self.s.len();
        self.direction.copy_from_slice(&self.gradient);
        for k in 0..self.stored {
            let i = (self.newest + m - k) % m;
            let a = self.rho[i] * dot(&self.s[i], &self.direction);
            self.alpha[i] = a;
            for (q, y) in self.direction.iter_mut().zip(&self.y[i]) {
                *q -= a * *y;
            }
        }
        solve_h0(
            &mut self.cholesky,
            &mut self.single,
            self.options.single_precision,
            flat(&mut self.direction),
            1,
        )?;
        self.contact_update.correct(flat(&mut self.direction));
        for k in (0..self.stored).rev() {
            let i = (self.newest + m - k) % m;
            let b = self.rho[i] * dot(&self.y[i], &self.direction);
            let c = self.alpha[i] - b;
            for (r, s) in self.direction.iter_mut().zip(&self.s[i]) {
                *r += c * *s;
            }
        }
        for d in self.direction.iter_mut() {
            *d = -*d;
        }
        system.zero_fixed(&mut self.direction);
        Ok(())
    }

    /// Minimizes the objective from the initial guess `x` (the history starts empty).
    /// Where `x` is the result of the previous solve and the system has not changed
    /// since (the next implicit Euler step), the gradient of that final iterate is
    /// reused with the new inertia term, saving a pass over the elements.
    /// The gradient passes split over a spinning pair held for the solve, as in
    /// [`Newton::minimize`]. Moved Dirichlet targets are reached along the load path of
    /// [`super::continuation`], as in [`Newton::minimize`].
    pub fn minimize(
        &mut self,
        system: &mut FemSystem,
        x: &mut [DVec3],
        inertia: Option<&Inertia>,
    ) -> Result<SolveReport> {
        with_pair_if(system.elements().len() >= ELEMENTS_TO_PAIR, |pair| {
            let mut path = std::mem::take(&mut self.path);
            let result = path.solve(
                system,
                x,
                self.options.load_path,
                |system, x, force_scale| {
                    self.minimize_joined(system, x, inertia, force_scale, pair)
                },
            );
            self.path = path;
            result
        })
    }

    fn minimize_joined(
        &mut self,
        system: &mut FemSystem,
        x: &mut [DVec3],
        inertia: Option<&Inertia>,
        force_scale: f64,
        join: &impl Join,
    ) -> Result<SolveReport> {
        let o = self.options;
        let m = self.s.len();
        self.stored = 0;
        system.apply_fixed(x);
        self.update_contact(system, x)?;
        check_finite("positions", x)?;
        let resumes = self.last_revision.take() == Some(system.revision()) && self.last_x == x;
        let mut energy = if resumes {
            self.gradient.copy_from_slice(&self.last_gradient);
            self.last_energy
                + inertia.map_or(0.0, |i| system.add_inertia(x, i, 1.0, &mut self.gradient))
        } else {
            system.gradient_joined(x, inertia, &mut self.gradient, join)?
        };
        system.zero_fixed(&mut self.gradient);
        check_finite("gradient", &self.gradient)?;
        let r0 = dot(&self.gradient, &self.gradient).sqrt();
        let reference = r0.max(system.external_force_norm()).max(force_scale);
        let mut r = r0;
        let mut report = SolveReport {
            residual: r0,
            initial_residual: r0,
            energy,
            ..SolveReport::default()
        };
        let mut contact_updates = 0;
        while !converged(r, reference, o.tolerance, o.absolute_tolerance)
            && report.iterations < o.max_iterations
        {
            self.two_loop(system)?;
            let mut slope = dot(&self.gradient, &self.direction);
            if slope.is_nan() || slope >= 0.0 {
                self.stored = 0;
                self.two_loop(system)?;
                slope = dot(&self.gradient, &self.direction);
            }
            let Some(e) = line_search(
                system,
                x,
                &self.direction,
                &mut self.trial,
                &mut self.previous_gradient,
                inertia,
                energy,
                slope,
                o.armijo,
                o.max_backtracks,
                join,
            )?
            else {
                if self.stored == 0 {
                    break;
                }
                // Restart from H0 alone before giving up.
                self.stored = 0;
                continue;
            };
            // The line search left the new gradient in `previous_gradient`: swap, so
            // that `previous_gradient` holds the old one.
            std::mem::swap(&mut self.gradient, &mut self.previous_gradient);
            let slot = (self.newest + 1) % m;
            for v in 0..x.len() {
                self.s[slot][v] = self.trial[v] - x[v];
            }
            x.copy_from_slice(&self.trial);
            check_finite("positions", x)?;
            energy = e;
            check_finite("gradient", &self.gradient)?;
            for v in 0..x.len() {
                self.y[slot][v] = self.gradient[v] - self.previous_gradient[v];
            }
            let sy = dot(&self.s[slot], &self.y[slot]);
            let ss = dot(&self.s[slot], &self.s[slot]);
            let yy = dot(&self.y[slot], &self.y[slot]);
            // Keep the pair only if the curvature condition holds (else H stays PD).
            if sy > 1e-12 * (ss * yy).sqrt() {
                self.rho[slot] = 1.0 / sy;
                self.newest = slot;
                self.stored = (self.stored + 1).min(m);
            } else if self.stored == m {
                // The rejected pair overwrote the oldest one.
                self.stored = m - 1;
            }
            r = dot(&self.gradient, &self.gradient).sqrt();
            report.iterations += 1;
            // Nodes that reached or left the ground during the iterations: `H0` with the
            // wrong penalty stiffness there is a poor model (a bounce frame of the jelly
            // took 93 iterations with the set of the frame's start). The history
            // restarts: its pairs straddle the kink of the penalty (keeping them, the
            // same bounce frame took 14 iterations instead of 4).
            if contact_updates < MAX_CONTACT_UPDATES
                && !converged(r, reference, o.tolerance, o.absolute_tolerance)
                && self.update_contact(system, x)?
            {
                contact_updates += 1;
                self.stored = 0;
            }
        }
        report.converged = converged(r, reference, o.tolerance, o.absolute_tolerance);
        report.residual = r;
        report.energy = energy;
        self.last_x.copy_from_slice(x);
        self.last_gradient.copy_from_slice(&self.gradient);
        self.last_energy = energy
            + inertia.map_or(0.0, |i| {
                system.add_inertia(x, i, -1.0, &mut self.last_gradient)
            });
        self.last_revision = Some(system.revision());
        Ok(report)
    }
}

/// `b = H0^-1 b` for `columns` right-hand sides, in f32 when `single_precision` (through
/// the reused buffer `single`).
fn solve_h0(
    cholesky: &mut SparseCholesky,
    single: &mut Vec<f32>,
    single_precision: bool,
    b: &mut [f64],
    columns: usize,
) -> Result<()> {
    if !single_precision {
        return cholesky.solve_in_place(b, columns);
    }
    single.clear();
    single.extend(b.iter().map(|&v| v as f32));
    cholesky.solve_in_place_f32(single, columns)?;
    for (v, &s) in b.iter_mut().zip(single.iter()) {
        *v = f64::from(s);
    }
    Ok(())
}

/// Contact-set changes allowed within one L-BFGS solve (after the one at its start),
/// each of which restarts the history: a node hovering at the plane could otherwise
/// trigger one per iteration. Past it the set stays as it is until the next solve.
const MAX_CONTACT_UPDATES: usize = 8;

/// The most columns of `H0^-1` cached for contact changes between refactorizations
/// (`3n` values each).
const MAX_CONTACT_RANK: usize = 128;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::{FemParams, Ground, Lame, Material, Model};

    /// `-H0^-1 g` with `H0` assembled and factored afresh for the contact set `contact`,
    /// solved in f64 and in f32.
    fn refactored_direction(
        system: &mut FemSystem,
        weight: f64,
        contact: &[bool],
        g: &[DVec3],
    ) -> (Vec<DVec3>, Vec<DVec3>) {
        let rest = system.rest_positions().to_vec();
        let inertia = Inertia::new(&rest, weight);
        system.hessian(&rest, Some(&inertia), true).unwrap();
        let mut h0 = system.hessian_matrix().clone();
        let stiffness = system.ground().unwrap().stiffness;
        let diagonal = system.diagonal_indices().to_vec();
        for (v, &c) in contact.iter().enumerate() {
            if c {
                h0.values_mut()[diagonal[3 * v + 1]] += stiffness;
            }
        }
        let mut cholesky = SparseCholesky::new(&h0).unwrap();
        let mut exact = g.to_vec();
        cholesky.solve_vector_in_place(flat(&mut exact)).unwrap();
        let mut single = g.to_vec();
        solve_h0(&mut cholesky, &mut Vec::new(), true, flat(&mut single), 1).unwrap();
        let negate = |d: Vec<DVec3>| d.into_iter().map(|v| -v).collect();
        (negate(exact), negate(single))
    }

    /// A Stable Neo-Hookean box of 0.2 m with `cells` per side over the ground `y = 0`,
    /// its bottom face at `y = bottom`.
    fn box_on_ground(cells: usize, bottom: f64) -> FemSystem {
        let mut mesh = sinew_geometry::generate::tet_box(DVec3::splat(0.2), [cells; 3]).unwrap();
        for p in mesh.positions_mut() {
            p.y += bottom;
        }
        let params = FemParams {
            density: 1000.0,
            gravity: DVec3::new(0.0, -9.81, 0.0),
            ground: Some(Ground {
                height: 0.0,
                stiffness: 1e4,
            }),
        };
        let material = Material::new(
            Model::StableNeoHookean,
            Lame::from_young_poisson(1e5, 0.4).unwrap(),
        )
        .unwrap();
        FemSystem::new(&mesh, material, &params, &[]).unwrap()
    }

    /// The free residual `||g_free||` of the objective at `x`, computed afresh.
    fn fresh_residual(system: &mut FemSystem, x: &[DVec3], inertia: &Inertia) -> f64 {
        let mut g = vec![DVec3::ZERO; x.len()];
        system.gradient(x, Some(inertia), &mut g).unwrap();
        system.zero_fixed(&mut g);
        dot(&g, &g).sqrt()
    }

    /// A solve that starts where the last one ended reuses that iterate's gradient with
    /// the new inertia term: its initial residual is the one computed afresh. A change of
    /// the loads in between, or another system, makes it compute the gradient again.
    #[test]
    fn a_resumed_solve_starts_from_the_exact_gradient() {
        let mut system = box_on_ground(3, -0.002);
        let weight = 1e4;
        let options = LbfgsOptions {
            tolerance: 0.0,
            absolute_tolerance: 1e-9,
            ..LbfgsOptions::default()
        };
        let mut lbfgs = Lbfgs::new(&mut system, Some(weight), options).unwrap();
        let n = system.node_count();
        let mut x = system.rest_positions().to_vec();
        let mut target: Vec<DVec3> = x.iter().map(|p| *p + DVec3::new(0.0, -1e-3, 0.0)).collect();
        for step in 0..3 {
            let inertia = Inertia::new(&target, weight);
            let expected = fresh_residual(&mut system, &x, &inertia);
            let report = lbfgs.minimize(&mut system, &mut x, Some(&inertia)).unwrap();
            assert!(report.converged);
            let relative = (report.initial_residual - expected).abs() / expected;
            assert!(
                relative < 1e-12,
                "step {step}: {} vs {expected}",
                report.initial_residual
            );
            // The next step's target moves on from the new positions.
            target = x
                .iter()
                .map(|p| *p + DVec3::new(1e-4, -1e-3, 0.0))
                .collect();
            if step == 1 {
                let loads: Vec<DVec3> = (0..n)
                    .map(|v| DVec3::new(0.01 * v as f64, 0.0, 0.0))
                    .collect();
                system.set_loads(&loads).unwrap();
            }
        }
        // The same positions handed with another system (another rest shape, and the
        // same history of changes, one load change): its gradient is computed, not taken
        // from the first system's last solve.
        let mut other = box_on_ground(3, -0.003);
        other.set_loads(&vec![DVec3::ZERO; n]).unwrap();
        let inertia = Inertia::new(&target, weight);
        let expected = fresh_residual(&mut other, &x, &inertia);
        let report = lbfgs.minimize(&mut other, &mut x, Some(&inertia)).unwrap();
        let relative = (report.initial_residual - expected).abs() / expected;
        assert!(
            relative < 1e-12,
            "{} vs {expected}",
            report.initial_residual
        );
    }

    /// A body whose rest shape reaches below the plane: `H0` with its contact set is the
    /// objective's Hessian at rest as the system assembles it, with the ground counted
    /// once.
    #[test]
    fn h0_counts_the_ground_once() {
        let mut system = box_on_ground(3, -0.002);
        let weight = 1e4;
        let options = LbfgsOptions {
            single_precision: false,
            ..LbfgsOptions::default()
        };
        let mut lbfgs = Lbfgs::new(&mut system, Some(weight), options).unwrap();
        let rest = system.rest_positions().to_vec();
        assert!(lbfgs.update_contact(&system, &rest).unwrap());
        assert_eq!(lbfgs.contact.iter().filter(|c| **c).count(), 16);
        let g: Vec<DVec3> = (0..rest.len())
            .map(|v| DVec3::new((v as f64).cos(), 1.0, (0.3 * v as f64).sin()))
            .collect();
        lbfgs.gradient.copy_from_slice(&g);
        lbfgs.stored = 0;
        lbfgs.two_loop(&system).unwrap();
        system
            .hessian(&rest, Some(&Inertia::new(&rest, weight)), true)
            .unwrap();
        let mut expected = g.clone();
        SparseCholesky::new(system.hessian_matrix())
            .unwrap()
            .solve_vector_in_place(flat(&mut expected))
            .unwrap();
        let scale = expected
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs().max_element()));
        for (d, e) in lbfgs.direction.iter().zip(&expected) {
            assert!(
                (*d + *e).abs().max_element() <= 1e-10 * scale,
                "{d} vs {}",
                -*e
            );
        }
    }

    /// The contact changes applied as diagonal updates of the factored `H0` give the
    /// direction of a refactored `H0`, for additions, removals and both at once: to 1e-10
    /// with f64 solves, and with f32 solves to within ten times the rounding error of an
    /// f32 solve with the refactored `H0` itself.
    #[test]
    fn contact_updates_equal_a_refactored_h0() {
        for single_precision in [false, true] {
            contact_updates_equal_a_refactored_h0_in(single_precision);
        }
    }

    fn contact_updates_equal_a_refactored_h0_in(single_precision: bool) {
        let mut system = box_on_ground(4, 0.0);
        let weight = 1e4;
        let options = LbfgsOptions {
            single_precision,
            ..LbfgsOptions::default()
        };
        let mut lbfgs = Lbfgs::new(&mut system, Some(weight), options).unwrap();
        let n = system.node_count();
        let bottom: Vec<usize> = (0..n)
            .filter(|&v| system.rest_positions()[v].y == 0.0)
            .collect();
        assert_eq!(bottom.len(), 25);
        let g: Vec<DVec3> = (0..n)
            .map(|v| DVec3::new((v as f64).sin(), (0.7 * v as f64).cos(), 0.3))
            .collect();
        // Each state: which bottom nodes sit below the plane.
        let states = [0..20, 0..17, 2..22, 0..20];
        let mut ranks = Vec::new();
        for below in states {
            let mut x = system.rest_positions().to_vec();
            for b in below {
                x[bottom[b]].y = -1e-3;
            }
            assert!(lbfgs.update_contact(&system, &x).unwrap());
            ranks.push(lbfgs.contact_update.rank());
            lbfgs.gradient.copy_from_slice(&g);
            lbfgs.stored = 0;
            lbfgs.two_loop(&system).unwrap();
            let contact = lbfgs.contact.clone();
            let (expected, single) = refactored_direction(&mut system, weight, &contact, &g);
            let error = |d: &[DVec3]| {
                d.iter()
                    .zip(&expected)
                    .map(|(d, e)| (*d - *e).abs().max_element())
                    .fold(0.0, f64::max)
            };
            let scale = expected
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs().max_element()));
            let bound = if single_precision {
                10.0 * error(&single)
            } else {
                1e-10 * scale
            };
            let got = error(&lbfgs.direction);
            assert!(
                got <= bound,
                "f32 {single_precision}: error {got:e}, bound {bound:e} (scale {scale:e})"
            );
        }
        // The first state refactors (20 new columns cost more than a refactorization
        // at this size); the next two are updates relative to it (3 removals; 2
        // removals and 2 additions), the last is the factored set again.
        let columns_per_refactor = lbfgs.cholesky.factor_flops() / lbfgs.cholesky.solve_flops();
        assert_eq!(
            ranks,
            [0, 3, 4, 0],
            "{columns_per_refactor} columns per refactorization"
        );
    }
}
