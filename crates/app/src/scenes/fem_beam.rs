//! "FEM: cantilever beam": a tetrahedral beam clamped at `x = 0` sagging under gravity,
//! solved statically with Newton's method for the chosen hyperelastic model, Young's
//! modulus `E` and Poisson's ratio `nu`. The colour map shows `det F` (the local volume
//! ratio, averaged from the tets to the vertices); the panel compares the tip deflection
//! with Euler-Bernoulli beam theory, `w = q L^4 / (8 E I)`, `q = rho g A`, `I = h^4 / 12`
//! (square section of side `h`), valid for small deflections.

use glam::{DMat3, DVec3};
use sinew_geometry::generate::tet_box;
use sinew_geometry::{TetMesh, TriMesh};
use sinew_solver::fem::{
    FemParams, FemSystem, Fixed, Lame, Material, Model, Newton, NewtonOptions,
};

use super::{ScalarField, Scene};

/// Beam length and side, metres.
const LENGTH: f64 = 2.0;
const SIDE: f64 = 0.25;
/// Density, kg/m^3, and gravity, m/s^2.
const DENSITY: f64 = 1000.0;
const GRAVITY: f64 = 9.81;

/// `det F` of every tet: the ratio of its deformed to its rest signed volume.
pub fn tet_det_f(mesh: &TetMesh, x: &[DVec3]) -> Vec<f64> {
    let rest = mesh.positions();
    mesh.tets()
        .iter()
        .map(|&[a, b, c, d]| {
            let [a, b, c, d] = [a as usize, b as usize, c as usize, d as usize];
            let edges = |p: &[DVec3]| DMat3::from_cols(p[b] - p[a], p[c] - p[a], p[d] - p[a]);
            let rest_volume = edges(rest).determinant();
            if rest_volume.abs() < 1e-300 {
                1.0
            } else {
                edges(x).determinant() / rest_volume
            }
        })
        .collect()
}

/// The scene.
pub struct FemBeamScene {
    tets: TetMesh,
    model: Model,
    youngs: f64,
    poisson: f64,
    positions: Vec<DVec3>,
    mesh: TriMesh,
    field: ScalarField,
    revision: u64,
    status: String,
    error: Option<String>,
}

impl Default for FemBeamScene {
    fn default() -> Self {
        Self::new()
    }
}

impl FemBeamScene {
    /// The scene's name.
    pub const NAME: &'static str = "FEM: cantilever beam";

    /// A stable Neo-Hookean beam, `E = 2e7 Pa`, `nu = 0.3`.
    pub fn new() -> Self {
        let (tets, error) = match tet_box(DVec3::new(LENGTH, SIDE, SIDE), [16, 2, 2]) {
            Ok(t) => (t, None),
            Err(e) => (TetMesh::default(), Some(e.to_string())),
        };
        let mut scene = FemBeamScene {
            positions: tets.positions().to_vec(),
            mesh: tets.boundary_mesh(),
            tets,
            model: Model::StableNeoHookean,
            youngs: 2e7,
            poisson: 0.3,
            field: ScalarField::auto_range("det F", Vec::new()),
            revision: 0,
            status: String::new(),
            error,
        };
        scene.solve();
        scene
    }

    /// Solves the static equilibrium for the current material.
    pub fn solve(&mut self) {
        let result = (|| -> sinew_solver::Result<String> {
            let lame = Lame::from_young_poisson(self.youngs, self.poisson)?;
            let material = Material::new(self.model, lame)?;
            let fixed: Vec<Fixed> = self
                .tets
                .positions()
                .iter()
                .enumerate()
                .filter(|(_, p)| p.x <= 1e-9)
                .map(|(vertex, &position)| Fixed { vertex, position })
                .collect();
            let params = FemParams {
                density: DENSITY,
                gravity: DVec3::new(0.0, -GRAVITY, 0.0),
                ..FemParams::default()
            };
            let mut system = FemSystem::new(&self.tets, material, &params, &fixed)?;
            let mut newton = Newton::new(
                &system,
                NewtonOptions {
                    tolerance: 1e-8,
                    ..NewtonOptions::default()
                },
            )?;
            let mut x = self.tets.positions().to_vec();
            let report = newton.minimize(&mut system, &mut x, None)?;
            self.positions = x;
            Ok(format!(
                "Newton: {} iterations, {}",
                report.iterations,
                if report.converged {
                    "converged"
                } else {
                    "not converged"
                }
            ))
        })();
        match result {
            Ok(status) => {
                self.status = status;
                self.error = None;
            }
            Err(error) => self.error = Some(error.to_string()),
        }
        let mut mesh = self.tets.boundary_mesh();
        if mesh.set_positions(&self.positions).is_ok() {
            self.mesh = mesh;
        }
        self.update_field();
        self.revision += 1;
    }

    fn update_field(&mut self) {
        let per_tet = tet_det_f(&self.tets, &self.positions);
        let n = self.tets.vertex_count();
        let (mut sum, mut count) = (vec![0.0; n], vec![0u32; n]);
        for (tet, det) in self.tets.tets().iter().zip(&per_tet) {
            for &v in tet {
                sum[v as usize] += det;
                count[v as usize] += 1;
            }
        }
        let values: Vec<f32> = sum
            .iter()
            .zip(&count)
            .map(|(s, &c)| {
                if c > 0 {
                    (s / f64::from(c)) as f32
                } else {
                    1.0
                }
            })
            .collect();
        let mut field = ScalarField::auto_range("det F", values);
        // Symmetric about 1 so that compression and expansion read alike.
        let reach = (field.max - 1.0)
            .abs()
            .max((1.0 - field.min).abs())
            .max(1e-4);
        field.min = 1.0 - reach;
        field.max = 1.0 + reach;
        self.field = field;
    }

    /// Mean downward deflection of the free end.
    pub fn tip_deflection(&self) -> f64 {
        let rest = self.tets.positions();
        let tip: Vec<usize> = (0..rest.len())
            .filter(|&v| rest[v].x >= LENGTH - 1e-9)
            .collect();
        if tip.is_empty() {
            return 0.0;
        }
        tip.iter()
            .map(|&v| rest[v].y - self.positions[v].y)
            .sum::<f64>()
            / tip.len() as f64
    }

    /// Euler-Bernoulli tip deflection of the beam under its own weight.
    pub fn euler_bernoulli_deflection(&self) -> f64 {
        let q = DENSITY * GRAVITY * SIDE * SIDE;
        let inertia = SIDE.powi(4) / 12.0;
        q * LENGTH.powi(4) / (8.0 * self.youngs * inertia)
    }
}

impl Scene for FemBeamScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        let mut solve = false;
        egui::ComboBox::from_label("Material model")
            .selected_text(self.model.name())
            .show_ui(ui, |ui| {
                for model in Model::ALL {
                    solve |= ui
                        .selectable_value(&mut self.model, model, model.name())
                        .changed();
                }
            });
        let e = ui.add(
            egui::Slider::new(&mut self.youngs, 1e5..=1e9)
                .logarithmic(true)
                .text("E, Pa"),
        );
        solve |= e.drag_stopped() || (e.changed() && !e.dragged());
        let nu = ui.add(egui::Slider::new(&mut self.poisson, 0.0..=0.45).text("nu"));
        solve |= nu.drag_stopped() || (nu.changed() && !nu.dragged());
        if solve {
            self.solve();
        }
        ui.label(format!(
            "{} tets, {} nodes",
            self.tets.tet_count(),
            self.tets.vertex_count()
        ));
        ui.label(&self.status);
        ui.label(format!(
            "Tip deflection: FEM {:.4} m, Euler-Bernoulli {:.4} m",
            self.tip_deflection(),
            self.euler_bernoulli_deflection()
        ));
        ui.small("(beam theory holds for small deflections; coarse linear tets are stiffer)");
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn det_f_is_one_at_rest_and_the_volume_ratio_of_a_scaling() {
        let mesh = tet_box(DVec3::ONE, [2, 2, 2]).expect("box");
        let rest = mesh.positions().to_vec();
        assert!(
            tet_det_f(&mesh, &rest)
                .iter()
                .all(|d| (d - 1.0).abs() < 1e-12)
        );
        let scaled: Vec<DVec3> = rest
            .iter()
            .map(|p| *p * DVec3::new(2.0, 1.0, 0.5))
            .collect();
        assert!(
            tet_det_f(&mesh, &scaled)
                .iter()
                .all(|d| (d - 1.0).abs() < 1e-12)
        );
        let stretched: Vec<DVec3> = rest
            .iter()
            .map(|p| *p * DVec3::new(2.0, 1.5, 1.0))
            .collect();
        assert!(
            tet_det_f(&mesh, &stretched)
                .iter()
                .all(|d| (d - 3.0).abs() < 1e-12)
        );
    }

    #[test]
    fn a_linear_beam_sags_in_inverse_proportion_to_e() {
        let mut scene = FemBeamScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        scene.model = Model::Linear;
        scene.youngs = 1e6;
        scene.solve();
        let soft = scene.tip_deflection();
        assert!(soft > 0.0, "the beam sags: {soft}");
        scene.youngs = 2e6;
        scene.solve();
        let stiff = scene.tip_deflection();
        assert!(
            (soft / stiff - 2.0).abs() < 1e-6,
            "linear elasticity: {soft} / {stiff}"
        );
        // The same order as beam theory (coarse tets lock: stiffer, never softer).
        let beam = scene.euler_bernoulli_deflection();
        assert!(
            stiff < 1.05 * beam && stiff > 0.2 * beam,
            "FEM {stiff}, beam {beam}"
        );
    }
}
