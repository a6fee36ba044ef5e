//! "Cage deformation": a mesh inside a cage; dragging a cage corner moves the mesh by
//! cage coordinates, `x = sum_j w_j(x) c_j` with weights computed once at the rest cage:
//! mean value coordinates (Floater 2003; Ju, Schaefer and Warren 2005) or harmonic
//! coordinates (Joshi, Meyer, DeRose, Green and Sanocki 2007), switched in the panel.
//! A concave star-prism cage shows where mean value coordinates go negative: those
//! vertices are marked, with their count and the most negative value; harmonic
//! coordinates never are.

use glam::{DVec3, Vec3};
use sinew_geometry::TriMesh;
use sinew_geometry::generate::{self, icosphere};
use sinew_solver::deform::cage::{
    CageCoordinateKind, CageCoordinates, CageDeformer, HarmonicCageOptions, MeanValueCage,
};

use super::{Overlay, ScalarField, Scene};
use crate::export::{self, GltfExport};

/// A closed box from `-half` to `half`, triangles facing outwards.
pub fn box_cage(half: DVec3) -> sinew_geometry::Result<TriMesh> {
    generate::box_surface(-half, half)
}

/// Corners of the five-pointed star of [`star_prism_cage`], counter-clockwise in the
/// `(x, -z)` plane: tips at `outer`, inner corners at `inner`.
pub fn star_polygon(outer: f64, inner: f64) -> Vec<(f64, f64)> {
    (0..10)
        .map(|i| {
            let r = if i % 2 == 0 { outer } else { inner };
            let a = std::f64::consts::PI * (0.5 + i as f64 / 5.0);
            (r * a.cos(), r * a.sin())
        })
        .collect()
}

/// The plane point `(u, v)` at height `y`: `(u, y, -v)` (a rotation, so orientation is
/// kept).
fn lift(u: f64, v: f64, y: f64) -> DVec3 {
    DVec3::new(u, y, -v)
}

/// A closed prism over [`star_polygon`] from `y = -half_height` to `half_height`, with a
/// centre vertex on each cap; triangles facing outwards. Concave: mean value coordinates
/// go negative inside it.
pub fn star_prism_cage(
    outer: f64,
    inner: f64,
    half_height: f64,
) -> sinew_geometry::Result<TriMesh> {
    let prism =
        generate::polygon_prism(&star_polygon(outer, inner), (0.0, 0.0), 2.0 * half_height)?;
    // The prism's z axis becomes y (centred), its plane the (x, -z) plane of `lift`.
    let positions = prism
        .positions()
        .iter()
        .map(|p| lift(p.x, p.y, p.z - half_height))
        .collect();
    TriMesh::new(positions, prism.triangles().to_vec())
}

/// A flat star sheet at `y = 0` inside [`star_prism_cage`]: the star scaled by `scale`,
/// `rings` rings of `10 * per_edge` vertices around a centre vertex.
pub fn star_sheet(
    outer: f64,
    inner: f64,
    scale: f64,
    rings: usize,
    per_edge: usize,
) -> sinew_geometry::Result<TriMesh> {
    let polygon = star_polygon(outer, inner);
    let around = polygon.len() * per_edge;
    let boundary: Vec<(f64, f64)> = (0..around)
        .map(|s| {
            let (edge, step) = (s / per_edge, s % per_edge);
            let (a, b) = (polygon[edge], polygon[(edge + 1) % polygon.len()]);
            let t = step as f64 / per_edge as f64;
            (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
        })
        .collect();
    let mut p = vec![DVec3::ZERO];
    for ring in 1..=rings {
        let r = scale * ring as f64 / rings as f64;
        p.extend(boundary.iter().map(|&(u, v)| lift(r * u, r * v, 0.0)));
    }
    let at = |ring: usize, s: usize| (1 + (ring - 1) * around + s % around) as u32;
    let mut t = Vec::new();
    for s in 0..around {
        t.push([0, at(1, s), at(1, s + 1)]);
    }
    for ring in 1..rings {
        for s in 0..around {
            let (a, b, c, d) = (
                at(ring, s),
                at(ring, s + 1),
                at(ring + 1, s),
                at(ring + 1, s + 1),
            );
            t.push([a, c, d]);
            t.push([a, d, b]);
        }
    }
    TriMesh::new(p, t)
}

/// Which cage the scene shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CageShape {
    /// A box around a sphere (convex: every coordinate is positive).
    Box,
    /// A five-pointed star prism around a star sheet (concave).
    Star,
}

/// Which coordinates deform the mesh.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CageCoordinatesChoice {
    /// Mean value coordinates.
    MeanValue,
    /// Harmonic coordinates on a grid.
    Harmonic,
}

/// The scene.
pub struct CageScene {
    shape: CageShape,
    choice: CageCoordinatesChoice,
    resolution: usize,
    cage: TriMesh,
    coordinates: Option<CageDeformer>,
    /// Per mesh vertex, its least mean value coordinate.
    mvc_least: Vec<f64>,
    /// Vertices with a negative mean value coordinate, and the most negative value.
    mvc_negative: (usize, f64),
    /// The least coordinate of the active deformer (dropped harmonic ones count as 0).
    active_least: f64,
    field: Option<ScalarField>,
    cage_positions: Vec<DVec3>,
    deformed: Vec<DVec3>,
    mesh: TriMesh,
    revision: u64,
    error: Option<String>,
}

impl Default for CageScene {
    fn default() -> Self {
        Self::new()
    }
}

/// Mean value coordinates count as negative below this (round-off aside).
const NEGATIVE: f64 = -1e-12;

impl CageScene {
    /// The scene's name.
    pub const NAME: &'static str = "Cage deformation";

    /// The sphere in its box cage, mean value coordinates, one corner pulled out.
    pub fn new() -> Self {
        Self::with(CageShape::Box, CageCoordinatesChoice::MeanValue)
    }

    /// The scene with a given cage and coordinates, the cage pulled out at one vertex.
    pub fn with(shape: CageShape, choice: CageCoordinatesChoice) -> Self {
        let mut scene = CageScene {
            shape,
            choice,
            resolution: HarmonicCageOptions::default().resolution,
            cage: TriMesh::default(),
            coordinates: None,
            mvc_least: Vec::new(),
            mvc_negative: (0, 0.0),
            active_least: 0.0,
            field: None,
            cage_positions: Vec::new(),
            deformed: Vec::new(),
            mesh: TriMesh::default(),
            revision: 0,
            error: None,
        };
        scene.rebuild();
        scene
    }

    /// Builds the mesh, the cage and both kinds of information for the current choices,
    /// then pulls the default cage vertex.
    fn rebuild(&mut self) {
        self.error = None;
        let built = match self.shape {
            CageShape::Box => icosphere(0.8, 4).and_then(|m| Ok((m, box_cage(DVec3::splat(1.0))?))),
            CageShape::Star => star_sheet(1.0, 0.4, 0.85, 12, 6)
                .and_then(|m| Ok((m, star_prism_cage(1.0, 0.4, 0.3)?))),
        };
        let (mesh, cage) = match built {
            Ok(pair) => pair,
            Err(e) => {
                self.error = Some(e.to_string());
                return;
            }
        };
        self.mesh = mesh;
        self.cage = cage;
        self.cage_positions = self.cage.positions().to_vec();
        self.deformed = self.mesh.positions().to_vec();
        self.revision += 1;
        let mvc = match MeanValueCage::new(&self.cage, self.mesh.positions()) {
            Ok(c) => c,
            Err(e) => {
                self.coordinates = None;
                self.error = Some(e.to_string());
                return;
            }
        };
        self.mvc_least = (0..mvc.point_count())
            .map(|i| mvc.point_min_weight(i).unwrap_or(0.0))
            .collect();
        self.mvc_negative = self
            .mvc_least
            .iter()
            .filter(|&&w| w < NEGATIVE)
            .fold((0, 0.0f64), |(n, m), &w| (n + 1, m.min(w)));
        let coordinates = match self.choice {
            CageCoordinatesChoice::MeanValue => Ok(CageDeformer::MeanValue(mvc)),
            CageCoordinatesChoice::Harmonic => CageDeformer::new(
                &CageCoordinateKind::Harmonic(HarmonicCageOptions {
                    resolution: self.resolution,
                    ..HarmonicCageOptions::default()
                }),
                &self.cage,
                self.mesh.positions(),
            ),
        };
        match coordinates {
            Ok(c) => {
                let least: Vec<f32> = (0..c.point_count())
                    .map(|i| c.point_min_weight(i).unwrap_or(0.0).min(0.0) as f32)
                    .collect();
                self.active_least = c.min_weight().map_or(0.0, |(_, w)| w);
                let low = (self.mvc_negative.1 as f32).min(-1e-6);
                self.field = Some(ScalarField {
                    label: "least cage coordinate (negative: below 0)".into(),
                    values: least,
                    min: low,
                    max: 0.0,
                    bands: 0,
                });
                self.coordinates = Some(c);
            }
            Err(e) => {
                self.coordinates = None;
                self.field = None;
                self.error = Some(e.to_string());
                return;
            }
        }
        let (corner, to) = match self.shape {
            CageShape::Box => (7, DVec3::new(1.6, 1.5, 1.3)),
            // The top of the first tip, pulled up and out.
            CageShape::Star => {
                let tip = self.cage.positions()[10];
                (10, tip + DVec3::new(0.0, 0.5, -0.4))
            }
        };
        self.move_corner(corner, to);
    }

    /// The cage shown.
    pub fn shape(&self) -> CageShape {
        self.shape
    }

    /// The coordinates in use.
    pub fn choice(&self) -> CageCoordinatesChoice {
        self.choice
    }

    /// Switches the cage and the coordinates (recomputing them).
    pub fn set(&mut self, shape: CageShape, choice: CageCoordinatesChoice) {
        if (shape, choice) != (self.shape, self.choice) {
            self.shape = shape;
            self.choice = choice;
            self.rebuild();
        }
    }

    /// How many mesh vertices have a negative mean value coordinate, and the most
    /// negative one (0 when none).
    pub fn mean_value_negatives(&self) -> (usize, f64) {
        self.mvc_negative
    }

    /// The least coordinate of the coordinates in use.
    pub fn least_coordinate(&self) -> f64 {
        self.active_least
    }

    /// The last error, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Moves cage vertex `corner` to `to` and deforms the mesh.
    pub fn move_corner(&mut self, corner: usize, to: DVec3) {
        let Some(slot) = self.cage_positions.get_mut(corner) else {
            return;
        };
        *slot = to;
        let Some(coordinates) = &self.coordinates else {
            return;
        };
        match coordinates.deform(&self.cage_positions, &mut self.deformed) {
            Ok(()) => {
                if self.mesh.set_positions(&self.deformed).is_ok() {
                    self.revision += 1;
                }
            }
            Err(error) => self.error = Some(error.to_string()),
        }
    }

    /// Back to the rest cage.
    pub fn reset(&mut self) {
        let rest = self.cage.positions().to_vec();
        for (corner, p) in rest.into_iter().enumerate() {
            self.move_corner(corner, p);
        }
    }

    /// The deformed mesh positions.
    pub fn positions(&self) -> &[DVec3] {
        self.mesh.positions()
    }
}

impl Scene for CageScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        let (mut shape, mut choice) = (self.shape, self.choice);
        ui.horizontal(|ui| {
            ui.label("Cage:");
            ui.selectable_value(&mut shape, CageShape::Box, "Box");
            ui.selectable_value(&mut shape, CageShape::Star, "Star (concave)");
        });
        ui.horizontal(|ui| {
            ui.label("Coordinates:");
            ui.selectable_value(&mut choice, CageCoordinatesChoice::MeanValue, "Mean value");
            ui.selectable_value(&mut choice, CageCoordinatesChoice::Harmonic, "Harmonic");
        });
        self.set(shape, choice);
        if self.choice == CageCoordinatesChoice::Harmonic {
            // Recompute when the slider is let go (each solve takes a moment).
            let response =
                ui.add(egui::Slider::new(&mut self.resolution, 8..=64).text("grid cells"));
            if response.drag_stopped() || (response.changed() && !response.dragged()) {
                self.rebuild();
            }
            if let Some(grid) = match &self.coordinates {
                Some(CageDeformer::Harmonic(h)) => h.grid(),
                _ => None,
            } {
                ui.label(format!(
                    "grid {}x{}x{}, h = {:.3}, {} interior nodes",
                    grid.dims[0], grid.dims[1], grid.dims[2], grid.spacing, grid.interior_nodes
                ));
            }
        }
        ui.label("Drag a cage corner (a square).");
        if ui.button("Reset cage").clicked() {
            self.reset();
        }
        ui.label(format!(
            "{} mesh vertices, {} cage vertices",
            self.mesh.vertex_count(),
            self.cage_positions.len()
        ));
        let (count, most) = self.mvc_negative;
        if count > 0 {
            ui.colored_label(
                egui::Color32::from_rgb(230, 90, 70),
                format!(
                    "mean value coordinates: {count} vertices (red) have a negative coordinate, the most negative {most:.3e}"
                ),
            );
        } else {
            ui.label("mean value coordinates: none negative");
        }
        ui.label(format!(
            "least coordinate in use: {:.3e}",
            self.active_least
        ));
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
        self.field.as_ref()
    }

    fn overlay(&self, overlay: &mut Overlay) {
        let positions: Vec<Vec3> = self.cage_positions.iter().map(|p| p.as_vec3()).collect();
        let mut edges = Overlay::default();
        edges.triangle_edges(&positions, self.cage.triangles(), Vec3::new(0.4, 0.9, 1.0));
        overlay.lines_on_top.extend(edges.lines);
        for (p, &w) in self.mesh.positions().iter().zip(&self.mvc_least) {
            if w < NEGATIVE {
                overlay.point(p.as_vec3(), Vec3::new(0.95, 0.2, 0.15), 4.0);
            }
        }
    }

    fn handles(&self, out: &mut Vec<Vec3>) {
        out.extend(self.cage_positions.iter().map(|p| p.as_vec3()));
    }

    fn drag_to(&mut self, handle: usize, world: Vec3) {
        self.move_corner(handle, world.as_dvec3());
    }

    fn export_offer(&self) -> Option<String> {
        Some(format!(
            "the deformed mesh ({} vertices)",
            self.mesh.vertex_count()
        ))
    }

    fn export_gltf(&mut self) -> Result<GltfExport, String> {
        export::mesh_export(
            &self.mesh,
            "cage-deformed",
            format!(
                "the mesh deformed by its cage, {} vertices",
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
    fn the_export_is_the_cage_deformed_mesh() {
        let mut scene = CageScene::new();
        let shown: Vec<Vec3> = scene
            .mesh()
            .positions()
            .iter()
            .map(|p| p.as_vec3())
            .collect();
        let mut character = round_trip(scene.export_gltf().unwrap());
        assert!(max_distance(&positions_at(&mut character, None, 0.0), &shown) < 1e-6);
    }

    #[test]
    fn the_rest_cage_reproduces_the_mesh_and_a_translated_cage_translates_it() {
        let mut scene = CageScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        scene.reset();
        let rest = icosphere(0.8, 4).expect("sphere");
        for (a, b) in scene.positions().iter().zip(rest.positions()) {
            assert!(a.distance(*b) < 1e-9, "linear precision");
        }
        let shift = DVec3::new(0.3, -0.2, 0.5);
        let corners = scene.cage.positions().to_vec();
        for (corner, p) in corners.iter().enumerate() {
            scene.move_corner(corner, *p + shift);
        }
        for (a, b) in scene.positions().iter().zip(rest.positions()) {
            assert!((*a - *b - shift).length() < 1e-9, "reproduces translations");
        }
    }

    #[test]
    fn mean_value_coordinates_go_negative_in_the_star_and_harmonic_ones_do_not() {
        let mut scene = CageScene::with(CageShape::Star, CageCoordinatesChoice::MeanValue);
        assert!(scene.error().is_none(), "{:?}", scene.error());
        let (count, most) = scene.mean_value_negatives();
        assert!(count > 0 && most < 0.0, "{count} {most}");
        assert!((scene.least_coordinate() - most).abs() < 1e-15);
        let field = scene.scalar_field().expect("field");
        assert_eq!(field.values.len(), scene.mesh().vertex_count());
        assert_eq!(
            field
                .values
                .iter()
                .filter(|&&v| (v as f64) < NEGATIVE)
                .count(),
            count
        );
        let mut overlay = Overlay::default();
        scene.overlay(&mut overlay);
        assert_eq!(overlay.points.len(), count);

        scene.set(CageShape::Star, CageCoordinatesChoice::Harmonic);
        assert!(scene.error().is_none(), "{:?}", scene.error());
        assert!(
            scene.least_coordinate() >= 0.0,
            "{}",
            scene.least_coordinate()
        );
        // Translations still carry over exactly.
        scene.reset();
        let rest = scene.positions().to_vec();
        let shift = DVec3::new(0.1, 0.2, -0.3);
        let corners = scene.cage.positions().to_vec();
        for (corner, p) in corners.iter().enumerate() {
            scene.move_corner(corner, *p + shift);
        }
        for (a, b) in scene.positions().iter().zip(&rest) {
            assert!((*a - *b - shift).length() < 1e-9);
        }
    }
}
