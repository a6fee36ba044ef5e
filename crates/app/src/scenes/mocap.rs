//! "Mocap playback": plays a BVH clip on its skeleton (solid bones), scrubbed by the
//! timeline. Opens `.bvh` files; without one it plays a built-in clip: a BVH text made
//! here procedurally (a walking-in-place figure, 2 s at 30 fps) and read back through
//! the project's BVH reader, so the default exercises the same path as a file.

use std::f64::consts::PI;
use std::fmt::Write as _;

use glam::{DVec3, Mat4, Vec3};
use sinew_geometry::io::bvh::{self, Bvh, BvhReadOptions};
use sinew_geometry::{Skeleton, Transform, TriMesh};

use super::default_mesh::bone_mesh;
use super::{Overlay, Scene};
use crate::export::GltfExport;
use sinew_geometry::io::gltf_write::{BvhExportOptions, GltfDocument};

/// One joint of the built-in figure: name, parent (index into the list), offset (cm),
/// and `(amplitude deg, phase)` of its X rotation over the gait cycle.
type FigureJoint = (&'static str, Option<usize>, [f64; 3], (f64, f64));

const FIGURE: [FigureJoint; 13] = [
    ("Hips", None, [0.0, 95.0, 0.0], (0.0, 0.0)),
    ("Spine", Some(0), [0.0, 12.0, 0.0], (4.0, 0.5)),
    ("Chest", Some(1), [0.0, 22.0, 0.0], (3.0, 0.5)),
    ("Head", Some(2), [0.0, 26.0, 0.0], (5.0, 0.0)),
    ("LeftUpLeg", Some(0), [9.0, -4.0, 0.0], (28.0, 0.0)),
    ("LeftLeg", Some(4), [0.0, -44.0, 0.0], (-30.0, 0.7)),
    ("LeftFoot", Some(5), [0.0, -42.0, 0.0], (12.0, 0.3)),
    ("RightUpLeg", Some(0), [-9.0, -4.0, 0.0], (28.0, PI)),
    ("RightLeg", Some(7), [0.0, -44.0, 0.0], (-30.0, PI + 0.7)),
    ("RightFoot", Some(8), [0.0, -42.0, 0.0], (12.0, PI + 0.3)),
    ("LeftArm", Some(2), [18.0, 20.0, 0.0], (-25.0, 0.0)),
    ("RightArm", Some(2), [-18.0, 20.0, 0.0], (-25.0, PI)),
    ("LeftForeArm", Some(10), [0.0, -28.0, 0.0], (-20.0, 0.5)),
];

/// Frames of the built-in clip.
const FRAMES: usize = 60;

/// The built-in clip as BVH text.
pub fn builtin_bvh_text() -> String {
    let mut text = String::from("HIERARCHY\n");
    fn write_joint(text: &mut String, j: usize, depth: usize) {
        let (name, parent, offset, _) = FIGURE[j];
        let pad = "  ".repeat(depth);
        let kind = if parent.is_none() { "ROOT" } else { "JOINT" };
        let _ = writeln!(text, "{pad}{kind} {name}\n{pad}{{");
        let _ = writeln!(
            text,
            "{pad}  OFFSET {} {} {}",
            offset[0], offset[1], offset[2]
        );
        if parent.is_none() {
            let _ = writeln!(
                text,
                "{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            );
        } else {
            let _ = writeln!(text, "{pad}  CHANNELS 3 Zrotation Xrotation Yrotation");
        }
        let children: Vec<usize> = (0..FIGURE.len())
            .filter(|&c| FIGURE[c].1 == Some(j))
            .collect();
        if children.is_empty() {
            let _ = writeln!(
                text,
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 -8 6\n{pad}  }}"
            );
        }
        for c in children {
            write_joint(text, c, depth + 1);
        }
        let _ = writeln!(text, "{pad}}}");
    }
    write_joint(&mut text, 0, 0);
    let _ = writeln!(
        text,
        "MOTION\nFrames: {FRAMES}\nFrame Time: {:.6}",
        1.0 / 30.0
    );
    // Depth-first order of the hierarchy = the order the channels appear in.
    let mut order = Vec::new();
    fn visit(j: usize, order: &mut Vec<usize>) {
        order.push(j);
        for c in (0..FIGURE.len()).filter(|&c| FIGURE[c].1 == Some(j)) {
            visit(c, order);
        }
    }
    visit(0, &mut order);
    for f in 0..FRAMES {
        let phase = std::f64::consts::TAU * f as f64 / FRAMES as f64;
        let mut row = Vec::new();
        for &j in &order {
            let (_, parent, offset, (amplitude, shift)) = FIGURE[j];
            if parent.is_none() {
                let bob = 2.0 * (2.0 * phase).cos();
                row.extend([
                    offset[0],
                    offset[1] + bob,
                    offset[2],
                    0.0,
                    0.0,
                    8.0 * phase.sin(),
                ]);
            } else {
                row.extend([0.0, amplitude * (phase + shift).sin(), 0.0]);
            }
        }
        let line: Vec<String> = row.iter().map(|v| format!("{v:.4}")).collect();
        let _ = writeln!(text, "{}", line.join(" "));
    }
    text
}

/// A loaded clip with its skeleton.
struct Loaded {
    bvh: Bvh,
    skeleton: Skeleton,
    name: String,
}

/// The scene.
pub struct MocapScene {
    clip: Option<Loaded>,
    local: Vec<Transform>,
    world: Vec<Mat4>,
    frame: usize,
    bones: TriMesh,
    revision: u64,
    error: Option<String>,
}

impl Default for MocapScene {
    fn default() -> Self {
        Self::new()
    }
}

impl MocapScene {
    /// The scene's name.
    pub const NAME: &'static str = "Mocap playback";

    /// The built-in clip.
    pub fn new() -> Self {
        let mut scene = MocapScene {
            clip: None,
            local: Vec::new(),
            world: Vec::new(),
            frame: 0,
            bones: TriMesh::default(),
            revision: 0,
            error: None,
        };
        if let Err(error) = scene.load("built-in walk", builtin_bvh_text().as_bytes()) {
            scene.error = Some(error);
        }
        scene
    }

    /// Parses and loads a BVH clip (metres: offsets in centimetres are scaled when the
    /// figure is taller than 10 units).
    fn load(&mut self, name: &str, bytes: &[u8]) -> Result<String, String> {
        let probe = bvh::parse(bytes, &BvhReadOptions::default()).map_err(|e| e.to_string())?;
        let height = probe
            .world_positions(0)
            .map_err(|e| e.to_string())?
            .iter()
            .map(|p| p.y)
            .fold(0.0f32, f32::max);
        let scale = if height > 10.0 { 0.01 } else { 1.0 };
        let bvh = bvh::parse(bytes, &BvhReadOptions { scale }).map_err(|e| e.to_string())?;
        let skeleton = bvh.skeleton().map_err(|e| e.to_string())?;
        let summary = format!(
            "{name}: {} joints, {} frames at {:.0} fps",
            skeleton.joint_count(),
            bvh.frame_count(),
            1.0 / bvh.frame_time().max(1e-6)
        );
        self.local = skeleton.rest_local().to_vec();
        self.world = vec![Mat4::IDENTITY; skeleton.joint_count()];
        self.clip = Some(Loaded {
            bvh,
            skeleton,
            name: name.to_owned(),
        });
        self.error = None;
        self.show_frame(0);
        Ok(summary)
    }

    /// Poses the skeleton at frame `frame`.
    pub fn show_frame(&mut self, frame: usize) {
        let Some(clip) = &self.clip else {
            return;
        };
        let frame = frame.min(clip.bvh.frame_count().saturating_sub(1));
        self.frame = frame;
        let result = clip.bvh.local_pose(frame, &mut self.local).and_then(|()| {
            clip.skeleton
                .forward_kinematics(&self.local, &mut self.world)
        });
        if let Err(error) = result {
            self.error = Some(error.to_string());
            return;
        }
        let position = |m: &Mat4| m.transform_point3(Vec3::ZERO).as_dvec3();
        let mut segments: Vec<(DVec3, DVec3)> = (0..self.world.len())
            .filter_map(|j| {
                clip.skeleton
                    .parent(j)
                    .map(|p| (position(&self.world[p]), position(&self.world[j])))
            })
            .collect();
        let ends = clip.bvh.end_site_positions(&self.world);
        for (site, end) in clip.bvh.end_sites().iter().zip(ends) {
            segments.push((position(&self.world[site.parent]), end.as_dvec3()));
        }
        self.bones = bone_mesh(&segments, 0.025);
        self.revision += 1;
    }

    /// World positions of the joints in the shown frame.
    pub fn joint_positions(&self) -> Vec<Vec3> {
        self.world
            .iter()
            .map(|m| m.transform_point3(Vec3::ZERO))
            .collect()
    }
}

impl Scene for MocapScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        match &self.clip {
            Some(clip) => {
                ui.label(format!("Clip: {}", clip.name));
                ui.label(format!(
                    "Frame {} of {}",
                    self.frame + 1,
                    clip.bvh.frame_count()
                ));
            }
            None => {
                ui.label("No clip.");
            }
        }
        ui.label("Open a .bvh file (Files below, or drop it) to play it.");
        if ui.button("Built-in clip").clicked()
            && let Err(error) = self.load("built-in walk", builtin_bvh_text().as_bytes())
        {
            self.error = Some(error);
        }
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, _dt: f32) {}

    fn duration(&self) -> Option<f32> {
        self.clip
            .as_ref()
            .map(|c| (c.bvh.frame_count().saturating_sub(1) as f64 * c.bvh.frame_time()) as f32)
    }

    fn seek(&mut self, time: f32) {
        let Some(clip) = &self.clip else {
            return;
        };
        let frame = (f64::from(time) / clip.bvh.frame_time().max(1e-6)).round() as usize;
        if frame != self.frame || self.revision == 0 {
            self.show_frame(frame);
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.bones
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn held(&self) -> Vec<super::HeldModel> {
        let Some(clip) = &self.clip else {
            return Vec::new();
        };
        vec![super::HeldModel {
            name: clip.name.clone(),
            vertices: self.bones.vertex_count(),
            triangles: Some(self.bones.triangle_count()),
            tetrahedra: None,
            joints: Some(clip.skeleton.joint_count()),
        }]
    }

    fn overlay(&self, overlay: &mut Overlay) {
        for p in self.joint_positions() {
            overlay.point(p, Vec3::new(0.2, 0.9, 1.0), 6.0);
        }
    }

    fn focus(&self) -> Option<(Vec3, f32)> {
        let positions = self.joint_positions();
        let top = positions.iter().map(|p| p.y).fold(0.5f32, f32::max);
        let root = positions.first().copied().unwrap_or(Vec3::ZERO);
        Some((Vec3::new(root.x, 0.5 * top, root.z), 0.6 * top))
    }

    fn extensions(&self) -> &'static [&'static str] {
        &["bvh"]
    }

    fn open_file(&mut self, name: &str, bytes: &[u8]) -> Result<String, String> {
        self.load(name, bytes)
    }

    fn export_offer(&self) -> Option<String> {
        let clip = self.clip.as_ref()?;
        Some(format!(
            "the skeleton of {} ({} joints) with its clip of {} frames, and a bone mesh skinned to it",
            clip.name,
            clip.skeleton.joint_count(),
            clip.bvh.frame_count()
        ))
    }

    fn export_gltf(&mut self) -> Result<GltfExport, String> {
        let clip = self.clip.as_ref().ok_or("no clip is loaded")?;
        let document = GltfDocument::from_bvh(&clip.bvh, &BvhExportOptions { bone_mesh: true })
            .map_err(|error| format!("could not export {}: {error}", clip.name))?;
        let stem = clip
            .name
            .rsplit(['/', '\\'])
            .next()
            .and_then(|file| file.split('.').next())
            .filter(|stem| !stem.is_empty())
            .unwrap_or("mocap")
            .to_owned();
        Ok(GltfExport {
            document,
            file_stem: stem,
            summary: format!(
                "{}: {} joints, {} frames at {:.1} frames/s",
                clip.name,
                clip.skeleton.joint_count(),
                clip.bvh.frame_count(),
                1.0 / clip.bvh.frame_time()
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testing::{max_distance, round_trip};

    #[test]
    fn the_export_is_the_skeleton_with_its_clip_and_a_bone_mesh() {
        let mut scene = MocapScene::new();
        let clip = scene.clip.as_ref().unwrap();
        let (frames, dt) = (clip.bvh.frame_count(), clip.bvh.frame_time() as f32);
        let skeleton = clip.skeleton.clone();
        let character = round_trip(scene.export_gltf().unwrap());
        assert_eq!(character.scene().animation.clips.len(), 1);
        // The bone mesh is skinned rigidly to the joints: each vertex moves with its
        // joint, so the joint origins, as the reader poses them, follow the clip.
        let nodes = character.scene().animation.nodes().clone();
        let mut world = vec![Mat4::IDENTITY; nodes.joint_count()];
        let mut expected = vec![Mat4::IDENTITY; skeleton.joint_count()];
        for f in [0, frames / 2, frames - 1] {
            let t = f as f32 * dt;
            let mut pose = sinew_geometry::clip::Pose::rest(&nodes, 0);
            character
                .scene()
                .animation
                .world(Some(0), t, &mut pose, &mut world)
                .unwrap();
            let mut local = skeleton.rest_local().to_vec();
            scene
                .clip
                .as_ref()
                .unwrap()
                .bvh
                .local_pose(f, &mut local)
                .unwrap();
            skeleton.forward_kinematics(&local, &mut expected).unwrap();
            let got: Vec<Vec3> = (0..skeleton.joint_count())
                .map(|j| {
                    world[nodes.find(&skeleton.names()[j]).unwrap()]
                        .w_axis
                        .truncate()
                })
                .collect();
            let want: Vec<Vec3> = Skeleton::positions(&expected).collect();
            assert!(
                max_distance(&got, &want) < 1e-4,
                "frame {f}: {}",
                max_distance(&got, &want)
            );
        }
    }

    #[test]
    fn the_built_in_clip_parses_and_stands_on_the_floor() {
        let scene = MocapScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        let clip = scene.clip.as_ref().expect("clip");
        assert_eq!(clip.bvh.frame_count(), FRAMES);
        assert_eq!(clip.skeleton.joint_count(), FIGURE.len());
        // Centimetres were scaled to metres: the head is at about 1.55 m.
        let head = scene.joint_positions()[3];
        assert!((head.y - 1.55).abs() < 0.1, "head at {head}");
        let duration = scene.duration().expect("duration");
        assert!((duration - 59.0 / 30.0).abs() < 1e-4);
    }

    #[test]
    fn scrubbing_moves_the_legs_and_a_broken_file_is_an_error() {
        let mut scene = MocapScene::new();
        let before = scene.joint_positions();
        scene.seek(0.5);
        assert_eq!(scene.frame, 15);
        let after = scene.joint_positions();
        assert!(before[6].distance(after[6]) > 0.05, "the left foot moves");
        let result = scene.open_file("bad.bvh", b"HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n");
        assert!(result.is_err());
        assert!(scene.clip.is_some(), "the previous clip stays");
    }
}
