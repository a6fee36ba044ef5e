//! "Laplacian & ARAP": surface editing of a ~20k-vertex sheet by dragging handles.
//!
//! The left edge is anchored; two handle patches at the right corners can be dragged.
//! *Laplacian editing* (Sorkine et al. 2004) keeps the differential coordinates
//! `delta = L x` of the rest shape in the least-squares sense with the handles as hard
//! or soft constraints; the system is factored once per handle set, and a drag of one
//! patch is an affine map of its targets, so [`LaplacianEditor::affine_drag`] turns
//! every frame of the drag into a 3x4 product per vertex (Botsch and Sorkine 2008).
//! *ARAP* (Sorkine and Alexa 2007) alternates per-vertex best rotations and a prefactored
//! global solve, warm-started from the previous frame, a few iterations a frame.

use glam::{DAffine3, DVec3, Vec3};
use sinew_geometry::TriMesh;
use sinew_solver::deform::AffineDrag;
use sinew_solver::deform::arap::{ArapDeformer, ArapOptions, ArapReport};
use sinew_solver::deform::laplacian::{
    HandleConstraints, LaplacianEditor, LaplacianOptions, LaplacianWeights,
};

use super::default_mesh::wavy_sheet;
use super::{Overlay, ScalarField, Scene};
use crate::export::{self, GltfExport};

/// Cells a side of the sheet: 140 gives 141 x 141 = 19,881 vertices.
pub const SHEET_CELLS: usize = 140;

/// Side of the sheet, metres.
const SHEET_SIZE: f64 = 2.0;

/// Radius of a handle patch, metres.
const PATCH_RADIUS: f64 = 0.14;

/// Which deformation runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EditMethod {
    /// Linear Laplacian editing (one prefactored solve; affine drags are exact and cheap).
    Laplacian,
    /// As-rigid-as-possible, local/global iterations each frame.
    Arap,
}

/// The handle sets of the sheet: anchored vertices and two draggable patches.
#[derive(Clone, Debug, PartialEq)]
pub struct HandleLayout {
    /// Every constrained vertex: the anchors, then patch 0, then patch 1.
    pub vertices: Vec<usize>,
    /// Entries of `vertices` (positions in the handle list) of each draggable patch.
    pub patches: [Vec<usize>; 2],
}

impl HandleLayout {
    /// Anchors at the left edge (`x` within a cell of the minimum) and patches within
    /// `PATCH_RADIUS` of the two right corners.
    pub fn for_sheet(mesh: &TriMesh) -> Self {
        let positions = mesh.positions();
        let (mut min_x, mut max_x, mut min_z, mut max_z) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in positions {
            min_x = min_x.min(p.x);
            max_x = max_x.max(p.x);
            min_z = min_z.min(p.z);
            max_z = max_z.max(p.z);
        }
        let cell = (max_x - min_x) / SHEET_CELLS as f64;
        let corners = [DVec3::new(max_x, 0.0, min_z), DVec3::new(max_x, 0.0, max_z)];
        let mut vertices = Vec::new();
        let mut patches: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
        for (v, p) in positions.iter().enumerate() {
            if p.x <= min_x + 1.5 * cell {
                vertices.push(v);
            }
        }
        for (k, corner) in corners.iter().enumerate() {
            for (v, p) in positions.iter().enumerate() {
                let planar = DVec3::new(p.x, 0.0, p.z);
                if planar.distance(*corner) <= PATCH_RADIUS {
                    patches[k].push(vertices.len());
                    vertices.push(v);
                }
            }
        }
        HandleLayout { vertices, patches }
    }
}

/// The scene.
pub struct LaplacianArapScene {
    method: EditMethod,
    weights: LaplacianWeights,
    soft: bool,
    soft_weight: f64,
    arap_iterations: usize,
    show_delta: bool,
    rest: Vec<DVec3>,
    layout: HandleLayout,
    /// Current target of every handle vertex.
    targets: Vec<DVec3>,
    editor: Option<LaplacianEditor>,
    arap: Option<ArapDeformer>,
    arap_report: ArapReport,
    /// Frames of ARAP iterations still to run after a change.
    arap_frames_left: u32,
    drag: Option<ActiveDrag>,
    positions: Vec<DVec3>,
    mesh: TriMesh,
    displacement: ScalarField,
    revision: u64,
    /// Seconds of the last factorization, and of the last per-frame update.
    factor_seconds: f64,
    update_seconds: f64,
    error: Option<String>,
}

/// A drag in progress: which patch, where its targets started, its precomputation.
struct ActiveDrag {
    patch: usize,
    start_targets: Vec<DVec3>,
    start_centroid: DVec3,
    affine: Option<AffineDrag>,
}

impl Default for LaplacianArapScene {
    fn default() -> Self {
        Self::new()
    }
}

impl LaplacianArapScene {
    /// The scene's name.
    pub const NAME: &'static str = "Laplacian & ARAP editing";

    /// The sheet at rest, Laplacian editing with cotangent weights and hard handles.
    pub fn new() -> Self {
        Self::with_cells(SHEET_CELLS)
    }

    /// The scene on a sheet of `cells x cells` quads (tests use small ones).
    pub fn with_cells(cells: usize) -> Self {
        let (mesh, error) = match wavy_sheet(SHEET_SIZE, cells, 0.08) {
            Ok(mesh) => (mesh, None),
            Err(error) => (TriMesh::default(), Some(error.to_string())),
        };
        let rest = mesh.positions().to_vec();
        let layout = HandleLayout::for_sheet(&mesh);
        let targets = layout.vertices.iter().map(|&v| rest[v]).collect();
        let mut scene = LaplacianArapScene {
            method: EditMethod::Laplacian,
            weights: LaplacianWeights::Cotangent,
            soft: false,
            soft_weight: 10.0,
            arap_iterations: 2,
            show_delta: false,
            positions: rest.clone(),
            displacement: ScalarField::auto_range("displacement, m", vec![0.0; rest.len()]),
            rest,
            layout,
            targets,
            editor: None,
            arap: None,
            arap_report: ArapReport::default(),
            arap_frames_left: 0,
            drag: None,
            mesh,
            revision: 0,
            factor_seconds: 0.0,
            update_seconds: 0.0,
            error,
        };
        scene.rebuild_solver();
        scene.update_displacement();
        // Start with one corner lifted, so the first frame shows an edit.
        let lifted = scene.patch_centroid(0) + DVec3::new(0.0, 0.45, 0.15);
        scene.move_patch(0, lifted);
        scene.drag = None;
        scene
    }

    /// Factors the system of the current method and options.
    fn rebuild_solver(&mut self) {
        let started = Clock::now();
        self.editor = None;
        self.arap = None;
        let result = match self.method {
            EditMethod::Laplacian => {
                let options = LaplacianOptions {
                    weights: self.weights,
                    constraints: if self.soft {
                        HandleConstraints::Soft {
                            weight: self.soft_weight,
                        }
                    } else {
                        HandleConstraints::Hard
                    },
                };
                LaplacianEditor::new(&self.mesh_at_rest(), &self.layout.vertices, &options)
                    .map(|editor| self.editor = Some(editor))
            }
            EditMethod::Arap => ArapDeformer::new(
                &self.mesh_at_rest(),
                &self.layout.vertices,
                &ArapOptions::default(),
            )
            .map(|arap| self.arap = Some(arap)),
        };
        self.factor_seconds = started.seconds();
        match result {
            Ok(()) => {
                self.error = None;
                self.solve_all();
            }
            Err(error) => self.error = Some(error.to_string()),
        }
    }

    fn mesh_at_rest(&self) -> TriMesh {
        let mut mesh = self.mesh.clone();
        // Same connectivity, rest positions (the solvers precompute from the rest shape).
        let _ = mesh.set_positions(&self.rest);
        mesh
    }

    /// Solves for the current targets from scratch (after a rebuild or a reset).
    fn solve_all(&mut self) {
        let started = Clock::now();
        let result = match self.method {
            EditMethod::Laplacian => match &mut self.editor {
                Some(editor) => editor.solve(&self.targets, &mut self.positions),
                None => Ok(()),
            },
            EditMethod::Arap => {
                self.arap_frames_left = 30;
                self.iterate_arap()
            }
        };
        self.update_seconds = started.seconds();
        self.finish_update(result);
    }

    fn iterate_arap(&mut self) -> sinew_solver::Result<()> {
        match &mut self.arap {
            Some(arap) => arap.solve_into(
                &self.targets,
                self.arap_iterations,
                &mut self.positions,
                &mut self.arap_report,
            ),
            None => Ok(()),
        }
    }

    fn finish_update(&mut self, result: sinew_solver::Result<()>) {
        match result {
            Ok(()) => {
                if self.mesh.set_positions(&self.positions).is_ok() {
                    self.update_displacement();
                    self.revision += 1;
                }
            }
            Err(error) => self.error = Some(error.to_string()),
        }
    }

    fn update_displacement(&mut self) {
        self.displacement.values.clear();
        self.displacement.values.extend(
            self.positions
                .iter()
                .zip(&self.rest)
                .map(|(p, r)| p.distance(*r) as f32),
        );
        let max = self.displacement.values.iter().copied().fold(0.0, f32::max);
        self.displacement.min = 0.0;
        self.displacement.max = max.max(1e-3);
    }

    fn patch_centroid(&self, patch: usize) -> DVec3 {
        let entries = &self.layout.patches[patch];
        if entries.is_empty() {
            return DVec3::ZERO;
        }
        entries.iter().map(|&e| self.targets[e]).sum::<DVec3>() / entries.len() as f64
    }

    /// Moves patch `patch` so that its centroid is at `to` (the drag's work, callable
    /// from tests without a window).
    pub fn move_patch(&mut self, patch: usize, to: DVec3) {
        if self.drag.as_ref().is_none_or(|d| d.patch != patch) {
            self.start_drag(patch);
        }
        let Some(drag) = &self.drag else {
            return;
        };
        let translation = to - drag.start_centroid;
        for &entry in &self.layout.patches[patch] {
            self.targets[entry] = drag.start_targets[entry] + translation;
        }
        let started = Clock::now();
        let result = match (self.method, &drag.affine) {
            (EditMethod::Laplacian, Some(affine)) => affine.apply(
                &DAffine3::from_translation(translation),
                &mut self.positions,
            ),
            (EditMethod::Laplacian, None) => match &mut self.editor {
                Some(editor) => editor.solve(&self.targets, &mut self.positions),
                None => Ok(()),
            },
            (EditMethod::Arap, _) => {
                self.arap_frames_left = 30;
                self.iterate_arap()
            }
        };
        self.update_seconds = started.seconds();
        self.finish_update(result);
    }

    fn start_drag(&mut self, patch: usize) {
        let affine = match (self.method, &mut self.editor) {
            (EditMethod::Laplacian, Some(editor)) => {
                match editor.affine_drag(&self.layout.patches[patch], &self.targets) {
                    Ok(affine) => Some(affine),
                    Err(error) => {
                        self.error = Some(error.to_string());
                        None
                    }
                }
            }
            _ => None,
        };
        self.drag = Some(ActiveDrag {
            patch,
            start_targets: self.targets.clone(),
            start_centroid: self.patch_centroid(patch),
            affine,
        });
    }

    /// The current vertex positions.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// The handle layout.
    pub fn layout(&self) -> &HandleLayout {
        &self.layout
    }

    /// Switches the method (refactoring).
    pub fn set_method(&mut self, method: EditMethod) {
        self.method = method;
        self.drag = None;
        self.rebuild_solver();
    }

    fn reset(&mut self) {
        self.targets = self.layout.vertices.iter().map(|&v| self.rest[v]).collect();
        self.positions.copy_from_slice(&self.rest);
        self.drag = None;
        self.solve_all();
    }
}

impl Scene for LaplacianArapScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        let mut rebuild = false;
        ui.horizontal(|ui| {
            for (method, label) in [
                (EditMethod::Laplacian, "Laplacian"),
                (EditMethod::Arap, "ARAP"),
            ] {
                rebuild |= ui
                    .selectable_value(&mut self.method, method, label)
                    .changed();
            }
        });
        ui.add_enabled_ui(self.method == EditMethod::Laplacian, |ui| {
            ui.horizontal(|ui| {
                rebuild |= ui
                    .selectable_value(&mut self.weights, LaplacianWeights::Cotangent, "Cotangent")
                    .changed();
                rebuild |= ui
                    .selectable_value(&mut self.weights, LaplacianWeights::Uniform, "Uniform")
                    .changed();
            });
            ui.horizontal(|ui| {
                rebuild |= ui
                    .selectable_value(&mut self.soft, false, "Hard handles")
                    .changed();
                rebuild |= ui
                    .selectable_value(&mut self.soft, true, "Soft handles")
                    .changed();
            });
            let slider = ui.add_enabled(
                self.soft,
                egui::Slider::new(&mut self.soft_weight, 0.1..=100.0)
                    .logarithmic(true)
                    .text("soft weight"),
            );
            rebuild |= slider.drag_stopped() || (slider.changed() && !slider.dragged());
        });
        ui.add_enabled(
            self.method == EditMethod::Arap,
            egui::Slider::new(&mut self.arap_iterations, 1..=10).text("ARAP iterations / frame"),
        );
        ui.checkbox(&mut self.show_delta, "Show differential coordinates");
        if rebuild {
            self.drag = None;
            self.rebuild_solver();
        }
        if ui.button("Reset handles").clicked() {
            self.reset();
        }
        ui.label(format!(
            "{} vertices, {} handle vertices",
            self.mesh.vertex_count(),
            self.layout.vertices.len()
        ));
        ui.label(format!(
            "Factorization: {:.0} ms",
            self.factor_seconds * 1000.0
        ));
        ui.label(format!(
            "Update per drag frame: {:.2} ms",
            self.update_seconds * 1000.0
        ));
        if let (EditMethod::Arap, Some(energy)) = (self.method, self.arap_report.energies.last()) {
            ui.label(format!("ARAP energy: {energy:.3e}"));
        }
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, _dt: f32) {
        if self.method == EditMethod::Arap && self.arap_frames_left > 0 && self.drag.is_none() {
            self.arap_frames_left -= 1;
            let started = Clock::now();
            let result = self.iterate_arap();
            self.update_seconds = started.seconds();
            self.finish_update(result);
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn scalar_field(&self) -> Option<&ScalarField> {
        Some(&self.displacement)
    }

    fn overlay(&self, overlay: &mut Overlay) {
        let anchor = Vec3::new(0.3, 0.8, 1.0);
        for (entry, &v) in self.layout.vertices.iter().enumerate() {
            let in_patch = self.layout.patches.iter().any(|p| p.contains(&entry));
            if !in_patch && entry % 3 == 0 {
                overlay.point(self.positions[v].as_vec3(), anchor, 4.0);
            }
        }
        if self.show_delta
            && let Some(editor) = &self.editor
        {
            let delta = editor.differential_coordinates();
            let longest = delta.iter().map(|d| d.length()).fold(0.0, f64::max);
            let scale = if longest > 0.0 { 0.12 / longest } else { 0.0 };
            let stride = (self.positions.len() / 1500).max(1);
            for (p, d) in self.positions.iter().zip(delta).step_by(stride) {
                overlay.line(
                    p.as_vec3(),
                    (*p + *d * scale).as_vec3(),
                    Vec3::new(1.0, 1.0, 0.3),
                );
            }
        }
    }

    fn handles(&self, out: &mut Vec<Vec3>) {
        for patch in 0..2 {
            out.push(self.patch_centroid(patch).as_vec3());
        }
    }

    fn begin_drag(&mut self, handle: usize) {
        if handle < 2 {
            self.start_drag(handle);
        }
    }

    fn drag_to(&mut self, handle: usize, world: Vec3) {
        if handle < 2 {
            self.move_patch(handle, world.as_dvec3());
        }
    }

    fn end_drag(&mut self) {
        self.drag = None;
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
            "deformed",
            format!(
                "the {} result, {} vertices",
                match self.method {
                    EditMethod::Laplacian => "Laplacian editing",
                    EditMethod::Arap => "ARAP",
                },
                self.mesh.vertex_count()
            ),
        )
    }
}

/// Wall-clock timing that works natively and in the browser.
pub(crate) struct Clock {
    #[cfg(not(target_arch = "wasm32"))]
    start: std::time::Instant,
    #[cfg(target_arch = "wasm32")]
    start: f64,
}

impl Clock {
    /// Starts timing.
    pub(crate) fn now() -> Self {
        #[cfg(not(target_arch = "wasm32"))]
        {
            Clock {
                start: std::time::Instant::now(),
            }
        }
        #[cfg(target_arch = "wasm32")]
        {
            Clock {
                start: browser_now_ms(),
            }
        }
    }

    /// Seconds since [`Clock::now`].
    pub(crate) fn seconds(&self) -> f64 {
        #[cfg(not(target_arch = "wasm32"))]
        {
            self.start.elapsed().as_secs_f64()
        }
        #[cfg(target_arch = "wasm32")]
        {
            (browser_now_ms() - self.start) / 1000.0
        }
    }
}

#[cfg(target_arch = "wasm32")]
fn browser_now_ms() -> f64 {
    web_sys::window()
        .and_then(|window| window.performance())
        .map_or(0.0, |performance| performance.now())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testing::{max_distance, positions_at, round_trip};

    #[test]
    fn the_export_is_the_deformed_mesh() {
        let mut scene = LaplacianArapScene::new();
        assert!(scene.export_offer().is_some());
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
    fn the_default_sheet_has_about_twenty_thousand_vertices_and_three_handle_sets() {
        let mesh = wavy_sheet(SHEET_SIZE, SHEET_CELLS, 0.08).expect("sheet");
        assert!((19_000..=21_000).contains(&mesh.vertex_count()));
        let layout = HandleLayout::for_sheet(&mesh);
        assert!(layout.patches.iter().all(|p| !p.is_empty()));
        let anchors = layout.vertices.len() - layout.patches[0].len() - layout.patches[1].len();
        assert!(anchors > SHEET_CELLS, "the whole left edge is anchored");
    }

    #[test]
    fn dragging_a_patch_moves_it_exactly_and_keeps_the_anchors() {
        let mut scene = LaplacianArapScene::with_cells(24);
        assert!(scene.error.is_none(), "{:?}", scene.error);
        scene.reset();
        let start = scene.patch_centroid(0);
        let to = start + DVec3::new(0.0, 0.4, 0.1);
        scene.move_patch(0, to);
        let layout = scene.layout().clone();
        // Hard handles: the patch's vertices moved by the drag's translation.
        for &entry in &layout.patches[0] {
            let v = layout.vertices[entry];
            let moved = scene.positions()[v] - scene.rest[v];
            assert!(
                (moved - DVec3::new(0.0, 0.4, 0.1)).length() < 1e-8,
                "{moved}"
            );
        }
        // Anchors stay; the other patch stays.
        for (entry, &v) in layout.vertices.iter().enumerate() {
            if !layout.patches[0].contains(&entry) {
                assert!(scene.positions()[v].distance(scene.rest[v]) < 1e-8);
            }
        }
        // The affine shortcut equals a full solve with the same targets.
        let mut full = vec![DVec3::ZERO; scene.positions().len()];
        let targets = scene.targets.clone();
        scene
            .editor
            .as_mut()
            .expect("editor")
            .solve(&targets, &mut full)
            .expect("solve");
        let worst = full
            .iter()
            .zip(scene.positions())
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-8,
            "affine drag differs from the solve by {worst}"
        );
        // Interior vertices follow part of the way (between the anchor and the handle).
        let middle = scene
            .rest
            .iter()
            .position(|p| p.x.abs() < 0.05 && (p.z + 0.95).abs() < 0.05)
            .expect("a vertex in the middle of the near edge");
        let lift = scene.positions()[middle].y - scene.rest[middle].y;
        assert!(lift > 0.0 && lift < 0.4, "lift {lift}");
    }

    #[test]
    fn dragging_the_full_sheet_uses_the_prefactored_affine_drag() {
        let mut scene = LaplacianArapScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        let start = scene.patch_centroid(1);
        scene.begin_drag(1);
        assert!(
            scene.drag.as_ref().is_some_and(|d| d.affine.is_some()),
            "a Laplacian drag must use the affine precomputation"
        );
        scene.move_patch(1, start + DVec3::new(0.0, 0.3, 0.0));
        scene.move_patch(1, start + DVec3::new(0.0, 0.35, 0.0));
        eprintln!(
            "{} vertices: factorization {:.1} ms, drag frame {:.3} ms",
            scene.mesh().vertex_count(),
            scene.factor_seconds * 1e3,
            scene.update_seconds * 1e3
        );
    }

    #[test]
    fn arap_reaches_the_targets_and_lowers_its_energy() {
        let mut scene = LaplacianArapScene::with_cells(16);
        scene.set_method(EditMethod::Arap);
        scene.reset();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        let start = scene.patch_centroid(1);
        scene.move_patch(1, start + DVec3::new(-0.3, 0.5, 0.0));
        for _ in 0..10 {
            scene.arap_frames_left = 1;
            scene.drag = None;
            scene.step(0.016);
        }
        let energies = &scene.arap_report.energies;
        assert!(energies.len() >= 2);
        assert!(energies.last() <= energies.first(), "{energies:?}");
        let layout = scene.layout().clone();
        for &entry in &layout.patches[1] {
            let v = layout.vertices[entry];
            assert!(scene.positions()[v].distance(scene.targets[entry]) < 1e-9);
        }
    }
}
