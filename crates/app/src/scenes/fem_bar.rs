//! "FEM: 1D bar": a bar of length `L`, cross-section `A` and Young's modulus `E`, clamped
//! at its top (`x = 0`) and hanging along `x`, loaded by an end force `P` at `x = L`, a
//! uniform body load `q` per length (its weight `rho g A`, say), or both, and solved with
//! `n` two-node linear elements ([`sinew_solver::fem::bar`]).
//!
//! The solver's bar module does all the numbers: the FEM solve, the reference solution
//! (the closed form `u(x) = (P x + q (L x - x^2 / 2)) / (E A)` for the linear material,
//! a Simpson quadrature of the exact stretch with cubic Hermite interpolation for the
//! nonlinear ones), the max and L2 errors, the convergence sweep and its observed orders
//! ([`sinew_solver::fem::bar::BarStudy`]). The scene converts the panel's forces to the
//! solver's traction `P / A` and body force `q / A`, and draws.
//!
//! The viewport shows the bar as a tube deformed by the FEM displacement (optionally
//! exaggerated), coloured by the axial strain `du/dX` of every element (constant per
//! element, dots at the nodes), and beside it the reference bar with its smoothly varying
//! strain. The panel plots `u(x)` of the FEM against the reference, the error
//! `u_h - u` along the bar and the max and L2 errors against `n` on log-log axes, and
//! tabulates those errors with the observed orders. The bar module has no dynamics and only linear elements, so the scene
//! is static.

use egui_plot::{Legend, Line, Points};
use glam::{DVec3, Vec3};
use sinew_geometry::TriMesh;
use sinew_solver::fem::Lame;
use sinew_solver::fem::bar::{BarErrors, BarMaterial, BarStudy, ERROR_SAMPLES};

use super::{Overlay, ScalarField, Scene, side_plot};

/// The most elements the slider offers.
pub const MAX_ELEMENTS: usize = 200;

/// Element counts of the convergence table.
const SWEEP: [usize; 8] = [1, 2, 4, 8, 16, 32, 64, 128];

/// Samples of the reference curve in the displacement plot.
const PLOT_SAMPLES: usize = 200;

/// Most nodes drawn as dots in the displacement plot.
const MAX_DOTS: usize = 65;

/// Sides of the drawn tubes.
const TUBE_SIDES: usize = 16;

/// Pieces of the drawn reference bar.
const EXACT_SEGMENTS: usize = 64;

/// Colours of the plots: the reference, the FEM solution and its error.
const REFERENCE_COLOR: egui::Color32 = egui::Color32::from_rgb(200, 200, 200);
const FEM_COLOR: egui::Color32 = egui::Color32::from_rgb(240, 120, 90);
const ERROR_COLOR: egui::Color32 = egui::Color32::from_rgb(110, 160, 240);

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

/// Solves the bar of `params` and measures it against the solver's reference
/// ([`BarStudy::run`] with the traction `P / A` and the body force `q / A`).
pub fn analyse(params: &BarParams) -> Result<BarStudy, String> {
    params.validate()?;
    let material = params.material()?;
    let (p, q) = params.loads();
    BarStudy::run(
        material,
        params.length,
        params.elements,
        p / params.area,
        q / params.area,
        &SWEEP,
    )
    .map_err(|e| e.to_string())
}

/// The scene.
pub struct FemBarScene {
    params: BarParams,
    /// The parameters of [`FemBarScene::analysis`], what the viewport shows.
    shown: BarParams,
    analysis: Option<BarStudy>,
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
    pub fn analysis(&self) -> Option<&BarStudy> {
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
                            analysis.solution.displacements[i],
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
        let length = self.shown.length;
        let reference: Vec<[f64; 2]> = (0..=PLOT_SAMPLES)
            .map(|k| {
                let x = length * k as f64 / PLOT_SAMPLES as f64;
                [x, analysis.reference.displacement(x)]
            })
            .collect();
        let fem: Vec<[f64; 2]> = analysis
            .nodes
            .iter()
            .zip(&analysis.solution.displacements)
            .map(|(&x, &u)| [x, u])
            .collect();
        let reference_name = if analysis.reference.is_closed_form() {
            "exact (closed form)"
        } else {
            "reference (quadrature of the exact stretch)"
        };
        let fem_name = format!("FEM, {} elements", analysis.strains.len());
        side_plot("fem_bar_displacement", 160.0)
            .x_axis_label("x, m")
            .y_axis_label("u, m")
            .include_x(0.0)
            .include_x(length)
            .include_y(0.0)
            .legend(Legend::default())
            .show(ui, |plot| {
                plot.line(
                    Line::new(reference_name, reference)
                        .color(REFERENCE_COLOR)
                        .width(3.0),
                );
                let dots = fem.len() <= MAX_DOTS;
                plot.line(
                    Line::new(fem_name.as_str(), fem.clone())
                        .color(FEM_COLOR)
                        .width(1.5),
                );
                if dots {
                    plot.points(
                        Points::new(fem_name.as_str(), fem)
                            .color(FEM_COLOR)
                            .radius(2.5),
                    );
                }
            });
    }

    /// The error `u_h(x) - u(x)` along the bar (zero at the nodes for the linear bar).
    fn error_plot(&self, ui: &mut egui::Ui) {
        let Some(analysis) = &self.analysis else {
            return;
        };
        let Ok(points) = analysis.reference.error_curve(
            &analysis.nodes,
            &analysis.solution.displacements,
            ERROR_SAMPLES,
        ) else {
            return;
        };
        side_plot("fem_bar_error", 100.0)
            .x_axis_label("x, m")
            .y_axis_label("u_h - u, m")
            .include_x(0.0)
            .include_x(self.shown.length)
            .include_y(0.0)
            .legend(Legend::default())
            .show(ui, |plot| {
                plot.line(Line::new("u_h - u", points).color(ERROR_COLOR).width(1.5));
            });
    }

    /// The max and L2 errors against the element count on log-log axes (the slope is the
    /// order); errors at the rounding floor have no logarithm worth showing and are left
    /// out.
    fn convergence_plot(&self, ui: &mut egui::Ui) {
        let Some(analysis) = &self.analysis else {
            return;
        };
        let floor = analysis.rounding_floor();
        let series = |error: fn(&BarErrors) -> f64| -> Vec<[f64; 2]> {
            analysis
                .convergence
                .iter()
                .filter(|row| error(row) > floor)
                .map(|row| [(row.elements as f64).log10(), error(row).log10()])
                .collect()
        };
        let (max, l2) = (series(|row| row.max), series(|row| row.l2));
        if max.is_empty() && l2.is_empty() {
            return;
        }
        side_plot("fem_bar_convergence", 130.0)
            .x_axis_label("elements n")
            .y_axis_label("error")
            .x_axis_formatter(|mark, _| decade(mark.value, false))
            .y_axis_formatter(|mark, _| decade(mark.value, true))
            .legend(Legend::default())
            .show(ui, |plot| {
                for (name, points, color) in [
                    ("max error, m", max, FEM_COLOR),
                    ("L2 error, m^1.5", l2, ERROR_COLOR),
                ] {
                    plot.line(Line::new(name, points.clone()).color(color).width(1.5));
                    plot.points(Points::new(name, points).color(color).radius(2.5));
                }
            });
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
        let orders = analysis.orders();
        egui::Grid::new("fem_bar_errors")
            .striped(true)
            .show(ui, |ui| {
                for heading in ["n", "max error", "order", "L2 error", "order"] {
                    ui.strong(heading);
                }
                ui.end_row();
                let order =
                    |order: Option<f64>| order.map_or("-".to_owned(), |o| format!("{o:.2}"));
                for (k, row) in analysis.convergence.iter().enumerate() {
                    // Row k's orders are from row k - 1; the first row has none.
                    let observed = k.checked_sub(1).and_then(|k| orders.get(k));
                    ui.label(row.elements.to_string());
                    ui.label(format!("{:.2e}", row.max));
                    ui.label(observed.map_or(String::new(), |o| order(o.max)));
                    ui.label(format!("{:.2e}", row.l2));
                    ui.label(observed.map_or(String::new(), |o| order(o.l2)));
                    ui.end_row();
                }
            });
        if analysis.is_exact_on_every_mesh() {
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

/// The label of a tick at `k` on a log10 axis: `10^k` at the decades (as `1e-5` when
/// `scientific`, else as a plain number), nothing between them.
fn decade(exponent: f64, scientific: bool) -> String {
    let k = exponent.round();
    if (exponent - k).abs() > 1e-9 {
        String::new()
    } else if scientific || k < 0.0 {
        format!("1e{}", k as i64)
    } else {
        format!("{}", 10f64.powi(k as i32))
    }
}
impl Scene for FemBarScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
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
            let tip = analysis
                .solution
                .displacements
                .last()
                .copied()
                .unwrap_or(0.0);
            ui.label(format!(
                "u(L): FEM {:.6e} m, {} {:.6e} m ({} Newton iterations)",
                tip,
                if analysis.reference.is_closed_form() {
                    "exact"
                } else {
                    "reference"
                },
                analysis.reference.displacement(self.shown.length),
                analysis.solution.iterations
            ));
        }
        self.plot(ui);
        self.error_plot(ui);
        self.convergence_plot(ui);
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
        for (&x, &u) in analysis.nodes.iter().zip(&analysis.solution.displacements) {
            let p = self.axis_point(-FEM_OFFSET * r, x, u);
            overlay.point(p.as_vec3(), Vec3::splat(0.95), 5.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `u(x) = (P x + q (L x - x^2 / 2)) / (E A)`, written out independently of the scene.
    fn closed_form(params: &BarParams, x: f64) -> f64 {
        let (p, q) = params.loads();
        let l = params.length;
        (p * x + q * (l * x - 0.5 * x * x)) / (params.youngs_modulus * params.area)
    }

    /// The scene hands the solver the traction `P / A` and the body force `q / A` of the
    /// chosen loads (the solver's tests check the numbers against the closed forms).
    #[test]
    fn the_scene_solves_the_panels_bar_in_the_solvers_units() {
        for load in BarLoad::ALL {
            for model in BarModel::ALL {
                let params = BarParams {
                    length: 2.5,
                    area: 3e-4,
                    youngs_modulus: 7e7,
                    end_force: 120.0,
                    body_load: -40.0,
                    elements: 7,
                    load,
                    model,
                    ..BarParams::default()
                };
                let mut scene = FemBarScene::new();
                scene.set_params(params);
                assert!(scene.error().is_none(), "{:?}", scene.error());
                let analysis = scene.analysis().expect("solved");
                let (p, q) = params.loads();
                let direct = BarStudy::run(
                    params.material().expect("material"),
                    params.length,
                    params.elements,
                    p / params.area,
                    q / params.area,
                    &SWEEP,
                )
                .expect("solved");
                assert_eq!(analysis, &direct);
                assert_eq!(
                    analysis.reference.is_closed_form(),
                    model == BarModel::Linear
                );
                if model == BarModel::Linear {
                    let tip = closed_form(&params, params.length);
                    let u = analysis.solution.displacements[params.elements];
                    assert!(
                        (u - tip).abs() <= 1e-10 * tip.abs(),
                        "{load:?}: {u} vs {tip}"
                    );
                }
            }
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
