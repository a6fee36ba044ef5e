//! # sinew-app
//!
//! The Sinew viewer: an eframe app with a scene list and controls on the left, a status
//! line at the bottom and a 3D viewport drawn with wgpu inside egui's render pass.
//! It runs natively (`src/main.rs`) and in the browser (`web::start`, wasm32 only).
//!
//! - [`render`]: orbit camera, meshes on the GPU, the viewport paint callback.
//! - [`scenes`]: the [`scenes::Scene`] trait and one file a scene.
//! - [`cli`]: the native command line.
//! - [`export`]: "Export glTF": the scenes' results as GLB files or browser downloads.
//! - [`fonts`]: fonts registered by hand (eframe runs without default features).
//!
//! The scene list is data: each entry names a scene, builds it, and says which files it
//! opens, so a dropped file goes to the scene that takes it:
//!
//! ```
//! use sinew_app::scenes::{SCENES, find_scene, mocap::MocapScene};
//!
//! let mocap = find_scene(MocapScene::NAME).expect("the motion-capture scene");
//! assert!(SCENES[mocap].extensions.contains(&"bvh"));
//! assert_eq!(sinew_app::scene_for_file(0, "walk.BVH"), Some(mocap));
//! ```

#![warn(missing_docs)]

#[cfg(not(target_arch = "wasm32"))]
pub mod automation;
pub mod cli;
pub mod export;
pub mod fonts;
#[cfg(not(target_arch = "wasm32"))]
pub mod logging;
pub mod render;
pub mod scenes;
pub mod timeline;

use std::sync::Arc;

use egui::{Color32, PointerButton, Sense};
use glam::{Vec2, Vec3};

pub use cli::StartupOptions;
use render::overlay::{self, Overlay, ScalarField};
use render::{OrbitCamera, OverlayDraw, ViewParameters, ViewportPaint, ViewportRenderer};
use scenes::{SCENES, Scene};
use timeline::Timeline;

/// How close (pixels) the cursor must be to a handle or vertex to pick it.
const PICK_RADIUS_PIXELS: f32 = 14.0;

/// The window title and the name eframe stores settings under.
pub const APP_NAME: &str = "Sinew";

/// Longest time step handed to a scene, seconds (a stalled frame must not blow up a
/// simulation).
const MAX_SCENE_STEP: f32 = 0.1;

/// What the status line says about the GPU.
struct GpuSummary {
    /// egui-wgpu's device, queue and renderer, shared with eframe.
    render_state: egui_wgpu::RenderState,
    /// "Vulkan", "Gl", "BrowserWebGpu", ...
    backend: String,
    /// The adapter's name, e.g. "llvmpipe (LLVM 19.1.7, 256 bits)".
    adapter_name: String,
    /// Whether this device can run compute shaders (false on WebGL2 and native GL).
    compute_available: bool,
    /// The same device wrapped for the solver's compute kernels (when it has compute).
    compute: Option<sinew_solver::gpu::GpuContext>,
}

/// Viewport settings that do not belong to a scene.
#[derive(Clone, Debug, PartialEq)]
struct ViewSettings {
    draw_surface: bool,
    draw_wireframe: bool,
    draw_grid: bool,
    draw_colors: bool,
    /// Light direction: angle about Y, degrees.
    light_azimuth_degrees: f32,
    /// Light direction: angle above the horizon, degrees.
    light_elevation_degrees: f32,
    /// Share of ambient light.
    ambient: f32,
    surface_color: Color32,
    wire_color: Color32,
    background: Color32,
}

impl Default for ViewSettings {
    fn default() -> Self {
        ViewSettings {
            draw_surface: true,
            draw_wireframe: false,
            draw_grid: true,
            draw_colors: true,
            light_azimuth_degrees: -40.0,
            light_elevation_degrees: 50.0,
            ambient: 0.18,
            surface_color: Color32::from_rgb(214, 160, 112),
            wire_color: Color32::from_rgb(30, 34, 40),
            background: Color32::from_rgb(38, 42, 52),
        }
    }
}

impl ViewSettings {
    /// Unit direction from the scene towards the light.
    fn light_direction(&self) -> Vec3 {
        let azimuth = self.light_azimuth_degrees.to_radians();
        let elevation = self.light_elevation_degrees.to_radians();
        Vec3::new(
            elevation.cos() * azimuth.sin(),
            elevation.sin(),
            elevation.cos() * azimuth.cos(),
        )
    }
}

/// Linear RGB of an sRGB colour (the shader lights in linear space).
fn linear_rgb(color: Color32) -> Vec3 {
    let rgba = egui::Rgba::from(color);
    Vec3::new(rgba.r(), rgba.g(), rgba.b())
}

/// A running average of the frame interval.
#[derive(Clone, Copy, Debug, Default)]
struct FrameTimer {
    average_seconds: Option<f32>,
}

impl FrameTimer {
    fn record(&mut self, dt: f32) {
        if dt.is_finite() && dt > 0.0 {
            self.average_seconds = Some(match self.average_seconds {
                Some(average) => average + 0.1 * (dt - average),
                None => dt,
            });
        }
    }
}

/// The app: the active scene, the camera, view settings and what the GPU offers.
pub struct SinewApp {
    scene_index: usize,
    scene: Box<dyn Scene>,
    camera: OrbitCamera,
    view: ViewSettings,
    /// The GPU, or why there is none.
    gpu: Result<GpuSummary, String>,
    /// `(scene index, mesh revision)` last uploaded to the GPU.
    uploaded: Option<(usize, u64)>,
    /// Set when the camera should frame the scene's mesh on the next frame.
    reframe: bool,
    frame_timer: FrameTimer,
    timeline: Timeline,
    /// The scene's overlay of this frame (reused).
    overlay: Overlay,
    /// Handle positions of this frame (reused).
    handles: Vec<Vec3>,
    /// The handle being dragged and the normal of its camera-facing plane.
    dragging: Option<(usize, Vec3)>,
    /// Per-vertex colours staged for upload (reused).
    color_staging: Vec<[f32; 4]>,
    /// Time the scene's `step` took last frame, seconds (the solver's share of the frame).
    scene_step_seconds: f32,
    /// Frames drawn since the current scene opened (for [`SinewApp::status`]).
    scene_frames: u64,
    /// The path typed into the "Open" field (native).
    #[cfg(not(target_arch = "wasm32"))]
    file_path: String,
    /// What the last file open did: a summary or the error.
    file_message: Option<Result<String, String>>,
    /// Where "Export glTF" writes (native); empty: the offered name in the working
    /// directory.
    #[cfg(not(target_arch = "wasm32"))]
    export_path: String,
    /// What the last export did: what was written (and the writer's warnings), or the
    /// error.
    export_message: Option<Result<String, String>>,
    /// Files the browser has finished reading, waiting to be opened.
    #[cfg(target_arch = "wasm32")]
    web_files: WebFileQueue,
    #[cfg(not(target_arch = "wasm32"))]
    automation: Option<automation::Automation>,
    /// Where `--status` writes the status when the window closes (native).
    #[cfg(not(target_arch = "wasm32"))]
    status_path: Option<std::path::PathBuf>,
}

/// Dropped files read by the browser: name and bytes (or the read error).
#[cfg(target_arch = "wasm32")]
type WebFileQueue = Arc<std::sync::Mutex<Vec<(String, Result<Vec<u8>, String>)>>>;

/// The index in [`SCENES`] of the scene that opens files named `name`: the current one
/// when it takes the extension, else the first that does.
pub fn scene_for_file(current: usize, name: &str) -> Option<usize> {
    let extension = scenes::extension_of(name);
    let takes = |index: usize| {
        SCENES
            .get(index)
            .is_some_and(|entry| entry.extensions.contains(&extension.as_str()))
    };
    if takes(current) {
        return Some(current);
    }
    (0..SCENES.len()).find(|&index| takes(index))
}

/// A snapshot of the app's state, for scripts and tests (the browser test reads it as
/// JSON through `WebHandle::status`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AppStatus {
    /// The open scene's name.
    pub scene: String,
    /// Frames drawn since that scene opened.
    pub scene_frames: u64,
    /// The wgpu backend ("Vulkan", "BrowserWebGpu", "Gl", ...), or `None` without a GPU.
    pub backend: Option<String>,
    /// The adapter's name.
    pub adapter: Option<String>,
    /// Whether the device runs compute shaders (false on WebGL2).
    pub compute_available: bool,
    /// The running average of the frame interval, milliseconds.
    pub frame_ms: Option<f32>,
    /// Time the scene's update took last frame, milliseconds.
    pub update_ms: f32,
    /// Time the scene's last precompute took (factorization, weights, fitting),
    /// milliseconds, for scenes that precompute.
    pub precompute_ms: Option<f32>,
    /// What the scene holds now: each model's file name (or `built-in ...`) and size.
    pub files: Vec<scenes::HeldModel>,
    /// The last error shown: the scene's own, else the last file's, else the last
    /// export's; `None` when there is none.
    pub error: Option<String>,
    /// Where the open scene's solver runs, for scenes with a GPU path
    /// ([`scenes::Scene::compute_path`]): "GPU compute ..." or "CPU ..." with the reason.
    pub scene_compute: Option<String>,
    /// What the last opened file was, when it opened.
    pub file_summary: Option<String>,
    /// Why the last file did not open.
    pub file_error: Option<String>,
    /// What "Export glTF" would write now ([`scenes::Scene::export_offer`]), or `None`
    /// when the scene has nothing to export.
    pub export_offer: Option<String>,
    /// What the last export wrote.
    pub export_summary: Option<String>,
    /// Why the last export failed.
    pub export_error: Option<String>,
}

impl SinewApp {
    /// Sets up fonts and the viewport's GPU resources (from `cc.wgpu_render_state`) and
    /// opens the scene chosen in `options`.
    pub fn new(cc: &eframe::CreationContext<'_>, options: StartupOptions) -> Self {
        fonts::install_fonts(&cc.egui_ctx);
        let gpu = match &cc.wgpu_render_state {
            Some(render_state) => Ok(Self::install_viewport_renderer(render_state)),
            None => Err(
                "eframe started without a wgpu device, so the 3D viewport is off. \
                         Start with the wgpu renderer (the default of this app)."
                    .to_owned(),
            ),
        };
        if let Err(message) = &gpu {
            log::error!("{message}");
        }
        let scene_index = if options.scene_index < SCENES.len() {
            options.scene_index
        } else {
            0
        };
        let open = options.open.clone();
        #[cfg(not(target_arch = "wasm32"))]
        let status_path = options.status.clone();
        let mut scene = (SCENES[scene_index].create)();
        if let Ok(GpuSummary {
            compute: Some(compute),
            ..
        }) = &gpu
        {
            scene.attach_gpu(compute);
        }
        #[cfg_attr(target_arch = "wasm32", allow(unused_mut))]
        let mut app = SinewApp {
            scene_index,
            scene,
            camera: OrbitCamera::default(),
            view: ViewSettings::default(),
            gpu,
            uploaded: None,
            reframe: true,
            frame_timer: FrameTimer::default(),
            timeline: Timeline::default(),
            overlay: Overlay::default(),
            handles: Vec::new(),
            dragging: None,
            color_staging: Vec::new(),
            scene_step_seconds: 0.0,
            scene_frames: 0,
            #[cfg(not(target_arch = "wasm32"))]
            file_path: String::new(),
            file_message: None,
            #[cfg(not(target_arch = "wasm32"))]
            export_path: String::new(),
            export_message: None,
            #[cfg(target_arch = "wasm32")]
            web_files: WebFileQueue::default(),
            #[cfg(not(target_arch = "wasm32"))]
            automation: None,
            #[cfg(not(target_arch = "wasm32"))]
            status_path,
        };
        #[cfg(not(target_arch = "wasm32"))]
        for path in open {
            app.open_path(&path.display().to_string());
        }
        #[cfg(target_arch = "wasm32")]
        let _ = open;
        app
    }

    /// Opens a file's bytes in the scene that takes its extension (switching scenes if
    /// needed). Errors are kept for the side panel; the app keeps running either way.
    pub fn open_file_bytes(&mut self, name: &str, bytes: &[u8]) {
        let result = match scene_for_file(self.scene_index, name) {
            None => Err(format!(
                "no scene opens .{} files (try OBJ, OFF, MESH, MSH, glTF/GLB or BVH)",
                scenes::extension_of(name)
            )),
            Some(index) => {
                if index != self.scene_index {
                    self.open_scene(index);
                }
                let result = self.scene.open_file(name, bytes);
                if result.is_ok() {
                    self.uploaded = None;
                    self.reframe = true;
                    self.timeline.rewind();
                }
                result
            }
        };
        if let Err(message) = &result {
            log::warn!("could not open {name}: {message}");
        }
        self.file_message = Some(result);
    }

    /// Native: reads `path` and opens it.
    #[cfg(not(target_arch = "wasm32"))]
    fn open_path(&mut self, path: &str) {
        let path = path.trim();
        match std::fs::read(path) {
            Ok(bytes) => self.open_file_bytes(path, &bytes),
            Err(error) => self.file_message = Some(Err(format!("could not read {path}: {error}"))),
        }
    }

    fn file_panel(&mut self, ui: &mut egui::Ui) {
        ui.label("Files");
        #[cfg(not(target_arch = "wasm32"))]
        ui.horizontal(|ui| {
            let field = ui.add(
                egui::TextEdit::singleline(&mut self.file_path)
                    .hint_text("path to .obj .off .gltf .glb .bvh .mesh ...")
                    .desired_width(150.0),
            );
            let enter = field.lost_focus() && ui.input(|input| input.key_pressed(egui::Key::Enter));
            if ui.button("Open").clicked() || enter {
                let path = self.file_path.clone();
                self.open_path(&path);
            }
        });
        #[cfg(target_arch = "wasm32")]
        if ui.button("Open a file...").clicked()
            && let Err(message) = web::choose_file()
        {
            self.file_message = Some(Err(message));
        }
        ui.small("Or drop a file on the window.");
        match &self.file_message {
            Some(Ok(summary)) => {
                ui.label(summary);
            }
            Some(Err(message)) => {
                ui.colored_label(ui.visuals().error_fg_color, format!("Error: {message}"));
            }
            None => {}
        }
    }

    /// Opens files dropped on the window (natively at once; on the web the browser reads
    /// them asynchronously and they are opened on a later frame).
    fn take_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped = ctx.input(|input| input.raw.dropped_files.clone());
        for file in dropped {
            let name = file.path().display().to_string();
            #[cfg(not(target_arch = "wasm32"))]
            match file.bytes() {
                Ok(bytes) => self.open_file_bytes(&name, &bytes),
                Err(error) => {
                    self.file_message = Some(Err(format!("could not read {name}: {error}")))
                }
            }
            #[cfg(target_arch = "wasm32")]
            {
                let queue = Arc::clone(&self.web_files);
                let ctx = ctx.clone();
                wasm_bindgen_futures::spawn_local(async move {
                    let bytes = file.bytes_async().await;
                    queue
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner)
                        .push((name, bytes));
                    ctx.request_repaint();
                });
            }
        }
        #[cfg(target_arch = "wasm32")]
        {
            let ready: Vec<_> = std::mem::take(
                &mut *self
                    .web_files
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner),
            );
            for (name, bytes) in ready {
                match bytes {
                    Ok(bytes) => self.open_file_bytes(&name, &bytes),
                    Err(error) => {
                        self.file_message = Some(Err(format!("could not read {name}: {error}")))
                    }
                }
            }
        }
    }

    /// Makes the app render a scripted number of frames, optionally save a screenshot,
    /// and close (native only).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn with_automation(mut self, automation: automation::Automation) -> Self {
        self.automation = Some(automation);
        self
    }

    /// Builds the viewport pipelines for the surface's format and stores them in the
    /// renderer's callback resources.
    fn install_viewport_renderer(render_state: &egui_wgpu::RenderState) -> GpuSummary {
        let viewport_renderer = ViewportRenderer::new(
            &render_state.device,
            render_state.target_format,
            render::viewport_depth_format(),
        );
        render_state
            .renderer
            .write()
            .callback_resources
            .insert(viewport_renderer);
        let info = render_state.adapter.get_info();
        // Pitfall: WebGL2 and native GL devices have no compute; creating a compute
        // pipeline there panics, so the solvers only get a device that has it.
        let compute_available = render_state
            .device
            .limits()
            .max_compute_invocations_per_workgroup
            > 0;
        let compute = compute_available.then(|| {
            sinew_solver::gpu::GpuContext::from_device(
                render_state.device.clone(),
                render_state.queue.clone(),
                info.clone(),
            )
        });
        GpuSummary {
            render_state: render_state.clone(),
            backend: info.backend.to_string(),
            adapter_name: info.name,
            compute_available,
            compute,
        }
    }

    /// Switches to scene `index` of [`SCENES`].
    fn open_scene(&mut self, index: usize) {
        if let Some(entry) = SCENES.get(index) {
            self.scene_index = index;
            self.scene = (entry.create)();
            if let Ok(GpuSummary {
                compute: Some(compute),
                ..
            }) = &self.gpu
            {
                self.scene.attach_gpu(compute);
            }
            self.uploaded = None;
            self.reframe = true;
            self.dragging = None;
            self.timeline.rewind();
            self.scene_frames = 0;
            self.export_message = None;
        }
    }

    /// Switches to the scene called `name` (as listed by [`scenes::SCENES`]).
    pub fn open_scene_named(&mut self, name: &str) -> Result<(), String> {
        let index = scenes::find_scene(name).ok_or_else(|| {
            let names: Vec<&str> = SCENES.iter().map(|entry| entry.name).collect();
            format!("no scene is called {name:?}; the scenes are {names:?}")
        })?;
        self.open_scene(index);
        Ok(())
    }

    /// What the app is doing now: the scene, frames drawn in it, the GPU backend and
    /// whether compute shaders run, and the last file message.
    pub fn status(&self) -> AppStatus {
        let (backend, adapter, compute_available) = match &self.gpu {
            Ok(gpu) => (
                Some(gpu.backend.clone()),
                Some(gpu.adapter_name.clone()),
                gpu.compute_available,
            ),
            Err(_) => (None, None, false),
        };
        let (file_summary, file_error) = match &self.file_message {
            Some(Ok(summary)) => (Some(summary.clone()), None),
            Some(Err(message)) => (None, Some(message.clone())),
            None => (None, None),
        };
        let (export_summary, export_error) = match &self.export_message {
            Some(Ok(summary)) => (Some(summary.clone()), None),
            Some(Err(message)) => (None, Some(message.clone())),
            None => (None, None),
        };
        AppStatus {
            scene: self.scene.name().to_owned(),
            scene_frames: self.scene_frames,
            backend,
            adapter,
            compute_available,
            frame_ms: self.frame_timer.average_seconds.map(|s| 1000.0 * s),
            update_ms: 1000.0 * self.scene_step_seconds,
            precompute_ms: self.scene.precompute_ms(),
            files: self.scene.held(),
            error: self
                .scene
                .error()
                .map(str::to_owned)
                .or_else(|| file_error.clone())
                .or_else(|| export_error.clone()),
            scene_compute: self.scene.compute_path().map(str::to_owned),
            file_summary,
            file_error,
            export_offer: self.scene.export_offer(),
            export_summary,
            export_error,
        }
    }

    /// The scene's result as GLB ([`scenes::Scene::export_gltf`]).
    pub fn encode_export(&mut self) -> Result<export::EncodedExport, String> {
        self.scene.export_gltf()?.encode()
    }

    /// Exports the scene's result to `path`, or to the offered file name in the working
    /// directory when `path` is empty (native); the outcome shows in the panel and in
    /// [`SinewApp::status`].
    #[cfg(not(target_arch = "wasm32"))]
    pub fn export_to(&mut self, path: &std::path::Path) -> Result<String, String> {
        let result = self.encode_export().and_then(|encoded| {
            let path = if path.as_os_str().is_empty() {
                std::path::PathBuf::from(&encoded.file_name)
            } else {
                path.to_path_buf()
            };
            let summary = export::save(&encoded, &path)?;
            Ok(with_warnings(summary, &encoded.warnings))
        });
        match &result {
            Ok(summary) => log::info!("{summary}"),
            Err(message) => log::warn!("export failed: {message}"),
        }
        self.export_message = Some(result.clone());
        result
    }

    /// Offers the scene's result as a download (browser).
    #[cfg(target_arch = "wasm32")]
    pub fn export_download(&mut self) -> Result<String, String> {
        let result = self.encode_export().and_then(|encoded| {
            let summary = export::download(&encoded)?;
            Ok(with_warnings(summary, &encoded.warnings))
        });
        self.export_message = Some(result.clone());
        result
    }

    fn export_panel(&mut self, ui: &mut egui::Ui) {
        let Some(offer) = self.scene.export_offer() else {
            return;
        };
        ui.separator();
        ui.label("Export");
        ui.small(format!("glTF (GLB) of {offer}"));
        #[cfg(not(target_arch = "wasm32"))]
        {
            ui.add(
                egui::TextEdit::singleline(&mut self.export_path)
                    .hint_text("file.glb (empty: the offered name, here)")
                    .desired_width(190.0),
            );
            if ui.button("Export glTF").clicked() {
                let path = std::path::PathBuf::from(self.export_path.trim());
                let _ = self.export_to(&path);
            }
        }
        #[cfg(target_arch = "wasm32")]
        if ui.button("Export glTF (download)").clicked() {
            let _ = self.export_download();
        }
        match &self.export_message {
            Some(Ok(summary)) => {
                ui.small(summary);
            }
            Some(Err(message)) => {
                ui.colored_label(ui.visuals().error_fg_color, format!("Error: {message}"));
            }
            None => {}
        }
    }

    /// Sends the scene's mesh to the GPU if it changed since the last upload.
    fn upload_mesh_if_changed(&mut self) {
        let Ok(gpu) = &self.gpu else {
            return;
        };
        let current = (self.scene_index, self.scene.mesh_revision());
        if self.uploaded == Some(current) {
            return;
        }
        let mut renderer = gpu.render_state.renderer.write();
        if let Some(viewport) = renderer.callback_resources.get_mut::<ViewportRenderer>() {
            viewport.mesh.upload(
                &gpu.render_state.device,
                &gpu.render_state.queue,
                self.scene.mesh(),
            );
            self.color_staging.clear();
            if let Some(field) = self.scene.scalar_field() {
                field.fill_colors(&mut self.color_staging);
            }
            viewport.upload_vertex_colors(
                &gpu.render_state.device,
                &gpu.render_state.queue,
                &self.color_staging,
            );
            self.uploaded = Some(current);
        }
    }

    /// Points the camera at the scene's mesh.
    fn frame_mesh(&mut self) {
        if let Some((center, radius)) = self.scene.focus() {
            self.camera.frame_sphere(center, radius);
            return;
        }
        if let Some(bounds) = self.scene.mesh().bounds() {
            let center = bounds.center().as_vec3();
            let radius = 0.5 * bounds.diagonal() as f32;
            let model = self.scene.model_matrix();
            self.camera
                .frame_sphere(model.transform_point3(center), radius.max(1e-3));
        }
    }

    fn side_panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("Sinew");
        ui.separator();
        ui.label("Scenes");
        let mut chosen = None;
        for (index, entry) in SCENES.iter().enumerate() {
            if ui
                .selectable_label(index == self.scene_index, entry.name)
                .clicked()
            {
                chosen = Some(index);
            }
        }
        if let Some(index) = chosen.filter(|&index| index != self.scene_index) {
            self.open_scene(index);
        }
        ui.separator();

        ui.strong(self.scene.name());
        self.scene.ui(ui);
        ui.separator();

        egui::CollapsingHeader::new("View")
            .default_open(false)
            .show(ui, |ui| self.view_panel(ui));
        ui.separator();
        self.file_panel(ui);
        self.export_panel(ui);
        ui.separator();
        ui.small(
            "Drag a handle (a square) to move it. Drag elsewhere: orbit. Right- or \
             shift-drag: pan. Scroll: zoom. Double-click: frame.",
        );
    }

    fn view_panel(&mut self, ui: &mut egui::Ui) {
        ui.checkbox(&mut self.view.draw_surface, "Surface");
        ui.checkbox(&mut self.view.draw_wireframe, "Wireframe");
        ui.checkbox(&mut self.view.draw_grid, "Ground grid");
        ui.checkbox(&mut self.view.draw_colors, "Colour map");
        ui.add(
            egui::Slider::new(&mut self.view.light_azimuth_degrees, -180.0..=180.0)
                .text("Light azimuth, deg"),
        );
        ui.add(
            egui::Slider::new(&mut self.view.light_elevation_degrees, -90.0..=90.0)
                .text("Light elevation, deg"),
        );
        ui.add(egui::Slider::new(&mut self.view.ambient, 0.0..=1.0).text("Ambient"));
        ui.horizontal(|ui| {
            ui.color_edit_button_srgba(&mut self.view.surface_color);
            ui.label("Surface colour");
        });
        ui.horizontal(|ui| {
            ui.color_edit_button_srgba(&mut self.view.wire_color);
            ui.label("Wireframe colour");
        });
        ui.horizontal(|ui| {
            ui.color_edit_button_srgba(&mut self.view.background);
            ui.label("Background");
        });
        ui.horizontal(|ui| {
            if ui.button("Frame mesh").clicked() {
                self.reframe = true;
            }
            if ui.button("Reset view").clicked() {
                self.camera = OrbitCamera::default();
                self.view = ViewSettings::default();
                self.reframe = true;
            }
        });
        ui.separator();

        self.file_panel(ui);
        ui.separator();

        ui.strong(self.scene.name());
        self.scene.ui(ui);
        ui.separator();
        ui.small(
            "Drag a handle (a square) to move it. Drag elsewhere: orbit. Right- or \
             shift-drag: pan. Scroll: zoom. Double-click: frame.",
        );
    }

    fn status_line(&self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            match &self.gpu {
                Ok(gpu) => {
                    ui.label(format!("Backend: {}", gpu.backend));
                    ui.separator();
                    if gpu.adapter_name.is_empty() {
                        // Browsers' WebGPU does not name the adapter (fingerprinting).
                        ui.label("Adapter: not named by the browser");
                    } else {
                        ui.label(format!("Adapter: {}", gpu.adapter_name));
                    }
                    ui.separator();
                    ui.label(if gpu.compute_available {
                        "Compute shaders: available"
                    } else {
                        "Compute shaders: not available (CPU solvers only)"
                    });
                }
                Err(_) => {
                    ui.colored_label(ui.visuals().error_fg_color, "No GPU device");
                }
            }
            ui.separator();
            match self.frame_timer.average_seconds {
                Some(seconds) => ui.label(format!("Frame: {:.1} ms", seconds * 1000.0)),
                None => ui.label("Frame: -"),
            };
            ui.separator();
            ui.label(format!(
                "Scene update: {:.2} ms",
                self.scene_step_seconds * 1000.0
            ));
        });
    }

    fn viewport(&mut self, ui: &mut egui::Ui) {
        let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        ui.painter().rect_filled(rect, 0.0, self.view.background);

        if let Err(message) = &self.gpu {
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                message,
                egui::FontId::proportional(16.0),
                ui.visuals().error_fg_color,
            );
            return;
        }

        let shift = ui.input(|input| input.modifiers.shift);
        let delta = response.drag_delta();
        let aspect = rect.width() / rect.height().max(1.0);
        let view_projection = self.camera.view_projection(aspect);
        let size = Vec2::new(rect.width(), rect.height());
        let cursor = response
            .interact_pointer_pos()
            .or(response.hover_pos())
            .map(|p| Vec2::new(p.x - rect.left(), p.y - rect.top()));
        self.handles.clear();
        self.scene.handles(&mut self.handles);
        if response.drag_started_by(PointerButton::Primary)
            && !shift
            && let Some(cursor) = cursor
        {
            let start = cursor - Vec2::new(delta.x, delta.y);
            if let Some(handle) = overlay::pick_nearest(
                view_projection,
                size,
                &self.handles,
                start,
                PICK_RADIUS_PIXELS,
            ) {
                self.dragging = Some((handle, -self.camera.direction_to_eye()));
                self.scene.begin_drag(handle);
            }
        }
        if let Some((handle, normal)) = self.dragging {
            if response.dragged_by(PointerButton::Primary) {
                if let (Some(cursor), Some(&anchor)) = (cursor, self.handles.get(handle))
                    && let Some(world) =
                        overlay::drag_point(view_projection, size, cursor, anchor, normal)
                {
                    self.scene.drag_to(handle, world);
                }
            } else {
                self.dragging = None;
                self.scene.end_drag();
            }
        } else if response.dragged_by(PointerButton::Secondary)
            || response.dragged_by(PointerButton::Middle)
            || (response.dragged_by(PointerButton::Primary) && shift)
        {
            self.camera.pan(delta.x, delta.y, rect.height());
        } else if response.dragged_by(PointerButton::Primary) {
            self.camera.orbit(delta.x, delta.y);
        }
        if response.hovered() {
            let scroll = ui.input(|input| input.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom(scroll);
            }
        }
        if response.double_clicked() {
            self.reframe = true;
        } else if response.clicked()
            && self.scene.wants_vertex_clicks()
            && let Some(cursor) = cursor
        {
            let model = self.scene.model_matrix();
            let world: Vec<Vec3> = self
                .scene
                .mesh()
                .positions()
                .iter()
                .map(|p| model.transform_point3(p.as_vec3()))
                .collect();
            if let Some(vertex) =
                overlay::pick_nearest(view_projection, size, &world, cursor, PICK_RADIUS_PIXELS)
            {
                self.scene.click_vertex(vertex);
            }
        }
        if self.reframe {
            self.frame_mesh();
            self.reframe = false;
        }

        let params = ViewParameters {
            view_projection: self.camera.view_projection(aspect),
            model: self.scene.model_matrix(),
            eye: self.camera.eye(),
            light_direction: self.view.light_direction(),
            ambient: self.view.ambient,
            base_color: linear_rgb(self.view.surface_color),
            specular: 0.35,
            wire_color: linear_rgb(self.view.wire_color),
        };
        let overlay = Arc::new(self.build_overlay(rect));
        let colored = self.view.draw_colors && self.scene.scalar_field().is_some();
        ui.painter().add(egui_wgpu::Callback::new_paint_callback(
            rect,
            ViewportPaint {
                params,
                draw_surface: self.view.draw_surface,
                draw_wireframe: self.view.draw_wireframe,
                colored,
                overlay,
                vertices: self.scene.gpu_vertices(),
            },
        ));
        if colored && let Some(field) = self.scene.scalar_field() {
            draw_legend(ui.painter(), rect, field);
        }
    }

    /// The scene's overlay plus the ground grid and the handles, as one vertex list.
    fn build_overlay(&mut self, rect: egui::Rect) -> OverlayDraw {
        self.overlay.clear();
        if self.view.draw_grid && self.scene.show_ground() {
            let focus = self
                .scene
                .focus()
                .map(|(c, r)| (c - Vec3::splat(r), c + Vec3::splat(r)));
            let bounds = self
                .scene
                .mesh()
                .bounds()
                .map(|b| (b.min.as_vec3(), b.max.as_vec3()));
            if let Some((lo, hi)) = focus.or(bounds) {
                let model = if focus.is_some() {
                    glam::Mat4::IDENTITY
                } else {
                    self.scene.model_matrix()
                };
                let corners = [
                    lo,
                    hi,
                    Vec3::new(lo.x, lo.y, hi.z),
                    Vec3::new(hi.x, lo.y, lo.z),
                ];
                let floor = corners
                    .iter()
                    .map(|&c| model.transform_point3(c).y)
                    .fold(f32::INFINITY, f32::min);
                let extent = (hi - lo).length().max(1e-3);
                let spacing = overlay::grid_spacing(extent);
                let center = model.transform_point3(0.5 * (lo + hi));
                let snap = |x: f32| (x / spacing).round() * spacing;
                let cells = ((2.0 * extent / spacing).ceil() as u32).clamp(4, 80) & !1;
                self.overlay.ground_grid(
                    Vec2::new(snap(center.x), snap(center.z)),
                    floor - 0.02 * extent,
                    cells,
                    spacing,
                );
            }
        }
        self.scene.overlay(&mut self.overlay);
        for (index, &handle) in self.handles.iter().enumerate() {
            let active = self.dragging.is_some_and(|(h, _)| h == index);
            let color = if active {
                Vec3::new(1.0, 0.95, 0.2)
            } else {
                Vec3::new(0.95, 0.25, 0.6)
            };
            self.overlay
                .point(handle, color, if active { 13.0 } else { 10.0 });
        }
        let mut draw = OverlayDraw::default();
        draw.vertices.extend_from_slice(&self.overlay.lines);
        let lines_end = draw.vertices.len() as u32;
        draw.vertices.extend_from_slice(&self.overlay.lines_on_top);
        let top_end = draw.vertices.len() as u32;
        let (right, up) = self.camera.screen_axes();
        let pixel_scale = 2.0 * (0.5 * self.camera.vertical_fov).tan() / rect.height().max(1.0);
        overlay::point_sprites(
            &self.overlay.points,
            right,
            up,
            self.camera.eye(),
            pixel_scale,
            &mut draw.vertices,
        );
        let sprites_end = draw.vertices.len() as u32;
        draw.lines = 0..lines_end;
        draw.lines_on_top = lines_end..top_end;
        draw.sprites = top_end..sprites_end;
        draw
    }
}

impl eframe::App for SinewApp {
    /// Writes `--status` (native).
    #[cfg(not(target_arch = "wasm32"))]
    fn on_exit(&mut self) {
        if let Some(path) = &self.status_path {
            let written = serde_json::to_string_pretty(&self.status())
                .map_err(|e| e.to_string())
                .and_then(|json| std::fs::write(path, json).map_err(|e| e.to_string()));
            if let Err(error) = written {
                log::error!("could not write the status {}: {error}", path.display());
            }
        }
    }

    /// Lets the web handle reach the app (`eframe::WebRunner::app_mut`).
    #[cfg(target_arch = "wasm32")]
    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        Some(self)
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        #[cfg(not(target_arch = "wasm32"))]
        if let Some(mut automation) = self.automation.take() {
            if let Some(path) = automation.export_path().map(std::path::Path::to_path_buf) {
                if automation.is_first_frame() {
                    self.scene.start_recording();
                }
                if automation.is_last_frame()
                    && let Err(message) = self.export_to(&path)
                {
                    automation.fail(ui.ctx(), message);
                }
            }
            automation.on_frame(ui.ctx());
            self.automation = Some(automation);
        }

        self.take_dropped_files(ui.ctx());
        let dt = ui.input(|input| input.unstable_dt);
        self.frame_timer.record(dt);
        let duration = self.scene.duration();
        let step = self
            .timeline
            .advance(dt.clamp(0.0, MAX_SCENE_STEP), duration);
        let started = web_time_now();
        if duration.is_some() {
            self.scene.seek(self.timeline.time);
        }
        self.scene.step(step.clamp(0.0, MAX_SCENE_STEP));
        self.scene_step_seconds = elapsed_seconds(started);
        self.upload_mesh_if_changed();

        egui::Panel::bottom("sinew_status").show(ui, |ui| self.status_line(ui));
        egui::Panel::bottom("sinew_timeline").show(ui, |ui| {
            if self.timeline.ui(ui, duration) && duration.is_some() {
                self.scene.seek(self.timeline.time);
                self.upload_mesh_if_changed();
            }
        });
        egui::Panel::left("sinew_controls")
            .default_size(250.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui));
            });
        egui::CentralPanel::no_frame().show(ui, |ui| self.viewport(ui));

        self.scene_frames += 1;
        // Scenes animate and the frame time should stay current: keep drawing.
        ui.ctx().request_repaint();
    }
}

/// `summary`, followed by the writer's warnings, if any.
fn with_warnings(summary: String, warnings: &[String]) -> String {
    if warnings.is_empty() {
        summary
    } else {
        format!("{summary} (warnings: {})", warnings.join("; "))
    }
}

/// A clock for timing the scene update (the browser's `performance.now()` on the web,
/// where `std::time::Instant` is unavailable).
#[cfg(not(target_arch = "wasm32"))]
pub(crate) fn web_time_now() -> std::time::Instant {
    std::time::Instant::now()
}

#[cfg(not(target_arch = "wasm32"))]
pub(crate) fn elapsed_seconds(start: std::time::Instant) -> f32 {
    start.elapsed().as_secs_f32()
}

#[cfg(target_arch = "wasm32")]
pub(crate) fn web_time_now() -> f64 {
    web_sys::window()
        .and_then(|window| window.performance())
        .map_or(0.0, |performance| performance.now())
}

#[cfg(target_arch = "wasm32")]
pub(crate) fn elapsed_seconds(start: f64) -> f32 {
    ((web_time_now() - start) / 1000.0) as f32
}

/// Draws the colour scale of `field` at the right edge of the viewport `rect`.
fn draw_legend(painter: &egui::Painter, rect: egui::Rect, field: &ScalarField) {
    let bar = egui::Rect::from_min_size(
        egui::pos2(rect.right() - 46.0, rect.top() + 40.0),
        egui::vec2(16.0, (rect.height() - 100.0).clamp(40.0, 260.0)),
    );
    let steps = 32;
    for k in 0..steps {
        let t0 = k as f32 / steps as f32;
        let t1 = (k + 1) as f32 / steps as f32;
        let c = overlay::colormap(0.5 * (t0 + t1));
        let color = Color32::from(egui::Rgba::from_rgb(c.x, c.y, c.z));
        let slice = egui::Rect::from_min_max(
            egui::pos2(bar.left(), bar.bottom() - t1 * bar.height()),
            egui::pos2(bar.right(), bar.bottom() - t0 * bar.height()),
        );
        painter.rect_filled(slice, 0.0, color);
    }
    let text = Color32::from_gray(225);
    let font = egui::FontId::proportional(12.0);
    painter.text(
        egui::pos2(bar.left() - 4.0, bar.top()),
        egui::Align2::RIGHT_TOP,
        format!("{:.3}", field.max),
        font.clone(),
        text,
    );
    painter.text(
        egui::pos2(bar.left() - 4.0, bar.bottom()),
        egui::Align2::RIGHT_BOTTOM,
        format!("{:.3}", field.min),
        font.clone(),
        text,
    );
    painter.text(
        egui::pos2(bar.right(), bar.top() - 6.0),
        egui::Align2::RIGHT_BOTTOM,
        &field.label,
        font,
        text,
    );
}

/// The browser entry point (wasm32 only).
#[cfg(target_arch = "wasm32")]
pub mod web {
    use wasm_bindgen::JsCast;
    use wasm_bindgen::prelude::*;

    use crate::render::DEPTH_BUFFER_BITS;
    use crate::scenes::{SCENES, find_scene};
    use crate::{SinewApp, StartupOptions};

    /// A running app in a canvas: the page (and the browser test) drives it through this
    /// handle.
    #[wasm_bindgen]
    pub struct WebHandle {
        runner: eframe::WebRunner,
    }

    #[wasm_bindgen]
    impl WebHandle {
        /// Stops the app and releases the canvas.
        pub fn destroy(&self) {
            self.runner.destroy();
        }

        /// Whether the app has panicked (details are in the browser console).
        pub fn has_panicked(&self) -> bool {
            self.runner.has_panicked()
        }

        /// The app's state as JSON (`AppStatus`): scene, frames drawn in it, backend,
        /// compute, frame time, the last file message. `null` while the app is busy
        /// or has panicked.
        pub fn status(&self) -> Option<String> {
            let app = self.runner.app_mut::<SinewApp>()?;
            serde_json::to_string(&app.status()).ok()
        }

        /// The names of every scene, in the side panel's order.
        pub fn scene_names(&self) -> Vec<String> {
            SCENES.iter().map(|entry| entry.name.to_owned()).collect()
        }

        /// Switches to the scene called `name`; an error names the scenes there are.
        pub fn set_scene(&self, name: &str) -> Result<(), JsValue> {
            let mut app = self
                .runner
                .app_mut::<SinewApp>()
                .ok_or_else(|| JsValue::from_str("the app is not running"))?;
            app.open_scene_named(name)
                .map_err(|e| JsValue::from_str(&e))
        }

        /// Opens a file's bytes as if it had been dropped on the canvas (the page's file
        /// input calls this). Whether it opened shows in the side panel and in
        /// [`WebHandle::status`]; a bad file never stops the app.
        pub fn open_file(&self, name: &str, bytes: &[u8]) -> Result<(), JsValue> {
            let mut app = self
                .runner
                .app_mut::<SinewApp>()
                .ok_or_else(|| JsValue::from_str("the app is not running"))?;
            app.open_file_bytes(name, bytes);
            Ok(())
        }

        /// The open scene's result as GLB bytes, as "Export glTF" would write it (the
        /// browser test checks them); an error says why there is nothing to export.
        pub fn export_gltf(&self) -> Result<Vec<u8>, JsValue> {
            let mut app = self
                .runner
                .app_mut::<SinewApp>()
                .ok_or_else(|| JsValue::from_str("the app is not running"))?;
            app.encode_export()
                .map(|encoded| encoded.bytes)
                .map_err(|e| JsValue::from_str(&e))
        }

        /// Presses "Export glTF": the browser downloads the scene's result.
        pub fn download_gltf(&self) -> Result<String, JsValue> {
            let mut app = self
                .runner
                .app_mut::<SinewApp>()
                .ok_or_else(|| JsValue::from_str("the app is not running"))?;
            app.export_download().map_err(|e| JsValue::from_str(&e))
        }

        /// Starts recording the open scene for the export (simulations); returns
        /// whether the scene records.
        pub fn start_recording(&self) -> Result<bool, JsValue> {
            let mut app = self
                .runner
                .app_mut::<SinewApp>()
                .ok_or_else(|| JsValue::from_str("the app is not running"))?;
            Ok(app.scene.start_recording())
        }
    }

    /// Starts the app in the `<canvas>` with id `canvas_id`, on the scene called `scene`
    /// (the first scene when `None`). WebGPU is used where the browser has it, WebGL2
    /// otherwise (then without compute shaders).
    #[wasm_bindgen]
    pub async fn start(canvas_id: String, scene: Option<String>) -> Result<WebHandle, JsValue> {
        // A second start on the same page keeps the first logger.
        let _ = eframe::WebLogger::init(log::LevelFilter::Info);
        let document = web_sys::window()
            .and_then(|window| window.document())
            .ok_or_else(|| JsValue::from_str("no document to draw in"))?;
        let canvas = document
            .get_element_by_id(&canvas_id)
            .ok_or_else(|| JsValue::from_str(&format!("no element with id {canvas_id:?}")))?
            .dyn_into::<web_sys::HtmlCanvasElement>()
            .map_err(|_| JsValue::from_str(&format!("element {canvas_id:?} is not a <canvas>")))?;
        let mut startup = StartupOptions::default();
        if let Some(name) = scene.as_deref().filter(|name| !name.is_empty()) {
            startup.scene_index = find_scene(name)
                .ok_or_else(|| JsValue::from_str(&format!("no scene is called {name:?}")))?;
        }
        let options = eframe::WebOptions {
            depth_buffer: DEPTH_BUFFER_BITS,
            ..Default::default()
        };
        let runner = eframe::WebRunner::new();
        runner
            .start(
                canvas,
                options,
                Box::new(move |cc| Ok(Box::new(SinewApp::new(cc, startup)))),
            )
            .await?;
        Ok(WebHandle { runner })
    }

    /// Asks the page to show its file chooser (the `<input type="file">` with id
    /// `sinew_file`); the page hands the chosen file to [`WebHandle::open_file`].
    pub fn choose_file() -> Result<(), String> {
        let input = web_sys::window()
            .and_then(|window| window.document())
            .and_then(|document| document.get_element_by_id("sinew_file"))
            .ok_or("the page has no file input (id sinew_file)")?;
        let input = input
            .dyn_into::<web_sys::HtmlElement>()
            .map_err(|_| "sinew_file is not an input element".to_owned())?;
        input.click();
        Ok(())
    }
}
