//! "Mass-spring: cloth & rope": a cloth pinned at two corners falling onto a sphere, or a
//! rope pinned at one end, above a ground plane, with the integrator, the time step and
//! the substeps chosen in the panel and a live energy plot. The pins are handles: drag
//! them and the cloth or rope follows. Explicit schemes blow up past their critical time
//! step (about `2 sqrt(m / k)`); the blow-up is caught, shown and the simulation stops
//! until reset, so the app never crashes on it.
//!
//! When the app's wgpu device has compute shaders (native, or WebGPU in the browser) and
//! the integrator is XPBD, the cloth or rope steps on that device with the solver's XPBD
//! kernels (`xpbd_cloth.wgsl`: the sphere, the ground and the dragged pins run there
//! too), the
//! cloth's drawable vertices (positions and normals) are written on the device by
//! `particle_surface.wgsl` into the buffer the viewport draws, and the state comes back
//! to the CPU only asynchronously, a frame or more late, for the energy plot and the
//! rope's overlay. Other integrators have no GPU kernel: they run on the CPU, and the
//! panel says so.
//!
//! "Record" keeps the particles of every simulator step (on the GPU, of every readback)
//! for "Export glTF", which writes them as a vertex animation at the simulated times:
//! the cloth's own triangles, or a tube around the rope.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use egui_plot::{Legend, Line};
use glam::{DVec3, Vec3, Vec4};
use sinew_geometry::TriMesh;
use sinew_geometry::generate::{grid, tube_positions, tube_triangles, uv_sphere};
use sinew_solver::gpu::GpuContext;
use sinew_solver::gpu::readback::AsyncReadback;
use sinew_solver::gpu::springs::{GpuHandleTarget, XpbdCloth, XpbdClothGpu};
use sinew_solver::gpu::surface::{ParticleSurface, ParticleSurfaceGpu};
use sinew_solver::sim::{
    ClothParams, Collider, HandleTarget, MassSpringIntegrator, MassSpringSimulation,
    MassSpringStepOptions, MassSpringSystem, Shape, cloth_grid, grid_corner, rope,
};

use super::{Overlay, Scene, side_plot};
use crate::export::{GltfExport, Recorder};
use crate::render::GpuVertices;
use crate::render::mesh_buffers::{MeshVertex, fill_mesh_vertices};

/// The panel's line while the GPU simulates.
pub const GPU_STATUS: &str =
    "GPU compute on the app's device (XPBD kernel), drawn from the compute buffer";

/// Whether a simulation runs on the GPU: `Ok(())`, or why it runs on the CPU.
pub fn gpu_choice(
    has_compute: bool,
    use_gpu: bool,
    integrator: MassSpringIntegrator,
) -> Result<(), String> {
    if !has_compute {
        return Err("the app's device has no compute shaders (WebGL2?)".to_owned());
    }
    if !use_gpu {
        return Err("GPU simulation is switched off".to_owned());
    }
    if integrator != MassSpringIntegrator::Xpbd {
        return Err(format!(
            "the GPU kernel is XPBD; {} runs on the CPU only",
            integrator.name()
        ));
    }
    Ok(())
}

/// The simulation resident on the app's device.
struct GpuSimulation {
    /// The f32 model (kept for the handle targets of moving handles).
    model: XpbdCloth,
    cloth: XpbdClothGpu,
    /// The handle targets the device holds (a new submission starts when they change).
    written_handles: Vec<GpuHandleTarget>,
    /// Simulated time on the GPU (s).
    time: f64,
    /// The cloth's drawable vertices: the kernel and the buffer it writes (cloth
    /// particles first, then the sphere's vertices, written once).
    surface: Option<(ParticleSurfaceGpu, wgpu::Buffer, u32)>,
    revision: u64,
    /// Positions then velocities, read back without blocking.
    readback: AsyncReadback,
    /// Host copy of the last readback, allocated once.
    read: Vec<Vec4>,
}

impl GpuSimulation {
    /// Uploads `system` (XPBD with `settings`) and, for a cloth, makes the draw buffer
    /// from `mesh` (cloth particles first).
    fn new(
        ctx: &GpuContext,
        system: &MassSpringSystem,
        settings: &MassSpringStepOptions,
        cloth_surface: Option<(&[[u32; 3]], &TriMesh)>,
    ) -> sinew_solver::Result<Self> {
        let model = XpbdCloth::new(system, settings.h(), settings.iterations)?;
        let cloth = XpbdClothGpu::new(ctx, &model)?;
        let n = system.len();
        let surface = match cloth_surface {
            Some((triangles, mesh)) if mesh.vertex_count() >= n => {
                let surface_model = ParticleSurface::new(n, triangles)?;
                let mut vertices: Vec<MeshVertex> = Vec::new();
                fill_mesh_vertices(mesh, &mut vertices);
                let draw = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("mass-spring draw vertices"),
                    size: (vertices.len() * std::mem::size_of::<MeshVertex>()) as u64,
                    usage: wgpu::BufferUsages::VERTEX
                        | wgpu::BufferUsages::STORAGE
                        | wgpu::BufferUsages::COPY_DST
                        | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                });
                ctx.queue
                    .write_buffer(&draw, 0, bytemuck::cast_slice(&vertices));
                let kernel =
                    ParticleSurfaceGpu::new(ctx, &surface_model, cloth.position_buffer(), &draw)?;
                Some((kernel, draw, vertices.len() as u32))
            }
            _ => None,
        };
        let bytes = 2 * n as u64 * 16;
        Ok(GpuSimulation {
            written_handles: model.handles.clone(),
            model,
            cloth,
            time: 0.0,
            surface,
            revision: 0,
            readback: AsyncReadback::new(ctx, "mass-spring readback", bytes)?,
            read: vec![Vec4::ZERO; 2 * n],
        })
    }

    /// Records and submits `steps` steps of `settings.substeps` substeps, the surface
    /// pass and, when none is in flight, a readback of the state. Never waits.
    ///
    /// Handle targets are evaluated at the end of each substep, as the CPU simulator
    /// does; when they differ from what the device holds, the substeps recorded so far
    /// are submitted and the new targets written (a write applies before the next
    /// submission), so a dragged pin costs one more submission per frame and still
    /// handles only substep by substep.
    fn advance(
        &mut self,
        ctx: &GpuContext,
        system: &MassSpringSystem,
        settings: &MassSpringStepOptions,
        steps: usize,
    ) -> sinew_solver::Result<()> {
        let substeps = steps * settings.substeps;
        let h = settings.h();
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("mass-spring scene"),
            });
        let mut recorded = 0;
        for _ in 0..substeps {
            self.time += h;
            self.model.set_handle_targets(system, self.time)?;
            if self.model.handles != self.written_handles {
                if recorded > 0 {
                    self.cloth.dispatch(&mut encoder, recorded);
                    ctx.queue.submit([encoder.finish()]);
                    encoder = ctx
                        .device
                        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                            label: Some("mass-spring scene"),
                        });
                    recorded = 0;
                }
                self.cloth.write_handles(ctx, &self.model)?;
                self.written_handles.copy_from_slice(&self.model.handles);
            }
            recorded += 1;
        }
        self.cloth.dispatch(&mut encoder, recorded);
        if let Some((kernel, _, _)) = &self.surface {
            kernel.dispatch(&mut encoder);
        }
        let bytes = self.read.len() as u64 / 2 * 16;
        let reading = self.readback.record(
            &mut encoder,
            &[
                (self.cloth.position_buffer(), bytes),
                (self.cloth.velocity_buffer(), bytes),
            ],
        )?;
        ctx.queue.submit([encoder.finish()]);
        if reading {
            self.readback.submitted();
        }
        self.revision += 1;
        Ok(())
    }

    /// Copies a finished readback into `system`'s state (f64); true when one arrived.
    fn poll(
        &mut self,
        ctx: &GpuContext,
        system: &mut MassSpringSystem,
    ) -> sinew_solver::Result<bool> {
        if !self
            .readback
            .poll(ctx, bytemuck::cast_slice_mut(&mut self.read))?
        {
            return Ok(false);
        }
        let n = system.len();
        let p = &mut system.particles;
        for (out, v) in p.pos.iter_mut().zip(&self.read[..n]) {
            *out = v.truncate().as_dvec3();
        }
        for (out, v) in p.vel.iter_mut().zip(&self.read[n..]) {
            *out = v.truncate().as_dvec3();
        }
        Ok(true)
    }
}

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
    integrator: MassSpringIntegrator,
    dt: f64,
    substeps: usize,
    iterations: usize,
    sim: Option<MassSpringSimulation>,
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
    /// The app's device, when it has compute shaders.
    gpu_ctx: Option<GpuContext>,
    /// The simulation on that device (XPBD with the GPU switched on).
    gpu: Option<GpuSimulation>,
    /// The user's choice (checkbox).
    use_gpu: bool,
    /// Where the simulation runs, and why not on the GPU when it does not.
    gpu_status: String,
    /// Where each pin (handle) is held, shared with the system's handle targets (the
    /// user drags them).
    pin_targets: Vec<Arc<Mutex<DVec3>>>,
    /// Frames kept for the glTF export.
    recorder: Recorder,
    /// The exported vertices of the frame being recorded (reused).
    tube: Vec<Vec3>,
    /// The rope's particles of that frame, in f32 (reused).
    rope_points: Vec<Vec3>,
}

/// Radius (m) and sides of the tube the rope is exported as.
const ROPE_TUBE_RADIUS: f32 = 0.012;
const ROPE_TUBE_SIDES: usize = 8;

/// The value behind a pin target (a poisoned lock still holds the last value).
fn read_target(target: &Mutex<DVec3>) -> DVec3 {
    match target.lock() {
        Ok(value) => *value,
        Err(poisoned) => *poisoned.into_inner(),
    }
}

/// Height of the ground plane (m): where the app draws the grid under this scene.
pub const GROUND_Y: f64 = -0.96;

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
            integrator: MassSpringIntegrator::Xpbd,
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
            gpu_ctx: None,
            gpu: None,
            use_gpu: true,
            gpu_status: String::new(),
            pin_targets: Vec::new(),
            recorder: Recorder::default(),
            tube: Vec::new(),
            rope_points: Vec::new(),
        };
        scene.reset();
        scene
    }

    /// The system of the current setup with its pins as handles held at
    /// [`MassSpringScene::pin_targets`] (their starting places when there are none yet).
    fn build_system(&self) -> sinew_solver::Result<MassSpringSystem> {
        let (mut system, pins) = self.build_unpinned()?;
        for (k, &particle) in pins.iter().enumerate() {
            let target = match self.pin_targets.get(k) {
                Some(shared) => {
                    let shared = Arc::clone(shared);
                    HandleTarget::Function(Box::new(move |_| read_target(&shared)))
                }
                None => HandleTarget::Fixed(system.particles.pos[particle]),
            };
            system.add_handle(particle, target)?;
        }
        Ok(system)
    }

    /// The system of the current setup with its colliders, and the particles to pin.
    fn build_unpinned(&self) -> sinew_solver::Result<(MassSpringSystem, Vec<usize>)> {
        let ground = Collider::new(Shape::Plane {
            point: DVec3::new(0.0, GROUND_Y, 0.0),
            normal: DVec3::Y,
        })?
        .with_material(0.0, 0.6)?;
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
                let pins = ["top-left", "top-right"]
                    .map(|corner| grid_corner(corner, n, n).unwrap_or(0))
                    .to_vec();
                cloth.environment.drag = 0.001;
                cloth.colliders.push(
                    Collider::new(Shape::Sphere {
                        center: SPHERE_CENTER,
                        radius: SPHERE_RADIUS,
                    })?
                    .with_material(0.0, 0.3)?,
                );
                cloth.colliders.push(ground);
                Ok((cloth, pins))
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
                rope.colliders.push(ground);
                Ok((rope, vec![0]))
            }
        }
    }

    /// Rebuilds the system and the simulator with the current settings.
    pub fn reset(&mut self) {
        self.recorder.clear();
        self.blow_up = None;
        self.energy.clear();
        self.pending = 0.0;
        // The pins start where the setup puts them.
        self.pin_targets = match self.build_unpinned() {
            Ok((system, pins)) => pins
                .iter()
                .map(|&p| Arc::new(Mutex::new(system.particles.pos[p])))
                .collect(),
            Err(_) => Vec::new(),
        };
        let settings = MassSpringStepOptions {
            dt: self.dt,
            substeps: self.substeps,
            iterations: self.iterations,
            ..MassSpringStepOptions::default()
        };
        match self
            .build_system()
            .and_then(|system| MassSpringSimulation::new(system, self.integrator, settings))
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
        self.build_gpu();
    }

    /// Where the simulation runs with the current settings: `Ok(())` for the GPU, or
    /// the reason it runs on the CPU.
    pub fn gpu_choice(&self) -> Result<(), String> {
        gpu_choice(self.gpu_ctx.is_some(), self.use_gpu, self.integrator)
    }

    /// Uploads the freshly reset system to the GPU when [`MassSpringScene::gpu_choice`]
    /// allows, and sets the status line.
    fn build_gpu(&mut self) {
        self.gpu = None;
        if let Err(reason) = self.gpu_choice() {
            self.gpu_status = format!("CPU: {reason}");
            return;
        }
        let (Some(ctx), Some(sim)) = (&self.gpu_ctx, &self.sim) else {
            self.gpu_status = "CPU: no system to simulate".to_owned();
            return;
        };
        let surface = (self.setup == SpringSetup::Cloth)
            .then_some((self.cloth_triangles.as_slice(), &self.mesh));
        match GpuSimulation::new(ctx, &sim.system, sim.options(), surface) {
            Ok(gpu) => {
                self.gpu = Some(gpu);
                self.gpu_status = GPU_STATUS.to_owned();
            }
            Err(error) => self.gpu_status = format!("CPU: the GPU setup failed ({error})"),
        }
    }

    /// Whether the simulation runs on the GPU.
    pub fn on_gpu(&self) -> bool {
        self.gpu.is_some()
    }

    /// Where the simulation runs (the panel's line).
    pub fn compute_path(&self) -> &str {
        &self.gpu_status
    }

    /// Takes a finished GPU readback into the CPU mirror of the state and records its
    /// energy (a frame or more late). Never waits.
    pub fn poll_gpu(&mut self) {
        let (Some(ctx), Some(gpu), Some(sim)) = (&self.gpu_ctx, &mut self.gpu, &mut self.sim)
        else {
            return;
        };
        match gpu.poll(ctx, &mut sim.system) {
            Ok(true) => {
                if !sim.system.particles.is_finite() {
                    self.blow_up = Some(format!(
                        "the GPU state became non-finite by t = {:.3} s",
                        gpu.time
                    ));
                    return;
                }
                let e = sim.system.energy();
                if self.energy.len() == ENERGY_HISTORY {
                    self.energy.pop_front();
                }
                self.energy.push_back([e.kinetic, e.potential, e.total]);
                let time = gpu.time;
                self.capture(time);
            }
            Ok(false) => {}
            Err(error) => self.blow_up = Some(format!("GPU readback: {error}")),
        }
    }

    /// `steps` simulator steps, on the GPU when it runs there (one submission, nothing
    /// waits) or on the CPU.
    pub fn advance(&mut self, steps: usize) {
        if steps == 0 || self.blow_up.is_some() {
            return;
        }
        if let (Some(ctx), Some(gpu), Some(sim)) = (&self.gpu_ctx, &mut self.gpu, &self.sim) {
            if let Err(error) = gpu.advance(ctx, &sim.system, sim.options(), steps) {
                self.blow_up = Some(format!("GPU step: {error}"));
            }
            return;
        }
        for _ in 0..steps {
            self.step_once();
        }
        self.update_mesh();
    }

    /// One CPU simulator step; a blow-up stops the simulation and is reported.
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
                self.capture(report.time);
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

    /// Starts recording at the current state.
    pub fn record(&mut self) {
        let time = self.sim.as_ref().map_or(0.0, MassSpringSimulation::time);
        self.fill_frame();
        let frame = std::mem::take(&mut self.tube);
        self.recorder.start(time, frame.iter().copied());
        self.tube = frame;
    }

    /// The recorded frames.
    pub fn recorder(&self) -> &Recorder {
        &self.recorder
    }

    /// Keeps the state at simulated time `time`, while recording.
    fn capture(&mut self, time: f64) {
        if !self.recorder.is_recording() {
            return;
        }
        self.fill_frame();
        self.recorder.capture(time, self.tube.iter().copied());
    }

    /// The exported vertices of the current state into `self.tube`: the particles of
    /// the cloth, or the tube around the rope.
    fn fill_frame(&mut self) {
        let Some(sim) = &self.sim else {
            self.tube.clear();
            return;
        };
        let pos = &sim.system.particles.pos;
        match self.setup {
            SpringSetup::Cloth => {
                self.tube.clear();
                self.tube.extend(pos.iter().map(|p| p.as_vec3()));
            }
            SpringSetup::Rope => {
                // The particles in chain order (the rope's springs join i and i + 1).
                self.rope_points.clear();
                self.rope_points.extend(pos.iter().map(|p| p.as_vec3()));
                tube_positions(
                    &self.rope_points,
                    ROPE_TUBE_RADIUS,
                    ROPE_TUBE_SIDES,
                    &mut self.tube,
                );
            }
        }
    }

    /// The triangles of the exported mesh (see [`MassSpringScene::fill_frame`]).
    fn export_triangles(&self) -> Vec<[u32; 3]> {
        match self.setup {
            SpringSetup::Cloth => self.cloth_triangles.clone(),
            SpringSetup::Rope => {
                let n = self.sim.as_ref().map_or(0, |sim| sim.system.len());
                tube_triangles(n, ROPE_TUBE_SIDES)
            }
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

    /// Kinetic, potential and total energy of the last [`ENERGY_HISTORY`] steps (the
    /// solver's [`MassSpringSystem::energy`] of each step).
    fn energy_plot(&self, ui: &mut egui::Ui) {
        let colors = [
            egui::Color32::from_rgb(240, 120, 90),
            egui::Color32::from_rgb(110, 160, 240),
            egui::Color32::from_rgb(230, 230, 230),
        ];
        side_plot("mass_spring_energy", 130.0)
            .x_axis_label(format!("step (the last {ENERGY_HISTORY})"))
            .y_axis_label("energy, J")
            .include_x(0.0)
            .include_x((ENERGY_HISTORY - 1) as f64)
            .legend(Legend::default())
            .show(ui, |plot| {
                for (k, (color, name)) in colors
                    .iter()
                    .zip(["kinetic", "potential", "total"])
                    .enumerate()
                {
                    let points: Vec<[f64; 2]> = self
                        .energy
                        .iter()
                        .enumerate()
                        .filter(|(_, e)| e[k].is_finite())
                        .map(|(i, e)| [i as f64, e[k]])
                        .collect();
                    plot.line(Line::new(name, points).color(*color).width(1.5));
                }
            });
    }
}

impl Scene for MassSpringScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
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
                for integrator in MassSpringIntegrator::ALL {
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
        if self.gpu_ctx.is_some()
            && ui
                .checkbox(&mut self.use_gpu, "Simulate on the GPU")
                .changed()
        {
            self.reset();
        }
        ui.label(format!("Simulation: {}", self.gpu_status));
        ui.label("Record for the glTF export:");
        if self.recorder.ui(ui) {
            self.record();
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
        self.poll_gpu();
        if dt <= 0.0 {
            return;
        }
        self.pending += f64::from(dt);
        let mut steps = 0;
        while self.pending >= self.dt && steps < MAX_STEPS_PER_FRAME {
            self.pending -= self.dt;
            steps += 1;
        }
        if steps == MAX_STEPS_PER_FRAME {
            // Slower than real time: drop the backlog instead of spiralling.
            self.pending = 0.0;
        }
        self.advance(steps);
    }

    fn attach_gpu(&mut self, ctx: &GpuContext) {
        if ctx.supports_compute() {
            self.gpu_ctx = Some(ctx.clone());
            self.reset();
        }
    }

    fn handles(&self, out: &mut Vec<Vec3>) {
        out.extend(self.pin_targets.iter().map(|t| read_target(t).as_vec3()));
    }

    fn drag_to(&mut self, handle: usize, world: Vec3) {
        if let Some(target) = self.pin_targets.get(handle)
            && world.is_finite()
        {
            match target.lock() {
                Ok(mut value) => *value = world.as_dvec3(),
                Err(poisoned) => *poisoned.into_inner() = world.as_dvec3(),
            }
        }
    }

    fn compute_path(&self) -> Option<&str> {
        Some(&self.gpu_status)
    }

    fn export_offer(&self) -> Option<String> {
        let what = match self.setup {
            SpringSetup::Cloth => "cloth",
            SpringSetup::Rope => "rope",
        };
        Some(match self.recorder.frame_count() {
            0 | 1 => format!("the {what}'s recording (press Record first)"),
            n => format!("the {what}'s recording, {n} frames"),
        })
    }

    fn export_gltf(&mut self) -> Result<GltfExport, String> {
        let name = match self.setup {
            SpringSetup::Cloth => "cloth",
            SpringSetup::Rope => "rope",
        };
        self.recorder.export(&self.export_triangles(), name)
    }

    fn start_recording(&mut self) -> bool {
        self.record();
        true
    }

    fn gpu_vertices(&self) -> Option<GpuVertices> {
        let gpu = self.gpu.as_ref()?;
        let (_, buffer, count) = gpu.surface.as_ref()?;
        Some(GpuVertices {
            buffer: buffer.clone(),
            vertex_count: *count,
            revision: gpu.revision,
        })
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
    use crate::export::testing::{max_distance as max_distance_f32, positions_at, round_trip};

    #[test]
    fn a_recorded_cloth_and_rope_play_back_at_the_simulated_times() {
        for setup in [SpringSetup::Cloth, SpringSetup::Rope] {
            let mut scene = MassSpringScene::new();
            scene.setup = setup;
            scene.reset();
            assert!(scene.export_gltf().is_err(), "nothing recorded yet");
            scene.recorder.frames_wanted = 12;
            assert!(scene.start_recording());
            let mut frames = vec![scene.tube.clone()];
            let mut times = vec![scene.sim.as_ref().unwrap().time()];
            for _ in 0..11 {
                scene.step_once();
                frames.push(scene.tube.clone());
                times.push(scene.sim.as_ref().unwrap().time());
            }
            assert!(scene.blew_up().is_none());
            assert_eq!(scene.recorder().frame_count(), 12);
            let mut character = round_trip(scene.export_gltf().unwrap());
            for (frame, time) in frames.iter().zip(&times) {
                let t = (time - times[0]) as f32;
                let got = positions_at(&mut character, Some(0), t);
                let error = max_distance_f32(&got, frame);
                assert!(error < 1e-5, "{setup:?} at {t} s: {error}");
            }
        }
    }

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
        scene.integrator = MassSpringIntegrator::ExplicitEuler;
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

    #[test]
    fn the_gpu_runs_xpbd_only_and_the_reason_is_given_otherwise() {
        assert_eq!(gpu_choice(true, true, MassSpringIntegrator::Xpbd), Ok(()));
        let no_device = gpu_choice(false, true, MassSpringIntegrator::Xpbd).unwrap_err();
        assert!(no_device.contains("no compute"), "{no_device}");
        let off = gpu_choice(true, false, MassSpringIntegrator::Xpbd).unwrap_err();
        assert!(off.contains("switched off"), "{off}");
        for integrator in MassSpringIntegrator::ALL {
            if integrator != MassSpringIntegrator::Xpbd {
                let reason = gpu_choice(true, true, integrator).unwrap_err();
                assert!(reason.contains(integrator.name()), "{reason}");
            }
        }
        // Without a device the scene simulates on the CPU and says why.
        let scene = MassSpringScene::new();
        assert!(!scene.on_gpu());
        assert!(scene.gpu_vertices().is_none());
        assert!(
            scene
                .compute_path()
                .starts_with("CPU: the app's device has no compute")
        );
    }

    /// Largest distance between corresponding positions.
    fn max_distance(a: &[DVec3], b: &[DVec3]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| x.distance(*y))
            .fold(0.0, f64::max)
    }

    /// On a real adapter (skipped with a reason without one, a failure with
    /// `SINEW_REQUIRE_GPU=1`): the cloth stepped on the GPU equals the f64 CPU simulator
    /// to 1e-4 m after 15 steps, when some 40 particles lie on the sphere, and the f32
    /// CPU twin of the kernels to 1e-5 m after 60 steps, draped over it; the draw buffer
    /// holds the GPU positions with unit normals, then the sphere; the asynchronous
    /// readback brings the state and its energy to the CPU.
    ///
    /// Why not the f64 simulator after 60 steps: draping with Coulomb friction (stick or
    /// slip at each contact) is chaotic. Measured while writing this test, a 1e-7 m
    /// perturbation of the f64 run's initial positions stays below 3e-7 m up to step 15,
    /// grows to 5e-5 m by step 20 and 3e-3 m by step 40; the f32 runs (rounding 6e-8 per
    /// operation) end 1.3e-2 m from the f64 run at step 60, and 6e-6 m at step 15.
    #[test]
    fn the_cloth_on_the_gpu_matches_the_cpu_and_is_drawn_from_the_compute_buffer() {
        let Some(ctx) = crate::scenes::test_gpu::context() else {
            return;
        };
        let mut scene = MassSpringScene::new();
        scene.attach_gpu(&ctx);
        assert!(scene.on_gpu(), "{}", scene.compute_path());
        assert_eq!(scene.compute_path(), GPU_STATUS);
        let system = scene.build_system().unwrap();
        let settings = *scene.sim.as_ref().unwrap().options();
        let mut twin = XpbdCloth::new(&system, settings.h(), settings.iterations).unwrap();
        let mut reference =
            MassSpringSimulation::new(system, MassSpringIntegrator::Xpbd, settings).unwrap();
        let start = reference.system.particles.pos.clone();
        let mut done = 0;
        let mut positions = Vec::new();
        for steps in [15, 60] {
            // As frames of 1 to 4 steps.
            for chunk in [1, 4, 2, 3].iter().cycle() {
                if done == steps {
                    break;
                }
                let k = (*chunk).min(steps - done);
                scene.advance(k);
                for _ in 0..k {
                    reference.step().unwrap();
                }
                twin.substep_cpu(k * settings.substeps).unwrap();
                done += k;
            }
            assert!(scene.blew_up().is_none(), "{:?}", scene.blew_up());
            let gpu = scene.gpu.as_ref().unwrap();
            positions = gpu
                .cloth
                .positions(&ctx)
                .unwrap()
                .iter()
                .map(|p| p.as_dvec3())
                .collect();
            let twin_positions: Vec<DVec3> =
                twin.positions().iter().map(|p| p.as_dvec3()).collect();
            let vs_f64 = max_distance(&positions, &reference.system.particles.pos);
            let vs_twin = max_distance(&positions, &twin_positions);
            let motion = max_distance(&start, &reference.system.particles.pos);
            let touching = reference
                .system
                .particles
                .pos
                .iter()
                .filter(|p| p.distance(SPHERE_CENTER) < SPHERE_RADIUS + 1e-6)
                .count();
            eprintln!(
                "cloth on the GPU, {steps} steps: vs f64 {vs_f64:.2e} m, vs twin {vs_twin:.2e} m, motion {motion:.3} m, {touching} on the sphere"
            );
            assert!(touching > 0, "the cloth reaches the sphere");
            assert!(motion > 0.1, "motion {motion}");
            assert!(vs_twin < 1e-5, "GPU vs f32 CPU twin: {vs_twin:e}");
            if steps == 15 {
                assert!(vs_f64 < 1e-4, "GPU vs f64 CPU simulator: {vs_f64:e}");
            }
            // Nothing inside the sphere (to f32 rounding).
            for p in &positions {
                assert!(p.distance(SPHERE_CENTER) > SPHERE_RADIUS - 1e-5, "{p}");
            }
        }

        // The draw buffer: the cloth's GPU positions with unit normals, then the sphere.
        let drawn = scene.gpu_vertices().expect("GPU vertices");
        assert_eq!(drawn.vertex_count as usize, scene.mesh.vertex_count());
        let floats = ctx
            .read_buffer::<f32>(&drawn.buffer, 6 * drawn.vertex_count as usize)
            .unwrap();
        let vertices: &[MeshVertex] = bytemuck::cast_slice(&floats);
        let n = positions.len();
        for (v, vertex) in vertices[..n].iter().enumerate() {
            assert_eq!(Vec3::from_array(vertex.position).as_dvec3(), positions[v]);
            let len = Vec3::from_array(vertex.normal).length();
            assert!((len - 1.0).abs() < 1e-5, "normal {v} has length {len}");
        }
        let mut expected = Vec::new();
        fill_mesh_vertices(&scene.mesh, &mut expected);
        assert_eq!(&vertices[n..], &expected[n..], "the sphere");

        // The readback: wait (in the test only) for the one in flight, step once more
        // (which starts a new one), and wait for that: the CPU mirror is then the GPU
        // state, and an energy sample was taken from it.
        let wait = |scene: &mut MassSpringScene| {
            let started = std::time::Instant::now();
            while scene.gpu.as_ref().unwrap().readback.phase()
                != sinew_solver::gpu::readback::ReadbackPhase::Idle
            {
                scene.poll_gpu();
                assert!(started.elapsed().as_secs() < 30, "no readback");
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
        };
        wait(&mut scene);
        let samples = scene.energy.len();
        scene.advance(1);
        wait(&mut scene);
        assert_eq!(scene.energy.len(), samples + 1);
        let gpu = scene.gpu.as_ref().unwrap();
        let now: Vec<DVec3> = gpu
            .cloth
            .positions(&ctx)
            .unwrap()
            .iter()
            .map(|p| p.as_dvec3())
            .collect();
        let sim = scene.sim.as_ref().unwrap();
        assert_eq!(sim.system.particles.pos, now);
        let e = sim.system.energy();
        assert_eq!(
            scene.energy.back(),
            Some(&[e.kinetic, e.potential, e.total])
        );
    }

    /// The rope runs on the GPU too (drawn as an overlay from the read-back state); other
    /// integrators and the checkbox put it on the CPU, with the reason on the panel.
    #[test]
    fn the_rope_runs_on_the_gpu_and_other_integrators_on_the_cpu() {
        let Some(ctx) = crate::scenes::test_gpu::context() else {
            return;
        };
        let mut scene = MassSpringScene::new();
        scene.attach_gpu(&ctx);
        scene.setup = SpringSetup::Rope;
        scene.reset();
        assert!(scene.on_gpu(), "{}", scene.compute_path());
        assert!(scene.gpu_vertices().is_none(), "the rope has no surface");
        scene.advance(10);
        let gpu = scene.gpu.as_ref().unwrap();
        let tip = gpu.cloth.positions(&ctx).unwrap()[29];
        let mut reference = MassSpringSimulation::new(
            scene.build_system().unwrap(),
            MassSpringIntegrator::Xpbd,
            *scene.sim.as_ref().unwrap().options(),
        )
        .unwrap();
        for _ in 0..10 {
            reference.step().unwrap();
        }
        let error = tip.as_dvec3().distance(reference.system.particles.pos[29]);
        assert!(error < 1e-4, "rope tip GPU vs CPU: {error:e}");
        // Two more seconds: the rope swings down onto the ground plane and stays on it.
        scene.advance(120);
        let positions = scene.gpu.as_ref().unwrap().cloth.positions(&ctx).unwrap();
        let lowest = positions.iter().map(|p| p.y).fold(f32::MAX, f32::min);
        assert!(
            (lowest - GROUND_Y as f32).abs() < 1e-3,
            "the rope lies on the ground: lowest {lowest}"
        );
        assert!(
            lowest > GROUND_Y as f32 - 1e-5,
            "below the ground: {lowest}"
        );

        scene.integrator = MassSpringIntegrator::SymplecticEuler;
        scene.reset();
        assert!(!scene.on_gpu());
        assert!(
            scene
                .compute_path()
                .contains(MassSpringIntegrator::SymplecticEuler.name()),
            "{}",
            scene.compute_path()
        );
        scene.integrator = MassSpringIntegrator::Xpbd;
        scene.use_gpu = false;
        scene.reset();
        assert!(!scene.on_gpu());
        assert!(scene.compute_path().contains("switched off"));
        // The CPU path still steps.
        scene.advance(2);
        assert!(scene.energy.len() >= 2);
    }

    /// The pins are handles: dragging one moves its particle there at the next step, on
    /// the CPU (exactly) and on a real adapter (to f32 rounding), and the GPU run with
    /// the drag still equals the f64 CPU simulator with the same drag to 1e-4 m.
    #[test]
    fn a_dragged_pin_leads_its_particle_on_the_cpu_and_the_gpu_alike() {
        let mut scene = MassSpringScene::new();
        let mut handles = Vec::new();
        scene.handles(&mut handles);
        assert_eq!(handles.len(), 2, "two pinned corners");
        let corner = grid_corner("top-left", CLOTH_N, CLOTH_N).unwrap();
        let start = scene.sim.as_ref().unwrap().system.particles.pos[corner];
        assert_eq!(handles[0], start.as_vec3());
        let moved = handles[0] + Vec3::new(0.1, -0.05, 0.02);
        scene.drag_to(0, moved);
        scene.advance(1);
        let sim = scene.sim.as_ref().unwrap();
        assert_eq!(sim.system.particles.pos[corner], moved.as_dvec3());
        // A NaN drag is ignored.
        scene.drag_to(0, Vec3::NAN);
        let mut handles = Vec::new();
        scene.handles(&mut handles);
        assert_eq!(handles[0], moved);

        let Some(ctx) = crate::scenes::test_gpu::context() else {
            return;
        };
        let mut scene = MassSpringScene::new();
        scene.attach_gpu(&ctx);
        assert!(scene.on_gpu(), "{}", scene.compute_path());
        let mut reference = MassSpringSimulation::new(
            scene.build_system().unwrap(),
            MassSpringIntegrator::Xpbd,
            *scene.sim.as_ref().unwrap().options(),
        )
        .unwrap();
        for drag in [
            Vec3::ZERO,
            Vec3::new(0.1, -0.05, 0.02),
            Vec3::new(0.15, 0.0, 0.0),
        ] {
            let mut handles = Vec::new();
            scene.handles(&mut handles);
            scene.drag_to(1, handles[1] + drag);
            scene.advance(3);
            for _ in 0..3 {
                reference.step().unwrap();
            }
        }
        let positions = scene.gpu.as_ref().unwrap().cloth.positions(&ctx).unwrap();
        let mut handles = Vec::new();
        scene.handles(&mut handles);
        let pin = grid_corner("top-right", CLOTH_N, CLOTH_N).unwrap();
        assert!(
            positions[pin].distance(handles[1]) < 1e-6,
            "the pin is at its target"
        );
        let error = positions
            .iter()
            .zip(&reference.system.particles.pos)
            .map(|(g, c)| g.as_dvec3().distance(*c))
            .fold(0.0, f64::max);
        eprintln!("dragged cloth, 9 steps: GPU vs f64 CPU {error:.2e} m");
        assert!(error < 1e-4, "GPU vs CPU with a dragged pin: {error:e}");
    }
}
