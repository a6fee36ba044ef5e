//! "Character lab": a motion put on a character and played, with the feet locked and a
//! cape riding on it.
//!
//! Drop a glTF character (a humanoid skin whose joints follow the CMU, Mixamo or glTF
//! sample-figure names) and a BVH: the motion is retargeted onto the character
//! ([`retarget_clip`]), optionally with the feet held during the source's contacts
//! (the panel shows the foot sliding before and after), and played. "Cape" hangs a cape
//! from the shoulders ([`cape`]), stepped by XPBD against capsules fitted to the skin;
//! "Export glTF" writes the recorded playback, character and cape together
//! ([`character_bake_document`]). Everything runs on the CPU, so the browser runs it
//! on WebGL2 too.
//!
//! Without files it shows Sinew's mannequin ([`generate::mannequin`], rigid segments
//! with CMU names) walking the procedural walk of the walk scene's biped
//! ([`WalkCycle`]), retargeted like any other source.

use glam::{Vec3, Vec3A};
use sinew_geometry::clip::Pose;
use sinew_geometry::generate;
use sinew_geometry::io::bvh::{self, BvhReadOptions};
use sinew_geometry::io::gltf_skin::{self, GltfScene};
use sinew_geometry::io::gltf_write::GltfDocument;
use sinew_geometry::{Skeleton, Transform, TriMesh};
use sinew_solver::ik::walk::{Biped, BipedParams, WalkCycle, WalkParams};
use sinew_solver::motion::skinned_cloth::{
    BodyCapsules, CapeOptions, CapsuleFitOptions, SkinnedCloth, cape, character_bake_document,
};
use sinew_solver::motion::{
    Axis, ContactOptions, HumanJoint, LegLock, NamingScheme, RetargetOptions, RetargetReport,
    SourceFrames, retarget_clip,
};
use sinew_solver::rig::{GltfCharacter, SkinningMethod};

use super::{Overlay, Scene};
use crate::export::GltfExport;

/// The cape's frame step (s).
const CLOTH_DT: f32 = 1.0 / 60.0;
/// Most cloth steps in one drawn frame (a stalled frame does not run the cape for long).
const MAX_CLOTH_STEPS: usize = 3;
/// Seconds of playback kept for the export (the last ones).
const RECORD_SECONDS: f32 = 10.0;

/// The motion to retarget: local poses of a source skeleton.
struct Source {
    name: String,
    skeleton: Skeleton,
    frames: Vec<Vec<Transform>>,
    dt: f32,
    /// Up axis when the format defines it (the walk is +Y up); else detected.
    up: Option<Axis>,
}

/// The character to put it on.
struct Target {
    name: String,
    scene: GltfScene,
}

/// What the last retargeting gave.
struct Retargeted {
    character: GltfCharacter,
    /// The hips, as a joint of the character's nodes (for walking in place).
    hips: Option<usize>,
    /// Where the hips are at the clip's start.
    hips_start: Vec3,
    report: RetargetReport,
    locks: Vec<LegLock>,
    duration: f32,
}

/// The scene (see the module documentation).
pub struct CharacterLabScene {
    source: Source,
    target: Target,
    retargeted: Retargeted,
    foot_lock: bool,
    cloth: Option<SkinnedCloth>,
    cape_wanted: bool,
    time: f32,
    playing: bool,
    cloth_clock: f32,
    cloth_ms: f32,
    /// Recorded poses, cape frames and times for the export (cleared on every change).
    /// Once full, a ring: `recording_next` is its oldest entry, overwritten in place
    /// (reusing its buffers) by the next frame.
    recording: Vec<(f32, Pose, Vec<Vec3>)>,
    recording_next: usize,
    recorded_time: f32,
    mesh: TriMesh,
    body_triangles: Vec<[u32; 3]>,
    revision: u64,
    error: Option<String>,
    scratch: Vec<glam::DVec3>,
    /// Draw the character walking in place: its hips' horizontal travel is taken out of
    /// the drawing (not out of the simulation).
    in_place: bool,
    /// The hips' horizontal travel since the clip's start.
    travel: Vec3,
    /// Time of the last retargeting, capsule fit and cape (ms).
    precompute_ms: f32,
}

/// The mannequin as a glTF scene, through the GLB writer and reader (the path of a
/// file).
fn mannequin_scene() -> Result<GltfScene, String> {
    let m = generate::mannequin().map_err(|e| e.to_string())?;
    let document = GltfDocument::from_rigid_skin(&m.skeleton, &m.mesh, &m.joint_of_vertex, "body")
        .map_err(|e| e.to_string())?;
    let (glb, _) = document.to_glb().map_err(|e| e.to_string())?;
    gltf_skin::parse(&glb).map_err(|e| e.to_string())
}

/// Two periods of the walk scene's biped, at 30 frames a second, with CMU names.
fn walk_source() -> Result<Source, String> {
    let biped = Biped::new(BipedParams::default()).map_err(|e| e.to_string())?;
    let skeleton = biped.cmu_skeleton().map_err(|e| e.to_string())?;
    let mut walk = WalkCycle::new(biped, WalkParams::default()).map_err(|e| e.to_string())?;
    let dt = 1.0 / 30.0;
    let frames = ((2.0 * walk.period() / dt).round() as usize).max(2);
    let mut local = skeleton.rest_local().to_vec();
    let mut out = Vec::with_capacity(frames);
    for k in 0..frames {
        walk.pose(k as f64 * dt, &mut local)
            .map_err(|e| e.to_string())?;
        out.push(local.clone());
    }
    Ok(Source {
        name: "the biped's walk".into(),
        skeleton,
        frames: out,
        dt: dt as f32,
        up: Some(Axis::Y),
    })
}

/// A BVH's frames.
/// The file name of a path (what the panel and the status show).
fn file_name(name: &str) -> &str {
    name.rsplit(['/', '\\']).next().unwrap_or(name)
}

fn bvh_source(name: &str, bytes: &[u8]) -> Result<Source, String> {
    let motion =
        bvh::parse(bytes, &BvhReadOptions::default()).map_err(|e| format!("{name}: {e}"))?;
    let skeleton = motion.skeleton().map_err(|e| e.to_string())?;
    let frames = motion.local_poses().map_err(|e| e.to_string())?;
    Ok(Source {
        name: file_name(name).to_owned(),
        skeleton,
        frames,
        dt: motion.frame_time() as f32,
        up: None,
    })
}

/// The motion on the character (see [`retarget_clip`]).
fn retarget(source: &Source, target: &Target, foot_lock: bool) -> Result<Retargeted, String> {
    let skeleton = target.scene.animation.nodes().clone();
    let options = RetargetOptions {
        source_up: source.up,
        target_up: Some(Axis::Y), // glTF is +Y up
        ..Default::default()
    };
    let contact_options = ContactOptions::default();
    let made = retarget_clip(
        SourceFrames {
            skeleton: &source.skeleton,
            frames: &source.frames,
            dt: f64::from(source.dt),
        },
        &skeleton,
        &options,
        foot_lock.then_some(&contact_options),
        &[],
        &source.name,
    )
    .map_err(|e| format!("{} onto {}: {e}", source.name, target.name))?;
    let duration = made.clip.duration();
    let mut scene = target.scene.clone();
    scene.animation.clips = vec![made.clip];
    let mut character = GltfCharacter::new(scene).map_err(|e| e.to_string())?;
    let nodes = character.scene().animation.nodes();
    let hips = NamingScheme::detect(nodes).and_then(|s| s.find(nodes, HumanJoint::Hips));
    character
        .evaluate(Some(0), 0.0, SkinningMethod::Linear)
        .map_err(|e| e.to_string())?;
    let hips_start = hips.map_or(Vec3::ZERO, |h| character.joint_world()[h].w_axis.truncate());
    Ok(Retargeted {
        character,
        hips,
        hips_start,
        report: made.report,
        locks: made.locks,
        duration,
    })
}

impl Default for CharacterLabScene {
    fn default() -> Self {
        Self::new()
    }
}

impl CharacterLabScene {
    /// The scene's name.
    pub const NAME: &'static str = "Character lab";

    /// The mannequin walking, the feet locked, with a cape.
    pub fn new() -> Self {
        let started = crate::web_time_now();
        let built = (|| -> Result<CharacterLabScene, String> {
            let source = walk_source()?;
            let target = Target {
                name: "the mannequin".into(),
                scene: mannequin_scene()?,
            };
            let retargeted = retarget(&source, &target, true)?;
            Ok(CharacterLabScene {
                source,
                target,
                retargeted,
                foot_lock: true,
                cloth: None,
                cape_wanted: true,
                time: 0.0,
                playing: true,
                cloth_clock: 0.0,
                cloth_ms: 0.0,
                recording: Vec::new(),
                recording_next: 0,
                recorded_time: 0.0,
                mesh: TriMesh::default(),
                body_triangles: Vec::new(),
                revision: 0,
                error: None,
                scratch: Vec::new(),
                in_place: true,
                travel: Vec3::ZERO,
                precompute_ms: 0.0,
            })
        })();
        let mut scene = match built {
            Ok(scene) => scene,
            // The built-ins are tested; should they ever fail, say so in the panel.
            Err(error) => panic!("the character lab's built-in scene failed: {error}"),
        };
        scene.rebuild_cape();
        scene.pose();
        scene.precompute_ms = 1e3 * crate::elapsed_seconds(started);
        scene
    }

    /// Re-hangs the cape (when wanted) on the character's first pose.
    fn rebuild_cape(&mut self) {
        self.cloth = None;
        self.recording.clear();
        self.recording_next = 0;
        self.recorded_time = 0.0;
        self.time = 0.0;
        self.cloth_clock = 0.0;
        let character = &mut self.retargeted.character;
        let body = self
            .cape_wanted
            .then(|| BodyCapsules::fit(character, &CapsuleFitOptions::default()));
        // The body at the clip's start, where the cape is hung.
        if let Err(e) = character.evaluate(Some(0), 0.0, SkinningMethod::Linear) {
            self.error = Some(e.to_string());
            return;
        }
        if let Some(body) = body {
            match body.and_then(|body| cape(character, body, &CapeOptions::default())) {
                Ok(cloth) => self.cloth = Some(cloth),
                Err(e) => {
                    self.error = Some(format!("no cape: {e}"));
                    self.cape_wanted = false;
                }
            }
        }
        self.body_triangles.clear();
    }

    /// Poses the character at the current time and rebuilds the drawn mesh (the body,
    /// then the cape).
    fn pose(&mut self) {
        let character = &mut self.retargeted.character;
        if let Err(e) = character.evaluate(Some(0), self.time, SkinningMethod::Linear) {
            self.error = Some(e.to_string());
            return;
        }
        self.travel = match self.retargeted.hips {
            Some(h) if self.in_place => {
                let d = character.joint_world()[h].w_axis.truncate() - self.retargeted.hips_start;
                Vec3::new(d.x, 0.0, d.z)
            }
            _ => Vec3::ZERO,
        };
        let cape_vertices = self.cloth.as_ref().map_or(0, |c| c.len());
        let body_vertices: usize = character
            .primitives()
            .iter()
            .map(|p| p.positions.len())
            .sum();
        self.scratch.clear();
        for p in character.primitives() {
            self.scratch
                .extend(p.positions.iter().map(|x| x.as_dvec3()));
        }
        if let Some(cloth) = &self.cloth {
            self.scratch
                .extend(cloth.positions().iter().map(|x| Vec3::from(*x).as_dvec3()));
        }
        if self.body_triangles.is_empty()
            || self.mesh.vertex_count() != body_vertices + cape_vertices
        {
            let mut triangles = Vec::new();
            let mut offset = 0u32;
            for p in character.primitives() {
                triangles.extend(p.triangles.iter().map(|t| t.map(|i| i + offset)));
                offset += p.positions.len() as u32;
            }
            self.body_triangles = triangles.clone();
            if let Some(cloth) = &self.cloth {
                triangles.extend(cloth.triangles().iter().map(|t| t.map(|i| i + offset)));
            }
            match TriMesh::new(self.scratch.clone(), triangles) {
                Ok(mesh) => self.mesh = mesh,
                Err(e) => self.error = Some(e.to_string()),
            }
        } else {
            self.mesh.positions_mut().copy_from_slice(&self.scratch);
        }
        self.revision += 1;
    }

    /// Retargets again (a new source, target or foot-lock setting); keeps the previous
    /// result on error.
    fn redo(&mut self) -> Result<(), String> {
        let started = crate::web_time_now();
        let retargeted = retarget(&self.source, &self.target, self.foot_lock)?;
        self.retargeted = retargeted;
        self.error = None;
        self.rebuild_cape();
        self.pose();
        self.precompute_ms = 1e3 * crate::elapsed_seconds(started);
        Ok(())
    }

    fn summary(&self) -> String {
        let r = &self.retargeted.report;
        format!(
            "{} on {}: {} joints paired, {} left at rest, root motion x{:.3}",
            self.source.name,
            self.target.name,
            r.pairs.len(),
            r.unmapped_target.len(),
            r.leg_ratio
        )
    }

    /// The foot sliding figures of the last retargeting (mm per frame, in the target's
    /// units times 1000).
    pub fn sliding_mm(&self) -> Vec<(f32, f32, f32, f32)> {
        self.retargeted
            .locks
            .iter()
            .map(|l| {
                (
                    1e3 * l.before.mean,
                    1e3 * l.before.worst,
                    1e3 * l.after.mean,
                    1e3 * l.after.worst,
                )
            })
            .collect()
    }
}

impl Scene for CharacterLabScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        ui.label(self.summary());
        ui.small("Drop a glTF character and a BVH (or open them below).");
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.playing, "Play");
            if ui.button("Restart").clicked() {
                self.rebuild_cape();
                self.pose();
            }
        });
        let mut lock = self.foot_lock;
        ui.checkbox(&mut lock, "Foot lock (two-bone IK during contacts)");
        if lock != self.foot_lock {
            self.foot_lock = lock;
            if let Err(e) = self.redo() {
                self.error = Some(e);
            }
        }
        if self.foot_lock {
            for ((side, (bm, bw, am, aw)), lock) in ["left", "right"]
                .iter()
                .zip(self.sliding_mm())
                .zip(&self.retargeted.locks)
            {
                ui.small(format!(
                    "{side} foot, {} contact frames: sliding {bm:.2} mm/frame mean, {bw:.2} worst unlocked; {am:.3} mean, {aw:.3} worst locked",
                    lock.contact_frames
                ));
            }
        } else {
            ui.small("Foot lock off: the feet slide as the proportions make them.");
        }
        if self.retargeted.hips.is_some() {
            ui.checkbox(&mut self.in_place, "Walk in place (drawing only)");
        }
        let mut wanted = self.cape_wanted;
        ui.checkbox(&mut wanted, "Cape (XPBD, body capsules)");
        if wanted != self.cape_wanted {
            self.cape_wanted = wanted;
            self.rebuild_cape();
            self.pose();
        }
        if let Some(cloth) = &self.cloth {
            ui.small(format!(
                "cape: {} particles, {} capsules, {} substeps; {:.2} ms a step",
                cloth.len(),
                cloth.body().len(),
                cloth.options().substeps,
                self.cloth_ms
            ));
        }
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, dt: f32) {
        if !self.playing || self.retargeted.duration <= 0.0 {
            return;
        }
        let duration = self.retargeted.duration;
        if self.cloth.is_none() {
            self.time = (self.time + dt) % duration;
            self.pose();
            return;
        }
        self.cloth_clock += dt;
        let mut steps = 0;
        while self.cloth_clock >= CLOTH_DT && steps < MAX_CLOTH_STEPS {
            self.cloth_clock -= CLOTH_DT;
            steps += 1;
            self.time = (self.time + CLOTH_DT) % duration;
            let character = &mut self.retargeted.character;
            let stepped = character
                .evaluate(Some(0), self.time, SkinningMethod::Linear)
                .map_err(|e| e.to_string())
                .and_then(|()| {
                    let started = crate::web_time_now();
                    let cloth = self.cloth.as_mut().ok_or("no cape")?;
                    cloth.step(character).map_err(|e| e.to_string())?;
                    self.cloth_ms = 1e3 * crate::elapsed_seconds(started);
                    Ok(())
                });
            if let Err(e) = stepped {
                self.error = Some(format!("the cape stopped: {e}"));
                self.cloth = None;
                break;
            }
            if let Some(cloth) = &self.cloth {
                self.recorded_time += CLOTH_DT;
                let t = self.recorded_time;
                let positions = cloth.positions().iter().map(|&p: &Vec3A| Vec3::from(p));
                let pose = character.pose();
                let keep = (RECORD_SECONDS / CLOTH_DT) as usize;
                if self.recording.len() < keep {
                    self.recording.push((t, pose.clone(), positions.collect()));
                } else {
                    let slot = &mut self.recording[self.recording_next];
                    slot.0 = t;
                    slot.1.local.clone_from(&pose.local);
                    slot.1.weights.clone_from(&pose.weights);
                    slot.2.clear();
                    slot.2.extend(positions);
                    self.recording_next = (self.recording_next + 1) % keep;
                }
            }
        }
        self.cloth_clock = self.cloth_clock.min(CLOTH_DT);
        if steps > 0 {
            self.pose();
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn model_matrix(&self) -> glam::Mat4 {
        glam::Mat4::from_translation(-self.travel)
    }

    fn overlay(&self, overlay: &mut Overlay) {
        // The capsules' axes (orange) and the cape's pinned row (cyan), on top.
        let shift = -self.travel;
        if let Some(cloth) = &self.cloth {
            for &[a, b] in cloth.capsule_segments() {
                overlay.line_on_top(a + shift, b + shift, Vec3::new(1.0, 0.55, 0.1));
            }
            for &(i, _) in cloth.attachments() {
                let p: Vec3 = cloth.positions()[i].into();
                overlay.point(p + shift, Vec3::new(0.2, 0.9, 1.0), 4.0);
            }
        }
    }

    fn extensions(&self) -> &'static [&'static str] {
        &["gltf", "glb", "bvh"]
    }

    fn held(&self) -> Vec<super::HeldModel> {
        let character = &self.retargeted.character;
        let (vertices, triangles) = character.primitives().iter().fold((0, 0), |(v, t), p| {
            (v + p.positions.len(), t + p.triangles.len())
        });
        let skins = &character.scene().animation.skins;
        let mut held = vec![
            super::HeldModel {
                name: self.target.name.clone(),
                vertices,
                triangles: Some(triangles),
                tetrahedra: None,
                joints: Some(skins.iter().map(|s| s.joints.len()).sum()),
            },
            super::HeldModel {
                name: self.source.name.clone(),
                vertices: 0,
                triangles: None,
                tetrahedra: None,
                joints: Some(self.source.skeleton.joint_count()),
            },
        ];
        if let Some(cloth) = &self.cloth {
            held.push(super::HeldModel {
                name: "built-in cape".into(),
                vertices: cloth.len(),
                triangles: Some(cloth.triangles().len()),
                tetrahedra: None,
                joints: None,
            });
        }
        held
    }

    fn precompute_ms(&self) -> Option<f32> {
        Some(self.precompute_ms)
    }

    fn open_file(&mut self, name: &str, bytes: &[u8]) -> Result<String, String> {
        match super::extension_of(name).as_str() {
            "bvh" => {
                let source = bvh_source(name, bytes)?;
                let previous = std::mem::replace(&mut self.source, source);
                if let Err(e) = self.redo() {
                    self.source = previous;
                    return Err(e);
                }
            }
            _ => {
                let scene = gltf_skin::parse(bytes).map_err(|e| format!("{name}: {e}"))?;
                if scene.animation.skins.is_empty() {
                    return Err(format!(
                        "{name} has no skin: the character lab needs a skinned character"
                    ));
                }
                let target = Target {
                    name: file_name(name).to_owned(),
                    scene,
                };
                let previous = std::mem::replace(&mut self.target, target);
                if let Err(e) = self.redo() {
                    self.target = previous;
                    return Err(e);
                }
            }
        }
        Ok(self.summary())
    }

    fn export_offer(&self) -> Option<String> {
        Some(match (self.cloth.is_some(), self.recording.len()) {
            (false, _) => "the character with its retargeted clip".to_owned(),
            (true, 0 | 1) => "the character and its cape (play first)".to_owned(),
            (true, n) => format!(
                "the character and its cape, the last {:.1} s played",
                n as f32 * CLOTH_DT
            ),
        })
    }

    fn export_gltf(&mut self) -> Result<GltfExport, String> {
        let character = &self.retargeted.character;
        let stem = format!(
            "{}-on-{}",
            self.source.name.split('.').next().unwrap_or("motion"),
            self.target.name.split('.').next().unwrap_or("character")
        );
        let Some(cloth) = &self.cloth else {
            let document = GltfDocument::from_scene(character.scene())
                .map_err(|e| format!("could not export the character: {e}"))?;
            return Ok(GltfExport {
                document,
                file_stem: stem,
                summary: self.summary(),
            });
        };
        if self.recording.len() < 2 {
            return Err("play the scene first: the export holds what was played".into());
        }
        // Oldest first.
        let (newer, older) = self.recording.split_at(self.recording_next);
        let ordered: Vec<&(f32, Pose, Vec<Vec3>)> = older.iter().chain(newer).collect();
        let t0 = ordered[0].0;
        let times: Vec<f32> = ordered.iter().map(|(t, _, _)| t - t0).collect();
        let poses: Vec<Pose> = ordered.iter().map(|(_, p, _)| p.clone()).collect();
        let frames: Vec<Vec<Vec3>> = ordered.iter().map(|(_, _, f)| f.clone()).collect();
        let document = character_bake_document(
            character.scene(),
            &stem,
            &times,
            &poses,
            &frames,
            cloth.triangles(),
        )
        .map_err(|e| format!("could not export: {e}"))?;
        Ok(GltfExport {
            document,
            file_stem: stem,
            summary: format!(
                "{} with a cape, {} frames ({:.1} s)",
                self.summary(),
                times.len(),
                times[times.len() - 1]
            ),
        })
    }

    fn start_recording(&mut self) -> bool {
        self.recording.clear();
        self.recording_next = 0;
        self.recorded_time = 0.0;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mannequin_walks_with_its_feet_locked_and_a_cape() {
        let mut scene = CharacterLabScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        let report = &scene.retargeted.report;
        // The biped's 12 joints all find a mannequin joint; the arms stay at rest.
        assert_eq!(report.pairs.len(), 12, "{:?}", report.pairs);
        let sliding = scene.sliding_mm();
        assert_eq!(sliding.len(), 2);
        for (_, _, _, after_worst) in &sliding {
            assert!(*after_worst <= 0.5, "locked feet slide {after_worst} mm");
        }
        let cloth = scene.cloth.as_ref().expect("a cape");
        assert_eq!(cloth.len(), 2000);
        let before = scene.mesh.positions().to_vec();
        for _ in 0..60 {
            scene.step(CLOTH_DT);
        }
        assert!(scene.error.is_none(), "{:?}", scene.error);
        assert!(scene.mesh.positions().iter().all(|p| p.is_finite()));
        assert_ne!(before, scene.mesh.positions());
        assert_eq!(scene.recording.len(), 60);
        let export = scene.export_gltf().expect("an export");
        let (glb, _) = export.document.to_glb().expect("GLB");
        let back = gltf_skin::parse(&glb).expect("reads back");
        assert_eq!(back.instances.len(), 2, "the body and the cape");
        assert_eq!(back.animation.clips.len(), 1);
        // Past the ten seconds kept, the oldest frames are overwritten in place, and
        // the export still runs oldest first.
        let keep = (RECORD_SECONDS / CLOTH_DT) as usize;
        for _ in 0..keep {
            scene.step(CLOTH_DT);
        }
        assert_eq!(scene.recording.len(), keep);
        assert_eq!(scene.recording_next, 60);
        let clip = &gltf_skin::parse(&scene.export_gltf().unwrap().document.to_glb().unwrap().0)
            .unwrap()
            .animation
            .clips[0];
        let expected = (keep - 1) as f32 * CLOTH_DT;
        assert!(
            (clip.duration() - expected).abs() < 1e-3,
            "{}",
            clip.duration()
        );
    }

    #[test]
    fn turning_the_foot_lock_off_lets_the_feet_slide_and_bad_files_keep_the_scene() {
        let mut scene = CharacterLabScene::new();
        scene.foot_lock = false;
        scene.redo().expect("retargets");
        assert!(scene.retargeted.locks.is_empty());
        let pairs = scene.retargeted.report.pairs.len();
        assert!(scene.open_file("broken.bvh", b"HIERARCHY\nROOT").is_err());
        assert!(scene.open_file("broken.glb", b"glTF garbage").is_err());
        assert_eq!(scene.retargeted.report.pairs.len(), pairs);
        // A mesh without a skin is refused by name.
        let mesh = GltfDocument::from_tri_mesh(&generate::icosphere(1.0, 1).unwrap(), "ball")
            .unwrap()
            .to_glb()
            .unwrap()
            .0;
        let error = scene.open_file("ball.glb", &mesh).unwrap_err();
        assert!(error.contains("no skin"), "{error}");
        assert_eq!(scene.target.name, "the mannequin");
    }
}
