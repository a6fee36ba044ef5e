//! "Heat geodesics & weights": the heat method for geodesic distance (Crane, Weischedel
//! and Wardetzky 2013: diffuse heat `(M - t L) u = delta`, normalize `X = -grad u / |grad u|`,
//! solve `L phi = div X`) from a clicked vertex, shown as a colour map with isoline bands;
//! and smooth handle weights from heat diffusion (a partition of unity over handle sets).

use glam::Vec3;
use sinew_geometry::TriMesh;
use sinew_geometry::generate::torus;
use sinew_solver::deform::heat::{HandleWeights, HeatGeodesic, HeatWeightsOptions, heat_weights};

use super::{Overlay, ScalarField, Scene};

/// What the colour map shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GeodesicView {
    /// Geodesic distance from the source vertex.
    Distance,
    /// The heat weight of handle set 0 (of three spread around the torus).
    Weight,
}

/// The scene.
pub struct GeodesicScene {
    mesh: TriMesh,
    heat: Option<HeatGeodesic>,
    weights: Option<HandleWeights>,
    handle_sets: Vec<Vec<usize>>,
    source: usize,
    view: GeodesicView,
    shown_handle: usize,
    distance: Vec<f64>,
    field: ScalarField,
    revision: u64,
    error: Option<String>,
}

impl Default for GeodesicScene {
    fn default() -> Self {
        Self::new()
    }
}

impl GeodesicScene {
    /// The scene's name.
    pub const NAME: &'static str = "Heat geodesics & weights";

    /// A torus, distance from vertex 0.
    pub fn new() -> Self {
        let mesh = torus(1.0, 0.4, 96, 40).unwrap_or_default();
        let n = mesh.vertex_count();
        let (heat, error) = match HeatGeodesic::new(&mesh, None) {
            Ok(heat) => (Some(heat), None),
            Err(error) => (None, Some(error.to_string())),
        };
        // Three handle sets: small patches at 0, 120 and 240 degrees round the ring.
        let handle_sets: Vec<Vec<usize>> = (0..3)
            .map(|k| {
                let angle = k as f64 * std::f64::consts::TAU / 3.0;
                let centre = glam::DVec3::new(1.4 * angle.cos(), 0.0, -1.4 * angle.sin());
                mesh.positions()
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| p.distance(centre) < 0.12)
                    .map(|(v, _)| v)
                    .collect()
            })
            .collect();
        let mut scene = GeodesicScene {
            mesh,
            heat,
            weights: None,
            handle_sets,
            source: 0,
            view: GeodesicView::Distance,
            shown_handle: 0,
            distance: vec![0.0; n],
            field: ScalarField::auto_range("geodesic distance, m", vec![0.0; n]),
            revision: 0,
            error,
        };
        scene.set_source(0);
        scene
    }

    /// Computes the distance from `source` and shows it.
    pub fn set_source(&mut self, source: usize) {
        self.source = source;
        if let Some(heat) = &mut self.heat {
            match heat.distance(&[source], &mut self.distance) {
                Ok(()) => self.error = None,
                Err(error) => self.error = Some(error.to_string()),
            }
        }
        self.update_field();
    }

    /// The last distances.
    pub fn distance(&self) -> &[f64] {
        &self.distance
    }

    fn update_field(&mut self) {
        self.field = match (self.view, &self.weights) {
            (GeodesicView::Weight, Some(weights)) => {
                let values = weights
                    .handle(self.shown_handle)
                    .unwrap_or_default()
                    .iter()
                    .map(|&w| w as f32)
                    .collect();
                let mut field = ScalarField::auto_range(
                    format!("heat weight of handle set {}", self.shown_handle),
                    values,
                );
                field.min = 0.0;
                field.max = 1.0;
                field.bands = 10;
                field
            }
            _ => {
                let mut field = ScalarField::auto_range(
                    "geodesic distance, m",
                    self.distance.iter().map(|&d| d as f32).collect(),
                );
                field.min = 0.0;
                field.bands = 16;
                field
            }
        };
        self.revision += 1;
    }

    fn compute_weights(&mut self) {
        match heat_weights(
            &self.mesh,
            &self.handle_sets,
            &HeatWeightsOptions::default(),
        ) {
            Ok(weights) => {
                self.weights = Some(weights);
                self.error = None;
            }
            Err(error) => self.error = Some(error.to_string()),
        }
    }
}

impl Scene for GeodesicScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        let mut view = self.view;
        ui.horizontal(|ui| {
            ui.selectable_value(&mut view, GeodesicView::Distance, "Geodesic distance");
            ui.selectable_value(&mut view, GeodesicView::Weight, "Heat weights");
        });
        if view != self.view {
            self.view = view;
            if view == GeodesicView::Weight && self.weights.is_none() {
                self.compute_weights();
            }
            self.update_field();
        }
        match self.view {
            GeodesicView::Distance => {
                ui.label(format!(
                    "Click a vertex to make it the source (now {}).",
                    self.source
                ));
                if let Some(heat) = &self.heat {
                    ui.label(format!("Heat time t = {:.2e} m^2", heat.time()));
                }
            }
            GeodesicView::Weight => {
                let mut shown = self.shown_handle;
                ui.horizontal(|ui| {
                    ui.label("Handle set");
                    for k in 0..self.handle_sets.len() {
                        ui.selectable_value(&mut shown, k, k.to_string());
                    }
                });
                if shown != self.shown_handle {
                    self.shown_handle = shown;
                    self.update_field();
                }
            }
        }
        ui.label(format!("{} vertices", self.mesh.vertex_count()));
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

    fn overlay(&self, overlay: &mut Overlay) {
        let positions = self.mesh.positions();
        match self.view {
            GeodesicView::Distance => {
                if let Some(p) = positions.get(self.source) {
                    overlay.point(p.as_vec3(), Vec3::new(1.0, 1.0, 1.0), 10.0);
                }
            }
            GeodesicView::Weight => {
                for set in &self.handle_sets {
                    for &v in set {
                        overlay.point(positions[v].as_vec3(), Vec3::new(1.0, 0.3, 0.7), 5.0);
                    }
                }
            }
        }
    }

    fn wants_vertex_clicks(&self) -> bool {
        self.view == GeodesicView::Distance
    }

    fn click_vertex(&mut self, vertex: usize) {
        self.set_source(vertex);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_along_the_outer_equator_is_close_to_the_arc_length() {
        let mut scene = GeodesicScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        // Vertex 0 is on the outer equator (radius 1.4) at angle 0; find the outer
        // equator vertex at 90 degrees: arc length 1.4 * pi / 2 (the outer equator is a
        // geodesic of the torus by symmetry).
        let positions = scene.mesh.positions().to_vec();
        let source = positions
            .iter()
            .position(|p| (p.x - 1.4).abs() < 1e-9 && p.y.abs() < 1e-9)
            .expect("outer equator at angle 0");
        scene.set_source(source);
        let quarter = positions
            .iter()
            .position(|p| p.x.abs() < 1e-9 && (p.z + 1.4).abs() < 1e-9 && p.y.abs() < 1e-9)
            .expect("outer equator at 90 degrees");
        let d = scene.distance()[quarter];
        let exact = 1.4 * std::f64::consts::FRAC_PI_2;
        assert!((d - exact).abs() / exact < 0.05, "heat {d}, arc {exact}");
        assert!(scene.distance()[source].abs() < 0.05);
    }

    #[test]
    fn heat_weights_are_a_partition_of_unity() {
        let mut scene = GeodesicScene::new();
        scene.compute_weights();
        let weights = scene.weights.as_ref().expect("weights");
        for v in 0..weights.vertex_count() {
            let sum: f64 = weights.vertex(v).expect("vertex").iter().sum();
            assert!((sum - 1.0).abs() < 1e-6, "vertex {v}: {sum}");
        }
    }
}
