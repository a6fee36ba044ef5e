//! "Mass-spring: cloth & rope": a cloth pinned at two corners falling onto a sphere, or a
//! rope pinned at one end, with the integrator, the time step and the substeps chosen in
//! the panel and a live energy plot. Explicit schemes blow up past their critical time
//! step (about `2 sqrt(m / k)`); the blow-up is caught, shown and the simulation stops
//! until reset, so the app never crashes on it.

use std::collections::VecDeque;

use glam::{DVec3, Vec3};
use sinew_geometry::TriMesh;
use sinew_geometry::generate::{grid, uv_sphere};
use sinew_solver::sim::{
    ClothParams, Collider, Integrator, MassSpringSystem, Shape, Simulator, StepSettings,
    cloth_grid, grid_corner, rope,
};

use super::{Overlay, Scene};

/// Samples kept in the energy plot.
const ENERGY_HISTORY: usize = 300;

/// Most simulator steps per drawn frame (slower than real time beyond that).
const MAX_STEPS_PER_FRAME: usize = 4;

/// Cloth resolution (vertices a side).
const CLOTH_N: usize = 24;

/// Which system is simulated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpringSetup {
    /// A square cloth pinned at two corners, a sphere below.
    Cloth,
    /// A rope pinned at one end, starting horizontal.
    Rope,
}

/// Sphere collider of the cloth setup.
const SPHERE_CENTER: DVec3 = DVec3::new(0.0, 0.0, 0.1);
const SPHERE_RADIUS: f64 = 0.3;

/// The scene.
pub struct MassSpringScene {
    setup: SpringSetup,
    integrator: Integrator,
    dt: f64,
    substeps: usize,
    iterations: usize,
    sim: Option<Simulator>,
    /// Seconds of wall-clock time not yet simulated.
    pending: f64,
    /// `(kinetic, potential, total)` per step, newest last.
    energy: VecDeque<[f64; 3]>,
    blow_up: Option<String>,
    error: Option<String>,
    mesh: TriMesh,
    cloth_triangles: Vec<[u32; 3]>,
    sphere: TriMesh,
    revision: u64,
}

impl Default for MassSpringScene {
    fn default() -> Self {
        Self::new()
    }
}

impl MassSpringScene {
    /// The scene's name.
    pub const NAME: &'static str = "Mass-spring: cloth & rope";

    /// The cloth with XPBD at 1/60 s, 10 substeps.
    pub fn new() -> Self {
        let mut scene = MassSpringScene {
            setup: SpringSetup::Cloth,
            integrator: Integrator::Xpbd,
            dt: 1.0 / 60.0,
            substeps: 10,
            iterations: 1,
            sim: None,
            pending: 0.0,
            energy: VecDeque::with_capacity(ENERGY_HISTORY),
            blow_up: None,
            error: None,
            mesh: TriMesh::default(),
            cloth_triangles: grid(CLOTH_N, CLOTH_N, 1.0, 1.0)
                .map(|g| g.triangles().to_vec())
                .unwrap_or_default(),
            sphere: uv_sphere(SPHERE_RADIUS * 0.97, 24, 12).unwrap_or_default(),
            revision: 0,
        };
        scene.reset();
        scene
    }

    fn build_system(&self) -> sinew_solver::Result<MassSpringSystem> {
        match self.setup {
            SpringSetup::Cloth => {
                let n = CLOTH_N;
                let params = ClothParams {
                    stretch: 2000.0,
                    shear: 200.0,
                    bend: 2.0,
                    damping: 0.2,
                    mass: 1.0 / (n * n) as f64,
                };
                let mut cloth = cloth_grid(n, n, 1.0, 1.0, &params)?;
                for p in cloth.particles.pos.iter_mut() {
                    *p = DVec3::new(p.x - 0.5, 0.5, p.y + 0.5);
                }
                for corner in ["top-left", "top-right"] {
                    cloth
                        .particles
                        .pin(grid_corner(corner, n, n).unwrap_or(0))?;
                }
                cloth.environment.drag = 0.001;
                cloth.colliders.push(
                    Collider::new(Shape::Sphere {
                        center: SPHERE_CENTER,
                        radius: SPHERE_RADIUS,
                    })?
                    .with_material(0.0, 0.3)?,
                );
                Ok(cloth)
            }
            SpringSetup::Rope => {
                let params = ClothParams {
                    stretch: 500.0,
                    shear: 0.0,
                    bend: 0.0,
                    damping: 0.05,
                    mass: 0.02,
                };
                let mut rope = rope(30, 1.2, &params)?;
                rope.particles.pin(0)?;
                Ok(rope)
            }
        }
    }

    /// Rebuilds the system and the simulator with the current settings.
    pub fn reset(&mut self) {
        self.blow_up = None;
        self.energy.clear();
        self.pending = 0.0;
        let settings = StepSettings {
            dt: self.dt,
            substeps: self.substeps,
            iterations: self.iterations,
            ..StepSettings::default()
        };
        match self
            .build_system()
            .and_then(|system| Simulator::new(system, self.integrator, settings))
        {
            Ok(sim) => {
                self.sim = Some(sim);
                self.error = None;
            }
            Err(error) => {
                self.sim = None;
                self.error = Some(error.to_string());
            }
        }
        self.update_mesh();
    }

    /// One simulator step; a blow-up stops the simulation and is reported.
    pub fn step_once(&mut self) {
        if self.blow_up.is_some() {
            return;
        }
        let Some(sim) = &mut self.sim else {
            return;
        };
        match sim.step() {
            Ok(report) if report.finite => {
                if self.energy.len() == ENERGY_HISTORY {
                    self.energy.pop_front();
                }
                let e = report.energy;
                self.energy.push_back([e.kinetic, e.potential, e.total]);
            }
            Ok(report) => {
                self.blow_up = Some(format!(
                    "the state became non-finite at t = {:.3} s",
                    report.time
                ));
            }
            Err(error) => self.blow_up = Some(error.to_string()),
        }
    }

    /// Whether the simulation blew up (and stopped).
    pub fn blew_up(&self) -> Option<&str> {
        self.blow_up.as_deref()
    }

    fn update_mesh(&mut self) {
        let Some(sim) = &self.sim else {
            return;
        };
        let positions = &sim.system.particles.pos;
        if self.setup == SpringSetup::Cloth && positions.iter().all(|p| p.is_finite()) {
            let mut all = positions.clone();
            let mut triangles = self.cloth_triangles.clone();
            let offset = all.len() as u32;
            all.extend(self.sphere.positions().iter().map(|p| *p + SPHERE_CENTER));
            triangles.extend(
                self.sphere
                    .triangles()
                    .iter()
                    .map(|t| t.map(|i| i + offset)),
            );
            if let Ok(mesh) = TriMesh::new(all, triangles) {
                self.mesh = mesh;
            }
        } else {
            self.mesh = TriMesh::default();
        }
        self.revision += 1;
    }

    fn energy_plot(&self, ui: &mut egui::Ui) {
        let (rect, _) = ui.allocate_exact_size(
            egui::vec2(ui.available_width(), 120.0),
            egui::Sense::hover(),
        );
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
        if self.energy.len() < 2 {
            return;
        }
        let (lo, hi) = self
            .energy
            .iter()
            .flatten()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let span = (hi - lo).max(1e-9);
        let colors = [
            egui::Color32::from_rgb(240, 120, 90),
            egui::Color32::from_rgb(110, 160, 240),
            egui::Color32::from_rgb(230, 230, 230),
        ];
        for (k, color) in colors.iter().enumerate() {
            let points: Vec<egui::Pos2> = self
                .energy
                .iter()
                .enumerate()
                .map(|(i, e)| {
                    egui::pos2(
                        rect.left() + rect.width() * i as f32 / (ENERGY_HISTORY - 1) as f32,
                        rect.bottom() - rect.height() * ((e[k] - lo) / span) as f32,
                    )
                })
                .collect();
            painter.add(egui::Shape::line(points, egui::Stroke::new(1.5, *color)));
        }
        ui.horizontal(|ui| {
            for (color, name) in colors.iter().zip(["kinetic", "potential", "total"]) {
                ui.colored_label(*color, name);
            }
            ui.label(format!("[{lo:.3}, {hi:.3}] J"));
        });
    }
}

impl Scene for MassSpringScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        let mut reset = false;
        ui.horizontal(|ui| {
            reset |= ui
                .selectable_value(&mut self.setup, SpringSetup::Cloth, "Cloth")
                .changed();
            reset |= ui
                .selectable_value(&mut self.setup, SpringSetup::Rope, "Rope")
                .changed();
        });
        egui::ComboBox::from_label("Integrator")
            .selected_text(self.integrator.name())
            .show_ui(ui, |ui| {
                for integrator in Integrator::ALL {
                    reset |= ui
                        .selectable_value(&mut self.integrator, integrator, integrator.name())
                        .changed();
                }
            });
        let mut hz = 1.0 / self.dt;
        if ui
            .add(
                egui::Slider::new(&mut hz, 15.0..=960.0)
                    .logarithmic(true)
                    .text("steps / s (1/dt)"),
            )
            .changed()
        {
            self.dt = 1.0 / hz;
            reset = true;
        }
        reset |= ui
            .add(egui::Slider::new(&mut self.substeps, 1..=40).text("substeps"))
            .changed();
        reset |= ui
            .add(egui::Slider::new(&mut self.iterations, 1..=50).text("iterations"))
            .changed();
        if ui.button("Reset").clicked() {
            reset = true;
        }
        if reset {
            self.reset();
        }
        if let Some(sim) = &self.sim {
            ui.label(format!(
                "dt = {:.4} s, critical explicit dt about {:.4} s",
                self.dt,
                sim.system.critical_time_step()
            ));
        }
        self.energy_plot(ui);
        if let Some(message) = &self.blow_up {
            ui.colored_label(
                ui.visuals().error_fg_color,
                format!("Blew up: {message}. Lower dt, add substeps or pick an implicit scheme; then Reset."),
            );
        }
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, dt: f32) {
        if dt <= 0.0 {
            return;
        }
        self.pending += f64::from(dt);
        let mut steps = 0;
        while self.pending >= self.dt && steps < MAX_STEPS_PER_FRAME {
            self.pending -= self.dt;
            self.step_once();
            steps += 1;
        }
        if steps == MAX_STEPS_PER_FRAME {
            // Slower than real time: drop the backlog instead of spiralling.
            self.pending = 0.0;
        }
        if steps > 0 {
            self.update_mesh();
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn focus(&self) -> Option<(Vec3, f32)> {
        Some((Vec3::new(0.0, 0.0, 0.3), 0.9))
    }

    fn overlay(&self, overlay: &mut Overlay) {
        let Some(sim) = &self.sim else {
            return;
        };
        if self.setup != SpringSetup::Rope {
            return;
        }
        let pos = &sim.system.particles.pos;
        for ends in &sim.system.springs.ends {
            let (a, b) = (pos[ends[0] as usize], pos[ends[1] as usize]);
            if a.is_finite() && b.is_finite() {
                overlay.line_on_top(a.as_vec3(), b.as_vec3(), Vec3::new(0.9, 0.8, 0.3));
            }
        }
        for p in pos.iter().filter(|p| p.is_finite()) {
            overlay.point(p.as_vec3(), Vec3::new(0.2, 0.9, 1.0), 6.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cloth_falls_and_stays_above_the_sphere() {
        let mut scene = MassSpringScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        for _ in 0..60 {
            scene.step_once();
        }
        assert!(scene.blew_up().is_none(), "{:?}", scene.blew_up());
        let sim = scene.sim.as_ref().expect("sim");
        let lowest = sim
            .system
            .particles
            .pos
            .iter()
            .map(|p| p.y)
            .fold(f64::MAX, f64::min);
        assert!(lowest < 0.45, "the cloth fell: lowest {lowest}");
        for p in &sim.system.particles.pos {
            assert!(
                p.distance(SPHERE_CENTER) > 0.9 * SPHERE_RADIUS,
                "inside the sphere: {p}"
            );
        }
    }

    #[test]
    fn explicit_euler_past_its_critical_step_blows_up_and_is_reported() {
        let mut scene = MassSpringScene::new();
        scene.setup = SpringSetup::Rope;
        scene.integrator = Integrator::ExplicitEuler;
        scene.dt = 1.0 / 15.0;
        scene.reset();
        for _ in 0..500 {
            scene.step_once();
        }
        assert!(
            scene.blew_up().is_some(),
            "explicit Euler at dt = 1/15 s must blow up"
        );
        // Stepping again is a no-op, not a panic.
        scene.step(0.1);
    }
}
