//! "Skinning: LBS vs DQS": one capsule arm skinned twice, side by side, while its elbow
//! twists and bends: linear blend skinning (left, back) loses volume at a twist (the
//! candy wrapper), dual quaternion skinning (right, front; Kavan et al. 2008) keeps it.
//! The weights start as inverse-distance weights to the bone segments; the "automatic
//! weights" button computes bone heat weights (Baran and Popovic 2007). A heat map shows
//! the weight of the chosen bone.

use glam::{Affine3A, DVec3, Mat4, Quat, Vec3};
use sinew_geometry::TriMesh;
use sinew_geometry::generate::{Arm, capsule_arm};
use sinew_solver::gpu::skinning::{SkinnedMeshGpu, SkinningPipeline};
use sinew_solver::rig::{
    BoneHeatOptions, BoneSegment, DualQuatPalette, Influences, InverseDistanceOptions, SkinWeights,
    SkinningMethod, bone_heat_weights, dual_quaternion_skin, inverse_distance_weights,
    linear_blend_skin,
};

use super::{Overlay, ScalarField, Scene};

/// The skinning kernels on the app's own device (native: the result is read back into
/// the drawn mesh).
struct GpuSkinning {
    ctx: sinew_solver::gpu::GpuContext,
    lbs_pipeline: SkinningPipeline,
    dqs_pipeline: SkinningPipeline,
    meshes: Option<(SkinnedMeshGpu, SkinnedMeshGpu)>,
}

/// Distance between the two copies along z, metres.
const SIDE_BY_SIDE: f32 = 0.9;

/// Which weights the arm uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightSource {
    /// `1 / d^2` to the bone segments, four per vertex.
    InverseDistance,
    /// Bone heat (automatic weights).
    BoneHeat,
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
    dq_palette: DualQuatPalette,
    palette: Vec<Affine3A>,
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

impl SkinningScene {
    /// The scene's name.
    pub const NAME: &'static str = "Skinning: LBS vs DQS";

    /// A two-bone arm with inverse-distance weights, twisting.
    pub fn new() -> Self {
        let arm = capsule_arm(2.0, 0.22, 2, 14, 28)
            .or_else(|_| capsule_arm(2.0, 0.22, 2, 4, 8))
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
            bones,
            source: WeightSource::InverseDistance,
            twist_degrees: 160.0,
            bend_degrees: 35.0,
            animate: true,
            phase: 0.3,
            shown_bone: 1,
            lbs: vec![Vec3::ZERO; n],
            dqs: vec![Vec3::ZERO; n],
            dq_palette: DualQuatPalette::new(bone_count),
            palette: vec![Affine3A::IDENTITY; bone_count],
            joints_world: Vec::new(),
            mesh: TriMesh::default(),
            field: ScalarField::auto_range("weight", Vec::new()),
            revision: 0,
            status: String::new(),
            error: None,
            arm,
        };
        scene.gpu_status = "CPU (SIMD kernels; no compute device)".to_owned();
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
                bone_heat_weights(&self.arm.mesh, &self.bones, &BoneHeatOptions::default()).map(
                    |(w, report)| {
                        (
                            w,
                            format!("bone heat weights ({} unheated vertices)", report.unheated),
                        )
                    },
                )
            }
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
        let built = SkinnedMeshGpu::new(&gpu.ctx, &gpu.lbs_pipeline, &self.rest, &normals, weights)
            .and_then(|lbs| {
                SkinnedMeshGpu::new(&gpu.ctx, &gpu.dqs_pipeline, &self.rest, &normals, weights)
                    .map(|dqs| (lbs, dqs))
            });
        match built {
            Ok(meshes) => gpu.meshes = Some(meshes),
            Err(error) => {
                gpu.meshes = None;
                self.gpu_status = format!("CPU (GPU upload failed: {error})");
            }
        }
    }

    /// Skins both copies on the GPU; false when the GPU path is not available.
    #[cfg(not(target_arch = "wasm32"))]
    fn skin_on_gpu(&mut self, matrices: &[Mat4]) -> bool {
        let Some(GpuSkinning {
            ctx,
            meshes: Some((lbs, dqs)),
            ..
        }) = &mut self.gpu
        else {
            return false;
        };
        let result = lbs
            .set_bones(ctx, matrices)
            .and_then(|()| dqs.set_bones(ctx, matrices))
            .and_then(|()| lbs.run(ctx))
            .and_then(|()| dqs.run(ctx))
            .and_then(|()| Ok((lbs.read_vertices(ctx)?, dqs.read_vertices(ctx)?)));
        match result {
            Ok((l, d)) => {
                for (out, v) in self.lbs.iter_mut().zip(&l) {
                    *out = v.position();
                }
                for (out, v) in self.dqs.iter_mut().zip(&d) {
                    *out = v.position();
                }
                true
            }
            Err(error) => {
                self.gpu_status = format!("CPU (GPU skinning failed: {error})");
                self.gpu = None;
                false
            }
        }
    }

    /// In the browser the result cannot be read back synchronously: the CPU path runs.
    #[cfg(target_arch = "wasm32")]
    fn skin_on_gpu(&mut self, _matrices: &[Mat4]) -> bool {
        false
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
        let s = (std::f32::consts::TAU * self.phase).sin();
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
        for (p, m) in self.palette.iter_mut().zip(&matrices) {
            *p = Affine3A::from_mat4(*m);
        }
        let on_gpu = self.use_gpu && self.gpu.is_some() && self.skin_on_gpu(&matrices);
        let Some(influences) = &self.influences else {
            return;
        };
        let result = if on_gpu {
            Ok(())
        } else {
            linear_blend_skin(&self.rest, influences, &self.palette, &mut self.lbs)
                .and_then(|()| self.dq_palette.set_from_matrices(&matrices))
                .and_then(|()| {
                    dual_quaternion_skin(&self.rest, influences, &self.dq_palette, &mut self.dqs)
                })
        };
        if self.gpu.is_some() {
            self.gpu_status = if on_gpu {
                "GPU compute on the app's device (result read back for drawing)".to_owned()
            } else {
                "CPU (SIMD kernels)".to_owned()
            };
        }
        if let Err(error) = result {
            self.error = Some(error.to_string());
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
        // Joint positions for the skeleton overlay: the bone-start joints move with their
        // bone, the tip with the last bone.
        self.joints_world.clear();
        for (j, joint) in self.arm.joints.iter().enumerate() {
            // Joint j ends bone j - 1 (the shoulder starts bone 0).
            let m = matrices
                .get(j.saturating_sub(1))
                .copied()
                .unwrap_or(Mat4::IDENTITY);
            self.joints_world.push(m.transform_point3(joint.as_vec3()));
        }
        self.revision += 1;
    }

    /// Volume-loss measure of each copy: the mean distance of the vertices near the
    /// elbow from the bone axis, LBS then DQS (DQS keeps about the rest radius).
    pub fn elbow_radii(&self) -> (f32, f32) {
        let elbow_x = self.arm.joints.get(1).map_or(1.0, |j| j.x as f32);
        let (mut lbs, mut dqs, mut count) = (0.0, 0.0, 0);
        let matrices = self.pose_matrices();
        let elbow_world = matrices.first().map_or(Vec3::X, |m| {
            m.transform_point3(Vec3::new(elbow_x, 0.0, 0.0))
        });
        for (v, r) in self.rest.iter().enumerate() {
            if (r.x - elbow_x).abs() < 0.03 {
                lbs += (self.lbs[v] - elbow_world).length();
                dqs += (self.dqs[v] - elbow_world).length();
                count += 1;
            }
        }
        if count == 0 {
            return (0.0, 0.0);
        }
        (lbs / count as f32, dqs / count as f32)
    }
}

impl Scene for SkinningScene {
    fn name(&self) -> &'static str {
        Self::NAME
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
        if cfg!(target_arch = "wasm32") {
            self.gpu_status = "CPU (no synchronous GPU read-back in the browser)".to_owned();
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
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn gpu_skinning_on_a_device_equals_the_cpu_path() {
        let ctx = match sinew_solver::gpu::GpuContext::headless() {
            Ok(ctx) => ctx,
            Err(error) => {
                eprintln!("skipping: no compute device ({error})");
                return;
            }
        };
        let mut scene = SkinningScene::new();
        scene.attach_gpu(&ctx);
        assert!(scene.gpu.is_some(), "{}", scene.compute_path());
        scene.phase = 0.2;
        scene.pose();
        assert!(
            scene.compute_path().starts_with("GPU"),
            "{}",
            scene.compute_path()
        );
        let (gpu_lbs, gpu_dqs) = (scene.lbs.clone(), scene.dqs.clone());
        scene.use_gpu = false;
        scene.pose();
        assert!(scene.compute_path().starts_with("CPU"));
        let worst = |a: &[Vec3], b: &[Vec3]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (*x - *y).length())
                .fold(0.0f32, f32::max)
        };
        assert!(worst(&gpu_lbs, &scene.lbs) < 1e-4, "LBS differs");
        assert!(worst(&gpu_dqs, &scene.dqs) < 1e-4, "DQS differs");
    }

    #[test]
    fn automatic_weights_give_a_partition_of_unity() {
        let mut scene = SkinningScene::new();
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
