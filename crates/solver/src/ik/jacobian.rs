//! Damped least squares (DLS) / Levenberg-Marquardt IK on the chain Jacobian.
//!
//! With effector targets `t_e`, weights `w_e` and positions `p_e(theta)`, the solver
//! minimises `F = 1/2 sum_e w_e |t_e - p_e|^2` over the angles inside their limits. The
//! stacked, weighted error is `e = [sqrt(w_e) (t_e - p_e)]` and `J` the Jacobian of the
//! weighted positions ([`Chain::jacobian`], rows scaled by `sqrt(w_e)`). Each step is the
//! damped least-squares update
//!
//! ```text
//! dtheta = J^T (J J^T + lambda^2 I)^-1 e   =   (J^T J + lambda^2 I)^-1 J^T e
//! ```
//!
//! (S. R. Buss, "Introduction to inverse kinematics with Jacobian transpose, pseudoinverse
//! and damped least squares methods", 2004, section 5; Y. Nakamura and H. Hanafusa,
//! "Inverse kinematic solutions with singularity robustness for robot manipulator
//! control", 1986; C. W. Wampler, "Manipulator inverse kinematic solutions based on vector
//! formulations and damped least-squares methods", 1986). The solver forms whichever of
//! the two systems is smaller (`3E x 3E` or `n x n`) and factors it by Cholesky; both are
//! symmetric positive definite for `lambda > 0`.
//!
//! **Second-order term** ([`DlsParams::second_order`], on by default). `J^T J` is only
//! the Gauss-Newton part of the Hessian of `F`; the full Hessian is `J^T J - S` with
//!
//! ```text
//! S_ab = sum_e w_e (t_e - p_e) . d^2 p_e / (dtheta_a dtheta_b),
//! d^2 p / (dtheta_a dtheta_b) = w_a x (w_b x (p - q_b))     (angle a before b on the path)
//! ```
//!
//! (`q_b` the pivot of angle `b`). At a reachable target `S` vanishes with the error and
//! the step is the DLS step; at an unreachable one the error stays large and `S` carries
//! all the curvature of the stretched chain, which `J^T J` (singular there) lacks, so
//! plain DLS converges to the closest pose only linearly, and slowly. Each solve starts
//! with DLS steps; after an accepted step that lowers `F` by less than a fifth, the next
//! step is `(J^T J - S + lambda^2 I)^-1 J^T e` (Newton's method with Levenberg-Marquardt
//! damping), and after one that lowers it by more, DLS again: the switching rule of
//! R. Fletcher and C. Xu, "Hybrid methods for nonlinear least squares", IMA J. Numer.
//! Anal. 7, 1987. A reachable target mostly keeps the cheap DLS step, and where
//! `J^T J - S + lambda^2 I` is not positive definite (Cholesky fails; `J^T J - S` is
//! indefinite away from a minimum) the step falls back to DLS.
//!
//! **Adaptive damping** is Levenberg-Marquardt's trust control (Levenberg 1944, Marquardt
//! 1963) with the update of Madsen, Nielsen and Tingleff, "Methods for non-linear least
//! squares problems", 2004, section 3.2: a trial step is accepted only if it lowers `F`.
//! With the gain ratio `rho = (F - F_new) / (dtheta . g - 1/2 dtheta^T H dtheta)`
//! (`g = J^T e`, `H` the model Hessian, `J^T J` or `J^T J - S`), an accepted step lowers
//! `mu = lambda^2` by the factor `max(1/3, 1 - (2 rho - 1)^3)`; a rejected one restores
//! the angles and raises `mu` by a factor `nu` that doubles on each consecutive
//! rejection. The residual is therefore non-increasing from step to step, and at a
//! target out of reach, where no step lowers `F`, the pose stays still.
//!
//! **Joint limits** are handled by projection: the trial angles are clamped into their
//! box, and an angle sitting on a bound whose gradient component points out of the box is
//! frozen for the step (its Jacobian column is dropped), an active-set rule.
//!
//! **Stopping**: converged when the weighted RMS distance `sqrt(2 F / sum w_e)` is within
//! the tolerance; unreachable when the budget runs out, or at a stationary point that is
//! not a saddle. Stationary means the projected gradient vanishes
//! (`|g_d| <= gradient_tolerance * reach * sum w * residual` for every free angle), the
//! clamped step is below `step_tolerance`, or the damping reaches its maximum without
//! progress. There the solver tries the exact minimisation of `F` along each single
//! angle (a weighted CCD step) and, with the second-order term, a step along a direction
//! of negative curvature of `J^T J - S`; if either lowers `F` the point was a saddle (a
//! straight limb pulled towards its root, a knee held at its limit) and the iteration
//! goes on, else it is a local minimum of the distance, the closest pose, reported
//! unreachable.
//!
//! **Warm start**: the chain keeps its angles and the solver its damping between frames.
//! Every buffer is allocated by [`DlsSolver::new`]; [`DlsSolver::solve`] and
//! [`DlsSolver::iterate`] do not allocate.

use glam::DVec3;

use super::chain::Chain;
use super::{IkStatus, Target, check_tolerance};
use crate::error::{Error, Result};

/// Parameters of [`DlsSolver`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DlsParams {
    /// Converged when the weighted RMS effector distance is at most this (metres, > 0).
    pub tolerance: f64,
    /// Budget of trial steps per solve (>= 1).
    pub max_iterations: usize,
    /// Initial damping `lambda` (metres, the unit of the Jacobian's entries per radian).
    pub damping: f64,
    /// Smallest damping the adaptation may reach (metres, > 0).
    pub min_damping: f64,
    /// Largest damping; reaching it without progress stops the solve (metres).
    pub max_damping: f64,
    /// Stationarity threshold on the projected gradient, relative (see the module
    /// documentation; >= 0).
    pub gradient_tolerance: f64,
    /// Stop when the largest clamped angle change of a step is below this (radians, >= 0).
    pub step_tolerance: f64,
    /// Switch to the full Hessian when DLS stalls (see the module documentation):
    /// Newton's method with Levenberg-Marquardt damping, which converges quadratically to
    /// the closest pose at an out-of-reach target, where the Gauss-Newton (DLS) matrix
    /// `J^T J` misses the curvature and crawls. `false` keeps the classic DLS step.
    pub second_order: bool,
}

impl Default for DlsParams {
    fn default() -> Self {
        DlsParams {
            tolerance: 1e-6,
            max_iterations: 100,
            damping: 0.05,
            min_damping: 1e-6,
            max_damping: 1e4,
            gradient_tolerance: 1e-9,
            step_tolerance: 1e-12,
            second_order: true,
        }
    }
}

impl DlsParams {
    fn check(&self) -> Result<()> {
        check_tolerance(self.tolerance)?;
        if self.max_iterations == 0 {
            return Err(Error::invalid_parameter(
                "max_iterations",
                "the iteration budget must be at least 1",
            ));
        }
        let ok = |v: f64| v > 0.0 && v.is_finite();
        if !(ok(self.min_damping) && ok(self.damping) && ok(self.max_damping))
            || self.min_damping > self.damping
            || self.damping > self.max_damping
        {
            return Err(Error::invalid_parameter(
                "damping",
                format!(
                    "need 0 < min_damping <= damping <= max_damping, finite (got {}, {}, {})",
                    self.min_damping, self.damping, self.max_damping
                ),
            ));
        }
        if !(self.gradient_tolerance >= 0.0 && self.gradient_tolerance.is_finite()) {
            return Err(Error::invalid_parameter(
                "gradient_tolerance",
                "must be non-negative and finite",
            ));
        }
        if !(self.step_tolerance >= 0.0 && self.step_tolerance.is_finite()) {
            return Err(Error::invalid_parameter(
                "step_tolerance",
                "must be non-negative and finite",
            ));
        }
        Ok(())
    }
}

/// What one trial step did ([`DlsSolver::iterate`], and the observer of
/// [`DlsSolver::solve_with`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DlsStep {
    /// Weighted RMS residual after the step (unchanged when rejected; metres).
    pub residual: f64,
    /// Whether the step lowered the residual and was kept.
    pub accepted: bool,
    /// Damping `lambda` after the step's adaptation (metres).
    pub damping: f64,
}

enum Trial {
    Accepted,
    Rejected,
    /// No descent direction left inside the limits, or the step is negligible.
    Stationary,
    /// The damping hit its maximum.
    Stalled,
}

/// Damped least-squares / Levenberg-Marquardt solver for all effectors of a chain (see
/// the module documentation).
#[derive(Clone, Debug)]
pub struct DlsSolver {
    params: DlsParams,
    dofs: usize,
    rows: usize,
    /// Weighted Jacobian, row-major `rows x dofs`; frozen angles' columns zeroed.
    jac: Vec<f64>,
    err: Vec<f64>,
    grad: Vec<f64>,
    free: Vec<bool>,
    /// The smaller normal system, `size x size`, factored in place.
    system: Vec<f64>,
    /// Second-order term `S` (`dofs x dofs`, empty without `second_order`).
    curvature: Vec<f64>,
    rhs: Vec<f64>,
    step: Vec<f64>,
    saved: Vec<f64>,
    jstep: Vec<f64>,
    sqrt_w: Vec<f64>,
    /// Current energy `F` and total weight of the last linearisation.
    energy: f64,
    total_weight: f64,
    mu: f64,
    nu: f64,
    /// Whether the next step uses the second-order term.
    newton: bool,
}

impl DlsSolver {
    /// A solver for `chain`'s shape (its angle and effector counts), with every buffer
    /// allocated here.
    pub fn new(chain: &Chain, params: DlsParams) -> Result<Self> {
        params.check()?;
        let dofs = chain.dof_count();
        let rows = 3 * chain.effector_count();
        let size = if params.second_order {
            dofs
        } else {
            dofs.min(rows)
        };
        Ok(DlsSolver {
            params,
            dofs,
            rows,
            jac: vec![0.0; rows * dofs],
            err: vec![0.0; rows],
            grad: vec![0.0; dofs],
            free: vec![true; dofs],
            system: vec![0.0; size * size],
            curvature: vec![0.0; if params.second_order { dofs * dofs } else { 0 }],
            rhs: vec![0.0; size],
            step: vec![0.0; dofs],
            saved: vec![0.0; dofs],
            jstep: vec![0.0; rows],
            sqrt_w: vec![0.0; chain.effector_count()],
            energy: 0.0,
            total_weight: 0.0,
            mu: params.damping * params.damping,
            nu: 2.0,
            newton: false,
        })
    }

    /// The parameters.
    pub fn params(&self) -> DlsParams {
        self.params
    }

    /// Current damping `lambda` (metres).
    pub fn damping(&self) -> f64 {
        self.mu.sqrt()
    }

    /// Resets the damping to its initial value (the warm start otherwise carries it over
    /// from the previous solve).
    pub fn reset(&mut self) {
        self.mu = self.params.damping * self.params.damping;
        self.nu = 2.0;
        self.newton = false;
    }

    fn check(&mut self, chain: &Chain, targets: &[Target]) -> Result<()> {
        if chain.dof_count() != self.dofs || 3 * chain.effector_count() != self.rows {
            return Err(Error::DimensionMismatch {
                what: "chain (angles and effectors) the solver was built for",
                expected: self.dofs + self.rows / 3,
                got: chain.dof_count() + chain.effector_count(),
            });
        }
        if targets.len() != chain.effector_count() {
            return Err(Error::DimensionMismatch {
                what: "targets",
                expected: chain.effector_count(),
                got: targets.len(),
            });
        }
        let mut total = 0.0;
        for (i, t) in targets.iter().enumerate() {
            if !t.position.is_finite() {
                return Err(Error::NonFinite {
                    what: "target",
                    index: i,
                });
            }
            if !(t.weight >= 0.0 && t.weight.is_finite()) {
                return Err(Error::invalid_parameter(
                    "weight",
                    format!(
                        "target {i} has weight {}; weights must be finite and >= 0",
                        t.weight
                    ),
                ));
            }
            self.sqrt_w[i] = t.weight.sqrt();
            total += t.weight;
        }
        if total.is_nan() || total <= 0.0 {
            return Err(Error::invalid_parameter(
                "weight",
                "at least one target needs a positive weight",
            ));
        }
        self.total_weight = total;
        Ok(())
    }

    /// `F` at the current pose, filling the weighted error.
    fn evaluate(&mut self, chain: &Chain, targets: &[Target]) -> f64 {
        let mut f = 0.0;
        for (e, t) in targets.iter().enumerate() {
            let r = (t.position - chain.effector_position(e)) * self.sqrt_w[e];
            self.err[3 * e] = r.x;
            self.err[3 * e + 1] = r.y;
            self.err[3 * e + 2] = r.z;
            f += 0.5 * r.length_squared();
        }
        f
    }

    fn residual(&self, energy: f64) -> f64 {
        (2.0 * energy / self.total_weight).max(0.0).sqrt()
    }

    /// Jacobian, gradient and the active set at the current pose. Returns the largest
    /// free gradient component.
    fn linearise(&mut self, chain: &Chain) -> f64 {
        chain.jacobian_weighted(Some(&self.sqrt_w), &mut self.jac);
        let (n, m) = (self.dofs, self.rows);
        for d in 0..n {
            self.grad[d] = 0.0;
        }
        for r in 0..m {
            let e = self.err[r];
            let row = &self.jac[r * n..(r + 1) * n];
            for d in 0..n {
                self.grad[d] += row[d] * e;
            }
        }
        let mut largest: f64 = 0.0;
        let angles = chain.angles();
        for d in 0..n {
            let l = chain.limits()[d];
            let g = self.grad[d];
            // The step direction is along +g to first order.
            let blocked = (angles[d] >= l.max && g > 0.0) || (angles[d] <= l.min && g < 0.0);
            self.free[d] = !blocked;
            if blocked {
                for r in 0..m {
                    self.jac[r * n + d] = 0.0;
                }
            } else {
                largest = largest.max(g.abs());
            }
        }
        if self.newton {
            self.second_order_term(chain);
        }
        largest
    }

    /// `S = sum_e w_e (t_e - p_e) . d^2 p_e / (dtheta_a dtheta_b)` over free angles. For
    /// angle `a` before angle `b` on an effector's path (so `a`'s rotation carries `b`'s
    /// axis and pivot), `d^2 p / (dtheta_a dtheta_b) = w_a x (w_b x (p - q_b))`, so with
    /// the weighted error `e` and weighted Jacobian column `J_b`,
    /// `S_ab = J_b . (e x w_a)`.
    fn second_order_term(&mut self, chain: &Chain) {
        let n = self.dofs;
        self.curvature.iter_mut().for_each(|v| *v = 0.0);
        for e in 0..chain.effector_count() {
            let err = DVec3::new(self.err[3 * e], self.err[3 * e + 1], self.err[3 * e + 2]);
            if err == DVec3::ZERO {
                continue;
            }
            for a in 0..n {
                if !self.free[a] || !chain.moves(e, chain.dof_joint(a)) {
                    continue;
                }
                let u = err.cross(chain.dof_axis_world(a));
                for b in a..n {
                    let col = DVec3::new(
                        self.jac[(3 * e) * n + b],
                        self.jac[(3 * e + 1) * n + b],
                        self.jac[(3 * e + 2) * n + b],
                    );
                    // Zero for frozen angles and angles off the path (zeroed columns).
                    self.curvature[a * n + b] += col.dot(u);
                }
            }
        }
        for a in 0..n {
            for b in a + 1..n {
                self.curvature[b * n + a] = self.curvature[a * n + b];
            }
        }
    }

    /// Solves the damped system for `self.step` (zero for frozen angles). `false` when
    /// the factorization fails (only possible for a degenerate damping).
    fn damped_step(&mut self) -> bool {
        let (n, m) = (self.dofs, self.rows);
        let mu = self.mu;
        if m <= n && !self.newton {
            // (J J^T + mu I) y = e,  dtheta = J^T y
            for i in 0..m {
                for j in 0..=i {
                    let (ri, rj) = (&self.jac[i * n..(i + 1) * n], &self.jac[j * n..(j + 1) * n]);
                    let mut s = 0.0;
                    for d in 0..n {
                        s += ri[d] * rj[d];
                    }
                    self.system[i * m + j] = s;
                    self.system[j * m + i] = s;
                }
                self.system[i * m + i] += mu;
                self.rhs[i] = self.err[i];
            }
            if !cholesky_solve(&mut self.system, &mut self.rhs, m) {
                return false;
            }
            for d in 0..n {
                let mut s = 0.0;
                for r in 0..m {
                    s += self.jac[r * n + d] * self.rhs[r];
                }
                self.step[d] = s;
            }
        } else {
            // (J^T J - S + mu I) dtheta = J^T e   (S = 0 without the second-order term)
            for a in 0..n {
                for b in 0..=a {
                    let mut s = 0.0;
                    for r in 0..m {
                        s += self.jac[r * n + a] * self.jac[r * n + b];
                    }
                    if self.newton {
                        s -= self.curvature[a * n + b];
                    }
                    self.system[a * n + b] = s;
                    self.system[b * n + a] = s;
                }
                self.system[a * n + a] += mu;
                self.rhs[a] = if self.free[a] { self.grad[a] } else { 0.0 };
            }
            if !cholesky_solve(&mut self.system, &mut self.rhs, n) {
                return false;
            }
            self.step.copy_from_slice(&self.rhs);
        }
        for d in 0..n {
            if !self.free[d] {
                self.step[d] = 0.0;
            }
        }
        true
    }

    fn raise_damping(&mut self) -> bool {
        let max = self.params.max_damping * self.params.max_damping;
        if self.mu >= max {
            return false;
        }
        self.mu = (self.mu * self.nu).min(max);
        self.nu *= 2.0;
        true
    }

    /// One trial step from the current linearisation.
    fn trial(&mut self, chain: &mut Chain, targets: &[Target]) -> Trial {
        let mut solved = self.damped_step();
        if !solved && self.newton {
            // J^T J - S + mu I is indefinite: take the DLS step instead.
            self.newton = false;
            solved = self.damped_step();
        }
        if !solved {
            return if self.raise_damping() {
                Trial::Rejected
            } else {
                Trial::Stalled
            };
        }
        // Clamped trial angles; `step` becomes the change actually applied.
        let n = self.dofs;
        self.saved.copy_from_slice(chain.angles());
        let mut largest: f64 = 0.0;
        {
            let (angles, limits) = chain.angles_and_limits_mut();
            for d in 0..n {
                let new = limits[d].clamp(self.saved[d] + self.step[d]);
                angles[d] = new;
                self.step[d] = new - self.saved[d];
                largest = largest.max(self.step[d].abs());
            }
        }
        if largest <= self.params.step_tolerance {
            chain.angles_mut().copy_from_slice(&self.saved);
            return Trial::Stationary;
        }
        // Predicted decrease of the linear model: dtheta . g - 1/2 |J dtheta|^2.
        let m = self.rows;
        let mut predicted = 0.0;
        for d in 0..n {
            predicted += self.step[d] * self.grad[d];
        }
        for r in 0..m {
            let row = &self.jac[r * n..(r + 1) * n];
            let mut s = 0.0;
            for d in 0..n {
                s += row[d] * self.step[d];
            }
            self.jstep[r] = s;
            predicted -= 0.5 * s * s;
        }
        if self.newton {
            // + 1/2 dtheta^T S dtheta: the model's Hessian is J^T J - S.
            for a in 0..n {
                let mut s = 0.0;
                for b in 0..n {
                    s += self.curvature[a * n + b] * self.step[b];
                }
                predicted += 0.5 * self.step[a] * s;
            }
        }
        chain.update();
        let energy = self.evaluate(chain, targets);
        if energy < self.energy {
            let rho = if predicted > 0.0 {
                (self.energy - energy) / predicted
            } else {
                0.5
            };
            let min = self.params.min_damping * self.params.min_damping;
            self.mu = (self.mu * (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3))).max(min);
            self.nu = 2.0;
            // Fletcher and Xu's switch: a step that removes less than a fifth of F
            // signals a large residual; the next step uses the full Hessian, and goes back
            // to Gauss-Newton (DLS) after a step that removes more.
            self.newton = self.params.second_order && self.energy - energy < 0.2 * self.energy;
            self.energy = energy;
            Trial::Accepted
        } else {
            chain.angles_mut().copy_from_slice(&self.saved);
            chain.update();
            self.evaluate(chain, targets);
            if self.raise_damping() {
                Trial::Rejected
            } else {
                Trial::Stalled
            }
        }
    }

    /// The exact minimisation of `F` along each single angle, clamped to its limits, and
    /// the one that lowers `F` most, if it lowers it by more than `1e-12 F`. Turning
    /// angle `d` (axis `w` through `q`) by `delta` rotates every effector it moves, so with
    /// `r_e = p_e - q`, `s_e = t_e - q` and `r_perp` the part of `r_e` across the axis,
    ///
    /// ```text
    /// F(delta) = F(0) - B (cos(delta) - 1) - C sin(delta),
    /// B = sum_e w_e s_e . r_perp,e,   C = sum_e w_e s_e . (w x r_e),
    /// delta* = atan2(C, B)
    /// ```
    ///
    /// (the cyclic-coordinate-descent step of [`super::ccd`], weighted over effectors). At
    /// a local minimum every `delta*` is zero; at a saddle some is not. Keeps the pose and
    /// returns `false` when nothing improves. Allocation-free.
    fn coordinate_escape(&mut self, chain: &mut Chain, targets: &[Target]) -> bool {
        let n = self.dofs;
        let mut best = (0usize, 0.0f64, 0.0f64);
        for d in 0..n {
            let j = chain.dof_joint(d);
            let w = chain.dof_axis_world(d);
            let q = chain.joint_position(j);
            let (mut b, mut c) = (0.0, 0.0);
            for (e, t) in targets.iter().enumerate() {
                if t.weight == 0.0 || !chain.moves(e, j) {
                    continue;
                }
                let r = chain.effector_position(e) - q;
                let s = t.position - q;
                b += t.weight * s.dot(r - r.dot(w) * w);
                c += t.weight * s.dot(w.cross(r));
            }
            let angle = chain.angles()[d];
            let delta = chain.limits()[d].clamp(angle + f64::atan2(c, b)) - angle;
            // Decrease of F (the weighted energy is half the weighted squared distance).
            let decrease = b * (delta.cos() - 1.0) + c * delta.sin();
            if decrease > best.2 {
                best = (d, delta, decrease);
            }
        }
        let (d, delta, decrease) = best;
        if decrease <= 1e-12 * self.energy || delta.abs() <= self.params.step_tolerance {
            return false;
        }
        let before = chain.angles()[d];
        let (angles, limits) = chain.angles_and_limits_mut();
        angles[d] = limits[d].clamp(before + delta);
        chain.update();
        let energy = self.evaluate(chain, targets);
        if energy < self.energy {
            self.energy = energy;
            // A new region: restart the damping from its initial value.
            self.mu = self.mu.min(self.params.damping * self.params.damping);
            self.nu = 2.0;
            true
        } else {
            chain.angles_mut()[d] = before;
            chain.update();
            self.evaluate(chain, targets);
            false
        }
    }

    /// Leaves a saddle: a single-angle minimisation ([`DlsSolver::coordinate_escape`]),
    /// else, with the second-order term, a step along a direction of negative curvature.
    fn escape(&mut self, chain: &mut Chain, targets: &[Target]) -> bool {
        self.coordinate_escape(chain, targets)
            || (self.params.second_order && self.curvature_escape(chain, targets))
    }

    /// A direction `d` with `d^T H d < 0` for the Hessian `H = J^T J - S` at the current
    /// (stationary) pose, from the first non-positive pivot `p` of its Cholesky
    /// factorization: with the leading factor `L` and `l_j = L^-1 H[0..j, j]`,
    /// `d = (-L^-T l_j, 1, 0, ...)` has `d^T H d = p` (Gill and Murray, "Newton-type
    /// methods for unconstrained and linearly constrained optimization", Math.
    /// Programming 7, 1974; Moré and Sorensen, "On the use of directions of negative
    /// curvature in a modified Newton method", Math. Programming 16, 1979). Zero pivots
    /// (angles that move nothing, frozen angles) are replaced by 1, which can only raise
    /// `d^T H d`. The step along `+-d` (the sign that does not climb, and keeps frozen
    /// angles off their bounds) is halved from 0.5 rad until `F` drops. Allocation-free.
    fn curvature_escape(&mut self, chain: &mut Chain, targets: &[Target]) -> bool {
        let (n, m) = (self.dofs, self.rows);
        self.energy = self.evaluate(chain, targets);
        self.linearise(chain);
        self.second_order_term(chain);
        for a in 0..n {
            for b in 0..n {
                let mut s = 0.0;
                for r in 0..m {
                    s += self.jac[r * n + a] * self.jac[r * n + b];
                }
                self.system[a * n + b] = s - self.curvature[a * n + b];
            }
        }
        let scale = (0..n).fold(0.0f64, |acc, a| acc.max(self.system[a * n + a].abs()));
        let tiny = 1e-12 * scale.max(f64::MIN_POSITIVE);
        // Factor, replacing negligible pivots, until a clearly negative one.
        let mut negative = None;
        let mut start = 0;
        while start < n {
            match cholesky_factor_from(&mut self.system, n, start, tiny) {
                Ok(()) => break,
                Err((j, p)) if p < -tiny => {
                    negative = Some(j);
                    break;
                }
                Err((j, _)) => {
                    self.system[j * n + j] = 1.0;
                    for i in j + 1..n {
                        let mut s = self.system[i * n + j];
                        for k in 0..j {
                            s -= self.system[i * n + k] * self.system[j * n + k];
                        }
                        self.system[i * n + j] = s;
                    }
                    start = j + 1;
                }
            }
        }
        let Some(j) = negative else {
            return false;
        };
        // d = (-L^-T l_j, 1, 0, ...), in `step`.
        self.step.iter_mut().for_each(|v| *v = 0.0);
        self.step[j] = 1.0;
        for i in (0..j).rev() {
            let mut s = -self.system[j * n + i];
            for k in i + 1..j {
                s -= self.system[k * n + i] * self.step[k];
            }
            self.step[i] = s / self.system[i * n + i];
        }
        let mut along = 0.0;
        for d in 0..n {
            if !self.free[d] {
                self.step[d] = 0.0;
            }
            along += self.step[d] * self.grad[d];
        }
        let largest = self.step.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
        if largest == 0.0 {
            return false;
        }
        let sign = if along < 0.0 { -1.0 } else { 1.0 };
        self.saved.copy_from_slice(chain.angles());
        let mut alpha = sign * 0.5 / largest;
        for _ in 0..30 {
            {
                let (angles, limits) = chain.angles_and_limits_mut();
                for d in 0..n {
                    angles[d] = limits[d].clamp(self.saved[d] + alpha * self.step[d]);
                }
            }
            chain.update();
            let energy = self.evaluate(chain, targets);
            if energy < self.energy * (1.0 - 1e-12) {
                self.energy = energy;
                self.mu = self.mu.min(self.params.damping * self.params.damping);
                self.nu = 2.0;
                return true;
            }
            alpha *= 0.5;
        }
        chain.angles_mut().copy_from_slice(&self.saved);
        chain.update();
        self.evaluate(chain, targets);
        false
    }

    fn stationary(&self, largest_gradient: f64, reach: f64) -> bool {
        let r = self.residual(self.energy);
        largest_gradient <= self.params.gradient_tolerance * reach * self.total_weight * r
    }

    /// One trial step from the chain's current pose: linearise, solve the damped system,
    /// clamp, keep the step if it lowers the residual (else restore the pose and raise the
    /// damping). Allocation-free.
    pub fn iterate(&mut self, chain: &mut Chain, targets: &[Target]) -> Result<DlsStep> {
        self.check(chain, targets)?;
        self.energy = self.evaluate(chain, targets);
        self.linearise(chain);
        let accepted = matches!(self.trial(chain, targets), Trial::Accepted);
        Ok(DlsStep {
            residual: self.residual(self.energy),
            accepted,
            damping: self.mu.sqrt(),
        })
    }

    /// Solves from the chain's current pose (see the module documentation for the
    /// stopping rules). The residual is the weighted RMS effector distance. Allocation-free.
    pub fn solve(&mut self, chain: &mut Chain, targets: &[Target]) -> Result<IkStatus> {
        self.solve_with(chain, targets, |_| {})
    }

    /// [`DlsSolver::solve`], calling `observer` after every trial step.
    pub fn solve_with(
        &mut self,
        chain: &mut Chain,
        targets: &[Target],
        mut observer: impl FnMut(&DlsStep),
    ) -> Result<IkStatus> {
        self.check(chain, targets)?;
        let tol = self.params.tolerance;
        let reach = (0..chain.effector_count())
            .map(|e| chain.reach(e))
            .fold(0.0, f64::max);
        // Warm start: keep a small damping, but do not start above the initial one.
        let initial = self.params.damping * self.params.damping;
        self.mu = self.mu.min(initial);
        self.nu = 2.0;
        self.newton = false;
        self.energy = self.evaluate(chain, targets);
        let mut iterations = 0;
        'outer: loop {
            let residual = self.residual(self.energy);
            if residual <= tol {
                return Ok(IkStatus::Converged {
                    iterations,
                    residual,
                });
            }
            if iterations >= self.params.max_iterations {
                break;
            }
            let largest = self.linearise(chain);
            let mut stuck = self.stationary(largest, reach);
            while !stuck {
                if iterations >= self.params.max_iterations {
                    break 'outer;
                }
                iterations += 1;
                let outcome = self.trial(chain, targets);
                let step = DlsStep {
                    residual: self.residual(self.energy),
                    accepted: matches!(outcome, Trial::Accepted),
                    damping: self.mu.sqrt(),
                };
                observer(&step);
                match outcome {
                    Trial::Accepted => continue 'outer,
                    Trial::Rejected => {}
                    Trial::Stationary | Trial::Stalled => stuck = true,
                }
            }
            // A first-order stationary point above the tolerance: a local minimum, or a
            // saddle (a straight limb pulled towards its root) that one exact coordinate
            // minimisation leaves.
            if iterations >= self.params.max_iterations || !self.escape(chain, targets) {
                break;
            }
            iterations += 1;
            observer(&DlsStep {
                residual: self.residual(self.energy),
                accepted: true,
                damping: self.mu.sqrt(),
            });
        }
        Ok(IkStatus::from_residual(
            self.residual(self.energy),
            tol,
            iterations,
        ))
    }
}

/// Cholesky factorization `A = L L^T` in place (row-major `n x n`, `L` in the lower
/// triangle). On a pivot `<= 0` returns its index `j` and value
/// `p = A_jj - sum_k L_jk^2`; rows and columns before `j` then hold the factor of the
/// leading `j x j` block and row `j` holds `l_j = L^-1 A[0..j, j]`.
fn cholesky_factor(a: &mut [f64], n: usize) -> Result<(), (usize, f64)> {
    cholesky_factor_from(a, n, 0, 0.0)
}

/// [`cholesky_factor`] resumed at column `start` (columns before it already factored),
/// stopping at pivots `<= min_pivot`.
fn cholesky_factor_from(
    a: &mut [f64],
    n: usize,
    start: usize,
    min_pivot: f64,
) -> Result<(), (usize, f64)> {
    for j in start..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= min_pivot {
            return Err((j, d));
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    Ok(())
}

/// Solves `A x = b` in place for a symmetric positive definite row-major `n x n` matrix
/// (Cholesky `A = L L^T`, `L` overwriting the lower triangle; `b` becomes `x`). `false`
/// on a non-positive pivot.
fn cholesky_solve(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    if cholesky_factor(a, n).is_err() {
        return false;
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_small_spd_system() {
        // A = [[4, 2, 0], [2, 5, 1], [0, 1, 3]], x = [1, -2, 0.5].
        let a0 = [4.0, 2.0, 0.0, 2.0, 5.0, 1.0, 0.0, 1.0, 3.0];
        let x = [1.0, -2.0, 0.5];
        let mut b = [0.0; 3];
        for i in 0..3 {
            for j in 0..3 {
                b[i] += a0[i * 3 + j] * x[j];
            }
        }
        let mut a = a0;
        assert!(cholesky_solve(&mut a, &mut b, 3));
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
        let mut singular = [1.0, 1.0, 1.0, 1.0];
        assert!(!cholesky_solve(&mut singular, &mut [1.0, 1.0], 2));
    }
}
