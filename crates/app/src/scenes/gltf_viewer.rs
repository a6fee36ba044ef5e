//! "glTF viewer": opens a glTF/GLB file, lists its clips, plays and scrubs them with the
//! timeline, skinned by LBS or DQS through [`GltfCharacter`].
//!
//! Without a file it shows a character built here in memory: a capsule arm with a
//! three-joint skin and two animations ("wave" and "twist"), written as a binary glTF
//! (GLB: a 12-byte header, a JSON chunk and a BIN chunk, glTF 2.0 section 4.4) and read
//! back through the project's glTF reader, so the default runs the same path as a file.

use glam::{Mat4, Quat, Vec3};
use sinew_geometry::TriMesh;
use sinew_geometry::generate::capsule_arm;
use sinew_geometry::io::gltf_skin;
use sinew_solver::rig::{
    GltfCharacter, Influences, InverseDistanceOptions, SkinningMethod, inverse_distance_weights,
};

use super::{Overlay, Scene};
use crate::export::{GltfExport, Recorder};
use sinew_geometry::io::gltf_write::GltfDocument;

/// Frame rate of a baked (DQS) export.
const EXPORT_FPS: u32 = 30;

/// Appends `bytes` to `bin`, 4-byte aligned; returns `(offset, length)`.
fn push_view(bin: &mut Vec<u8>, bytes: &[u8]) -> (usize, usize) {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let offset = bin.len();
    bin.extend_from_slice(bytes);
    (offset, bytes.len())
}

/// The built-in character as GLB bytes.
pub fn builtin_character_glb() -> Result<Vec<u8>, String> {
    let arm = capsule_arm(2.0, 0.2, 2, 10, 20).map_err(|e| e.to_string())?;
    let mesh = &arm.mesh;
    let n = mesh.vertex_count();
    let positions = mesh.positions_f32();
    let normals: Vec<Vec3> = mesh.vertex_normals().iter().map(|v| v.as_vec3()).collect();
    let bones: Vec<_> = arm
        .bones
        .iter()
        .map(|&[a, b]| sinew_solver::rig::BoneSegment {
            head: arm.joints[a],
            tail: arm.joints[b],
        })
        .collect();
    let weights =
        inverse_distance_weights(mesh.positions(), &bones, &InverseDistanceOptions::default())
            .and_then(|w| Influences::from_sparse(&w, 4))
            .map_err(|e| e.to_string())?;
    // Bone b starts at joint b: its influence is joint b of the skin.
    let mut joints_u16 = Vec::with_capacity(4 * n);
    let mut weights_f32 = Vec::with_capacity(4 * n);
    for v in 0..n {
        let (js, ws) = weights.vertex(v).ok_or("influences")?;
        for k in 0..4 {
            joints_u16.push(js.get(k).map_or(0, |&j| j as u16));
            weights_f32.push(ws.get(k).copied().unwrap_or(0.0));
        }
    }
    let indices: Vec<u32> = mesh.triangles().iter().flatten().copied().collect();
    let joint_positions: Vec<Vec3> = arm.joints.iter().map(|j| j.as_vec3()).collect();
    let inverse_bind: Vec<f32> = joint_positions
        .iter()
        .flat_map(|p| Mat4::from_translation(-*p).to_cols_array())
        .collect();
    let keys = 25;
    let duration = 2.0f32;
    let times: Vec<f32> = (0..keys)
        .map(|k| duration * k as f32 / (keys - 1) as f32)
        .collect();
    let wave = |amplitude: f32, phase: f32| -> Vec<f32> {
        times
            .iter()
            .flat_map(|t| {
                let angle = amplitude * (std::f32::consts::TAU * t / duration + phase).sin();
                Quat::from_rotation_z(angle).to_array()
            })
            .collect()
    };
    let twist: Vec<f32> = times
        .iter()
        .flat_map(|t| {
            let angle = 2.6 * (std::f32::consts::TAU * t / duration).sin();
            Quat::from_rotation_x(angle).to_array()
        })
        .collect();
    let (lo, hi) = positions.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );

    let mut bin = Vec::new();
    let views = [
        push_view(&mut bin, bytemuck::cast_slice(&positions)),
        push_view(&mut bin, bytemuck::cast_slice(&normals)),
        push_view(&mut bin, bytemuck::cast_slice(&joints_u16)),
        push_view(&mut bin, bytemuck::cast_slice(&weights_f32)),
        push_view(&mut bin, bytemuck::cast_slice(&indices)),
        push_view(&mut bin, bytemuck::cast_slice(&inverse_bind)),
        push_view(&mut bin, bytemuck::cast_slice(&times)),
        push_view(&mut bin, bytemuck::cast_slice(&wave(0.6, 0.0))),
        push_view(&mut bin, bytemuck::cast_slice(&wave(0.9, 1.0))),
        push_view(&mut bin, bytemuck::cast_slice(&twist)),
    ];
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let buffer_views: Vec<String> = views
        .iter()
        .map(|(offset, length)| {
            format!(r#"{{"buffer":0,"byteOffset":{offset},"byteLength":{length}}}"#)
        })
        .collect();
    let accessors = [
        format!(
            r#"{{"bufferView":0,"componentType":5126,"count":{n},"type":"VEC3","min":[{},{},{}],"max":[{},{},{}]}}"#,
            lo.x, lo.y, lo.z, hi.x, hi.y, hi.z
        ),
        format!(r#"{{"bufferView":1,"componentType":5126,"count":{n},"type":"VEC3"}}"#),
        format!(r#"{{"bufferView":2,"componentType":5123,"count":{n},"type":"VEC4"}}"#),
        format!(r#"{{"bufferView":3,"componentType":5126,"count":{n},"type":"VEC4"}}"#),
        format!(
            r#"{{"bufferView":4,"componentType":5125,"count":{},"type":"SCALAR"}}"#,
            indices.len()
        ),
        format!(
            r#"{{"bufferView":5,"componentType":5126,"count":{},"type":"MAT4"}}"#,
            joint_positions.len()
        ),
        format!(
            r#"{{"bufferView":6,"componentType":5126,"count":{keys},"type":"SCALAR","min":[0],"max":[{duration}]}}"#
        ),
        format!(r#"{{"bufferView":7,"componentType":5126,"count":{keys},"type":"VEC4"}}"#),
        format!(r#"{{"bufferView":8,"componentType":5126,"count":{keys},"type":"VEC4"}}"#),
        format!(r#"{{"bufferView":9,"componentType":5126,"count":{keys},"type":"VEC4"}}"#),
    ];
    let step = joint_positions[1] - joint_positions[0];
    let json = format!(
        concat!(
            r#"{{"asset":{{"version":"2.0","generator":"sinew-app built-in character"}},"#,
            r#""scene":0,"scenes":[{{"nodes":[0,3]}}],"#,
            r#""nodes":[{{"name":"Shoulder","children":[1]}},"#,
            r#"{{"name":"Elbow","translation":[{sx},{sy},{sz}],"children":[2]}},"#,
            r#"{{"name":"Tip","translation":[{sx},{sy},{sz}]}},"#,
            r#"{{"name":"Arm","mesh":0,"skin":0}}],"#,
            r#""skins":[{{"joints":[0,1,2],"inverseBindMatrices":5}}],"#,
            r#""meshes":[{{"name":"Arm","primitives":[{{"attributes":{{"POSITION":0,"NORMAL":1,"JOINTS_0":2,"WEIGHTS_0":3}},"indices":4}}]}}],"#,
            r#""animations":["#,
            r#"{{"name":"wave","samplers":[{{"input":6,"output":7}},{{"input":6,"output":8}}],"#,
            r#""channels":[{{"sampler":0,"target":{{"node":0,"path":"rotation"}}}},{{"sampler":1,"target":{{"node":1,"path":"rotation"}}}}]}},"#,
            r#"{{"name":"twist","samplers":[{{"input":6,"output":9}}],"#,
            r#""channels":[{{"sampler":0,"target":{{"node":1,"path":"rotation"}}}}]}}],"#,
            r#""accessors":[{accessors}],"bufferViews":[{views}],"buffers":[{{"byteLength":{bin}}}]}}"#
        ),
        sx = step.x,
        sy = step.y,
        sz = step.z,
        accessors = accessors.join(","),
        views = buffer_views.join(","),
        bin = bin.len(),
    );
    let mut json = json.into_bytes();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut glb = Vec::with_capacity(total);
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&(total as u32).to_le_bytes());
    glb.extend_from_slice(&(json.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&json);
    glb.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&bin);
    Ok(glb)
}

/// The scene.
pub struct GltfViewerScene {
    character: Option<GltfCharacter>,
    name: String,
    clip: Option<usize>,
    method: SkinningMethod,
    time: f32,
    mesh: TriMesh,
    revision: u64,
    error: Option<String>,
}

impl Default for GltfViewerScene {
    fn default() -> Self {
        Self::new()
    }
}

impl GltfViewerScene {
    /// The scene's name.
    pub const NAME: &'static str = "glTF viewer";

    /// The built-in character playing "wave".
    pub fn new() -> Self {
        let mut scene = GltfViewerScene {
            character: None,
            name: String::new(),
            clip: None,
            method: SkinningMethod::Linear,
            time: 0.0,
            mesh: TriMesh::default(),
            revision: 0,
            error: None,
        };
        let loaded = builtin_character_glb().and_then(|glb| scene.load("built-in arm", &glb));
        if let Err(error) = loaded {
            scene.error = Some(error);
        }
        scene
    }

    fn load(&mut self, name: &str, bytes: &[u8]) -> Result<String, String> {
        let parsed = gltf_skin::parse(bytes).map_err(|e| e.to_string())?;
        let character = GltfCharacter::new(parsed).map_err(|e| e.to_string())?;
        let clips = character.scene().animation.clips.len();
        let summary = format!(
            "{name}: {} primitives, {clips} clips{}",
            character.primitives().len(),
            if character.warnings().is_empty() {
                String::new()
            } else {
                format!(", {} warnings", character.warnings().len())
            }
        );
        self.character = Some(character);
        self.name = name.to_owned();
        self.clip = (clips > 0).then_some(0);
        self.error = None;
        self.evaluate();
        Ok(summary)
    }

    /// Poses the character at the current time and rebuilds the drawn mesh.
    fn evaluate(&mut self) {
        let Some(character) = &mut self.character else {
            return;
        };
        if let Err(error) = character.evaluate(self.clip, self.time, self.method) {
            self.error = Some(error.to_string());
            return;
        }
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for primitive in character.primitives() {
            let offset = positions.len() as u32;
            positions.extend(primitive.positions.iter().map(|p| p.as_dvec3()));
            triangles.extend(primitive.triangles.iter().map(|t| t.map(|i| i + offset)));
        }
        match TriMesh::new(positions, triangles) {
            Ok(mesh) => self.mesh = mesh,
            Err(error) => self.error = Some(error.to_string()),
        }
        self.revision += 1;
    }

    /// Names of the clips.
    pub fn clip_names(&self) -> Vec<String> {
        self.character.as_ref().map_or_else(Vec::new, |c| {
            c.scene()
                .animation
                .clips
                .iter()
                .map(|clip| clip.name.clone())
                .collect()
        })
    }
}

impl Scene for GltfViewerScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        ui.label(format!("Showing: {}", self.name));
        let names = self.clip_names();
        let mut clip = self.clip;
        egui::ComboBox::from_label("Clip")
            .selected_text(
                clip.and_then(|c| names.get(c).cloned())
                    .unwrap_or_else(|| "rest pose".into()),
            )
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut clip, None, "rest pose");
                for (i, name) in names.iter().enumerate() {
                    let label = if name.is_empty() {
                        format!("clip {i}")
                    } else {
                        name.clone()
                    };
                    ui.selectable_value(&mut clip, Some(i), label);
                }
            });
        let mut method = self.method;
        ui.horizontal(|ui| {
            ui.selectable_value(&mut method, SkinningMethod::Linear, "LBS");
            ui.selectable_value(&mut method, SkinningMethod::DualQuaternion, "DQS");
        });
        if clip != self.clip || method != self.method {
            self.clip = clip;
            self.method = method;
            self.evaluate();
        }
        ui.label("Open a .gltf or .glb file (Files below, or drop it).");
        if ui.button("Built-in character").clicked() {
            let loaded = builtin_character_glb().and_then(|glb| self.load("built-in arm", &glb));
            if let Err(error) = loaded {
                self.error = Some(error);
            }
        }
        if let Some(character) = &self.character {
            for warning in character.warnings().iter().take(5) {
                ui.small(warning);
            }
        }
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, _dt: f32) {}

    fn duration(&self) -> Option<f32> {
        let character = self.character.as_ref()?;
        let clip = character.scene().animation.clips.get(self.clip?)?;
        Some(clip.duration().max(0.01))
    }

    fn seek(&mut self, time: f32) {
        if (time - self.time).abs() > 1e-6 || self.revision == 0 {
            self.time = time;
            self.evaluate();
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn overlay(&self, _overlay: &mut Overlay) {}

    fn held(&self) -> Vec<super::HeldModel> {
        let Some(character) = &self.character else {
            return Vec::new();
        };
        let joints: usize = (character.scene().animation.skins.iter())
            .map(|s| s.joints.len())
            .sum();
        vec![super::HeldModel {
            name: self.name.clone(),
            vertices: self.mesh.vertex_count(),
            triangles: Some(self.mesh.triangle_count()),
            tetrahedra: None,
            joints: Some(joints),
        }]
    }

    fn extensions(&self) -> &'static [&'static str] {
        &["gltf", "glb"]
    }

    fn open_file(&mut self, name: &str, bytes: &[u8]) -> Result<String, String> {
        self.time = 0.0;
        self.load(name, bytes)
    }

    fn export_offer(&self) -> Option<String> {
        let character = self.character.as_ref()?;
        Some(match self.method {
            SkinningMethod::Linear => format!(
                "the skinned character with its {} clips (viewers skin it themselves)",
                character.scene().animation.clips.len()
            ),
            SkinningMethod::DualQuaternion => match self.clip {
                Some(_) => {
                    format!("the DQS character, the current clip baked at {EXPORT_FPS} frames/s")
                }
                None => "the DQS character in its rest pose".to_owned(),
            },
        })
    }

    fn export_gltf(&mut self) -> Result<GltfExport, String> {
        let character = self.character.as_mut().ok_or("no character is loaded")?;
        let stem = if self.name.is_empty() {
            "character".to_owned()
        } else {
            self.name
                .rsplit(['/', '\\'])
                .next()
                .and_then(|file| file.split('.').next())
                .unwrap_or("character")
                .to_owned()
        };
        if self.method == SkinningMethod::Linear {
            // What the file holds, re-exported: viewers play linear blend skinning.
            let document = GltfDocument::from_scene(character.scene())
                .map_err(|error| format!("could not export the character: {error}"))?;
            return Ok(GltfExport {
                document,
                file_stem: stem,
                summary: format!(
                    "the skinned character and its {} clips",
                    character.scene().animation.clips.len()
                ),
            });
        }
        // Viewers do not skin with dual quaternions: the clip travels baked.
        let duration = self
            .clip
            .and_then(|c| character.scene().animation.clips.get(c))
            .map_or(0.0, |clip| clip.duration());
        let frames = ((duration * EXPORT_FPS as f32).ceil() as usize).max(1);
        let mut recorder = Recorder::new(frames + 1);
        let mut frame = Vec::new();
        let mut triangles = Vec::new();
        for k in 0..=frames {
            let time = duration * k as f32 / frames as f32;
            character
                .evaluate(self.clip, time, self.method)
                .map_err(|error| error.to_string())?;
            frame.clear();
            if k == 0 {
                triangles.clear();
            }
            for primitive in character.primitives() {
                if k == 0 {
                    let offset = frame.len() as u32;
                    triangles.extend(primitive.triangles.iter().map(|t| t.map(|i| i + offset)));
                }
                frame.extend_from_slice(&primitive.positions);
            }
            // A clip without duration still gives a two-key file (the pose held).
            let t = if frames == 1 && duration == 0.0 {
                k as f64
            } else {
                f64::from(time)
            };
            if k == 0 {
                recorder.start(t, frame.iter().copied());
            } else {
                recorder.capture(t, frame.iter().copied());
            }
        }
        // Back to what the viewport shows.
        character
            .evaluate(self.clip, self.time, self.method)
            .map_err(|error| error.to_string())?;
        let mut export = recorder.export(&triangles, &format!("{stem}-dqs"))?;
        export.file_stem = format!("{stem}-dqs");
        Ok(export)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testing::{max_distance, positions_at, round_trip};

    #[test]
    fn the_export_is_the_character_for_lbs_and_a_bake_for_dqs() {
        let mut scene = GltfViewerScene::new();
        scene.clip = Some(0);
        let duration = scene.duration().unwrap();
        // Linear blend skinning: the file itself, every clip, played by the reader.
        let mut lbs = round_trip(scene.export_gltf().unwrap());
        scene.method = SkinningMethod::DualQuaternion;
        scene.evaluate();
        let mut dqs = round_trip(scene.export_gltf().unwrap());
        // Key times of the bake (frames at EXPORT_FPS over the clip).
        let frames = ((duration * EXPORT_FPS as f32).ceil() as usize).max(1);
        for k in [0, frames / 2, frames] {
            let t = duration * k as f32 / frames as f32;
            scene.seek(t);
            let shown: Vec<Vec3> = scene
                .mesh()
                .positions()
                .iter()
                .map(|p| p.as_vec3())
                .collect();
            let baked = positions_at(&mut dqs, Some(0), t);
            assert!(max_distance(&baked, &shown) < 1e-5, "DQS at {t}");
            let character = scene.character.as_mut().unwrap();
            let direct = positions_at(character, Some(0), t);
            let exported = positions_at(&mut lbs, Some(0), t);
            assert!(max_distance(&exported, &direct) < 1e-5, "LBS at {t}");
        }
    }

    #[test]
    fn the_built_in_character_round_trips_through_the_glb_reader() {
        let mut scene = GltfViewerScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        assert_eq!(
            scene.clip_names(),
            vec!["wave".to_owned(), "twist".to_owned()]
        );
        assert!((scene.duration().expect("clip") - 2.0).abs() < 1e-6);
        // In the rest pose the skinned mesh is the capsule it was built from.
        scene.clip = None;
        scene.evaluate();
        let arm = capsule_arm(2.0, 0.2, 2, 10, 20).expect("arm");
        assert_eq!(scene.mesh.vertex_count(), arm.mesh.vertex_count());
        for (a, b) in scene.mesh.positions().iter().zip(arm.mesh.positions()) {
            assert!(a.distance(*b) < 1e-4, "{a} vs {b}");
        }
    }

    #[test]
    fn playing_moves_the_tip_and_a_bad_file_is_an_error() {
        let mut scene = GltfViewerScene::new();
        let tip_before = scene
            .mesh
            .positions()
            .iter()
            .map(|p| p.x)
            .fold(f64::MIN, f64::max);
        scene.seek(0.5); // a quarter period: the shoulder is turned by 0.6 rad
        let tip = scene
            .mesh
            .positions()
            .iter()
            .copied()
            .max_by(|a, b| a.length().total_cmp(&b.length()))
            .expect("vertices");
        assert!(
            tip.y > 0.5,
            "the arm waves up: tip {tip} (rest x max {tip_before})"
        );
        let result = scene.open_file("broken.glb", b"glTF\x02\x00\x00\x00garbage");
        assert!(result.is_err());
        assert!(scene.character.is_some(), "the previous character stays");
    }
}
