//! "Walk cycle": a procedural biped walking on a treadmill. The pelvis follows a bobbing
//! path, each ankle a footprint-to-footprint swing curve, and two-bone IK places hip and
//! knee; the hip, knee and ankle angles of the left leg over one cycle are plotted below,
//! with the timeline's time marked.

use egui_plot::{Legend, Line, VLine};
use glam::{DVec3, Mat4, Vec3};
use sinew_geometry::io::bvh::euler_angles;
use sinew_geometry::{Skeleton, Transform, TriMesh};
use sinew_solver::ik::walk::{Biped, BipedParams, WalkCycle, WalkParams};

use super::default_mesh::bone_mesh;
use super::{Overlay, Scene, side_plot};

/// Samples per cycle of the angle plot.
const PLOT_SAMPLES: usize = 120;

/// The signed angle about +x of a rotation, degrees (the sagittal-plane angle of a leg
/// joint; exact for rotations about x): the geometry crate's one-axis Euler angle,
/// `2 atan2(q_x, q_w)` wrapped to `[-180, 180]` ([`euler_angles`]).
pub fn sagittal_degrees(rotation: glam::Quat) -> f32 {
    euler_angles(rotation.as_dquat(), &[0])
        .and_then(|angles| angles.first().copied())
        .map_or(0.0, |degrees| degrees as f32)
}

/// The scene.
pub struct WalkScene {
    cycle: Option<WalkCycle>,
    local: Vec<Transform>,
    world: Vec<Mat4>,
    time: f32,
    /// Hip, knee and ankle angle of leg 0 over one cycle, degrees.
    curves: [Vec<f32>; 3],
    treadmill: bool,
    /// Solid bones of the pose (the scene's mesh).
    bones: TriMesh,
    revision: u64,
    error: Option<String>,
}

impl Default for WalkScene {
    fn default() -> Self {
        Self::new()
    }
}

impl WalkScene {
    /// The scene's name.
    pub const NAME: &'static str = "Walk cycle";

    /// The default biped and gait.
    pub fn new() -> Self {
        let built = Biped::new(BipedParams::default())
            .and_then(|biped| WalkCycle::new(biped, WalkParams::default()));
        let (cycle, error) = match built {
            Ok(cycle) => (Some(cycle), None),
            Err(error) => (None, Some(error.to_string())),
        };
        let joints = cycle
            .as_ref()
            .map_or(0, |c| c.biped().skeleton.joint_count());
        let mut scene = WalkScene {
            cycle,
            local: vec![Transform::default(); joints],
            world: vec![Mat4::IDENTITY; joints],
            time: 0.0,
            curves: [Vec::new(), Vec::new(), Vec::new()],
            treadmill: true,
            bones: TriMesh::default(),
            revision: 0,
            error,
        };
        scene.sample_curves();
        scene.seek(0.0);
        scene
    }

    fn skeleton(&self) -> Option<&Skeleton> {
        self.cycle.as_ref().map(|c| &c.biped().skeleton)
    }

    /// Samples the hip, knee and ankle angles of leg 0 over one period.
    fn sample_curves(&mut self) {
        let Some(cycle) = &mut self.cycle else {
            return;
        };
        let period = cycle.period();
        let leg = cycle.biped().legs[0];
        for curve in &mut self.curves {
            curve.clear();
        }
        for k in 0..=PLOT_SAMPLES {
            let t = period * k as f64 / PLOT_SAMPLES as f64;
            if cycle.pose(t, &mut self.local).is_err() {
                break;
            }
            for (curve, joint) in self.curves.iter_mut().zip([leg.hip, leg.knee, leg.ankle]) {
                curve.push(
                    self.local
                        .get(joint)
                        .map_or(0.0, |l| sagittal_degrees(l.rotation)),
                );
            }
        }
    }

    /// The pose at `time`, world matrices of every joint.
    pub fn world(&self) -> &[Mat4] {
        &self.world
    }

    /// The sampled angle curves (hip, knee, ankle), degrees.
    pub fn curves(&self) -> &[Vec<f32>; 3] {
        &self.curves
    }

    /// The hip, knee and ankle angles over one cycle, with the timeline's time marked.
    fn plot(&self, ui: &mut egui::Ui) {
        if self.curves.iter().all(Vec::is_empty) {
            return;
        }
        let colors = [
            egui::Color32::from_rgb(240, 120, 90),
            egui::Color32::from_rgb(110, 200, 120),
            egui::Color32::from_rgb(110, 160, 240),
        ];
        let phase = self
            .cycle
            .as_ref()
            .map(|cycle| (f64::from(self.time) / cycle.period()).fract());
        side_plot("walk_angles", 150.0)
            .x_axis_label("phase of the cycle (left leg)")
            .y_axis_label("angle, deg")
            .include_x(0.0)
            .include_x(1.0)
            .include_y(0.0)
            .legend(Legend::default())
            .show(ui, |plot| {
                for ((curve, color), name) in
                    self.curves.iter().zip(colors).zip(["hip", "knee", "ankle"])
                {
                    let points: Vec<[f64; 2]> = curve
                        .iter()
                        .enumerate()
                        .map(|(k, &v)| [k as f64 / PLOT_SAMPLES as f64, f64::from(v)])
                        .collect();
                    plot.line(Line::new(name, points).color(color).width(1.5));
                }
                if let Some(phase) = phase {
                    // Unnamed: the marker stays out of the legend.
                    plot.vline(VLine::new("", phase).color(egui::Color32::WHITE));
                }
            });
    }
}

impl Scene for WalkScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        ui.checkbox(&mut self.treadmill, "Treadmill (keep the pelvis in place)");
        if let Some(cycle) = &self.cycle {
            ui.label(format!(
                "Period {:.2} s, speed {:.2} m/s",
                cycle.period(),
                cycle.speed()
            ));
        }
        self.plot(ui);
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, _dt: f32) {}

    fn duration(&self) -> Option<f32> {
        self.cycle.as_ref().map(|c| 4.0 * c.period() as f32)
    }

    fn seek(&mut self, time: f32) {
        self.time = time;
        let Some(cycle) = &mut self.cycle else {
            return;
        };
        if let Err(error) = cycle.pose(f64::from(time), &mut self.local) {
            self.error = Some(error.to_string());
            return;
        }
        let skeleton = &cycle.biped().skeleton;
        if let Err(error) = skeleton.forward_kinematics(&self.local, &mut self.world) {
            self.error = Some(error.to_string());
        }
        if self.treadmill {
            let forward = cycle.pelvis_position(f64::from(time)).z as f32;
            let shift = Mat4::from_translation(Vec3::new(0.0, 0.0, -forward));
            for m in &mut self.world {
                *m = shift * *m;
            }
        }
        let position = |m: &Mat4| m.transform_point3(Vec3::ZERO).as_dvec3();
        let segments: Vec<(DVec3, DVec3)> = (0..self.world.len())
            .filter_map(|j| {
                skeleton
                    .parent(j)
                    .map(|p| (position(&self.world[p]), position(&self.world[j])))
            })
            .collect();
        self.bones = bone_mesh(&segments, 0.025);
        self.revision += 1;
    }

    fn mesh(&self) -> &TriMesh {
        &self.bones
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn focus(&self) -> Option<(Vec3, f32)> {
        Some((Vec3::new(0.0, 1.0, 0.0), 1.0))
    }

    fn overlay(&self, overlay: &mut Overlay) {
        let Some(skeleton) = self.skeleton() else {
            return;
        };
        let position = |j: usize| self.world[j].transform_point3(Vec3::ZERO);
        for joint in 0..self.world.len() {
            if let Some(parent) = skeleton.parent(joint) {
                overlay.line_on_top(position(parent), position(joint), Vec3::new(0.95, 0.9, 0.8));
            }
            overlay.point(position(joint), Vec3::new(0.2, 0.9, 1.0), 7.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_knee_flexes_in_swing_and_the_curves_close_over_a_cycle() {
        let scene = WalkScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        let [hip, knee, ankle] = scene.curves();
        for curve in [hip, knee, ankle] {
            assert_eq!(curve.len(), PLOT_SAMPLES + 1);
            let (first, last) = (curve[0], curve[PLOT_SAMPLES]);
            assert!((first - last).abs() < 1.0, "periodic: {first} vs {last}");
        }
        let range = |c: &Vec<f32>| {
            c.iter().copied().fold(f32::NEG_INFINITY, f32::max)
                - c.iter().copied().fold(f32::INFINITY, f32::min)
        };
        assert!(
            range(knee) > 20.0,
            "the knee bends during swing: {}",
            range(knee)
        );
        assert!(range(hip) > 10.0, "the hip swings: {}", range(hip));
    }

    #[test]
    fn sagittal_angles_of_x_rotations_are_exact() {
        let q = glam::Quat::from_rotation_x(0.7);
        assert!((sagittal_degrees(q) - 0.7f32.to_degrees()).abs() < 1e-3);
        assert!((sagittal_degrees(-q) - 0.7f32.to_degrees()).abs() < 1e-3);
    }
}
