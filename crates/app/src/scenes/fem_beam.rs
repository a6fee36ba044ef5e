//! "FEM: cantilever beam": a tetrahedral beam clamped at `x = 0` sagging under gravity,
//! solved statically with Newton's method for the chosen hyperelastic model, Young's
//! modulus `E` and Poisson's ratio `nu`. The colour map shows `det F` (the local volume
//! ratio, averaged from the tets to the vertices: [`FemSystem::vertex_det_f`]); the panel
//! compares the tip deflection ([`FemSystem::mean_displacement`] of the free end) with
//! Euler-Bernoulli beam theory ([`cantilever_tip_deflection`], `w = q L^4 / (8 E I)` with
//! `q = rho g A` and `I = h^4 / 12` for the square section of side `h`), valid for small
//! deflections, and reports the solver's strain statistics and strain energy.

use glam::DVec3;
use sinew_geometry::generate::tet_box;
use sinew_geometry::{TetMesh, TriMesh};
use sinew_solver::fem::bar::cantilever_tip_deflection;
use sinew_solver::fem::{
    FemParams, FemSystem, Fixed, Lame, Material, Model, Newton, NewtonOptions, StrainStats,
};

use super::{ScalarField, Scene};
use crate::export::{self, GltfExport};

/// Beam length and side, metres.
const LENGTH: f64 = 2.0;
const SIDE: f64 = 0.25;
/// Density, kg/m^3, and gravity, m/s^2.
const DENSITY: f64 = 1000.0;
const GRAVITY: f64 = 9.81;

/// The scene.
pub struct FemBeamScene {
    tets: TetMesh,
    model: Model,
    youngs: f64,
    poisson: f64,
    positions: Vec<DVec3>,
    /// The system of the last good solve, for the measures of `positions`.
    system: Option<FemSystem>,
    /// The vertices of the free end (`x = L`).
    tip: Vec<usize>,
    /// Strain statistics and strain energy (from rest) of `positions`.
    strain: Option<StrainStats>,
    strain_energy: Option<f64>,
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
        let tip = tets
            .positions()
            .iter()
            .enumerate()
            .filter(|(_, p)| p.x >= LENGTH - 1e-9)
            .map(|(v, _)| v)
            .collect();
        let mut scene = FemBeamScene {
            positions: tets.positions().to_vec(),
            system: None,
            tip,
            strain: None,
            strain_energy: None,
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

    /// Solves the static equilibrium for the current material. On an error the message
    /// is kept and the last good solution stays.
    pub fn solve(&mut self) {
        let result = (|| -> sinew_solver::Result<(FemSystem, Vec<DVec3>, String)> {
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
            let status = format!(
                "Newton: {} iterations, {}",
                report.iterations,
                if report.converged {
                    "converged"
                } else {
                    "not converged"
                }
            );
            Ok((system, x, status))
        })();
        match result {
            Ok((system, positions, status)) => {
                self.system = Some(system);
                self.positions = positions;
                self.status = status;
                self.error = None;
            }
            Err(error) => self.error = Some(error.to_string()),
        }
        let mut mesh = self.tets.boundary_mesh();
        if mesh.set_positions(&self.positions).is_ok() {
            self.mesh = mesh;
        }
        self.update_measures();
        self.revision += 1;
    }

    /// The solver's measures of the current positions: `det F` at the vertices for the
    /// colour map, the strain statistics and the strain energy for the panel.
    fn update_measures(&mut self) {
        let Some(system) = &self.system else {
            return;
        };
        let measured = system.vertex_det_f(&self.positions).and_then(|det| {
            Ok((
                det,
                system.strain_stats(&self.positions)?,
                system.strain_energy(&self.positions)?,
            ))
        });
        let (det, strain, energy) = match measured {
            Ok(measured) => measured,
            Err(error) => {
                self.error = Some(error.to_string());
                return;
            }
        };
        self.strain = Some(strain);
        self.strain_energy = Some(energy);
        let mut field = ScalarField::auto_range("det F", det.iter().map(|&d| d as f32).collect());
        // Symmetric about 1 so that compression and expansion read alike.
        let reach = (field.max - 1.0)
            .abs()
            .max((1.0 - field.min).abs())
            .max(1e-4);
        field.min = 1.0 - reach;
        field.max = 1.0 + reach;
        self.field = field;
    }

    /// Mean downward deflection of the free end (0 before a solve).
    pub fn tip_deflection(&self) -> f64 {
        self.system
            .as_ref()
            .and_then(|system| system.mean_displacement(&self.positions, &self.tip).ok())
            .map_or(0.0, |d| -d.y)
    }

    /// Euler-Bernoulli tip deflection of the beam under its own weight: the load per
    /// length `q = rho g A` and the second moment `I = h^4 / 12` of the square section;
    /// `None` when the solver rejects the values (a zero modulus, say).
    pub fn euler_bernoulli_deflection(&self) -> Option<f64> {
        let load = DENSITY * GRAVITY * SIDE * SIDE;
        let second_moment = SIDE.powi(4) / 12.0;
        cantilever_tip_deflection(load, LENGTH, self.youngs, second_moment).ok()
    }
}

impl Scene for FemBeamScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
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
            "Tip deflection: FEM {:.4} m, Euler-Bernoulli {}",
            self.tip_deflection(),
            self.euler_bernoulli_deflection()
                .map_or("-".to_owned(), |w| format!("{w:.4} m"))
        ));
        if let (Some(strain), Some(energy)) = (&self.strain, self.strain_energy) {
            ui.label(format!(
                "min det F {:.4}, max Green strain {:.3e}, {} inverted tets",
                strain.min_det, strain.max_strain, strain.inverted
            ));
            ui.label(format!("Strain energy {energy:.4e} J"));
        }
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

    fn export_offer(&self) -> Option<String> {
        Some(format!(
            "the deformed beam's surface ({} vertices)",
            self.mesh.vertex_count()
        ))
    }

    fn export_gltf(&mut self) -> Result<GltfExport, String> {
        export::mesh_export(
            &self.mesh,
            "fem-beam",
            format!(
                "the loaded beam's boundary, {} vertices",
                self.mesh.vertex_count()
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testing::{max_distance, positions_at, round_trip};

    #[test]
    fn the_export_is_the_loaded_beam() {
        let mut scene = FemBeamScene::new();
        let shown: Vec<glam::Vec3> = scene
            .mesh()
            .positions()
            .iter()
            .map(|p| p.as_vec3())
            .collect();
        let mut character = round_trip(scene.export_gltf().unwrap());
        assert!(max_distance(&positions_at(&mut character, None, 0.0), &shown) < 1e-6);
    }

    #[test]
    fn the_colour_map_is_the_solvers_det_f_and_the_panel_its_measures() {
        let scene = FemBeamScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        let system = scene.system.as_ref().expect("solved");
        let det = system.vertex_det_f(&scene.positions).expect("det F");
        assert_eq!(scene.field.values.len(), scene.tets.vertex_count());
        for (shown, exact) in scene.field.values.iter().zip(&det) {
            assert_eq!(*shown, *exact as f32);
        }
        // Symmetric about 1.
        assert!((scene.field.min + scene.field.max - 2.0).abs() < 1e-6);
        let strain = scene.strain.expect("strain statistics");
        assert_eq!(
            strain,
            system.strain_stats(&scene.positions).expect("stats")
        );
        assert!(strain.min_det > 0.0 && strain.inverted == 0);
        assert!(scene.strain_energy.expect("energy") > 0.0);
        // The tip: every vertex at x = L, and the beam sags there.
        assert_eq!(scene.tip.len(), 9, "a 2 x 2 section has 3 x 3 tip vertices");
        assert!(scene.tip_deflection() > 0.0);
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
        let beam = scene.euler_bernoulli_deflection().expect("beam theory");
        assert!(
            stiff < 1.05 * beam && stiff > 0.2 * beam,
            "FEM {stiff}, beam {beam}"
        );
    }
}
