//! Scenes: what the viewport shows and the side panel controls. One file a scene; each
//! registers itself in [`SCENES`].

pub mod default_mesh;
pub mod lit_mesh;

use glam::Mat4;
use sinew_geometry::TriMesh;

/// A scene the app can show: a mesh to draw, its own controls, and a time step.
pub trait Scene {
    /// The name shown in the scene list and accepted by `--scene`.
    fn name(&self) -> &'static str;

    /// The scene's controls, drawn in the side panel below the common ones.
    fn ui(&mut self, ui: &mut egui::Ui);

    /// Advances the scene by `dt` seconds of wall-clock time (clamped by the app to a
    /// tenth of a second so a stalled frame does not make simulations explode).
    fn step(&mut self, dt: f32);

    /// The mesh to draw, in object space.
    fn mesh(&self) -> &TriMesh;

    /// A number that changes whenever [`Scene::mesh`] changes (positions or topology), so
    /// the app uploads only then.
    fn mesh_revision(&self) -> u64;

    /// Object to world transform of the mesh.
    fn model_matrix(&self) -> Mat4 {
        Mat4::IDENTITY
    }
}

/// A scene's name and how to make one.
pub struct SceneEntry {
    /// The scene's name, equal to [`Scene::name`] of what `create` returns.
    pub name: &'static str,
    /// Builds the scene in its initial state.
    pub create: fn() -> Box<dyn Scene>,
}

/// Every scene, in the order of the scene list. The first is the default.
pub const SCENES: &[SceneEntry] = &[SceneEntry {
    name: lit_mesh::LitMeshScene::NAME,
    create: || Box::new(lit_mesh::LitMeshScene::new()),
}];

/// The index in [`SCENES`] of the scene called `name` (ignoring ASCII case).
pub fn find_scene(name: &str) -> Option<usize> {
    SCENES
        .iter()
        .position(|entry| entry.name.eq_ignore_ascii_case(name.trim()))
}
