//! "Skinning: LBS vs DQS": one capsule arm skinned twice, side by side, while its elbow
//! twists and bends: linear blend skinning (left, back) loses volume at a twist (the
//! candy wrapper), dual quaternion skinning (right, front; Kavan et al. 2008) keeps it.
//! The weights start as inverse-distance weights to the bone segments; the "automatic
//! weights" buttons compute bone heat weights (Baran and Popovic 2007) on the surface, or
//! bounded biharmonic weights (Jacobson et al. 2011) on a tet mesh of the arm's volume
//! whose boundary is the skin and whose axis vertices lie on the bones (the weights of
//! the skin's vertices are its rows), with the time each took. A heat map shows the
//! weight of the chosen bone.
//!
//! When the app's wgpu device has compute shaders (native, or WebGPU in the browser), both
//! copies are skinned by the solver's compute kernels on that device, straight into the
//! vertex buffer the viewport draws ([`Scene::gpu_vertices`]); the same code runs natively
//! and on wasm32. The side-by-side offset is folded into the bone matrices: with
//! `T` the translation by the offset, `sum_j w_j (T M_j) p = T sum_j w_j M_j p` since
//! the weights sum to one, and the dual quaternion of `T M_j` is `t q_j`, whose blend
//! `sum_j w_j t q_j = t sum_j w_j q_j` normalizes to `t` times the blend of the `q_j`
//! (`t` is a unit dual quaternion), so each kernel's output is the skinned copy moved by
//! `T` exactly. The CPU values the panel shows (elbow radii) are read back
//! asynchronously, a frame or more late; nothing waits for the GPU. Without compute
//! (WebGL2) the CPU kernels run and the panel says so.

use glam::{DVec3, Mat4, Quat, Vec3};
use sinew_geometry::TriMesh;
use sinew_geometry::generate::{Arm, capsule_arm, capsule_arm_volume};
use sinew_solver::gpu::readback::AsyncReadback;
use sinew_solver::gpu::skinning::{SkinnedMeshGpu, SkinnedVertex, SkinningPipeline};
use sinew_solver::rig::{
    BbwDomain, BbwHandle, BbwOptions, PartitionOfUnity, bounded_biharmonic_weights,
};
use sinew_solver::rig::{
    BoneHeatOptions, BonePalette, BoneSegment, Influences, InverseDistanceOptions, SkinWeights,
    SkinningMethod, bone_heat_weights, dual_quaternion_skin, inverse_distance_weights,
    linear_blend_skin,
};

use super::{Overlay, ScalarField, Scene};
use crate::export::{GltfExport, Recorder};
use crate::render::GpuVertices;

/// The skinning kernels on the app's own device.
struct GpuSkinning {
    ctx: sinew_solver::gpu::GpuContext,
    lbs_pipeline: SkinningPipeline,
    dqs_pipeline: SkinningPipeline,
    meshes: Option<GpuSkinnedPair>,
}

/// Both copies on the GPU: the two skinned meshes, the buffer the viewport draws (the
/// LBS copy's `n` vertices, then the DQS copy's), and its asynchronous readback.
struct GpuSkinnedPair {
    lbs: SkinnedMeshGpu,
    dqs: SkinnedMeshGpu,
    /// `2 n` vertices, `VERTEX | COPY_DST | COPY_SRC`.
    draw: wgpu::Buffer,
    readback: AsyncReadback,
    /// Host copy of the last readback (`2 n` vertices), allocated once.
    read: Vec<SkinnedVertex>,
}

/// Builds the pair for `rest` / `normals` / `weights` on `gpu`'s device.
fn build_pair(
    gpu: &GpuSkinning,
    rest: &[Vec3],
    normals: &[Vec3],
    weights: &SkinWeights,
) -> sinew_solver::Result<GpuSkinnedPair> {
    let lbs = SkinnedMeshGpu::new(&gpu.ctx, &gpu.lbs_pipeline, rest, normals, weights)?;
    let dqs = SkinnedMeshGpu::new(&gpu.ctx, &gpu.dqs_pipeline, rest, normals, weights)?;
    let bytes = 2 * rest.len() as u64 * SkinnedVertex::STRIDE;
    let draw = gpu.ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("skinning draw vertices"),
        size: bytes,
        usage: wgpu::BufferUsages::VERTEX
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let readback = AsyncReadback::new(&gpu.ctx, "skinning readback", bytes)?;
    Ok(GpuSkinnedPair {
        lbs,
        dqs,
        draw,
        readback,
        read: vec![SkinnedVertex::default(); 2 * rest.len()],
    })
}

/// The panel's line while the GPU skins.
pub const GPU_STATUS: &str = "GPU compute on the app's device, drawn from the compute buffer";

/// Sets `status` to `text` (without allocating when it already says that).
fn set_status(status: &mut String, text: &str) {
    if status != text {
        text.clone_into(status);
    }
}

/// Vertices per ring of the arm.
const ARM_SEGMENTS: usize = 28;

/// Distance between the two copies along z, metres.
const SIDE_BY_SIDE: f32 = 0.9;

/// Which weights the arm uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightSource {
    /// `1 / d^2` to the bone segments, four per vertex.
    InverseDistance,
    /// Bone heat (automatic weights).
    BoneHeat,
    /// Bounded biharmonic weights on the arm's volume (automatic weights).
    Bbw,
}

/// The scene.
pub struct SkinningScene {
    arm: Arm,
    rest: Vec<Vec3>,
    bones: Vec<BoneSegment>,
    influences: Option<Influences>,
    weights: Option<SkinWeights>,
    gpu: Option<GpuSkinning>,
    use_gpu: bool,
    gpu_status: String,
    /// Whether the last pose was skinned on the GPU (the viewport draws its buffer).
    drawn_on_gpu: bool,
    /// Changes at every GPU skinning (the revision of [`Scene::gpu_vertices`]).
    gpu_revision: u64,
    /// Per-frame bone matrices of each copy, offset folded in (allocated once).
    lbs_matrices: Vec<Mat4>,
    dqs_matrices: Vec<Mat4>,
    source: WeightSource,
    /// Elbow twist amplitude and bend amplitude, degrees.
    twist_degrees: f32,
    bend_degrees: f32,
    /// Animate with the timeline (else the sliders set the pose directly).
    animate: bool,
    phase: f32,
    shown_bone: usize,
    lbs: Vec<Vec3>,
    dqs: Vec<Vec3>,
    /// The bone palette both CPU methods read.
    palette: BonePalette,
    joints_world: Vec<Vec3>,
    mesh: TriMesh,
    field: ScalarField,
    revision: u64,
    status: String,
    error: Option<String>,
}

impl Default for SkinningScene {
    fn default() -> Self {
        Self::new()
    }
}

/// Length (s) and frame rate of the exported animation: one period of the timeline's
/// animation (the phase advances by a quarter a second).
const EXPORT_SECONDS: f32 = 4.0;
const EXPORT_FPS: u32 = 30;

impl SkinningScene {
    /// The scene's name.
    pub const NAME: &'static str = "Skinning: LBS vs DQS";

    /// A two-bone arm with inverse-distance weights, twisting.
    pub fn new() -> Self {
        let arm = capsule_arm(2.0, 0.22, 2, 14, ARM_SEGMENTS)
            .or_else(|_| capsule_arm(2.0, 0.22, 2, 4, ARM_SEGMENTS))
            .unwrap_or_else(|_| Arm {
                mesh: TriMesh::default(),
                joints: vec![DVec3::ZERO, DVec3::X, 2.0 * DVec3::X],
                bones: vec![[0, 1], [1, 2]],
            });
        let rest = arm.mesh.positions_f32();
        let bones: Vec<BoneSegment> = arm
            .bones
            .iter()
            .map(|&[a, b]| BoneSegment {
                head: arm.joints[a],
                tail: arm.joints[b],
            })
            .collect();
        let n = rest.len();
        let bone_count = bones.len();
        let mut scene = SkinningScene {
            rest,
            influences: None,
            weights: None,
            gpu: None,
            use_gpu: true,
            gpu_status: "CPU (the app's device has no compute shaders)".to_owned(),
            drawn_on_gpu: false,
            gpu_revision: 0,
            lbs_matrices: Vec::with_capacity(bone_count),
            dqs_matrices: Vec::with_capacity(bone_count),
            bones,
            source: WeightSource::InverseDistance,
            twist_degrees: 160.0,
            bend_degrees: 35.0,
            animate: true,
            phase: 0.3,
            shown_bone: 1,
            lbs: vec![Vec3::ZERO; n],
            dqs: vec![Vec3::ZERO; n],
            palette: BonePalette::new(bone_count),
            joints_world: Vec::new(),
            mesh: TriMesh::default(),
            field: ScalarField::auto_range("weight", Vec::new()),
            revision: 0,
            status: String::new(),
            error: None,
            arm,
        };
        scene.gpu_status =
            "CPU (SIMD kernels): the app's device has no compute shaders (WebGL2?)".to_owned();
        scene.mesh = scene.doubled_mesh();
        scene.compute_weights(WeightSource::InverseDistance);
        scene.pose();
        scene
    }

    /// The arm twice: LBS copy at `-z`, DQS copy at `+z`.
    fn doubled_mesh(&self) -> TriMesh {
        let n = self.arm.mesh.vertex_count() as u32;
        let mut positions = self.arm.mesh.positions().to_vec();
        positions.extend_from_slice(self.arm.mesh.positions());
        let mut triangles = self.arm.mesh.triangles().to_vec();
        triangles.extend(self.arm.mesh.triangles().iter().map(|t| t.map(|i| i + n)));
        TriMesh::new(positions, triangles).unwrap_or_default()
    }

    /// Computes the weights from `source` and the influences used by both skinnings.
    pub fn compute_weights(&mut self, source: WeightSource) {
        let result = match source {
            WeightSource::InverseDistance => inverse_distance_weights(
                self.arm.mesh.positions(),
                &self.bones,
                &InverseDistanceOptions::default(),
            )
            .map(|w| (w, "inverse-distance weights".to_owned())),
            WeightSource::BoneHeat => {
                let started = crate::web_time_now();
                bone_heat_weights(&self.arm.mesh, &self.bones, &BoneHeatOptions::default()).map(
                    |(w, report)| {
                        (
                            w,
                            format!(
                                "bone heat weights in {:.0} ms ({} unheated vertices)",
                                crate::elapsed_seconds(started) * 1e3,
                                report.unheated
                            ),
                        )
                    },
                )
            }
            WeightSource::Bbw => self.bbw_weights(),
        };
        match result.and_then(|(w, label)| Influences::from_sparse(&w, 4).map(|i| (w, i, label))) {
            Ok((weights, influences, label)) => {
                self.influences = Some(influences);
                self.weights = Some(weights);
                self.upload_gpu_meshes();
                self.source = source;
                self.status = label;
                self.error = None;
                self.update_field();
            }
            Err(error) => self.error = Some(error.to_string()),
        }
    }

    /// Bounded biharmonic weights on the arm's volume, normalized, the skin's rows.
    fn bbw_weights(&self) -> sinew_solver::Result<(SkinWeights, String)> {
        let started = crate::web_time_now();
        let volume = capsule_arm_volume(&self.arm, ARM_SEGMENTS)?;
        let handles: Vec<BbwHandle> = self.bones.iter().copied().map(BbwHandle::Bone).collect();
        let options = BbwOptions {
            partition_of_unity: PartitionOfUnity::Normalize,
            ..Default::default()
        };
        let (w, report) =
            bounded_biharmonic_weights(BbwDomain::Tetrahedra(&volume), &handles, &options)?;
        let n = self.arm.mesh.vertex_count();
        let skin = SkinWeights::from_dense(n, w.handles, &w.data[..n * w.handles])?;
        let label = format!(
            "bounded biharmonic weights in {:.0} ms ({} tets, {} active-set steps)",
            crate::elapsed_seconds(started) * 1e3,
            volume.tet_count(),
            report.iterations.iter().sum::<usize>()
        );
        Ok((skin, label))
    }

    /// Uploads the rest mesh and weights to the GPU kernels (after a weight change).
    fn upload_gpu_meshes(&mut self) {
        let (Some(gpu), Some(weights)) = (&mut self.gpu, &self.weights) else {
            return;
        };
        let normals: Vec<Vec3> = self
            .arm
            .mesh
            .vertex_normals()
            .iter()
            .map(|n| n.as_vec3())
            .collect();
        match build_pair(gpu, &self.rest, &normals, weights) {
            Ok(meshes) => gpu.meshes = Some(meshes),
            Err(error) => {
                gpu.meshes = None;
                self.gpu_status = format!("CPU (GPU upload failed: {error})");
            }
        }
    }

    /// Skins both copies on the GPU into the draw buffer (the offsets folded into the
    /// bone matrices), and starts a readback of it when none is in flight; false when
    /// the GPU path is not available. Never waits for the GPU.
    fn skin_on_gpu(&mut self, matrices: &[Mat4]) -> bool {
        let Some(GpuSkinning {
            ctx,
            meshes: Some(pair),
            ..
        }) = &mut self.gpu
        else {
            return false;
        };
        let offset = Vec3::new(0.0, 0.0, SIDE_BY_SIDE);
        self.lbs_matrices.clear();
        self.lbs_matrices.extend(
            matrices
                .iter()
                .map(|m| Mat4::from_translation(-offset) * *m),
        );
        self.dqs_matrices.clear();
        self.dqs_matrices
            .extend(matrices.iter().map(|m| Mat4::from_translation(offset) * *m));
        let uploaded = pair
            .lbs
            .set_bones(ctx, &self.lbs_matrices)
            .and_then(|()| pair.dqs.set_bones(ctx, &self.dqs_matrices));
        if let Err(error) = uploaded {
            self.gpu_status = format!("CPU (GPU skinning failed: {error})");
            self.gpu = None;
            return false;
        }
        let half = pair.lbs.vertex_count() as u64 * SkinnedVertex::STRIDE;
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("skinning scene"),
            });
        pair.lbs.dispatch(&mut encoder);
        pair.dqs.dispatch(&mut encoder);
        encoder.copy_buffer_to_buffer(pair.lbs.output_buffer(), 0, &pair.draw, 0, half);
        encoder.copy_buffer_to_buffer(pair.dqs.output_buffer(), 0, &pair.draw, half, half);
        let reading = pair
            .readback
            .record(&mut encoder, &[(&pair.draw, 2 * half)])
            .unwrap_or(false);
        ctx.queue.submit([encoder.finish()]);
        if reading {
            pair.readback.submitted();
        }
        self.gpu_revision += 1;
        true
    }

    /// Takes a finished readback of the draw buffer, if any, into the CPU copies of the
    /// skinned positions (the panel's elbow radii use them). Never waits.
    fn poll_readback(&mut self) {
        let Some(GpuSkinning {
            ctx,
            meshes: Some(pair),
            ..
        }) = &mut self.gpu
        else {
            return;
        };
        match pair
            .readback
            .poll(ctx, bytemuck::cast_slice_mut(&mut pair.read))
        {
            Ok(true) => {
                let n = self.rest.len();
                let offset = Vec3::new(0.0, 0.0, SIDE_BY_SIDE);
                for (out, v) in self.lbs.iter_mut().zip(&pair.read[..n]) {
                    *out = v.position() + offset;
                }
                for (out, v) in self.dqs.iter_mut().zip(&pair.read[n..]) {
                    *out = v.position() - offset;
                }
            }
            Ok(false) => {}
            Err(error) => self.error = Some(format!("GPU readback: {error}")),
        }
    }

    /// Where the skinning ran last.
    pub fn compute_path(&self) -> &str {
        &self.gpu_status
    }

    fn update_field(&mut self) {
        let n = self.rest.len();
        let mut values = vec![0.0f32; 2 * n];
        let Some(influences) = &self.influences else {
            return;
        };
        for v in 0..n {
            if let Some((joints, weights)) = influences.vertex(v) {
                for (&j, &w) in joints.iter().zip(weights) {
                    if j as usize == self.shown_bone {
                        values[v] = w;
                        values[v + n] = w;
                    }
                }
            }
        }
        self.field = ScalarField {
            label: format!("weight of bone {}", self.shown_bone),
            values,
            min: 0.0,
            max: 1.0,
            bands: 0,
        };
        self.revision += 1;
    }

    /// Skinning matrices of the current pose: bone 0 bends about z at the shoulder,
    /// bone 1 twists about x and bends at the elbow.
    pub fn pose_matrices(&self) -> Vec<Mat4> {
        self.pose_matrices_at(self.phase)
    }

    /// The bone matrices at `phase` of the animation's period (see
    /// [`SkinningScene::pose_matrices`]).
    fn pose_matrices_at(&self, phase: f32) -> Vec<Mat4> {
        let s = (std::f32::consts::TAU * phase).sin();
        let twist = (self.twist_degrees * s).to_radians();
        let bend = (self.bend_degrees * s.abs()).to_radians();
        let elbow = self.arm.joints.get(1).map_or(Vec3::X, |j| j.as_vec3());
        let shoulder_bend = Mat4::from_quat(Quat::from_rotation_z(0.25 * bend));
        let elbow_local = Mat4::from_translation(elbow)
            * Mat4::from_quat(Quat::from_rotation_z(bend) * Quat::from_rotation_x(twist))
            * Mat4::from_translation(-elbow);
        let mut matrices = vec![shoulder_bend; self.bones.len()];
        for m in matrices.iter_mut().skip(1) {
            *m = shoulder_bend * elbow_local;
        }
        matrices
    }

    /// Skins both copies for the current pose.
    pub fn pose(&mut self) {
        let matrices = self.pose_matrices();
        self.poll_readback();
        let on_gpu = self.use_gpu && self.gpu.is_some() && self.skin_on_gpu(&matrices);
        self.drawn_on_gpu = on_gpu;
        let Some(influences) = &self.influences else {
            return;
        };
        let result = if on_gpu {
            Ok(())
        } else {
            self.palette
                .set_matrices(&matrices)
                .and_then(|()| {
                    linear_blend_skin(&self.rest, influences, &self.palette, &mut self.lbs)
                })
                .and_then(|()| {
                    dual_quaternion_skin(&self.rest, influences, &self.palette, &mut self.dqs)
                })
        };
        // Otherwise the status keeps the reason the GPU path is unavailable.
        if on_gpu {
            set_status(&mut self.gpu_status, GPU_STATUS);
        } else if self.gpu.is_some() && !self.use_gpu {
            set_status(
                &mut self.gpu_status,
                "CPU (SIMD kernels): GPU skinning is switched off",
            );
        }
        if let Err(error) = result {
            self.error = Some(error.to_string());
            return;
        }
        self.update_joints(&matrices);
        if on_gpu {
            // The viewport draws the compute buffer: the mesh's positions are not touched
            // (and not uploaded) while the GPU skins.
            return;
        }
        let n = self.rest.len();
        let offset = Vec3::new(0.0, 0.0, SIDE_BY_SIDE);
        for (v, p) in self.mesh.positions_mut().iter_mut().enumerate() {
            *p = if v < n {
                (self.lbs[v] - offset).as_dvec3()
            } else {
                (self.dqs[v - n] + offset).as_dvec3()
            };
        }
        self.revision += 1;
    }

    /// Joint positions for the skeleton overlay: the bone-start joints move with their
    /// bone, the tip with the last bone.
    fn update_joints(&mut self, matrices: &[Mat4]) {
        self.joints_world.clear();
        for (j, joint) in self.arm.joints.iter().enumerate() {
            // Joint j ends bone j - 1 (the shoulder starts bone 0).
            let m = matrices
                .get(j.saturating_sub(1))
                .copied()
                .unwrap_or(Mat4::IDENTITY);
            self.joints_world.push(m.transform_point3(joint.as_vec3()));
        }
    }

    /// Volume-loss measure of each copy, LBS then DQS: the solver's
    /// [`sinew_solver::rig::mean_ring_radius`] of the vertices near the elbow (DQS keeps
    /// about the rest radius).
    pub fn elbow_radii(&self) -> (f32, f32) {
        let elbow_x = self.arm.joints.get(1).map_or(1.0, |j| j.x as f32);
        let matrices = self.pose_matrices();
        let elbow_world = matrices.first().map_or(Vec3::X, |m| {
            m.transform_point3(Vec3::new(elbow_x, 0.0, 0.0))
        });
        let ring = |posed: &[Vec3]| {
            let plane = Vec3::new(elbow_x, 0.0, 0.0);
            sinew_solver::rig::mean_ring_radius(
                &self.rest,
                posed,
                plane,
                Vec3::X,
                0.03,
                elbow_world,
            )
            .ok()
            .flatten()
            .unwrap_or(0.0)
        };
        (ring(&self.lbs), ring(&self.dqs))
    }
}

impl Scene for SkinningScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        ui.label("Back: linear blend skinning. Front: dual quaternion skinning.");
        let mut changed = false;
        changed |= ui
            .add(egui::Slider::new(&mut self.twist_degrees, 0.0..=180.0).text("elbow twist, deg"))
            .changed();
        changed |= ui
            .add(egui::Slider::new(&mut self.bend_degrees, 0.0..=120.0).text("elbow bend, deg"))
            .changed();
        ui.checkbox(&mut self.animate, "Animate with the timeline");
        changed |= ui
            .add_enabled(
                !self.animate,
                egui::Slider::new(&mut self.phase, 0.0..=1.0).text("pose phase"),
            )
            .changed();
        let bones = self.bones.len();
        let mut shown = self.shown_bone;
        ui.horizontal(|ui| {
            ui.label("Heat map of bone");
            for b in 0..bones {
                ui.selectable_value(&mut shown, b, b.to_string());
            }
        });
        if shown != self.shown_bone {
            self.shown_bone = shown;
            self.update_field();
        }
        ui.horizontal(|ui| {
            if ui.button("Automatic weights (bone heat)").clicked() {
                self.compute_weights(WeightSource::BoneHeat);
                changed = true;
            }
            if ui.button("Bounded biharmonic").clicked() {
                self.compute_weights(WeightSource::Bbw);
                changed = true;
            }
            if ui.button("Inverse distance").clicked() {
                self.compute_weights(WeightSource::InverseDistance);
                changed = true;
            }
        });
        ui.label(format!("Weights: {}", self.status));
        let (lbs, dqs) = self.elbow_radii();
        ui.label(format!(
            "Elbow radius: LBS {lbs:.3} m, DQS {dqs:.3} m (rest 0.220)"
        ));
        if self.gpu.is_some() {
            changed |= ui.checkbox(&mut self.use_gpu, "Skin on the GPU").changed();
        }
        ui.label(format!("Skinning: {}", self.gpu_status));
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
        if changed {
            self.pose();
        }
    }

    fn attach_gpu(&mut self, ctx: &sinew_solver::gpu::GpuContext) {
        if !ctx.supports_compute() {
            return;
        }
        let pipelines = SkinningPipeline::new(ctx, SkinningMethod::Linear).and_then(|lbs| {
            SkinningPipeline::new(ctx, SkinningMethod::DualQuaternion).map(|dqs| (lbs, dqs))
        });
        match pipelines {
            Ok((lbs_pipeline, dqs_pipeline)) => {
                self.gpu = Some(GpuSkinning {
                    ctx: ctx.clone(),
                    lbs_pipeline,
                    dqs_pipeline,
                    meshes: None,
                });
                self.upload_gpu_meshes();
                self.pose();
            }
            Err(error) => self.gpu_status = format!("CPU (no GPU kernels: {error})"),
        }
    }

    fn step(&mut self, dt: f32) {
        if self.animate && dt > 0.0 {
            self.phase = (self.phase + 0.25 * dt).fract();
            self.pose();
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn scalar_field(&self) -> Option<&ScalarField> {
        Some(&self.field)
    }

    fn compute_path(&self) -> Option<&str> {
        Some(&self.gpu_status)
    }

    fn gpu_vertices(&self) -> Option<GpuVertices> {
        let pair = self.gpu.as_ref()?.meshes.as_ref()?;
        (self.drawn_on_gpu && self.use_gpu).then(|| GpuVertices {
            buffer: pair.draw.clone(),
            vertex_count: (pair.lbs.vertex_count() + pair.dqs.vertex_count()) as u32,
            revision: self.gpu_revision,
        })
    }

    fn overlay(&self, overlay: &mut Overlay) {
        let bone_color = Vec3::new(0.95, 0.95, 0.95);
        for side in [-SIDE_BY_SIDE, SIDE_BY_SIDE] {
            let offset = Vec3::new(0.0, 0.0, side);
            for pair in self.joints_world.windows(2) {
                overlay.line_on_top(pair[0] + offset, pair[1] + offset, bone_color);
            }
            for &joint in &self.joints_world {
                overlay.point(joint + offset, Vec3::new(0.2, 0.9, 1.0), 8.0);
            }
        }
    }

    fn export_offer(&self) -> Option<String> {
        self.influences.as_ref().map(|_| {
            format!(
                "the DQS arm over one period ({EXPORT_SECONDS} s at {EXPORT_FPS} frames/s), baked"
            )
        })
    }

    fn export_gltf(&mut self) -> Result<GltfExport, String> {
        let influences = self
            .influences
            .as_ref()
            .ok_or("the arm has no weights yet, so there is nothing to skin")?;
        // Viewers play linear blend skinning only, so the dual-quaternion result travels
        // as baked vertex animation: one period of the animation the timeline plays.
        let frames = (EXPORT_SECONDS * EXPORT_FPS as f32).round() as usize;
        let mut recorder = Recorder::new(frames + 1);
        let mut palette = self.palette.clone();
        let mut out = vec![Vec3::ZERO; self.rest.len()];
        for k in 0..=frames {
            let phase = k as f32 / frames as f32;
            palette
                .set_matrices(&self.pose_matrices_at(phase))
                .and_then(|()| dual_quaternion_skin(&self.rest, influences, &palette, &mut out))
                .map_err(|error| error.to_string())?;
            let time = f64::from(EXPORT_SECONDS * phase);
            if k == 0 {
                recorder.start(time, out.iter().copied());
            } else {
                recorder.capture(time, out.iter().copied());
            }
        }
        let n = self.rest.len() as u32;
        let triangles: Vec<[u32; 3]> = self
            .mesh
            .triangles()
            .iter()
            .copied()
            .filter(|t| t.iter().all(|&i| i < n))
            .collect();
        recorder.export(&triangles, "arm-dqs")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testing::{max_distance, positions_at, round_trip};

    #[test]
    fn the_export_is_the_dqs_arm_baked_over_one_period() {
        let mut scene = SkinningScene::new();
        scene.use_gpu = false;
        let mut character = round_trip(scene.export_gltf().unwrap());
        let n = scene.rest.len();
        for phase in [0.0, 0.25, 0.4, 0.9] {
            scene.phase = phase;
            scene.pose();
            let offset = Vec3::new(0.0, 0.0, SIDE_BY_SIDE);
            let dqs: Vec<Vec3> = scene.dqs.clone();
            assert_eq!(dqs.len(), n);
            let shown: Vec<Vec3> = scene.mesh().positions()[n..]
                .iter()
                .map(|p| p.as_vec3() - offset)
                .collect();
            assert!(max_distance(&dqs, &shown) < 1e-6);
            // Phases on the 30 frames/s keys are exact; between keys the bake blends.
            let got = positions_at(&mut character, Some(0), EXPORT_SECONDS * phase);
            let tolerance = if (phase * 120.0).fract() == 0.0 {
                1e-5
            } else {
                5e-3
            };
            assert!(
                max_distance(&got, &dqs) < tolerance,
                "phase {phase}: {}",
                max_distance(&got, &dqs)
            );
        }
    }

    use crate::scenes::test_gpu as gpu;

    #[test]
    fn at_rest_both_skinnings_reproduce_the_rest_shape() {
        let mut scene = SkinningScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        scene.phase = 0.0;
        scene.pose();
        for ((l, d), r) in scene.lbs.iter().zip(&scene.dqs).zip(&scene.rest) {
            assert!((*l - *r).length() < 1e-5);
            assert!((*d - *r).length() < 1e-5);
        }
    }

    #[test]
    fn a_strong_twist_collapses_lbs_but_not_dqs() {
        let mut scene = SkinningScene::new();
        scene.twist_degrees = 170.0;
        scene.bend_degrees = 0.0;
        scene.phase = 0.25; // sin = 1: full twist
        scene.pose();
        let (lbs, dqs) = scene.elbow_radii();
        assert!(lbs < 0.6 * 0.22, "LBS radius {lbs}");
        assert!((dqs - 0.22).abs() < 0.03, "DQS radius {dqs}");
    }

    /// Without a device the CPU skins, says why, and offers no GPU buffer.
    #[test]
    fn without_a_device_the_cpu_skins_and_says_why() {
        let scene = SkinningScene::new();
        assert!(scene.gpu_vertices().is_none());
        assert!(
            scene.compute_path().starts_with("CPU"),
            "{}",
            scene.compute_path()
        );
        assert!(scene.compute_path().contains("no compute"));
    }

    /// Folding the side-by-side offset into the bone matrices moves each copy by the
    /// offset exactly (weights sum to one): checked on the CPU kernels, LBS and DQS.
    #[test]
    fn an_offset_folded_into_the_bones_moves_both_skinnings_by_it() {
        let mut scene = SkinningScene::new();
        scene.phase = 0.2;
        scene.pose();
        let offset = Vec3::new(0.0, 0.0, SIDE_BY_SIDE);
        let matrices: Vec<Mat4> = scene
            .pose_matrices()
            .iter()
            .map(|m| Mat4::from_translation(offset) * *m)
            .collect();
        let influences = scene.influences.as_ref().expect("influences");
        let mut lbs = vec![Vec3::ZERO; scene.rest.len()];
        let mut dq = BonePalette::new(matrices.len());
        dq.set_matrices(&matrices).unwrap();
        linear_blend_skin(&scene.rest, influences, &dq, &mut lbs).unwrap();
        let mut dqs = vec![Vec3::ZERO; scene.rest.len()];
        dual_quaternion_skin(&scene.rest, influences, &dq, &mut dqs).unwrap();
        for v in 0..scene.rest.len() {
            assert!(
                (lbs[v] - (scene.lbs[v] + offset)).length() < 1e-5,
                "LBS {v}"
            );
            assert!(
                (dqs[v] - (scene.dqs[v] + offset)).length() < 1e-5,
                "DQS {v}"
            );
        }
    }

    /// On a real adapter (skipped with a reason without one, a failure with
    /// `SINEW_REQUIRE_GPU=1`): the buffer the viewport draws, read back, equals the CPU
    /// skinning of both copies with their offsets to 1e-5 m, and the panel's CPU copies
    /// arrive through the asynchronous readback.
    #[test]
    fn the_draw_buffer_of_gpu_skinning_equals_the_cpu_path() {
        let Some(ctx) = gpu::context() else { return };
        let mut scene = SkinningScene::new();
        scene.attach_gpu(&ctx);
        assert!(scene.gpu.is_some(), "{}", scene.compute_path());
        scene.animate = false;
        for (phase, source) in [
            (0.2, WeightSource::InverseDistance),
            (0.7, WeightSource::BoneHeat),
        ] {
            scene.compute_weights(source);
            scene.use_gpu = true;
            scene.phase = phase;
            scene.pose();
            assert_eq!(scene.compute_path(), GPU_STATUS);
            let drawn = scene.gpu_vertices().expect("GPU vertices");
            assert_eq!(drawn.vertex_count as usize, scene.mesh.vertex_count());
            let revision = drawn.revision;
            let floats = ctx
                .read_buffer::<f32>(&drawn.buffer, 6 * drawn.vertex_count as usize)
                .unwrap();
            let gpu: Vec<Vec3> = bytemuck::cast_slice::<f32, SkinnedVertex>(&floats)
                .iter()
                .map(|v| v.position())
                .collect();
            // Wait (in the test only) until the asynchronous readback has delivered.
            let started = std::time::Instant::now();
            while scene
                .gpu
                .as_ref()
                .and_then(|g| g.meshes.as_ref())
                .map(|p| p.readback.phase())
                != Some(sinew_solver::gpu::readback::ReadbackPhase::Idle)
            {
                scene.poll_readback();
                assert!(started.elapsed().as_secs() < 30, "no readback");
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            let (gpu_lbs, gpu_dqs) = (scene.lbs.clone(), scene.dqs.clone());

            scene.use_gpu = false;
            scene.pose();
            assert!(scene.compute_path().starts_with("CPU"));
            assert!(scene.gpu_vertices().is_none());
            let cpu: Vec<Vec3> = scene.mesh.positions().iter().map(|p| p.as_vec3()).collect();
            let worst = |a: &[Vec3], b: &[Vec3]| {
                assert_eq!(a.len(), b.len());
                a.iter()
                    .zip(b)
                    .map(|(x, y)| (*x - *y).length())
                    .fold(0.0f32, f32::max)
            };
            let n = scene.rest.len();
            let lbs_error = worst(&gpu[..n], &cpu[..n]);
            let dqs_error = worst(&gpu[n..], &cpu[n..]);
            eprintln!(
                "{source:?}: draw buffer vs CPU: LBS {lbs_error:.2e} m, DQS {dqs_error:.2e} m"
            );
            assert!(lbs_error < 1e-5, "LBS differs by {lbs_error}");
            assert!(dqs_error < 1e-5, "DQS differs by {dqs_error}");
            // The async readback gave the panel the same skinned copies.
            assert!(worst(&gpu_lbs, &scene.lbs) < 1e-5);
            assert!(worst(&gpu_dqs, &scene.dqs) < 1e-5);
            // A new GPU pose is a new revision.
            scene.use_gpu = true;
            scene.pose();
            assert!(scene.gpu_vertices().expect("GPU").revision > revision);
        }
    }

    #[test]
    fn automatic_weights_give_a_partition_of_unity() {
        let mut scene = SkinningScene::new();
        scene.compute_weights(WeightSource::Bbw);
        assert!(scene.error.is_none(), "{:?}", scene.error);
        assert_eq!(scene.source, WeightSource::Bbw);
        assert!(scene.status.starts_with("bounded biharmonic weights in"));
        for v in 0..scene.rest.len() {
            let (_, w) = scene
                .influences
                .as_ref()
                .and_then(|i| i.vertex(v))
                .expect("vertex");
            let sum: f32 = w.iter().sum();
            assert!((sum - 1.0).abs() < 1e-4, "vertex {v} sums to {sum}");
            assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)));
        }
        scene.compute_weights(WeightSource::BoneHeat);
        assert!(scene.error.is_none(), "{:?}", scene.error);
        assert_eq!(scene.source, WeightSource::BoneHeat);
        for v in 0..scene.rest.len() {
            let (_, w) = scene
                .influences
                .as_ref()
                .and_then(|i| i.vertex(v))
                .expect("vertex");
            let sum: f32 = w.iter().sum();
            assert!((sum - 1.0).abs() < 1e-4, "vertex {v} sums to {sum}");
        }
    }
}
