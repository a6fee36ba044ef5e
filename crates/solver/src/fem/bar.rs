//! The 1D bar: `n` two-node linear elements on `[0, L]`, fixed at `X = 0`, pulled by a
//! traction `t` (force per unit cross-section area) at `X = L` and, optionally, by a
//! uniform axial body force `b` (force per unit rest volume, `rho g` for a hanging bar).
//!
//! With nodes `X_0 = 0 < X_1 < ... < X_n = L`, deformed positions `x_i` and the element
//! stretch `s_e = (x_{e+1} - x_e) / (X_{e+1} - X_e)`, the potential per unit area is
//! `sum_e (X_{e+1} - X_e) W(s_e) - t x_n`. Its stationarity says every element carries
//! the nominal stress `P(s_e) = W'(s_e) = t`: the exact solution is a uniform stretch
//! `s*` with `P(s*) = t`, `x(X) = s* X`. For the linear material `W = E/2 (s - 1)^2` that
//! is the classical `u(X) = t X / E`; linear elements represent a linear displacement
//! exactly, so the FEM nodal values equal it to rounding on any mesh.
//!
//! With the body force the potential gains `-int_0^L b x dX`, which on linear elements is
//! the consistent nodal load `b h_e / 2` at both ends of every element. Equilibrium of the
//! exact bar is `dP/dX = -b`, so the nominal stress is `N(X) = t + b (L - X)` and
//! `x(X) = int_0^X s(Y) dY` with `P(s(Y)) = N(Y)`. Summing the nodal equilibria from the
//! free end shows that element `e` carries exactly `N` at its midpoint `m_e`: the FEM
//! nodal positions are the midpoint rule `x_i = sum_{e < i} h_e s(m_e)` of that integral.
//! For the linear material `s - 1` is linear in `X`, the midpoint rule is exact and the
//! nodal values equal the closed form `u(X) = (t X + b (L X - X^2 / 2)) / E` on any
//! mesh; between the nodes the linear interpolant misses the parabola by up to
//! `b h^2 / (8 E)` (second order). Nonlinear materials are second order at the nodes too.
//!
//! Nonlinear materials (uniaxial strain, the 3D formulas at `F = diag(s, 1, 1)`):
//! - StVK: `W = E/8 (s^2 - 1)^2`, `P = E/2 (s^2 - 1) s` (with `E = lambda + 2 mu` the
//!   constrained modulus in 3D).
//! - Neo-Hookean: `W = mu/2 (s^2 - 1) - mu log s + lambda/2 (log s)^2`,
//!   `P = mu (s - 1/s) + lambda log(s) / s`.
//!
//! The nonlinear system is solved by Newton's method (tridiagonal Hessian, factorized by
//! [`SparseCholesky`]) with a backtracking line search.

use nalgebra_sparse::CsrMatrix;

use super::material::Lame;
use crate::error::{Error, Result};
use crate::linalg::SparseCholesky;

/// A 1D material law `W(s)` of the stretch `s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BarMaterial {
    /// `W = E/2 (s - 1)^2`.
    Linear {
        /// Young's modulus (Pa).
        youngs_modulus: f64,
    },
    /// `W = E/8 (s^2 - 1)^2`.
    Stvk {
        /// Modulus (Pa).
        youngs_modulus: f64,
    },
    /// `W = mu/2 (s^2 - 1) - mu log s + lambda/2 (log s)^2`.
    NeoHookean {
        /// Lamé parameters.
        lame: Lame,
    },
}

impl BarMaterial {
    /// Energy density `W(s)`; `+inf` for `s <= 0` with Neo-Hookean.
    pub fn energy(&self, s: f64) -> f64 {
        match *self {
            BarMaterial::Linear { youngs_modulus: e } => 0.5 * e * (s - 1.0) * (s - 1.0),
            BarMaterial::Stvk { youngs_modulus: e } => e / 8.0 * (s * s - 1.0) * (s * s - 1.0),
            BarMaterial::NeoHookean { lame } => {
                if s <= 0.0 {
                    return f64::INFINITY;
                }
                let l = s.ln();
                0.5 * lame.mu * (s * s - 1.0) - lame.mu * l + 0.5 * lame.lambda * l * l
            }
        }
    }

    /// Nominal stress `P(s) = W'(s)`.
    pub fn stress(&self, s: f64) -> f64 {
        match *self {
            BarMaterial::Linear { youngs_modulus: e } => e * (s - 1.0),
            BarMaterial::Stvk { youngs_modulus: e } => 0.5 * e * (s * s - 1.0) * s,
            BarMaterial::NeoHookean { lame } => lame.mu * (s - 1.0 / s) + lame.lambda * s.ln() / s,
        }
    }

    /// Tangent `W''(s)`.
    pub fn tangent(&self, s: f64) -> f64 {
        match *self {
            BarMaterial::Linear { youngs_modulus: e } => e,
            BarMaterial::Stvk { youngs_modulus: e } => 0.5 * e * (3.0 * s * s - 1.0),
            BarMaterial::NeoHookean { lame } => {
                lame.mu * (1.0 + 1.0 / (s * s)) + lame.lambda * (1.0 - s.ln()) / (s * s)
            }
        }
    }

    /// The exact stretch `s*` with `P(s*) = t` on the branch through `s = 1`, found by
    /// bisection on `[lo, hi]` where `P` is increasing (independent of the FEM solve).
    pub fn exact_stretch(&self, traction: f64) -> Result<f64> {
        let (mut lo, mut hi) = match *self {
            BarMaterial::Stvk { .. } => (1.0 / 3f64.sqrt() + 1e-12, 10.0),
            _ => (1e-6, 10.0),
        };
        if !(self.stress(lo) <= traction && self.stress(hi) >= traction) {
            return Err(Error::invalid_parameter(
                "traction",
                format!("no stretch in [{lo}, {hi}] carries the traction {traction}"),
            ));
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.stress(mid) < traction {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(0.5 * (lo + hi))
    }
}

/// A bar on rest nodes `0 = X_0 < ... < X_n = L`.
#[derive(Clone, Debug, PartialEq)]
pub struct Bar {
    nodes: Vec<f64>,
    material: BarMaterial,
}

/// The solution of [`Bar::solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct BarSolution {
    /// Deformed node positions `x_i`.
    pub positions: Vec<f64>,
    /// Displacements `u_i = x_i - X_i`.
    pub displacements: Vec<f64>,
    /// Newton iterations.
    pub iterations: usize,
    /// Final residual (max-norm of the free gradient, force per area).
    pub residual: f64,
}

impl Bar {
    /// A bar of `elements` equal elements on `[0, length]`.
    pub fn uniform(length: f64, elements: usize, material: BarMaterial) -> Result<Self> {
        if !(length.is_finite() && length > 0.0) {
            return Err(Error::invalid_parameter(
                "length",
                "the bar length must be positive",
            ));
        }
        if elements == 0 {
            return Err(Error::invalid_parameter(
                "elements",
                "the bar needs at least one element",
            ));
        }
        Self::with_nodes(
            (0..=elements)
                .map(|i| length * i as f64 / elements as f64)
                .collect(),
            material,
        )
    }

    /// A bar on the given rest nodes (strictly increasing, starting at 0).
    pub fn with_nodes(nodes: Vec<f64>, material: BarMaterial) -> Result<Self> {
        if nodes.len() < 2 || nodes[0] != 0.0 {
            return Err(Error::invalid_parameter(
                "nodes",
                "at least two nodes, the first at 0",
            ));
        }
        if let Some(e) = nodes
            .windows(2)
            .position(|w| !(w[1] > w[0] && w[1].is_finite()))
        {
            return Err(Error::invalid_parameter(
                "nodes",
                format!("element {e} has non-positive length"),
            ));
        }
        Ok(Bar { nodes, material })
    }

    /// Rest node coordinates.
    pub fn nodes(&self) -> &[f64] {
        &self.nodes
    }

    /// Solves for the equilibrium under the end traction `traction` by Newton's method
    /// (tolerance: residual `<= 1e-13 (|t| + modulus)`).
    pub fn solve(&self, traction: f64) -> Result<BarSolution> {
        self.solve_with_body_force(traction, 0.0)
    }

    /// Solves for the equilibrium under the end traction `traction` (force per area at
    /// `X = L`) and the uniform axial body force `body_force` (force per rest volume,
    /// along `+X`), by Newton's method (tolerance: residual
    /// `<= 1e-13 (|t| + |b| L + modulus)`).
    pub fn solve_with_body_force(&self, traction: f64, body_force: f64) -> Result<BarSolution> {
        if !traction.is_finite() {
            return Err(Error::invalid_parameter(
                "traction",
                "the end traction must be finite",
            ));
        }
        if !body_force.is_finite() {
            return Err(Error::invalid_parameter(
                "body_force",
                "the body force must be finite",
            ));
        }
        let n = self.nodes.len() - 1; // unknowns x_1..x_n
        let mut x: Vec<f64> = self.nodes.clone();
        let lengths: Vec<f64> = self.nodes.windows(2).map(|w| w[1] - w[0]).collect();
        // Tridiagonal pattern over the n free nodes.
        let mut offsets = vec![0];
        let mut columns = Vec::new();
        for i in 0..n {
            for j in i.saturating_sub(1)..(i + 2).min(n) {
                columns.push(j);
            }
            offsets.push(columns.len());
        }
        let nnz = columns.len();
        let mut matrix = CsrMatrix::try_from_csr_data(n, n, offsets, columns, vec![0.0; nnz])
            .map_err(|e| Error::LinearAlgebra(e.to_string()))?;
        let length = self.nodes[n];
        let scale = traction.abs() + body_force.abs() * length + self.material.tangent(1.0).abs();
        // External work is measured from the rest positions (u, not x) so that line-search
        // differences stay above rounding.
        let energy = |x: &[f64]| -> f64 {
            let mut e = -traction * (x[n] - self.nodes[n]);
            for (k, h) in lengths.iter().enumerate() {
                let (u0, u1) = (x[k] - self.nodes[k], x[k + 1] - self.nodes[k + 1]);
                e += h * self.material.energy((x[k + 1] - x[k]) / h)
                    - body_force * h * 0.5 * (u0 + u1);
            }
            e
        };
        // The size of the terms summed in `energy`, for its rounding floor.
        let energy_size = |x: &[f64]| -> f64 {
            let mut size = (traction * (x[n] - self.nodes[n])).abs();
            for (k, h) in lengths.iter().enumerate() {
                let (u0, u1) = (x[k] - self.nodes[k], x[k + 1] - self.nodes[k + 1]);
                size += (h * self.material.energy((x[k + 1] - x[k]) / h)).abs()
                    + (body_force * h * 0.5 * (u0 + u1)).abs();
            }
            size
        };
        let mut gradient = vec![0.0; n];
        let mut step = vec![0.0; n];
        let mut trial = x.clone();
        let mut cholesky: Option<SparseCholesky> = None;
        let mut iterations = 0;
        let mut residual = f64::INFINITY;
        for _ in 0..100 {
            // Gradient over free nodes 1..=n (index i - 1).
            gradient.fill(0.0);
            gradient[n - 1] -= traction;
            for (k, h) in lengths.iter().enumerate() {
                let p = self.material.stress((x[k + 1] - x[k]) / h);
                let load = 0.5 * body_force * h;
                if k >= 1 {
                    gradient[k - 1] -= p + load;
                }
                gradient[k] += p - load;
            }
            residual = gradient.iter().fold(0.0, |m: f64, g| m.max(g.abs()));
            if residual <= 1e-13 * scale {
                break;
            }
            let values = matrix.values_mut();
            values.fill(0.0);
            // Row i holds columns i-1, i, i+1 (those that exist).
            let add = |r: usize, c: usize, v: f64, values: &mut [f64]| {
                let start = if r == 0 { 0 } else { 3 * r - 1 };
                let first = r.saturating_sub(1);
                values[start + (c - first)] += v;
            };
            for (k, h) in lengths.iter().enumerate() {
                let kk = self.material.tangent((x[k + 1] - x[k]) / h) / h;
                add(k, k, kk, values);
                if k >= 1 {
                    add(k - 1, k - 1, kk, values);
                    add(k - 1, k, -kk, values);
                    add(k, k - 1, -kk, values);
                }
            }
            match cholesky.as_mut() {
                Some(c) => c.refactor(&matrix)?,
                None => cholesky = Some(SparseCholesky::new(&matrix)?),
            }
            for (s, g) in step.iter_mut().zip(&gradient) {
                *s = -g;
            }
            if let Some(c) = cholesky.as_mut() {
                c.solve_vector_in_place(&mut step)?;
            }
            let e0 = energy(&x);
            let slope: f64 = step.iter().zip(&gradient).map(|(s, g)| s * g).sum();
            // When the Newton decrement `-slope = g^T H^-1 g` is below the rounding floor
            // of the energy, the Armijo test compares noise (and may accept tiny steps
            // forever): take the full step, as in the quadratic convergence region.
            let floor = 1e3 * f64::EPSILON * energy_size(&x);
            let mut a = 1.0;
            let mut accepted = false;
            for _ in 0..50 {
                for i in 0..n {
                    trial[i + 1] = x[i + 1] + a * step[i];
                }
                let e = energy(&trial);
                if e.is_finite() && (e <= e0 + 1e-4 * a * slope || -slope <= floor) {
                    accepted = true;
                    break;
                }
                a *= 0.5;
            }
            if !accepted {
                // At the rounding floor of the energy: take the full step if it is tiny.
                for i in 0..n {
                    trial[i + 1] = x[i + 1] + step[i];
                }
            }
            x.copy_from_slice(&trial);
            iterations += 1;
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFiniteState {
                what: "bar positions",
                node: 0,
            });
        }
        let displacements = x
            .iter()
            .zip(&self.nodes)
            .map(|(x, rest)| x - rest)
            .collect();
        Ok(BarSolution {
            positions: x,
            displacements,
            iterations,
            residual,
        })
    }
}
