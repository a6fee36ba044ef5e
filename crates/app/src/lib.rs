//! # sinew-app
//!
//! The Sinew viewer: an eframe app with a scene list and controls on the left, a status
//! line at the bottom and a 3D viewport drawn with wgpu inside egui's render pass.
//! It runs natively (`src/main.rs`) and in the browser (`web::start`, wasm32 only).
//!
//! - [`render`]: orbit camera, meshes on the GPU, the viewport paint callback.
//! - [`scenes`]: the [`scenes::Scene`] trait and one file a scene.
//! - [`cli`]: the native command line.
//! - [`fonts`]: fonts registered by hand (eframe runs without default features).

#![warn(missing_docs)]

#[cfg(not(target_arch = "wasm32"))]
pub mod automation;
pub mod cli;
pub mod fonts;
#[cfg(not(target_arch = "wasm32"))]
pub mod logging;
pub mod render;
pub mod scenes;

use egui::{Color32, PointerButton, Sense};
use glam::Vec3;

pub use cli::StartupOptions;
use render::{OrbitCamera, ViewParameters, ViewportPaint, ViewportRenderer};
use scenes::{SCENES, Scene};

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
}

/// Viewport settings that do not belong to a scene.
#[derive(Clone, Debug, PartialEq)]
struct ViewSettings {
    draw_surface: bool,
    draw_wireframe: bool,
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
    #[cfg(not(target_arch = "wasm32"))]
    automation: Option<automation::Automation>,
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
        SinewApp {
            scene_index,
            scene: (SCENES[scene_index].create)(),
            camera: OrbitCamera::default(),
            view: ViewSettings::default(),
            gpu,
            uploaded: None,
            reframe: true,
            frame_timer: FrameTimer::default(),
            #[cfg(not(target_arch = "wasm32"))]
            automation: None,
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
        GpuSummary {
            render_state: render_state.clone(),
            backend: info.backend.to_string(),
            adapter_name: info.name,
            compute_available: render_state
                .device
                .limits()
                .max_compute_invocations_per_workgroup
                > 0,
        }
    }

    /// Switches to scene `index` of [`SCENES`].
    fn open_scene(&mut self, index: usize) {
        if let Some(entry) = SCENES.get(index) {
            self.scene_index = index;
            self.scene = (entry.create)();
            self.uploaded = None;
            self.reframe = true;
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
            self.uploaded = Some(current);
        }
    }

    /// Points the camera at the scene's mesh.
    fn frame_mesh(&mut self) {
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

        ui.label("View");
        ui.checkbox(&mut self.view.draw_surface, "Surface");
        ui.checkbox(&mut self.view.draw_wireframe, "Wireframe");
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

        ui.label(self.scene.name());
        self.scene.ui(ui);
        ui.separator();
        ui.small("Drag: orbit. Right- or shift-drag: pan. Scroll: zoom. Double-click: frame.");
    }

    fn status_line(&self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            match &self.gpu {
                Ok(gpu) => {
                    ui.label(format!("Backend: {}", gpu.backend));
                    ui.separator();
                    ui.label(format!("Adapter: {}", gpu.adapter_name));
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
        if response.dragged_by(PointerButton::Secondary)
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
        }
        if self.reframe {
            self.frame_mesh();
            self.reframe = false;
        }

        let aspect = rect.width() / rect.height().max(1.0);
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
        ui.painter().add(egui_wgpu::Callback::new_paint_callback(
            rect,
            ViewportPaint {
                params,
                draw_surface: self.view.draw_surface,
                draw_wireframe: self.view.draw_wireframe,
            },
        ));
    }
}

impl eframe::App for SinewApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        #[cfg(not(target_arch = "wasm32"))]
        if let Some(automation) = &mut self.automation {
            automation.on_frame(ui.ctx());
        }

        let dt = ui.input(|input| input.unstable_dt);
        self.frame_timer.record(dt);
        self.scene.step(dt.clamp(0.0, MAX_SCENE_STEP));
        self.upload_mesh_if_changed();

        egui::Panel::bottom("sinew_status").show(ui, |ui| self.status_line(ui));
        egui::Panel::left("sinew_controls")
            .default_size(250.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui));
            });
        egui::CentralPanel::no_frame().show(ui, |ui| self.viewport(ui));

        // Scenes animate and the frame time should stay current: keep drawing.
        ui.ctx().request_repaint();
    }
}

/// The browser entry point (wasm32 only).
#[cfg(target_arch = "wasm32")]
pub mod web {
    use wasm_bindgen::JsCast;
    use wasm_bindgen::prelude::*;

    use crate::render::DEPTH_BUFFER_BITS;
    use crate::{SinewApp, StartupOptions};

    /// A running app in a canvas; keep it to be able to stop it.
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
    }

    /// Starts the app in the `<canvas>` with id `canvas_id`. WebGPU is used where the
    /// browser has it, WebGL2 otherwise (then without compute shaders).
    #[wasm_bindgen]
    pub async fn start(canvas_id: String) -> Result<WebHandle, JsValue> {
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
        let options = eframe::WebOptions {
            depth_buffer: DEPTH_BUFFER_BITS,
            ..Default::default()
        };
        let runner = eframe::WebRunner::new();
        runner
            .start(
                canvas,
                options,
                Box::new(|cc| Ok(Box::new(SinewApp::new(cc, StartupOptions::default())))),
            )
            .await?;
        Ok(WebHandle { runner })
    }
}
