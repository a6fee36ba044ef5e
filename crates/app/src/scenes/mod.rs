//! Scenes: what the viewport shows and the side panel controls. One file a scene; each
//! registers itself in [`SCENES`].

pub mod blendshapes;
pub mod cage;
pub mod character_lab;
pub mod default_mesh;
pub mod fem_bar;
pub mod fem_beam;
pub mod geodesic;
pub mod gltf_viewer;
pub mod ik;
pub mod keyframes;
pub mod laplacian_arap;
pub mod lit_mesh;
pub mod mass_spring;
pub mod mocap;
pub mod skinning;
pub mod walk;

/// The GPU tests' adapter rule, shared with the solver's suites: a real adapter, or a
/// printed skip reason, or a failure under `SINEW_REQUIRE_GPU=1`.
#[cfg(all(test, not(target_arch = "wasm32")))]
pub(crate) use sinew_testsupport::gpu as test_gpu;

use glam::{Mat4, Vec3};
use sinew_geometry::TriMesh;

pub use crate::render::overlay::{Overlay, ScalarField};

/// A model a scene holds, as the status reports it (`--status`, the page's `status()`):
/// the file it came from (or what built it), and its size.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct HeldModel {
    /// The file name, or `built-in ...` for a model the scene made.
    pub name: String,
    /// Vertices (joints for a motion without a mesh).
    pub vertices: usize,
    /// Triangles of a surface.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub triangles: Option<usize>,
    /// Tetrahedra of a volume.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tetrahedra: Option<usize>,
    /// Joints of a skeleton.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joints: Option<usize>,
}

impl HeldModel {
    /// A surface mesh called `name`.
    pub fn surface(name: impl Into<String>, mesh: &TriMesh) -> Self {
        HeldModel {
            name: name.into(),
            vertices: mesh.vertex_count(),
            triangles: Some(mesh.triangle_count()),
            tetrahedra: None,
            joints: None,
        }
    }
}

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

    /// Adds the scene's lines and points (world space) to `overlay`, each frame.
    fn overlay(&self, _overlay: &mut Overlay) {}

    /// A per-vertex scalar field to colour the mesh with (one value per vertex of
    /// [`Scene::mesh`]); re-read when [`Scene::mesh_revision`] changes.
    fn scalar_field(&self) -> Option<&ScalarField> {
        None
    }

    /// World-space positions of the points the user can drag (handles, IK targets,
    /// cage vertices); indices into this list are handle numbers.
    fn handles(&self, _out: &mut Vec<Vec3>) {}

    /// The user grabbed handle `handle` (precompute what the drag needs here).
    fn begin_drag(&mut self, _handle: usize) {}

    /// The grabbed handle follows the cursor to `world` (a point on the camera-facing
    /// plane through the handle).
    fn drag_to(&mut self, _handle: usize, _world: Vec3) {}

    /// The user let go of the handle.
    fn end_drag(&mut self) {}

    /// Whether a click on the mesh picks a vertex ([`Scene::click_vertex`]).
    fn wants_vertex_clicks(&self) -> bool {
        false
    }

    /// The user clicked mesh vertex `vertex` (nearest projected vertex to the cursor).
    fn click_vertex(&mut self, _vertex: usize) {}

    /// Length of the scene's clip in seconds, when it plays a clip the timeline scrubs.
    fn duration(&self) -> Option<f32> {
        None
    }

    /// Shows the clip at `time` seconds (in `[0, duration]`).
    fn seek(&mut self, _time: f32) {}

    /// File extensions (lower case, no dot) this scene opens.
    fn extensions(&self) -> &'static [&'static str] {
        &[]
    }

    /// Opens a file's bytes (`name` carries the extension). Returns what was loaded, or
    /// an error message to show; the scene keeps its previous state on error.
    fn open_file(&mut self, name: &str, _bytes: &[u8]) -> Result<String, String> {
        Err(format!("{} cannot open {name}", self.name()))
    }

    /// The sphere the camera frames (world space centre and radius); `None` frames the
    /// mesh.
    fn focus(&self) -> Option<(Vec3, f32)> {
        None
    }

    /// Hands the scene the app's own wgpu device for compute kernels (called once after
    /// creation, only when the device has compute shaders).
    fn attach_gpu(&mut self, _gpu: &sinew_solver::gpu::GpuContext) {}

    /// Vertices the scene computed on the app's GPU device this frame, in
    /// [`crate::render::MeshVertex`] layout, one per vertex of [`Scene::mesh`]: the
    /// viewport then draws the surface and the wireframe from that buffer (indices still
    /// from [`Scene::mesh`]) and the mesh's own positions are not uploaded each frame.
    /// `None` (the default) draws [`Scene::mesh`].
    fn gpu_vertices(&self) -> Option<crate::render::GpuVertices> {
        None
    }

    /// Where the scene's solver runs, for scenes with a GPU path ("GPU compute ..." or
    /// "CPU ..." with the reason): the panel shows it, and the app's status reports it
    /// ([`crate::AppStatus::scene_compute`]). `None` for CPU-only scenes.
    fn compute_path(&self) -> Option<&str> {
        None
    }

    /// Whether the app draws the ground grid under this scene.
    fn show_ground(&self) -> bool {
        true
    }

    /// What "Export glTF" writes now (shown beside the button: "the deformed mesh",
    /// "the recording, 120 frames"), or `None` when the scene has no result to export
    /// (then there is no button).
    fn export_offer(&self) -> Option<String> {
        None
    }

    /// The scene's result as a glTF document ([`crate::export`]); an error says why
    /// there is nothing to export yet (for example, nothing recorded).
    fn export_gltf(&mut self) -> Result<crate::export::GltfExport, String> {
        Err(format!("{} has nothing to export", self.name()))
    }

    /// Starts recording frames for the export, in scenes that record (simulations);
    /// returns whether the scene records. Scripted runs (`--export` with `--frames`)
    /// call it at the first frame.
    fn start_recording(&mut self) -> bool {
        false
    }

    /// What the scene holds now, for the status; by default the drawn mesh, built in.
    fn held(&self) -> Vec<HeldModel> {
        vec![HeldModel::surface(
            format!("built-in ({})", self.name()),
            self.mesh(),
        )]
    }

    /// The error the scene shows now, if any.
    fn error(&self) -> Option<&str> {
        None
    }

    /// How long the scene's last precompute took (factorization, weights, fitting), in
    /// milliseconds, for scenes that precompute.
    fn precompute_ms(&self) -> Option<f32> {
        None
    }
}

/// A plot of the side panel, `height` points tall across the panel's width: a static
/// figure (no dragging, zooming or scrolling, so the panel keeps scrolling over it;
/// double-click still resets the view) that the scene fills with
/// [`egui_plot::Plot::show`].
pub fn side_plot(id: &str, height: f32) -> egui_plot::Plot<'static> {
    egui_plot::Plot::new(id)
        .height(height)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .show_crosshair(false)
}

/// The lower-case extension of a file name (`"Arm.GLB"` gives `"glb"`).
pub fn extension_of(name: &str) -> String {
    name.rsplit_once('.')
        .map(|(_, ext)| ext.to_ascii_lowercase())
        .unwrap_or_default()
}

/// A scene's name and how to make one.
pub struct SceneEntry {
    /// The scene's name, equal to [`Scene::name`] of what `create` returns.
    pub name: &'static str,
    /// Builds the scene in its initial state.
    pub create: fn() -> Box<dyn Scene>,
    /// File extensions the scene opens (equal to [`Scene::extensions`]).
    pub extensions: &'static [&'static str],
}

/// Every scene, in the order of the scene list. The first is the default.
pub const SCENES: &[SceneEntry] = &[
    SceneEntry {
        name: lit_mesh::LitMeshScene::NAME,
        create: || Box::new(lit_mesh::LitMeshScene::new()),
        extensions: lit_mesh::MESH_EXTENSIONS,
    },
    SceneEntry {
        name: laplacian_arap::LaplacianArapScene::NAME,
        create: || Box::new(laplacian_arap::LaplacianArapScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: cage::CageScene::NAME,
        create: || Box::new(cage::CageScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: geodesic::GeodesicScene::NAME,
        create: || Box::new(geodesic::GeodesicScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: blendshapes::BlendshapeScene::NAME,
        create: || Box::new(blendshapes::BlendshapeScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: skinning::SkinningScene::NAME,
        create: || Box::new(skinning::SkinningScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: walk::WalkScene::NAME,
        create: || Box::new(walk::WalkScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: keyframes::KeyframeScene::NAME,
        create: || Box::new(keyframes::KeyframeScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: mocap::MocapScene::NAME,
        create: || Box::new(mocap::MocapScene::new()),
        extensions: &["bvh"],
    },
    SceneEntry {
        name: gltf_viewer::GltfViewerScene::NAME,
        create: || Box::new(gltf_viewer::GltfViewerScene::new()),
        extensions: &["gltf", "glb"],
    },
    SceneEntry {
        name: mass_spring::MassSpringScene::NAME,
        create: || Box::new(mass_spring::MassSpringScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: fem_beam::FemBeamScene::NAME,
        create: || Box::new(fem_beam::FemBeamScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: fem_bar::FemBarScene::NAME,
        create: || Box::new(fem_bar::FemBarScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: ik::IkScene::NAME,
        create: || Box::new(ik::IkScene::new()),
        extensions: &[],
    },
    SceneEntry {
        name: character_lab::CharacterLabScene::NAME,
        create: || Box::new(character_lab::CharacterLabScene::new()),
        extensions: &["gltf", "glb", "bvh"],
    },
];

/// The index in [`SCENES`] of the scene called `name` (ignoring ASCII case).
pub fn find_scene(name: &str) -> Option<usize> {
    SCENES
        .iter()
        .position(|entry| entry.name.eq_ignore_ascii_case(name.trim()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_entry_builds_its_scene_with_a_unique_name_and_matching_extensions() {
        let mut names = std::collections::HashSet::new();
        for entry in SCENES {
            let scene = (entry.create)();
            assert_eq!(scene.name(), entry.name);
            assert_eq!(scene.extensions(), entry.extensions, "{}", entry.name);
            assert!(
                names.insert(entry.name),
                "duplicate scene name {}",
                entry.name
            );
            assert_eq!(
                find_scene(&entry.name.to_uppercase()),
                names.len().checked_sub(1)
            );
            // Every scene starts from an embedded default: something to draw.
            let mut handles = Vec::new();
            scene.handles(&mut handles);
            let mut overlay = Overlay::default();
            scene.overlay(&mut overlay);
            assert!(
                scene.mesh().triangle_count() > 0 || !overlay.lines_on_top.is_empty(),
                "{} draws nothing",
                entry.name
            );
            if let Some(field) = scene.scalar_field() {
                assert_eq!(
                    field.values.len(),
                    scene.mesh().vertex_count(),
                    "{}",
                    entry.name
                );
            }
        }
    }

    #[test]
    fn files_go_to_the_scene_that_opens_them() {
        let index = |name: &str| find_scene(name).expect("scene");
        let lit = index(lit_mesh::LitMeshScene::NAME);
        let mocap = index(mocap::MocapScene::NAME);
        let gltf = index(gltf_viewer::GltfViewerScene::NAME);
        assert_eq!(crate::scene_for_file(0, "bunny.OBJ"), Some(lit));
        assert_eq!(crate::scene_for_file(0, "walk.bvh"), Some(mocap));
        assert_eq!(crate::scene_for_file(0, "fox.glb"), Some(gltf));
        // From any scene: glTF goes to the viewer, which also shows static glTF meshes.
        assert_eq!(crate::scene_for_file(lit, "fox.glb"), Some(gltf));
        assert_eq!(crate::scene_for_file(mocap, "bunny.off"), Some(lit));
        assert_eq!(crate::scene_for_file(0, "notes.txt"), None);
        assert_eq!(extension_of("a.b.Mesh"), "mesh");
        assert_eq!(extension_of("noext"), "");
    }
}
