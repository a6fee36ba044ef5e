//! "FEM: 1D bar": a bar of length `L`, cross-section `A` and Young's modulus `E`, clamped
//! at its top (`x = 0`) and hanging along `x`, loaded by an end force `P` at `x = L`, a
//! uniform body load `q` per length (its weight `rho g A`, say), or both, and solved with
//! `n` two-node linear elements ([`sinew_solver::fem::bar`]).
//!
//! For the linear material the exact displacement of the uniform bar is the closed form
//!
//! `u(x) = (P x + q (L x - x^2 / 2)) / (E A)`
//!
//! (integrate `E A u'' = -q` with `u(0) = 0` and `E A u'(L) = P`). Linear elements hit it
//! exactly at the nodes on any mesh; between the nodes the piecewise linear interpolant
//! misses the parabola by `q h^2 / (8 E A)` at each element's midpoint, so the max error
//! is that and the L2 error is `q h^2 sqrt(L / 30) / (2 E A)` (the integral of the
//! squared interpolation error `q / (2 E A) (x - x_a) (x_b - x)` over every element),
//! both second order in `h = L / n`. Under the end force alone the exact solution is
//! linear and the error is rounding on every mesh.
//!
//! For the nonlinear bar materials (StVK, Neo-Hookean) the reference is
//! `x(X) = int_0^X s(Y) dY` with the stretch `s(Y)` solving `P(s) = N(Y)`,
//! `N(Y) = (P + q (L - Y)) / A` (the bar module's bisection), integrated by Simpson's rule
//! on a fine table and interpolated by cubic Hermite pieces (fourth order, far below the
//! FEM error shown).
//!
//! The viewport shows the bar as a tube deformed by the FEM displacement (optionally
//! exaggerated), coloured by the axial strain `du/dX` of every element (constant per
//! element, dots at the nodes), and beside it the reference bar with its smoothly varying
//! strain. The panel plots `u(x)` of the FEM against the reference, the error
//! `u_h - u` along the bar, and tabulates the max and L2 errors against `n` with the
//! observed orders. The bar module has no dynamics and only linear elements, so the scene
//! is static.

use glam::{DVec3, Vec3};
use sinew_geometry::TriMesh;
use sinew_solver::fem::Lame;
use sinew_solver::fem::bar::{Bar, BarMaterial};

use super::{Overlay, ScalarField, Scene};

/// The most elements the slider offers.
pub const MAX_ELEMENTS: usize = 200;

/// Element counts of the convergence table.
const SWEEP: [usize; 8] = [1, 2, 4, 8, 16, 32, 64, 128];

/// Intervals of the nonlinear reference table.
const REFERENCE_INTERVALS: usize = 256;

/// Samples per element where the max error is looked for (the midpoint included).
const ERROR_SAMPLES: usize = 8;

/// Sides of the drawn tubes.
const TUBE_SIDES: usize = 16;

/// Pieces of the drawn reference bar.
const EXACT_SEGMENTS: usize = 64;

/// Distance of either bar's axis from the middle, in tube radii.
const FEM_OFFSET: f64 = 2.0;

/// One straight piece of a drawn tube: its axis end points (upper first) and the field
/// value at each end.
struct Segment {
    ends: [DVec3; 2],
    values: [f32; 2],
}

/// Triangle soup of tubes along the y axis with a scalar value per vertex.
#[derive(Default)]
struct Tubes {
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    values: Vec<f32>,
}

impl Tubes {
    /// Adds a tube of radius `r` through `segments` (each with its own two rings, so the
    /// value may jump between them), closed by a cap at each end.
    fn add(&mut self, segments: &[Segment], r: f64) {
        let (Some(first), Some(last)) = (segments.first(), segments.last()) else {
            return;
        };
        let ring = |k: usize| {
            let angle = std::f64::consts::TAU * k as f64 / TUBE_SIDES as f64;
            DVec3::new(r * angle.cos(), 0.0, r * angle.sin())
        };
        let sides = TUBE_SIDES as u32;
        for segment in segments {
            let base = self.positions.len() as u32;
            for (centre, value) in segment.ends.iter().zip(segment.values) {
                self.positions
                    .extend((0..TUBE_SIDES).map(|k| *centre + ring(k)));
                self.values.extend(std::iter::repeat_n(value, TUBE_SIDES));
            }
            for k in 0..sides {
                let next = (k + 1) % sides;
                let (a, b) = (base + k, base + next);
                let (c, d) = (base + sides + k, base + sides + next);
                // Outward faces: the upper ring is at larger y.
                self.triangles.push([a, b, d]);
                self.triangles.push([a, d, c]);
            }
        }
        for (centre, value, facing_up) in [
            (first.ends[0], first.values[0], true),
            (last.ends[1], last.values[1], false),
        ] {
            let base = self.positions.len() as u32;
            self.positions.push(centre);
            self.positions
                .extend((0..TUBE_SIDES).map(|k| centre + ring(k)));
            self.values
                .extend(std::iter::repeat_n(value, TUBE_SIDES + 1));
            for k in 0..sides {
                let (a, b) = (base + 1 + k, base + 1 + (k + 1) % sides);
                self.triangles.push(if facing_up {
                    [base, b, a]
                } else {
                    [base, a, b]
                });
            }
        }
    }
}

/// Which loads act on the bar.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BarLoad {
    /// The end force `P` at `x = L` only.
    EndForce,
    /// The uniform body load `q` (force per length) only.
    BodyLoad,
    /// Both.
    Both,
}

impl BarLoad {
    /// Every choice, in the order of the panel.
    pub const ALL: [BarLoad; 3] = [BarLoad::EndForce, BarLoad::BodyLoad, BarLoad::Both];

    /// The name shown in the panel.
    pub fn name(self) -> &'static str {
        match self {
            BarLoad::EndForce => "End force P",
            BarLoad::BodyLoad => "Body load q (weight)",
            BarLoad::Both => "Both",
        }
    }
}

/// The material law of the bar (those of [`BarMaterial`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BarModel {
    /// Linear elasticity, `W = E/2 (s - 1)^2`: the closed form applies.
    Linear,
    /// St. Venant-Kirchhoff, `W = E/8 (s^2 - 1)^2`.
    Stvk,
    /// Neo-Hookean in uniaxial strain, Lamé parameters from `E` and Poisson's ratio.
    NeoHookean,
}

impl BarModel {
    /// Every choice, in the order of the panel.
    pub const ALL: [BarModel; 3] = [BarModel::Linear, BarModel::Stvk, BarModel::NeoHookean];

    /// The name shown in the panel.
    pub fn name(self) -> &'static str {
        match self {
            BarModel::Linear => "Linear",
            BarModel::Stvk => "St. Venant-Kirchhoff",
            BarModel::NeoHookean => "Neo-Hookean",
        }
    }
}

/// Everything the panel sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarParams {
    /// Young's modulus `E`, Pa.
    pub youngs_modulus: f64,
    /// Poisson's ratio (Neo-Hookean only: the Lamé parameters).
    pub poisson_ratio: f64,
    /// Cross-section area `A`, m^2.
    pub area: f64,
    /// Length `L`, m.
    pub length: f64,
    /// End force `P`, N (positive pulls the bar longer).
    pub end_force: f64,
    /// Body load `q`, N/m (positive along the bar, away from the clamp).
    pub body_load: f64,
    /// Which of the two loads act.
    pub load: BarLoad,
    /// The material law.
    pub model: BarModel,
    /// Number of elements `n`.
    pub elements: usize,
    /// Factor on the displacement in the viewport (1: true scale).
    pub exaggeration: f64,
}

impl Default for BarParams {
    /// A soft 1 m bar of 1 cm^2 under 50 N at the end and 50 N/m along it, 4 elements.
    fn default() -> Self {
        BarParams {
            youngs_modulus: 1e7,
            poisson_ratio: 0.3,
            area: 1e-4,
            length: 1.0,
            end_force: 50.0,
            body_load: 50.0,
            load: BarLoad::Both,
            model: BarModel::Linear,
            elements: 4,
            exaggeration: 1.0,
        }
    }
}

impl BarParams {
    /// The acting end force and body load `(P, q)`.
    pub fn loads(&self) -> (f64, f64) {
        match self.load {
            BarLoad::EndForce => (self.end_force, 0.0),
            BarLoad::BodyLoad => (0.0, self.body_load),
            BarLoad::Both => (self.end_force, self.body_load),
        }
    }

    /// Checks the values the solver does not check itself; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |value: f64, what: &str| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(format!("{what} must be positive and finite, got {value}"))
            }
        };
        positive(self.youngs_modulus, "Young's modulus E")?;
        positive(self.area, "the area A")?;
        positive(self.length, "the length L")?;
        if self.elements == 0 || self.elements > MAX_ELEMENTS {
            return Err(format!(
                "the element count must lie in 1..={MAX_ELEMENTS}, got {}",
                self.elements
            ));
        }
        let (p, q) = self.loads();
        if !(p.is_finite() && q.is_finite()) {
            return Err(format!("the loads must be finite, got P = {p}, q = {q}"));
        }
        Ok(())
    }

    /// The solver's material for these parameters.
    pub fn material(&self) -> Result<BarMaterial, String> {
        Ok(match self.model {
            BarModel::Linear => BarMaterial::Linear {
                youngs_modulus: self.youngs_modulus,
            },
            BarModel::Stvk => BarMaterial::Stvk {
                youngs_modulus: self.youngs_modulus,
            },
            BarModel::NeoHookean => BarMaterial::NeoHookean {
                lame: Lame::from_young_poisson(self.youngs_modulus, self.poisson_ratio)
                    .map_err(|e| e.to_string())?,
            },
        })
    }
}

/// The reference displacement of the bar: the closed form for the linear material, a
/// quadrature of the exact stretch for the nonlinear ones.
#[derive(Clone, Debug, PartialEq)]
pub enum Reference {
    /// `u(x) = (t x + b (L x - x^2 / 2)) / E` with `t = P / A`, `b = q / A`.
    ClosedForm {
        /// End traction `P / A`, Pa.
        traction: f64,
        /// Body force `q / A`, N/m^3.
        body_force: f64,
        /// Length, m.
        length: f64,
        /// Young's modulus, Pa.
        youngs_modulus: f64,
    },
    /// `u` and `u' = s - 1` on `REFERENCE_INTERVALS + 1` equally spaced points of
    /// `[0, L]`, interpolated by cubic Hermite pieces.
    Table {
        /// Length, m.
        length: f64,
        /// `u` at the table points.
        displacement: Vec<f64>,
        /// `du/dX = s - 1` at the table points.
        strain: Vec<f64>,
    },
}

impl Reference {
    /// The reference for `params` (validated).
    pub fn new(params: &BarParams, material: &BarMaterial) -> Result<Self, String> {
        let (p, q) = params.loads();
        let (traction, body_force) = (p / params.area, q / params.area);
        let length = params.length;
        if params.model == BarModel::Linear {
            return Ok(Reference::ClosedForm {
                traction,
                body_force,
                length,
                youngs_modulus: params.youngs_modulus,
            });
        }
        // Simpson's rule per interval, with the stretch at both ends and the midpoint.
        let m = REFERENCE_INTERVALS;
        let h = length / m as f64;
        let strain_at = |x: f64| -> Result<f64, String> {
            material
                .exact_stretch(traction + body_force * (length - x))
                .map(|s| s - 1.0)
                .map_err(|e| format!("reference solution: {e}"))
        };
        let mut displacement = Vec::with_capacity(m + 1);
        let mut strain = Vec::with_capacity(m + 1);
        displacement.push(0.0);
        strain.push(strain_at(0.0)?);
        for k in 0..m {
            let x = k as f64 * h;
            let mid = strain_at(x + 0.5 * h)?;
            let end = strain_at(x + h)?;
            let u = displacement[k] + h / 6.0 * (strain[k] + 4.0 * mid + end);
            displacement.push(u);
            strain.push(end);
        }
        Ok(Reference::Table {
            length,
            displacement,
            strain,
        })
    }

    /// The reference displacement at `x` in `[0, L]`.
    pub fn displacement(&self, x: f64) -> f64 {
        match self {
            Reference::ClosedForm {
                traction,
                body_force,
                length,
                youngs_modulus,
            } => (traction * x + body_force * (length * x - 0.5 * x * x)) / youngs_modulus,
            Reference::Table {
                length,
                displacement,
                strain,
            } => {
                let m = displacement.len().saturating_sub(1);
                if m == 0 || strain.len() != displacement.len() {
                    return f64::NAN;
                }
                let h = length / m as f64;
                let k = ((x / h).floor().max(0.0) as usize).min(m - 1);
                let t = (x - k as f64 * h) / h;
                // Cubic Hermite basis on [0, 1].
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

    /// The reference strain `du/dx` at `x` in `[0, L]` (the table's linearly
    /// interpolated, for drawing).
    pub fn strain(&self, x: f64) -> f64 {
        match self {
            Reference::ClosedForm {
                traction,
                body_force,
                length,
                youngs_modulus,
            } => (traction + body_force * (length - x)) / youngs_modulus,
            Reference::Table { length, strain, .. } => {
                let m = strain.len().saturating_sub(1);
                if m == 0 {
                    return f64::NAN;
                }
                let h = length / m as f64;
                let k = ((x / h).floor().max(0.0) as usize).min(m - 1);
                let t = (x - k as f64 * h) / h;
                strain[k] + t * (strain[k + 1] - strain[k])
            }
        }
    }

    /// Whether this is the closed form of the linear bar.
    pub fn is_closed_form(&self) -> bool {
        matches!(self, Reference::ClosedForm { .. })
    }
}

/// The errors of a FEM displacement against the reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarErrors {
    /// Number of elements.
    pub elements: usize,
    /// `max |u_h - u|` over the bar (nodes and `ERROR_SAMPLES` points per element), m.
    pub max: f64,
    /// `sqrt(int_0^L (u_h - u)^2 dx)` by four-point Gauss-Legendre per element, m^1.5.
    pub l2: f64,
    /// `max |u_h - u|` at the nodes only, m.
    pub nodal: f64,
}

/// Four-point Gauss-Legendre nodes and weights on `[-1, 1]`.
const GAUSS4: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_85),
    (-0.339_981_043_584_856_26, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_26, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_85),
];

/// The errors of the piecewise linear `displacements` on `nodes` against `reference`.
pub fn errors(nodes: &[f64], displacements: &[f64], reference: &Reference) -> BarErrors {
    let (mut max, mut squared, mut nodal) = (0.0f64, 0.0, 0.0f64);
    for (&x, &u) in nodes.iter().zip(displacements) {
        nodal = nodal.max((u - reference.displacement(x)).abs());
    }
    for (x, u) in nodes.windows(2).zip(displacements.windows(2)) {
        let h = x[1] - x[0];
        let at = |t: f64| {
            let uh = u[0] + t * (u[1] - u[0]);
            uh - reference.displacement(x[0] + t * h)
        };
        for k in 0..=ERROR_SAMPLES {
            max = max.max(at(k as f64 / ERROR_SAMPLES as f64).abs());
        }
        for (xi, w) in GAUSS4 {
            let e = at(0.5 * (xi + 1.0));
            squared += 0.5 * h * w * e * e;
        }
    }
    BarErrors {
        elements: nodes.len().saturating_sub(1),
        max,
        l2: squared.sqrt(),
        nodal,
    }
}

/// The FEM solution of the bar with its errors.
#[derive(Clone, Debug, PartialEq)]
pub struct BarAnalysis {
    /// Rest node coordinates `x_i`, m.
    pub nodes: Vec<f64>,
    /// FEM nodal displacements `u_i`, m.
    pub displacements: Vec<f64>,
    /// Axial strain `du/dx` of every element.
    pub strains: Vec<f64>,
    /// Newton iterations of the solve.
    pub iterations: usize,
    /// The reference solution.
    pub reference: Reference,
    /// Errors of this solution.
    pub errors: BarErrors,
    /// Errors of the same bar on the meshes of the convergence table.
    pub convergence: Vec<BarErrors>,
}

/// Solves the bar of `params` and measures it against the reference.
pub fn analyse(params: &BarParams) -> Result<BarAnalysis, String> {
    params.validate()?;
    let material = params.material()?;
    let reference = Reference::new(params, &material)?;
    let (p, q) = params.loads();
    let solve = |elements: usize| -> Result<(Vec<f64>, Vec<f64>, usize), String> {
        let bar = Bar::uniform(params.length, elements, material).map_err(|e| e.to_string())?;
        let solution = bar
            .solve_with_body_force(p / params.area, q / params.area)
            .map_err(|e| e.to_string())?;
        Ok((
            bar.nodes().to_vec(),
            solution.displacements,
            solution.iterations,
        ))
    };
    let (nodes, displacements, iterations) = solve(params.elements)?;
    let strains = nodes
        .windows(2)
        .zip(displacements.windows(2))
        .map(|(x, u)| (u[1] - u[0]) / (x[1] - x[0]))
        .collect();
    let measured = errors(&nodes, &displacements, &reference);
    let mut convergence = Vec::with_capacity(SWEEP.len());
    for n in SWEEP {
        let (x, u, _) = solve(n)?;
        convergence.push(errors(&x, &u, &reference));
    }
    Ok(BarAnalysis {
        nodes,
        displacements,
        strains,
        iterations,
        reference,
        errors: measured,
        convergence,
    })
}

/// The scene.
pub struct FemBarScene {
    params: BarParams,
    /// The parameters of [`FemBarScene::analysis`], what the viewport shows.
    shown: BarParams,
    analysis: Option<BarAnalysis>,
    mesh: TriMesh,
    field: ScalarField,
    revision: u64,
    error: Option<String>,
}

impl Default for FemBarScene {
    fn default() -> Self {
        Self::new()
    }
}

impl FemBarScene {
    /// The scene's name.
    pub const NAME: &'static str = "FEM: 1D bar";

    /// The default bar ([`BarParams::default`]), solved.
    pub fn new() -> Self {
        let mut scene = FemBarScene {
            params: BarParams::default(),
            shown: BarParams::default(),
            analysis: None,
            mesh: TriMesh::default(),
            field: ScalarField::auto_range("axial strain du/dx", Vec::new()),
            revision: 0,
            error: None,
        };
        scene.solve();
        scene
    }

    /// The current parameters.
    pub fn params(&self) -> &BarParams {
        &self.params
    }

    /// Sets the parameters and solves again. On an error the message is kept (see
    /// [`FemBarScene::error`]) and the last good solution stays on screen.
    pub fn set_params(&mut self, params: BarParams) {
        self.params = params;
        self.solve();
    }

    /// The last good solution.
    pub fn analysis(&self) -> Option<&BarAnalysis> {
        self.analysis.as_ref()
    }

    /// Why the current parameters have no solution, if they have none.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn solve(&mut self) {
        match analyse(&self.params) {
            Ok(analysis) => {
                self.analysis = Some(analysis);
                self.shown = self.params;
                self.error = None;
                self.update_mesh();
            }
            Err(error) => self.error = Some(error),
        }
    }

    /// World height of the clamp: the bar hangs from it along -y.
    fn top(&self) -> f64 {
        1.2 * self.shown.length
    }

    /// Radius of the drawn tube (schematic: the true section is far thinner).
    fn radius(&self) -> f64 {
        0.04 * self.shown.length
    }

    /// The world position at rest coordinate `x` displaced by `u` of a bar axis through
    /// `(side, y, 0)`.
    fn axis_point(&self, side: f64, x: f64, u: f64) -> DVec3 {
        DVec3::new(side, self.top() - (x + self.shown.exaggeration * u), 0.0)
    }

    /// Rebuilds the two tubes: the FEM bar (two rings per element, not shared, so the
    /// strain colour is constant on each element) and beside it the reference bar
    /// (`EXACT_SEGMENTS` pieces, its strain varying smoothly).
    fn update_mesh(&mut self) {
        let Some(analysis) = &self.analysis else {
            return;
        };
        let r = self.radius();
        let fem: Vec<Segment> = (0..analysis.strains.len())
            .map(|e| {
                let strain = analysis.strains[e] as f32;
                Segment {
                    ends: [e, e + 1].map(|i| {
                        self.axis_point(
                            -FEM_OFFSET * r,
                            analysis.nodes[i],
                            analysis.displacements[i],
                        )
                    }),
                    values: [strain; 2],
                }
            })
            .collect();
        let length = self.shown.length;
        let at = |k: usize| length * k as f64 / EXACT_SEGMENTS as f64;
        let exact: Vec<Segment> = (0..EXACT_SEGMENTS)
            .map(|k| {
                let x = [at(k), at(k + 1)];
                Segment {
                    ends: x.map(|x| {
                        self.axis_point(FEM_OFFSET * r, x, analysis.reference.displacement(x))
                    }),
                    values: x.map(|x| analysis.reference.strain(x) as f32),
                }
            })
            .collect();
        let mut tubes = Tubes::default();
        tubes.add(&fem, r);
        tubes.add(&exact, r);
        match TriMesh::new(tubes.positions, tubes.triangles) {
            Ok(mesh) => {
                self.mesh = mesh;
                let mut field = ScalarField::auto_range("axial strain du/dx", tubes.values);
                // The scale always includes zero, so a uniform strain shows at one end.
                field.min = field.min.min(0.0);
                field.max = field.max.max(0.0);
                if field.max - field.min < 1e-12 {
                    field.max = field.min + 1e-12;
                }
                self.field = field;
            }
            Err(error) => self.error = Some(error.to_string()),
        }
        self.revision += 1;
    }

    /// `u(x)` of the FEM (nodes joined by straight lines, dots at the nodes) against the
    /// reference (a smooth curve).
    fn plot(&self, ui: &mut egui::Ui) {
        let Some(analysis) = &self.analysis else {
            return;
        };
        let (rect, _) = ui.allocate_exact_size(
            egui::vec2(ui.available_width(), 160.0),
            egui::Sense::hover(),
        );
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
        let length = self.shown.length;
        let samples = 200;
        let exact: Vec<(f64, f64)> = (0..=samples)
            .map(|k| {
                let x = length * k as f64 / samples as f64;
                (x, analysis.reference.displacement(x))
            })
            .collect();
        let (lo, hi) = exact
            .iter()
            .map(|&(_, u)| u)
            .chain(analysis.displacements.iter().copied())
            .chain([0.0])
            .filter(|u| u.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), u| {
                (a.min(u), b.max(u))
            });
        let span = (hi - lo).max(1e-12);
        let (lo, hi) = (lo - 0.08 * span, hi + 0.08 * span);
        let inner = rect.shrink2(egui::vec2(6.0, 4.0));
        let to_screen = |x: f64, u: f64| {
            egui::pos2(
                inner.left() + inner.width() * (x / length) as f32,
                inner.bottom() - inner.height() * ((u - lo) / (hi - lo)) as f32,
            )
        };
        let zero = to_screen(0.0, 0.0).y;
        painter.line_segment(
            [
                egui::pos2(rect.left(), zero),
                egui::pos2(rect.right(), zero),
            ],
            egui::Stroke::new(1.0, egui::Color32::from_gray(70)),
        );
        let exact_color = egui::Color32::from_rgb(200, 200, 200);
        let fem_color = egui::Color32::from_rgb(240, 120, 90);
        painter.add(egui::Shape::line(
            exact.iter().map(|&(x, u)| to_screen(x, u)).collect(),
            egui::Stroke::new(3.0, exact_color),
        ));
        let fem: Vec<egui::Pos2> = analysis
            .nodes
            .iter()
            .zip(&analysis.displacements)
            .map(|(&x, &u)| to_screen(x, u))
            .collect();
        painter.add(egui::Shape::line(
            fem.clone(),
            egui::Stroke::new(1.5, fem_color),
        ));
        if fem.len() <= 65 {
            for p in fem {
                painter.circle_filled(p, 2.5, fem_color);
            }
        }
        let font = egui::FontId::proportional(11.0);
        painter.text(
            rect.left_top() + egui::vec2(4.0, 2.0),
            egui::Align2::LEFT_TOP,
            format!("u = {hi:.3e} m"),
            font.clone(),
            egui::Color32::GRAY,
        );
        painter.text(
            rect.left_bottom() + egui::vec2(4.0, -2.0),
            egui::Align2::LEFT_BOTTOM,
            format!("u = {lo:.3e} m"),
            font.clone(),
            egui::Color32::GRAY,
        );
        painter.text(
            rect.right_bottom() + egui::vec2(-4.0, -2.0),
            egui::Align2::RIGHT_BOTTOM,
            format!("x = L = {length:.2} m"),
            font,
            egui::Color32::GRAY,
        );
        ui.horizontal(|ui| {
            ui.colored_label(
                fem_color,
                format!("FEM, {} elements", analysis.strains.len()),
            );
            ui.colored_label(
                exact_color,
                if analysis.reference.is_closed_form() {
                    "exact (closed form)"
                } else {
                    "reference (quadrature of the exact stretch)"
                },
            );
        });
    }

    /// The error `u_h(x) - u(x)` along the bar (zero at the nodes for the linear bar).
    fn error_plot(&self, ui: &mut egui::Ui) {
        let Some(analysis) = &self.analysis else {
            return;
        };
        let mut points = Vec::with_capacity(analysis.strains.len() * ERROR_SAMPLES + 1);
        for (x, u) in analysis
            .nodes
            .windows(2)
            .zip(analysis.displacements.windows(2))
        {
            for k in 0..ERROR_SAMPLES {
                let t = k as f64 / ERROR_SAMPLES as f64;
                let at = x[0] + t * (x[1] - x[0]);
                points.push((
                    at,
                    u[0] + t * (u[1] - u[0]) - analysis.reference.displacement(at),
                ));
            }
        }
        if let (Some(&x), Some(&u)) = (analysis.nodes.last(), analysis.displacements.last()) {
            points.push((x, u - analysis.reference.displacement(x)));
        }
        let reach = points.iter().fold(0.0f64, |m, &(_, e)| m.max(e.abs()));
        let (rect, _) =
            ui.allocate_exact_size(egui::vec2(ui.available_width(), 70.0), egui::Sense::hover());
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
        let inner = rect.shrink2(egui::vec2(6.0, 4.0));
        let length = self.shown.length;
        let reach_drawn = reach.max(1e-300);
        let to_screen = |x: f64, e: f64| {
            egui::pos2(
                inner.left() + inner.width() * (x / length) as f32,
                inner.center().y - 0.5 * inner.height() * (e / reach_drawn) as f32,
            )
        };
        painter.line_segment(
            [
                egui::pos2(rect.left(), inner.center().y),
                egui::pos2(rect.right(), inner.center().y),
            ],
            egui::Stroke::new(1.0, egui::Color32::from_gray(70)),
        );
        painter.add(egui::Shape::line(
            points.iter().map(|&(x, e)| to_screen(x, e)).collect(),
            egui::Stroke::new(1.5, egui::Color32::from_rgb(110, 160, 240)),
        ));
        painter.text(
            rect.left_top() + egui::vec2(4.0, 2.0),
            egui::Align2::LEFT_TOP,
            format!("u_h - u, scale +-{reach:.2e} m"),
            egui::FontId::proportional(11.0),
            egui::Color32::GRAY,
        );
    }

    /// The error table against the element count, with the observed orders.
    fn error_table(&self, ui: &mut egui::Ui) {
        let Some(analysis) = &self.analysis else {
            return;
        };
        let errors = &analysis.errors;
        ui.label(format!(
            "{} elements: max error {:.3e} m, L2 error {:.3e} m^1.5, at the nodes {:.3e} m",
            errors.elements, errors.max, errors.l2, errors.nodal
        ));
        let u_scale = analysis
            .displacements
            .iter()
            .fold(0.0f64, |m, u| m.max(u.abs()))
            .max(1e-300);
        // Below this the error is rounding and has no order.
        let floor = 1e-10 * u_scale;
        egui::Grid::new("fem_bar_errors")
            .striped(true)
            .show(ui, |ui| {
                for heading in ["n", "max error", "order", "L2 error", "order"] {
                    ui.strong(heading);
                }
                ui.end_row();
                let order = |coarse: f64, fine: f64| {
                    if coarse > floor && fine > floor {
                        format!("{:.2}", (coarse / fine).log2())
                    } else {
                        "-".to_owned()
                    }
                };
                let mut previous: Option<&BarErrors> = None;
                for row in &analysis.convergence {
                    ui.label(row.elements.to_string());
                    ui.label(format!("{:.2e}", row.max));
                    ui.label(previous.map_or("".to_owned(), |p| order(p.max, row.max)));
                    ui.label(format!("{:.2e}", row.l2));
                    ui.label(previous.map_or("".to_owned(), |p| order(p.l2, row.l2)));
                    ui.end_row();
                    previous = Some(row);
                }
            });
        if analysis.convergence.iter().all(|row| row.max <= floor) {
            ui.small("Exact to rounding on every mesh: linear elements represent this solution.");
        } else if analysis.reference.is_closed_form() {
            ui.small(
                "Nodal values are exact; between the nodes the error is q h^2 / (8 E A) \
                 (order 2).",
            );
        } else {
            ui.small("Second order in h = L / n.");
        }
    }
}

impl Scene for FemBarScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        let mut params = self.params;
        egui::ComboBox::from_label("Load")
            .selected_text(params.load.name())
            .show_ui(ui, |ui| {
                for load in BarLoad::ALL {
                    ui.selectable_value(&mut params.load, load, load.name());
                }
            });
        egui::ComboBox::from_label("Material")
            .selected_text(params.model.name())
            .show_ui(ui, |ui| {
                for model in BarModel::ALL {
                    ui.selectable_value(&mut params.model, model, model.name());
                }
            });
        ui.add(
            egui::Slider::new(&mut params.youngs_modulus, 1e5..=1e11)
                .logarithmic(true)
                .text("E, Pa"),
        );
        if params.model == BarModel::NeoHookean {
            ui.add(egui::Slider::new(&mut params.poisson_ratio, 0.0..=0.45).text("nu"));
        }
        ui.add(
            egui::Slider::new(&mut params.area, 1e-6..=1e-2)
                .logarithmic(true)
                .text("area A, m^2"),
        );
        ui.add(egui::Slider::new(&mut params.length, 0.1..=5.0).text("length L, m"));
        ui.add_enabled(
            params.load != BarLoad::BodyLoad,
            egui::Slider::new(&mut params.end_force, -200.0..=200.0).text("end force P, N"),
        );
        ui.add_enabled(
            params.load != BarLoad::EndForce,
            egui::Slider::new(&mut params.body_load, -200.0..=200.0).text("body load q, N/m"),
        );
        ui.add(
            egui::Slider::new(&mut params.elements, 1..=MAX_ELEMENTS)
                .logarithmic(true)
                .text("elements n"),
        );
        ui.add(
            egui::Slider::new(&mut params.exaggeration, 1.0..=1e4)
                .logarithmic(true)
                .text("drawn displacement x"),
        );
        if params != self.params {
            let drawing_only = BarParams {
                exaggeration: params.exaggeration,
                ..self.params
            } == params;
            if drawing_only {
                self.params = params;
                self.shown.exaggeration = params.exaggeration;
                self.update_mesh();
            } else {
                self.set_params(params);
            }
        }
        ui.small(
            "Clamped at the top; P pulls the free end, q acts along the bar (weight). \
             Left: the FEM bar (dots: nodes), right: the exact one.",
        );
        if let Some(error) = &self.error {
            ui.colored_label(
                ui.visuals().error_fg_color,
                format!("{error} (showing the last solution)"),
            );
        }
        if let Some(analysis) = &self.analysis {
            let last = analysis.displacements.len() - 1;
            ui.label(format!(
                "u(L): FEM {:.6e} m, {} {:.6e} m ({} Newton iterations)",
                analysis.displacements[last],
                if analysis.reference.is_closed_form() {
                    "exact"
                } else {
                    "reference"
                },
                analysis.reference.displacement(self.shown.length),
                analysis.iterations
            ));
        }
        self.plot(ui);
        self.error_plot(ui);
        self.error_table(ui);
    }

    fn step(&mut self, _dt: f32) {}

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn scalar_field(&self) -> Option<&ScalarField> {
        Some(&self.field)
    }

    fn show_ground(&self) -> bool {
        false
    }

    fn focus(&self) -> Option<(Vec3, f32)> {
        let length = self.shown.length;
        let centre = DVec3::new(0.0, self.top() - 0.5 * length, 0.0);
        Some((centre.as_vec3(), (0.6 * length) as f32))
    }

    fn overlay(&self, overlay: &mut Overlay) {
        // The clamp: a plate with hatching above both bars.
        let (r, top) = (self.radius(), self.top());
        let grey = Vec3::splat(0.75);
        let half = (FEM_OFFSET + 2.0) * r;
        let at = |x: f64, y: f64| DVec3::new(x, y, 0.0).as_vec3();
        overlay.line_on_top(at(-half, top), at(half, top), grey);
        for k in 0..9 {
            let x = -half + 2.0 * half * k as f64 / 8.0;
            overlay.line_on_top(at(x, top), at(x + 0.6 * r, top + 0.8 * r), grey);
        }
        let Some(analysis) = &self.analysis else {
            return;
        };
        // The rest length beside the bars, and the FEM nodes on the FEM bar.
        let side = half + r;
        let rest = Vec3::new(0.4, 0.6, 0.9);
        let length = self.shown.length;
        overlay.line(at(side, top), at(side, top - length), rest);
        for y in [top, top - length] {
            overlay.line(at(side - 0.5 * r, y), at(side + 0.5 * r, y), rest);
        }
        for (&x, &u) in analysis.nodes.iter().zip(&analysis.displacements) {
            let p = self.axis_point(-FEM_OFFSET * r, x, u);
            overlay.point(p.as_vec3(), Vec3::splat(0.95), 5.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn linear(load: BarLoad, elements: usize) -> BarParams {
        BarParams {
            load,
            elements,
            model: BarModel::Linear,
            ..BarParams::default()
        }
    }

    /// `u(x) = (P x + q (L x - x^2 / 2)) / (E A)`, written out independently of the scene.
    fn closed_form(params: &BarParams, x: f64) -> f64 {
        let (p, q) = params.loads();
        let l = params.length;
        (p * x + q * (l * x - 0.5 * x * x)) / (params.youngs_modulus * params.area)
    }

    #[test]
    fn linear_nodal_displacements_match_the_closed_form() {
        for load in BarLoad::ALL {
            for elements in [1, 3, 7, 50, MAX_ELEMENTS] {
                let params = BarParams {
                    length: 2.5,
                    area: 3e-4,
                    youngs_modulus: 7e7,
                    end_force: 120.0,
                    body_load: -40.0,
                    ..linear(load, elements)
                };
                let mut scene = FemBarScene::new();
                scene.set_params(params);
                assert!(scene.error().is_none(), "{:?}", scene.error());
                let analysis = scene.analysis().expect("solved");
                assert_eq!(analysis.nodes.len(), elements + 1);
                let scale = (0..=100)
                    .map(|k| closed_form(&params, params.length * k as f64 / 100.0).abs())
                    .fold(0.0, f64::max);
                assert!(scale > 0.0);
                for (&x, &u) in analysis.nodes.iter().zip(&analysis.displacements) {
                    let exact = closed_form(&params, x);
                    assert!(
                        (u - exact).abs() <= 1e-10 * scale,
                        "{load:?}, n = {elements}: u({x}) = {u}, exact {exact}"
                    );
                }
                assert!(analysis.errors.nodal <= 1e-10 * scale);
            }
        }
    }

    #[test]
    fn errors_are_rounding_under_an_end_force_and_second_order_under_a_body_load() {
        let end = analyse(&linear(BarLoad::EndForce, 5)).expect("solved");
        let tip = closed_form(&linear(BarLoad::EndForce, 5), 1.0);
        for row in &end.convergence {
            assert!(row.max <= 1e-10 * tip && row.l2 <= 1e-10 * tip, "{row:?}");
        }
        // Under q alone: max error q h^2 / (8 E A), L2 error q h^2 sqrt(L / 30) / (2 E A).
        let params = linear(BarLoad::BodyLoad, 5);
        let body = analyse(&params).expect("solved");
        let ea = params.youngs_modulus * params.area;
        let tip = closed_form(&params, params.length);
        for pair in body.convergence.windows(2) {
            assert!(pair[1].max < pair[0].max && pair[1].l2 < pair[0].l2);
            let ratio = pair[0].l2 / pair[1].l2;
            assert!((ratio - 4.0).abs() < 1e-4, "L2 order 2: ratio {ratio}");
        }
        // Up to the rounding of the nodal values (the bound of the nodal test above).
        for row in &body.convergence {
            let h = params.length / row.elements as f64;
            let max = params.body_load * h * h / (8.0 * ea);
            let l2 = params.body_load * h * h * (params.length / 30.0).sqrt() / (2.0 * ea);
            assert!((row.max - max).abs() <= 1e-10 * tip, "{row:?} vs max {max}");
            assert!((row.l2 - l2).abs() <= 1e-10 * tip, "{row:?} vs L2 {l2}");
        }
    }

    #[test]
    fn nonlinear_errors_shrink_at_second_order() {
        for model in [BarModel::Stvk, BarModel::NeoHookean] {
            let params = BarParams {
                model,
                youngs_modulus: 2e6,
                load: BarLoad::Both,
                ..BarParams::default()
            };
            let analysis = analyse(&params).expect("solved");
            // The strain reaches 0.5: well into the nonlinear range.
            assert!(analysis.strains[0] > 0.3, "{:?}", analysis.strains);
            for pair in analysis.convergence.windows(2).skip(2) {
                let ratio = pair[0].nodal / pair[1].nodal;
                assert!(
                    (3.5..4.5).contains(&ratio),
                    "{model:?}: nodal errors {:?} -> {:?}",
                    pair[0],
                    pair[1]
                );
                assert!(pair[1].l2 < 0.3 * pair[0].l2);
            }
        }
        // Under the end force alone the stretch is uniform: exact on every mesh, and
        // Newton converges in a few iterations.
        for model in [BarModel::Stvk, BarModel::NeoHookean] {
            let params = BarParams {
                model,
                youngs_modulus: 1e7,
                load: BarLoad::EndForce,
                ..BarParams::default()
            };
            let analysis = analyse(&params).expect("solved");
            let tip = analysis.displacements[params.elements];
            assert!(
                analysis.iterations < 20,
                "{model:?}: {}",
                analysis.iterations
            );
            for row in &analysis.convergence {
                assert!(row.max <= 1e-10 * tip, "{model:?}: {row:?}");
            }
        }
    }

    #[test]
    fn the_hermite_reference_reproduces_the_linear_closed_form() {
        // The table reference on a linear material must equal the closed form (Simpson
        // and cubic Hermite are exact for the quadratic u).
        let params = linear(BarLoad::Both, 4);
        let material = params.material().expect("material");
        let closed = Reference::new(&params, &material).expect("reference");
        let m = REFERENCE_INTERVALS;
        let h = params.length / m as f64;
        let strain = |x: f64| {
            let (p, q) = params.loads();
            (p + q * (params.length - x)) / (params.youngs_modulus * params.area)
        };
        let table = Reference::Table {
            length: params.length,
            displacement: (0..=m)
                .map(|k| closed_form(&params, k as f64 * h))
                .collect(),
            strain: (0..=m).map(|k| strain(k as f64 * h)).collect(),
        };
        for k in 0..=97 {
            let x = params.length * k as f64 / 97.0;
            let (a, b) = (closed.displacement(x), table.displacement(x));
            assert!((a - b).abs() < 1e-14, "u({x}): {a} vs {b}");
        }
    }

    #[test]
    fn bad_values_show_an_error_and_keep_the_last_solution() {
        let mut scene = FemBarScene::new();
        let good = scene.analysis().cloned().expect("solved");
        let revision = scene.mesh_revision();
        for (params, needle) in [
            (
                BarParams {
                    elements: 0,
                    ..BarParams::default()
                },
                "element count",
            ),
            (
                BarParams {
                    youngs_modulus: 0.0,
                    ..BarParams::default()
                },
                "Young's modulus",
            ),
            (
                BarParams {
                    youngs_modulus: 0.0,
                    model: BarModel::NeoHookean,
                    ..BarParams::default()
                },
                "Young's modulus",
            ),
            (
                BarParams {
                    area: -1.0,
                    ..BarParams::default()
                },
                "area",
            ),
            (
                BarParams {
                    length: f64::NAN,
                    ..BarParams::default()
                },
                "length",
            ),
            (
                BarParams {
                    end_force: f64::INFINITY,
                    ..BarParams::default()
                },
                "loads",
            ),
            (
                // StVK cannot carry this compression (its stress has a minimum).
                BarParams {
                    model: BarModel::Stvk,
                    end_force: -200.0,
                    youngs_modulus: 1e5,
                    ..BarParams::default()
                },
                "traction",
            ),
        ] {
            scene.set_params(params);
            let error = scene.error().unwrap_or_default().to_owned();
            assert!(error.contains(needle), "{params:?}: {error:?}");
            assert_eq!(scene.analysis(), Some(&good));
            assert!(scene.mesh().triangle_count() > 0);
            let mut overlay = Overlay::default();
            scene.overlay(&mut overlay);
        }
        assert_eq!(
            scene.mesh_revision(),
            revision,
            "the last solution stays drawn"
        );
        scene.set_params(BarParams::default());
        assert!(scene.error().is_none());
    }

    #[test]
    fn the_tube_follows_the_displacement_and_is_coloured_by_the_strain() {
        let scene = FemBarScene::new();
        let analysis = scene.analysis().expect("solved");
        let n = analysis.strains.len();
        let tube = |segments: usize| 2 * segments * TUBE_SIDES + 2 * (TUBE_SIDES + 1);
        assert_eq!(scene.mesh().vertex_count(), tube(n) + tube(EXACT_SEGMENTS));
        assert_eq!(scene.field.values.len(), scene.mesh().vertex_count());
        let params = scene.params();
        // Both bars end at the exact tip (linear elements are nodally exact).
        let tip = scene.top() - params.length - closed_form(params, params.length);
        let positions = scene.mesh().positions();
        let lowest = |range: std::ops::Range<usize>| {
            positions[range]
                .iter()
                .map(|p| p.y)
                .fold(f64::INFINITY, f64::min)
        };
        assert!((lowest(0..tube(n)) - tip).abs() < 1e-12);
        assert!((lowest(tube(n)..positions.len()) - tip).abs() < 1e-12);
        // Under q the strain falls from the clamp to the free end. The FEM element
        // carries the exact strain at its midpoint; the scale reaches the exact strain at
        // the clamp, `(P + q L) / (E A)`.
        assert!(analysis.strains.windows(2).all(|w| w[0] > w[1]));
        let ea = params.youngs_modulus * params.area;
        let h = params.length / n as f64;
        let mid_strain = (params.end_force + params.body_load * (params.length - 0.5 * h)) / ea;
        assert!((analysis.strains[0] - mid_strain).abs() < 1e-12);
        let clamp_strain = (params.end_force + params.body_load * params.length) / ea;
        assert!((f64::from(scene.field.max) - clamp_strain).abs() < 1e-6);
        assert_eq!(scene.field.min, 0.0);
        assert_eq!(scene.field.values[0], analysis.strains[0] as f32);
        // Outward normals: the FEM tube's side faces point away from its axis.
        let normals = scene.mesh().face_normals();
        let axis = -FEM_OFFSET * scene.radius();
        for (t, normal) in normals.iter().enumerate().take(2 * n * TUBE_SIDES) {
            let [a, b, c] = scene.mesh().corners(t);
            let centre = (a + b + c) / 3.0;
            assert!(normal.dot(DVec3::new(centre.x - axis, 0.0, centre.z)) > 0.0);
        }
    }
}
