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
//!
//! # Reference solutions and errors
//!
//! [`BarReference`] is the exact displacement `u(X)` a FEM solution is measured against:
//! the closed form above for the linear material, and for the nonlinear ones
//! `u(X) = int_0^X (s(Y) - 1) dY` with `P(s(Y)) = N(Y)` ([`BarMaterial::exact_stretch`]),
//! integrated by Simpson's rule on [`REFERENCE_INTERVALS`] equal intervals and
//! interpolated between the table points by cubic Hermite pieces through `u` and
//! `u' = s - 1` (both fourth order in the table spacing, far below the FEM error).
//!
//! [`BarReference::errors`] measures a piecewise linear FEM displacement `u_h` against it
//! ([`BarErrors`]): the max error `max |u_h - u|` (the nodes and [`ERROR_SAMPLES`] equal
//! steps per element), the L2 error `sqrt(int_0^L (u_h - u)^2 dX)` by four-point
//! Gauss-Legendre quadrature per element ([`GAUSS_LEGENDRE_4`]) and the nodal max error.
//! For the linear material under the body force `b` alone the FEM nodal values are exact
//! and `u_h` is the linear interpolant of the parabola, whose error on an element of
//! length `h` is `b / (2 E) (X - X_a) (X_b - X)` (Strang and Fix 1973, ch. 1): the max
//! error is `b h^2 / (8 E)` at the midpoints and the L2 error `b h^2 sqrt(L / 30) / (2 E)`
//! on a uniform mesh, both second order in `h`. [`BarStudy`] solves a bar, measures it and
//! repeats that on a sequence of meshes, with [`observed_order`] for the rates.
//!
//! [`cantilever_tip_deflection`] is the Euler-Bernoulli closed form of a cantilever under
//! a uniform load, the 1D reference of the tetrahedral beam.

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

impl BarMaterial {
    /// Checks that the moduli are positive and finite (Young's modulus for the linear
    /// and StVK laws; for Neo-Hookean `mu > 0`, `lambda >= 0`, as
    /// [`Lame::from_young_poisson`] gives for `E > 0`, `0 <= nu < 1/2`).
    pub fn validate(&self) -> Result<()> {
        match *self {
            BarMaterial::Linear { youngs_modulus } | BarMaterial::Stvk { youngs_modulus } => {
                if youngs_modulus.is_finite() && youngs_modulus > 0.0 {
                    Ok(())
                } else {
                    Err(Error::invalid_parameter(
                        "youngs_modulus",
                        format!(
                            "Young's modulus must be positive and finite, got {youngs_modulus}"
                        ),
                    ))
                }
            }
            BarMaterial::NeoHookean { lame } => {
                if lame.mu.is_finite() && lame.mu > 0.0 && lame.lambda.is_finite() {
                    Ok(())
                } else {
                    Err(Error::invalid_parameter(
                        "lame",
                        format!(
                            "the Lamé parameters must be finite with mu > 0, got mu = {}, lambda = {}",
                            lame.mu, lame.lambda
                        ),
                    ))
                }
            }
        }
    }
}

/// Intervals of the Simpson table of [`BarReference::new`] for the nonlinear materials.
pub const REFERENCE_INTERVALS: usize = 256;

/// Equal steps per element at whose ends [`BarReference::errors`] evaluates the max error
/// (the element's midpoint among them, the count being even).
pub const ERROR_SAMPLES: usize = 8;

/// Four-point Gauss-Legendre nodes and weights `(xi, w)` on `[-1, 1]`, exact for
/// polynomials up to degree 7 (Abramowitz and Stegun 1964, table 25.4).
pub const GAUSS_LEGENDRE_4: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_85),
    (-0.339_981_043_584_856_26, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_26, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_85),
];

/// The exact displacement `u(X)` of a uniform bar on `[0, L]` clamped at `X = 0` under
/// the end traction `t` and the uniform body force `b` (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct BarReference {
    length: f64,
    kind: ReferenceKind,
}

#[derive(Clone, Debug, PartialEq)]
enum ReferenceKind {
    /// `u(X) = (t X + b (L X - X^2 / 2)) / E`.
    ClosedForm {
        traction: f64,
        body_force: f64,
        youngs_modulus: f64,
    },
    /// `u` and `u' = s - 1` on equally spaced points of `[0, L]`.
    Table {
        displacement: Vec<f64>,
        strain: Vec<f64>,
    },
}

/// A positive, finite length.
fn check_length(length: f64) -> Result<()> {
    if length.is_finite() && length > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid_parameter(
            "length",
            format!("the bar length must be positive and finite, got {length}"),
        ))
    }
}

/// Finite loads `t` (force per area) and `b` (force per rest volume).
fn check_loads(traction: f64, body_force: f64) -> Result<()> {
    if !traction.is_finite() {
        return Err(Error::invalid_parameter(
            "traction",
            format!("the end traction must be finite, got {traction}"),
        ));
    }
    if !body_force.is_finite() {
        return Err(Error::invalid_parameter(
            "body_force",
            format!("the body force must be finite, got {body_force}"),
        ));
    }
    Ok(())
}

impl BarReference {
    /// The reference of a bar of `material` and `length` under the end traction
    /// `traction` (force per area at `X = L`) and the body force `body_force` (force per
    /// rest volume along `+X`): [`BarReference::closed_form`] for the linear material,
    /// [`BarReference::quadrature`] on [`REFERENCE_INTERVALS`] intervals otherwise.
    ///
    /// Errors: a bad material ([`BarMaterial::validate`]), length or load, and a traction
    /// no stretch carries ([`BarMaterial::exact_stretch`], e.g. StVK in strong
    /// compression).
    pub fn new(
        material: &BarMaterial,
        length: f64,
        traction: f64,
        body_force: f64,
    ) -> Result<Self> {
        match *material {
            BarMaterial::Linear { youngs_modulus } => {
                Self::closed_form(length, youngs_modulus, traction, body_force)
            }
            _ => Self::quadrature(material, length, traction, body_force, REFERENCE_INTERVALS),
        }
    }

    /// The closed form of the linear bar, `u(X) = (t X + b (L X - X^2 / 2)) / E`
    /// (integrate `E u'' = -b` with `u(0) = 0` and `E u'(L) = t`).
    pub fn closed_form(
        length: f64,
        youngs_modulus: f64,
        traction: f64,
        body_force: f64,
    ) -> Result<Self> {
        check_length(length)?;
        BarMaterial::Linear { youngs_modulus }.validate()?;
        check_loads(traction, body_force)?;
        Ok(BarReference {
            length,
            kind: ReferenceKind::ClosedForm {
                traction,
                body_force,
                youngs_modulus,
            },
        })
    }

    /// `u(X) = int_0^X (s(Y) - 1) dY` with `P(s(Y)) = t + b (L - Y)`, by Simpson's rule
    /// on each of `intervals` equal intervals (the stretch at both ends and the midpoint,
    /// from [`BarMaterial::exact_stretch`]), for any material.
    pub fn quadrature(
        material: &BarMaterial,
        length: f64,
        traction: f64,
        body_force: f64,
        intervals: usize,
    ) -> Result<Self> {
        check_length(length)?;
        material.validate()?;
        check_loads(traction, body_force)?;
        if intervals == 0 {
            return Err(Error::invalid_parameter(
                "intervals",
                "the reference table needs at least one interval",
            ));
        }
        let h = length / intervals as f64;
        let strain_at = |x: f64| {
            material
                .exact_stretch(traction + body_force * (length - x))
                .map(|s| s - 1.0)
        };
        let mut displacement = Vec::with_capacity(intervals + 1);
        let mut strain = Vec::with_capacity(intervals + 1);
        displacement.push(0.0);
        strain.push(strain_at(0.0)?);
        for k in 0..intervals {
            let x = k as f64 * h;
            let mid = strain_at(x + 0.5 * h)?;
            let end = strain_at(x + h)?;
            let u = displacement[k] + h / 6.0 * (strain[k] + 4.0 * mid + end);
            displacement.push(u);
            strain.push(end);
        }
        Ok(BarReference {
            length,
            kind: ReferenceKind::Table {
                displacement,
                strain,
            },
        })
    }

    /// A table reference from `u` and `u'` at `m + 1` equally spaced points of
    /// `[0, length]` (`m >= 1`, both lists of the same length, finite values).
    pub fn from_table(length: f64, displacement: Vec<f64>, strain: Vec<f64>) -> Result<Self> {
        check_length(length)?;
        if displacement.len() < 2 {
            return Err(Error::invalid_parameter(
                "displacement",
                "the table needs at least two points",
            ));
        }
        if strain.len() != displacement.len() {
            return Err(Error::DimensionMismatch {
                what: "reference strain table",
                expected: displacement.len(),
                got: strain.len(),
            });
        }
        for (what, values) in [
            ("reference displacement table", &displacement),
            ("reference strain table", &strain),
        ] {
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite { what, index });
            }
        }
        Ok(BarReference {
            length,
            kind: ReferenceKind::Table {
                displacement,
                strain,
            },
        })
    }

    /// The bar's length `L`.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Whether this is the closed form of the linear bar.
    pub fn is_closed_form(&self) -> bool {
        matches!(self.kind, ReferenceKind::ClosedForm { .. })
    }

    /// The table interval holding `x` and the local coordinate `t` in it (the first and
    /// last intervals extend past the ends), with the spacing `h`.
    fn locate(&self, points: usize, x: f64) -> (usize, f64, f64) {
        let m = points - 1;
        let h = self.length / m as f64;
        let k = ((x / h).floor().max(0.0) as usize).min(m - 1);
        (k, (x - k as f64 * h) / h, h)
    }

    /// The reference displacement `u(x)` at `x` in `[0, L]`: the closed form, or the
    /// cubic Hermite interpolant of the table,
    /// `u = h00 u_k + h10 h u'_k + h01 u_{k+1} + h11 h u'_{k+1}` with
    /// `h00 = 2t^3 - 3t^2 + 1`, `h10 = t^3 - 2t^2 + t`, `h01 = -2t^3 + 3t^2`,
    /// `h11 = t^3 - t^2` at `t = (x - X_k) / h`.
    pub fn displacement(&self, x: f64) -> f64 {
        match &self.kind {
            ReferenceKind::ClosedForm {
                traction,
                body_force,
                youngs_modulus,
            } => (traction * x + body_force * (self.length * x - 0.5 * x * x)) / youngs_modulus,
            ReferenceKind::Table {
                displacement,
                strain,
            } => {
                let (k, t, h) = self.locate(displacement.len(), x);
                let t2 = t * t;
                let t3 = t2 * t;
                let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
                let h10 = t3 - 2.0 * t2 + t;
                let h01 = -2.0 * t3 + 3.0 * t2;
                let h11 = t3 - t2;
                h00 * displacement[k]
                    + h10 * h * strain[k]
                    + h01 * displacement[k + 1]
                    + h11 * h * strain[k + 1]
            }
        }
    }

    /// The reference strain `du/dX` at `x` in `[0, L]`: `(t + b (L - x)) / E` for the
    /// closed form, the table's values linearly interpolated otherwise.
    pub fn strain(&self, x: f64) -> f64 {
        match &self.kind {
            ReferenceKind::ClosedForm {
                traction,
                body_force,
                youngs_modulus,
            } => (traction + body_force * (self.length - x)) / youngs_modulus,
            ReferenceKind::Table { strain, .. } => {
                let (k, t, _) = self.locate(strain.len(), x);
                strain[k] + t * (strain[k + 1] - strain[k])
            }
        }
    }

    /// The errors of the piecewise linear displacement `displacements` on the rest nodes
    /// `nodes` (increasing, as [`Bar::nodes`]) against this reference; see [`BarErrors`].
    pub fn errors(&self, nodes: &[f64], displacements: &[f64]) -> Result<BarErrors> {
        check_nodal(nodes, displacements)?;
        let (mut max, mut squared, mut nodal) = (0.0f64, 0.0, 0.0f64);
        for (&x, &u) in nodes.iter().zip(displacements) {
            nodal = nodal.max((u - self.displacement(x)).abs());
        }
        for (x, u) in nodes.windows(2).zip(displacements.windows(2)) {
            let h = x[1] - x[0];
            let at = |t: f64| u[0] + t * (u[1] - u[0]) - self.displacement(x[0] + t * h);
            for k in 0..=ERROR_SAMPLES {
                max = max.max(at(k as f64 / ERROR_SAMPLES as f64).abs());
            }
            for (xi, w) in GAUSS_LEGENDRE_4 {
                let e = at(0.5 * (xi + 1.0));
                squared += 0.5 * h * w * e * e;
            }
        }
        Ok(BarErrors {
            elements: nodes.len() - 1,
            max,
            l2: squared.sqrt(),
            nodal,
        })
    }

    /// The error `u_h(X) - u(X)` of the piecewise linear `displacements` on `nodes` as
    /// `[X, error]` points: `per_element` equal steps per element (at least one), the
    /// last node included.
    pub fn error_curve(
        &self,
        nodes: &[f64],
        displacements: &[f64],
        per_element: usize,
    ) -> Result<Vec<[f64; 2]>> {
        check_nodal(nodes, displacements)?;
        let per_element = per_element.max(1);
        let mut points = Vec::with_capacity((nodes.len() - 1) * per_element + 1);
        for (x, u) in nodes.windows(2).zip(displacements.windows(2)) {
            for k in 0..per_element {
                let t = k as f64 / per_element as f64;
                let at = x[0] + t * (x[1] - x[0]);
                points.push([at, u[0] + t * (u[1] - u[0]) - self.displacement(at)]);
            }
        }
        let last = nodes.len() - 1;
        points.push([
            nodes[last],
            displacements[last] - self.displacement(nodes[last]),
        ]);
        Ok(points)
    }
}

/// At least two strictly increasing finite nodes and one finite displacement per node.
fn check_nodal(nodes: &[f64], displacements: &[f64]) -> Result<()> {
    if nodes.len() < 2 {
        return Err(Error::invalid_parameter(
            "nodes",
            "at least two nodes (one element)",
        ));
    }
    if displacements.len() != nodes.len() {
        return Err(Error::DimensionMismatch {
            what: "bar displacements",
            expected: nodes.len(),
            got: displacements.len(),
        });
    }
    if let Some(index) = nodes.iter().position(|x| !x.is_finite()) {
        return Err(Error::NonFinite {
            what: "bar nodes",
            index,
        });
    }
    if let Some(index) = displacements.iter().position(|u| !u.is_finite()) {
        return Err(Error::NonFinite {
            what: "bar displacements",
            index,
        });
    }
    if let Some(e) = nodes.windows(2).position(|w| w[1] <= w[0]) {
        return Err(Error::invalid_parameter(
            "nodes",
            format!("element {e} has non-positive length"),
        ));
    }
    Ok(())
}

/// The axial strain `du/dX = (u_{e+1} - u_e) / (X_{e+1} - X_e)` of every element of a
/// piecewise linear displacement (constant per element; for the FEM solution of the
/// module documentation it is the exact strain at the element's midpoint).
pub fn element_strains(nodes: &[f64], displacements: &[f64]) -> Result<Vec<f64>> {
    check_nodal(nodes, displacements)?;
    Ok(nodes
        .windows(2)
        .zip(displacements.windows(2))
        .map(|(x, u)| (u[1] - u[0]) / (x[1] - x[0]))
        .collect())
}

/// The errors of a FEM displacement against a [`BarReference`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarErrors {
    /// Number of elements.
    pub elements: usize,
    /// `max |u_h - u|` over the bar: the nodes and [`ERROR_SAMPLES`] equal steps per
    /// element (length units).
    pub max: f64,
    /// `sqrt(int_0^L (u_h - u)^2 dX)` by [`GAUSS_LEGENDRE_4`] on every element (length
    /// units to the power 1.5).
    pub l2: f64,
    /// `max |u_h - u|` at the nodes only.
    pub nodal: f64,
}

/// The observed order of convergence `log(e_coarse / e_fine) / log(r)` between two
/// meshes whose element size shrinks by the factor `refinement = h_coarse / h_fine`;
/// `None` where it has no meaning: an error at or below `floor` (rounding), a non-finite
/// error or `refinement <= 1`.
pub fn observed_order(coarse: f64, fine: f64, refinement: f64, floor: f64) -> Option<f64> {
    let meaningful = coarse.is_finite()
        && fine.is_finite()
        && coarse > floor
        && fine > floor
        && fine > 0.0
        && refinement.is_finite()
        && refinement > 1.0;
    meaningful.then(|| (coarse / fine).ln() / refinement.ln())
}

/// The observed orders of the max and L2 errors between two uniform meshes of the same
/// bar ([`observed_order`] with the refinement `fine.elements / coarse.elements`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BarOrders {
    /// Order of [`BarErrors::max`].
    pub max: Option<f64>,
    /// Order of [`BarErrors::l2`].
    pub l2: Option<f64>,
}

impl BarOrders {
    /// The orders from `coarse` to `fine` (uniform meshes of the same length), errors
    /// at or below `floor` counting as rounding.
    pub fn between(coarse: &BarErrors, fine: &BarErrors, floor: f64) -> Self {
        let refinement = fine.elements as f64 / coarse.elements.max(1) as f64;
        BarOrders {
            max: observed_order(coarse.max, fine.max, refinement, floor),
            l2: observed_order(coarse.l2, fine.l2, refinement, floor),
        }
    }
}

/// A uniform bar solved and measured against its [`BarReference`], with the errors of
/// the same bar on a sequence of meshes.
#[derive(Clone, Debug, PartialEq)]
pub struct BarStudy {
    /// Rest node coordinates `X_i`.
    pub nodes: Vec<f64>,
    /// The FEM solution on `nodes`.
    pub solution: BarSolution,
    /// [`element_strains`] of the solution.
    pub strains: Vec<f64>,
    /// The reference solution.
    pub reference: BarReference,
    /// Errors of the solution.
    pub errors: BarErrors,
    /// Errors of the same bar on each mesh of the sequence, in its order.
    pub convergence: Vec<BarErrors>,
}

/// Errors at or below this share of the largest nodal displacement are rounding
/// ([`BarStudy::rounding_floor`]).
const ROUNDING_SHARE: f64 = 1e-10;

impl BarStudy {
    /// Solves the bar of `material` on `elements` equal elements of `[0, length]` under
    /// the end traction `traction` and the body force `body_force`
    /// ([`Bar::solve_with_body_force`]), measures it against [`BarReference::new`] and
    /// repeats that on `element_counts` equal elements each (the convergence table).
    pub fn run(
        material: BarMaterial,
        length: f64,
        elements: usize,
        traction: f64,
        body_force: f64,
        element_counts: &[usize],
    ) -> Result<Self> {
        let reference = BarReference::new(&material, length, traction, body_force)?;
        let solve = |elements: usize| -> Result<(Vec<f64>, BarSolution)> {
            let bar = Bar::uniform(length, elements, material)?;
            let solution = bar.solve_with_body_force(traction, body_force)?;
            Ok((bar.nodes, solution))
        };
        let (nodes, solution) = solve(elements)?;
        let strains = element_strains(&nodes, &solution.displacements)?;
        let errors = reference.errors(&nodes, &solution.displacements)?;
        let convergence = element_counts
            .iter()
            .map(|&n| {
                let (x, s) = solve(n)?;
                reference.errors(&x, &s.displacements)
            })
            .collect::<Result<_>>()?;
        Ok(BarStudy {
            nodes,
            solution,
            strains,
            reference,
            errors,
            convergence,
        })
    }

    /// The error below which a difference is rounding: `1e-10 max_i |u_i|` of the
    /// solution (positive even for a bar at rest).
    pub fn rounding_floor(&self) -> f64 {
        let scale = self
            .solution
            .displacements
            .iter()
            .fold(0.0f64, |m, u| m.max(u.abs()));
        ROUNDING_SHARE * scale.max(f64::MIN_POSITIVE)
    }

    /// The observed orders between consecutive rows of the convergence table: entry `k`
    /// is from row `k` to row `k + 1` ([`BarOrders::between`] with
    /// [`BarStudy::rounding_floor`]).
    pub fn orders(&self) -> Vec<BarOrders> {
        let floor = self.rounding_floor();
        self.convergence
            .windows(2)
            .map(|pair| BarOrders::between(&pair[0], &pair[1], floor))
            .collect()
    }

    /// Whether every mesh of the table is exact to rounding (max error at or below
    /// [`BarStudy::rounding_floor`]): linear elements represent the solution.
    pub fn is_exact_on_every_mesh(&self) -> bool {
        let floor = self.rounding_floor();
        self.convergence.iter().all(|row| row.max <= floor)
    }
}

/// The Euler-Bernoulli tip deflection `w = q L^4 / (8 E I)` of a cantilever of length
/// `L` clamped at one end under the uniform load `q` per length (its weight
/// `rho g A`, say), with Young's modulus `E` and the second moment of area `I` of its
/// section (`h^4 / 12` for a square of side `h`); valid for small deflections
/// (Timoshenko and Gere, *Mechanics of Materials*, table of cantilever deflections).
pub fn cantilever_tip_deflection(
    load_per_length: f64,
    length: f64,
    youngs_modulus: f64,
    second_moment: f64,
) -> Result<f64> {
    check_length(length)?;
    BarMaterial::Linear { youngs_modulus }.validate()?;
    if !(second_moment.is_finite() && second_moment > 0.0) {
        return Err(Error::invalid_parameter(
            "second_moment",
            format!("the second moment of area must be positive and finite, got {second_moment}"),
        ));
    }
    if !load_per_length.is_finite() {
        return Err(Error::invalid_parameter(
            "load_per_length",
            format!("the load must be finite, got {load_per_length}"),
        ));
    }
    Ok(load_per_length * length.powi(4) / (8.0 * youngs_modulus * second_moment))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The meshes of the convergence tables below.
    const SWEEP: [usize; 8] = [1, 2, 4, 8, 16, 32, 64, 128];

    /// A bar in the app's units: force `P` at the end, `q` per length, section `A`.
    #[derive(Clone, Copy)]
    struct Loaded {
        youngs_modulus: f64,
        area: f64,
        length: f64,
        end_force: f64,
        body_load: f64,
    }

    impl Loaded {
        /// A soft 1 m bar of 1 cm^2 under 50 N at the end and 50 N/m along it.
        fn soft() -> Self {
            Loaded {
                youngs_modulus: 1e7,
                area: 1e-4,
                length: 1.0,
                end_force: 50.0,
                body_load: 50.0,
            }
        }

        fn traction(&self) -> f64 {
            self.end_force / self.area
        }

        fn body_force(&self) -> f64 {
            self.body_load / self.area
        }

        fn linear(&self) -> BarMaterial {
            BarMaterial::Linear {
                youngs_modulus: self.youngs_modulus,
            }
        }

        /// `u(x) = (P x + q (L x - x^2 / 2)) / (E A)`, written out independently.
        fn closed_form(&self, x: f64) -> f64 {
            let (p, q, l) = (self.end_force, self.body_load, self.length);
            (p * x + q * (l * x - 0.5 * x * x)) / (self.youngs_modulus * self.area)
        }

        fn study(&self, material: BarMaterial, elements: usize) -> BarStudy {
            BarStudy::run(
                material,
                self.length,
                elements,
                self.traction(),
                self.body_force(),
                &SWEEP,
            )
            .expect("solved")
        }
    }

    #[test]
    fn linear_nodal_displacements_match_the_closed_form() {
        let base = Loaded {
            length: 2.5,
            area: 3e-4,
            youngs_modulus: 7e7,
            end_force: 120.0,
            body_load: -40.0,
        };
        let loads = [
            Loaded {
                body_load: 0.0,
                ..base
            },
            Loaded {
                end_force: 0.0,
                ..base
            },
            base,
        ];
        for bar in loads {
            for elements in [1, 3, 7, 50, 200] {
                let study = bar.study(bar.linear(), elements);
                assert!(study.reference.is_closed_form());
                assert_eq!(study.nodes.len(), elements + 1);
                let scale = (0..=100)
                    .map(|k| bar.closed_form(bar.length * k as f64 / 100.0).abs())
                    .fold(0.0, f64::max);
                assert!(scale > 0.0);
                for (&x, &u) in study.nodes.iter().zip(&study.solution.displacements) {
                    let exact = bar.closed_form(x);
                    assert!(
                        (u - exact).abs() <= 1e-10 * scale,
                        "n = {elements}: u({x}) = {u}, exact {exact}"
                    );
                    let reference = study.reference.displacement(x);
                    assert!((reference - exact).abs() <= 1e-12 * scale);
                }
                assert!(study.errors.nodal <= 1e-10 * scale);
            }
        }
    }

    #[test]
    fn errors_are_rounding_under_an_end_force_and_second_order_under_a_body_load() {
        let end = Loaded {
            body_load: 0.0,
            ..Loaded::soft()
        };
        let study = end.study(end.linear(), 5);
        let tip = end.closed_form(end.length);
        for row in &study.convergence {
            assert!(row.max <= 1e-10 * tip && row.l2 <= 1e-10 * tip, "{row:?}");
        }
        assert!(study.is_exact_on_every_mesh());
        assert!(
            study
                .orders()
                .iter()
                .all(|o| o.max.is_none() && o.l2.is_none())
        );
        // Under q alone: max error q h^2 / (8 E A), L2 error q h^2 sqrt(L / 30) / (2 E A).
        let body = Loaded {
            end_force: 0.0,
            ..Loaded::soft()
        };
        let study = body.study(body.linear(), 5);
        let ea = body.youngs_modulus * body.area;
        let tip = body.closed_form(body.length);
        for pair in study.convergence.windows(2) {
            assert!(pair[1].max < pair[0].max && pair[1].l2 < pair[0].l2);
            let ratio = pair[0].l2 / pair[1].l2;
            assert!((ratio - 4.0).abs() < 1e-4, "L2 order 2: ratio {ratio}");
        }
        // Up to the rounding of the nodal values (the bound of the nodal test above).
        for row in &study.convergence {
            let h = body.length / row.elements as f64;
            let max = body.body_load * h * h / (8.0 * ea);
            let l2 = body.body_load * h * h * (body.length / 30.0).sqrt() / (2.0 * ea);
            assert!((row.max - max).abs() <= 1e-10 * tip, "{row:?} vs max {max}");
            assert!((row.l2 - l2).abs() <= 1e-10 * tip, "{row:?} vs L2 {l2}");
        }
        assert!(!study.is_exact_on_every_mesh());
        let orders = study.orders();
        assert_eq!(orders.len(), SWEEP.len() - 1);
        for order in orders {
            let (max, l2) = (order.max.expect("max order"), order.l2.expect("L2 order"));
            assert!(
                (max - 2.0).abs() < 1e-4 && (l2 - 2.0).abs() < 1e-4,
                "{order:?}"
            );
        }
    }

    #[test]
    fn nonlinear_errors_shrink_at_second_order() {
        let lame = |e: f64| Lame::from_young_poisson(e, 0.3).expect("Lamé");
        let bar = Loaded {
            youngs_modulus: 2e6,
            ..Loaded::soft()
        };
        for material in [
            BarMaterial::Stvk {
                youngs_modulus: 2e6,
            },
            BarMaterial::NeoHookean { lame: lame(2e6) },
        ] {
            let study = bar.study(material, 4);
            assert!(!study.reference.is_closed_form());
            // The strain reaches 0.5: well into the nonlinear range.
            assert!(study.strains[0] > 0.3, "{:?}", study.strains);
            for pair in study.convergence.windows(2).skip(2) {
                let ratio = pair[0].nodal / pair[1].nodal;
                assert!(
                    (3.5..4.5).contains(&ratio),
                    "{material:?}: nodal errors {:?} -> {:?}",
                    pair[0],
                    pair[1]
                );
                assert!(pair[1].l2 < 0.3 * pair[0].l2);
            }
        }
        // Under the end force alone the stretch is uniform: exact on every mesh, and
        // Newton converges in a few iterations.
        let end = Loaded {
            body_load: 0.0,
            ..Loaded::soft()
        };
        for material in [
            BarMaterial::Stvk {
                youngs_modulus: 1e7,
            },
            BarMaterial::NeoHookean { lame: lame(1e7) },
        ] {
            let study = end.study(material, 4);
            let tip = study.solution.displacements[4];
            assert!(
                study.solution.iterations < 20,
                "{material:?}: {}",
                study.solution.iterations
            );
            for row in &study.convergence {
                assert!(row.max <= 1e-10 * tip, "{material:?}: {row:?}");
            }
        }
    }

    #[test]
    fn the_hermite_reference_reproduces_the_linear_closed_form() {
        // The table reference of the quadratic u must equal the closed form (cubic
        // Hermite is exact for it), whether built from the closed form's values or by
        // Simpson's rule over the exact stretch of the linear material.
        let bar = Loaded::soft();
        let closed = BarReference::new(&bar.linear(), bar.length, bar.traction(), bar.body_force())
            .expect("reference");
        assert!(closed.is_closed_form());
        let m = REFERENCE_INTERVALS;
        let h = bar.length / m as f64;
        let ea = bar.youngs_modulus * bar.area;
        let strain = |x: f64| (bar.end_force + bar.body_load * (bar.length - x)) / ea;
        let table = BarReference::from_table(
            bar.length,
            (0..=m).map(|k| bar.closed_form(k as f64 * h)).collect(),
            (0..=m).map(|k| strain(k as f64 * h)).collect(),
        )
        .expect("table");
        let simpson = BarReference::quadrature(
            &bar.linear(),
            bar.length,
            bar.traction(),
            bar.body_force(),
            m,
        )
        .expect("quadrature");
        assert!(!table.is_closed_form() && !simpson.is_closed_form());
        for k in 0..=97 {
            let x = bar.length * k as f64 / 97.0;
            let a = closed.displacement(x);
            for b in [table.displacement(x), simpson.displacement(x)] {
                assert!((a - b).abs() < 1e-14, "u({x}): {a} vs {b}");
            }
            let (sa, sb) = (closed.strain(x), table.strain(x));
            assert!((sa - sb).abs() < 1e-14, "u'({x}): {sa} vs {sb}");
            assert!((sa - strain(x)).abs() < 1e-14);
        }
    }

    #[test]
    fn element_strains_are_the_exact_strain_at_the_midpoints() {
        let bar = Loaded::soft();
        let study = bar.study(bar.linear(), 4);
        let ea = bar.youngs_modulus * bar.area;
        let h = bar.length / 4.0;
        assert!(study.strains.windows(2).all(|w| w[0] > w[1]));
        for (e, &strain) in study.strains.iter().enumerate() {
            let mid = (e as f64 + 0.5) * h;
            let exact = (bar.end_force + bar.body_load * (bar.length - mid)) / ea;
            assert!(
                (strain - exact).abs() < 1e-12,
                "element {e}: {strain} vs {exact}"
            );
        }
        let clamp = (bar.end_force + bar.body_load * bar.length) / ea;
        assert!((study.reference.strain(0.0) - clamp).abs() < 1e-15);
    }

    #[test]
    fn the_error_curve_is_the_interpolation_error() {
        // Linear bar under q alone: zero at the nodes, q h^2 / (8 E A) at the midpoints.
        let bar = Loaded {
            end_force: 0.0,
            ..Loaded::soft()
        };
        let study = bar.study(bar.linear(), 4);
        let curve = study
            .reference
            .error_curve(&study.nodes, &study.solution.displacements, ERROR_SAMPLES)
            .expect("curve");
        assert_eq!(curve.len(), 4 * ERROR_SAMPLES + 1);
        let tip = bar.closed_form(bar.length);
        let h = 0.25;
        let ea = bar.youngs_modulus * bar.area;
        for (k, [x, e]) in curve.iter().enumerate() {
            let t = x / h - (x / h).floor();
            let exact = -bar.body_load / (2.0 * ea) * (t * h) * ((1.0 - t) * h);
            assert!(
                (e - exact).abs() <= 1e-10 * tip,
                "point {k} at {x}: {e} vs {exact}"
            );
        }
        let mid = curve[ERROR_SAMPLES / 2][1];
        assert!((mid.abs() - study.errors.max).abs() <= 1e-10 * tip);
    }

    #[test]
    fn observed_orders_and_their_rounding_floor() {
        assert!((observed_order(4e-2, 1e-2, 2.0, 0.0).unwrap() - 2.0).abs() < 1e-14);
        assert!((observed_order(27.0, 1.0, 3.0, 0.0).unwrap() - 3.0).abs() < 1e-14);
        assert_eq!(observed_order(4e-2, 1e-12, 2.0, 1e-10), None);
        assert_eq!(observed_order(1e-12, 1e-13, 2.0, 1e-10), None);
        assert_eq!(observed_order(4e-2, 1e-2, 1.0, 0.0), None);
        assert_eq!(observed_order(f64::NAN, 1e-2, 2.0, 0.0), None);
        assert_eq!(observed_order(4e-2, 0.0, 2.0, 0.0), None);
    }

    #[test]
    fn the_cantilever_deflection_is_q_l4_over_8_e_i() {
        let w = cantilever_tip_deflection(1.0, 1.0, 1.0, 1.0).expect("w");
        assert_eq!(w, 0.125);
        // Fourth power of the length, inverse in E and I, linear in q.
        let w2 = cantilever_tip_deflection(3.0, 2.0, 5.0, 7.0).expect("w");
        assert!((w2 - 3.0 * 16.0 / (8.0 * 35.0)).abs() < 1e-15);
        for (q, l, e, i, name) in [
            (1.0, 0.0, 1.0, 1.0, "length"),
            (1.0, 1.0, 0.0, 1.0, "youngs_modulus"),
            (1.0, 1.0, 1.0, -1.0, "second_moment"),
            (f64::NAN, 1.0, 1.0, 1.0, "load_per_length"),
        ] {
            match cantilever_tip_deflection(q, l, e, i) {
                Err(Error::InvalidParameter { name: got, .. }) => assert_eq!(got, name),
                other => panic!("{name}: {other:?}"),
            }
        }
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let linear = BarMaterial::Linear {
            youngs_modulus: 1e7,
        };
        let invalid = |result: Result<BarReference>| match result {
            Err(Error::InvalidParameter { name, .. }) => name,
            other => panic!("expected an invalid parameter, got {other:?}"),
        };
        assert_eq!(
            invalid(BarReference::new(
                &BarMaterial::Linear {
                    youngs_modulus: 0.0
                },
                1.0,
                1.0,
                0.0
            )),
            "youngs_modulus"
        );
        assert_eq!(
            invalid(BarReference::new(&linear, f64::NAN, 1.0, 0.0)),
            "length"
        );
        assert_eq!(
            invalid(BarReference::new(&linear, 1.0, f64::INFINITY, 0.0)),
            "traction"
        );
        assert_eq!(
            invalid(BarReference::new(&linear, 1.0, 0.0, f64::NAN)),
            "body_force"
        );
        assert_eq!(
            invalid(BarReference::quadrature(&linear, 1.0, 1.0, 0.0, 0)),
            "intervals"
        );
        // StVK cannot carry this compression (its stress has a minimum).
        let stvk = BarMaterial::Stvk {
            youngs_modulus: 1e5,
        };
        assert_eq!(
            invalid(BarReference::new(&stvk, 1.0, -200.0 / 1e-4, 0.0)),
            "traction"
        );
        let neo = BarMaterial::NeoHookean {
            lame: Lame {
                mu: 0.0,
                lambda: 1.0,
            },
        };
        assert_eq!(invalid(BarReference::new(&neo, 1.0, 1.0, 0.0)), "lame");
        assert!(matches!(
            BarReference::from_table(1.0, vec![0.0, 1.0], vec![0.0]),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            BarReference::from_table(1.0, vec![0.0, f64::NAN], vec![0.0, 0.0]),
            Err(Error::NonFinite { index: 1, .. })
        ));
        let reference = BarReference::new(&linear, 1.0, 1.0, 0.0).expect("reference");
        assert!(matches!(
            reference.errors(&[0.0, 1.0], &[0.0]),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            reference.errors(&[0.0], &[0.0]),
            Err(Error::InvalidParameter { name: "nodes", .. })
        ));
        assert!(matches!(
            reference.errors(&[0.0, 0.5, 0.5], &[0.0; 3]),
            Err(Error::InvalidParameter { name: "nodes", .. })
        ));
        assert!(matches!(
            element_strains(&[0.0, 1.0], &[0.0, f64::NAN]),
            Err(Error::NonFinite { index: 1, .. })
        ));
        assert!(matches!(
            BarStudy::run(linear, 1.0, 0, 1.0, 0.0, &[1]),
            Err(Error::InvalidParameter {
                name: "elements",
                ..
            })
        ));
    }
}
