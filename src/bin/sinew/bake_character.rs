//! `sinew bake SECONDARY.json --character CHARACTER.glb [--clip C] --frames N --out
//! OUT.glb`: a glTF character playing one of its clips (looped), with the secondary
//! motion the scene describes riding on it, baked into one glTF file.
//!
//! The scene (JSON, every field optional):
//!
//! ```json
//! {
//!   "cape": {"columns": 40, "rows": 50, "width": 1.2, "length": 0.9, "gap": 0.02,
//!            "mass": 0.5, "stretch": 2000, "shear": 200, "bend": 0.5, "damping": 0.05},
//!   "fps": 60, "substeps": 8, "iterations": 2, "thickness": 0.003, "friction": 0.3
//! }
//! ```
//!
//! (`sinew_solver::motion::skinned_cloth::CapeOptions` says what each cape field means;
//! `"cape": {}` takes its defaults). The output holds the character as its file has it
//! (nodes, meshes, skins) with one animation, the clip resampled at every baked frame
//! over the whole bake (so a clip shorter than the bake loops in the file too), and the
//! cape as a mesh node (`cloth`) whose morph weights, in the same animation, play its baked
//! frames (`sinew_geometry::io::gltf_bake::vertex_animation_document`). A run that
//! fails part way writes the frames done before the failure and names the frame.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Deserialize;
use sinew::geometry::clip::Pose;
use sinew::geometry::glam::Vec3;
use sinew::geometry::io::gltf_skin;
use sinew::solver::motion::skinned_cloth::{
    BodyCapsules, CapeOptions, CapsuleFitOptions, SkinnedCloth, cape, character_bake_document,
};
use sinew::solver::rig::{GltfCharacter, SkinningMethod};
use sinew::solver::sim::ClothParams;

use crate::Failure;

/// The cape of a secondary-motion scene (see the module documentation).
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct CapeScene {
    columns: Option<usize>,
    rows: Option<usize>,
    width: Option<f32>,
    length: Option<f32>,
    gap: Option<f32>,
    mass: Option<f64>,
    stretch: Option<f64>,
    shear: Option<f64>,
    bend: Option<f64>,
    damping: Option<f64>,
}

/// A secondary-motion scene (see the module documentation).
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SecondaryScene {
    cape: Option<CapeScene>,
    fps: Option<f64>,
    substeps: Option<usize>,
    iterations: Option<usize>,
    thickness: Option<f32>,
    friction: Option<f64>,
}

impl SecondaryScene {
    fn read(path: &Path) -> Result<Self, Failure> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read the scene: {e}", path.display()))?;
        serde_json::from_str(&text)
            .map_err(|e| format!("{}: not a secondary-motion scene: {e}", path.display()).into())
    }

    fn cape_options(&self) -> Result<Option<CapeOptions>, Failure> {
        let Some(c) = &self.cape else {
            return Ok(None);
        };
        let mut o = CapeOptions::default();
        let m: ClothParams = o.material;
        o.columns = c.columns.unwrap_or(o.columns);
        o.rows = c.rows.unwrap_or(o.rows);
        o.width = c.width.unwrap_or(o.width);
        o.length = c.length.unwrap_or(o.length);
        o.gap = c.gap.unwrap_or(o.gap);
        o.mass = c.mass.unwrap_or(o.mass);
        o.material = ClothParams {
            stretch: c.stretch.unwrap_or(m.stretch),
            shear: c.shear.unwrap_or(m.shear),
            bend: c.bend.unwrap_or(m.bend),
            damping: c.damping.unwrap_or(m.damping),
            mass: m.mass,
        };
        o.material.validate()?;
        let s = &mut o.stepping;
        if let Some(fps) = self.fps {
            if !(fps.is_finite() && fps > 0.0) {
                return Err(format!("fps must be positive, got {fps}").into());
            }
            s.frame_dt = 1.0 / fps;
        }
        s.substeps = self.substeps.unwrap_or(s.substeps);
        s.iterations = self.iterations.unwrap_or(s.iterations);
        s.thickness = self.thickness.unwrap_or(s.thickness);
        s.friction = self.friction.unwrap_or(s.friction);
        Ok(Some(o))
    }
}

/// What `sinew bake --character` needs from the command line.
pub struct CharacterBake<'a> {
    pub scene: &'a Path,
    pub character: &'a Path,
    pub clip: Option<&'a str>,
    pub frames: usize,
    pub every: usize,
    pub out: &'a PathBuf,
    pub quiet: bool,
}

/// Runs `sinew bake --character`.
pub fn run(args: &CharacterBake<'_>) -> Result<(), Failure> {
    let secondary = SecondaryScene::read(args.scene)?;
    let cape_options = secondary.cape_options()?.ok_or_else(|| {
        format!(
            "{}: the scene names no secondary motion (give \"cape\")",
            args.scene.display()
        )
    })?;
    let scene = gltf_skin::read(args.character)?;
    for w in &scene.warnings {
        eprintln!("warning: {}: {w}", args.character.display());
    }
    let names: Vec<String> = scene
        .animation
        .clips
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let clip = match args.clip {
        Some(c) => scene.animation.find_clip(c).ok_or_else(|| {
            format!(
                "{}: no clip '{c}'; the file has {} ({})",
                args.character.display(),
                names.len(),
                names.join(", ")
            )
        })?,
        None if names.is_empty() => {
            return Err(format!(
                "{}: the character has no animation to play (give a file with a clip, for example from `sinew retarget`)",
                args.character.display()
            )
            .into());
        }
        None => 0,
    };
    let duration = scene.animation.clips[clip].duration();
    let mut character = GltfCharacter::new(scene)?;
    let started = Instant::now();
    let body = BodyCapsules::fit(&mut character, &CapsuleFitOptions::default())?;
    let dt = cape_options.stepping.frame_dt;
    let time_of = |f: usize| -> f32 {
        let t = (f as f64 * dt) as f32;
        if duration > 0.0 { t % duration } else { 0.0 }
    };
    // The cape hangs from the clip's first pose, not the rest pose.
    character.evaluate(Some(clip), time_of(0), SkinningMethod::Linear)?;
    let mut cloth: SkinnedCloth = cape(&character, body, &cape_options)?;
    let mut poses: Vec<Pose> = Vec::new();
    let mut frames: Vec<Vec<Vec3>> = Vec::new();
    let mut failure = None;
    for f in 0..=args.frames {
        if f > 0 {
            let stepped = character
                .evaluate(Some(clip), time_of(f), SkinningMethod::Linear)
                .map_err(Failure::from)
                .and_then(|()| cloth.step(&character).map_err(Failure::from));
            if let Err(e) = stepped {
                failure = Some(format!("frame {f} of {} failed: {e}", args.frames));
                break;
            }
        }
        if f % args.every == 0 {
            poses.push(character.pose().clone());
            frames.push(cloth.positions().iter().map(|&p| p.into()).collect());
        }
    }
    let simulating = started.elapsed().as_secs_f64();
    let times: Vec<f32> = (0..frames.len())
        .map(|k| (k as f64 * dt * args.every as f64) as f32)
        .collect();
    if frames.len() >= 2 {
        let name = args
            .scene
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("bake")
            .to_owned();
        let document = character_bake_document(
            character.scene(),
            &name,
            &times,
            &poses,
            &frames,
            cloth.triangles(),
        )?;
        document.write_file(args.out)?;
    }
    if let Some(e) = failure {
        return Err(if frames.len() >= 2 {
            format!(
                "{e}; {} holds the {} keys baked before it",
                args.out.display(),
                frames.len()
            )
        } else {
            format!("{e}; nothing was written")
        }
        .into());
    }
    if frames.len() < 2 {
        return Err(format!(
            "--frames {} with --every {} bakes a single key; give more frames",
            args.frames, args.every
        )
        .into());
    }
    if !args.quiet {
        eprintln!(
            "baked {} keys: {} with a cape of {} particles ({} body capsules, {} substeps a frame) to {}; simulation {simulating:.3} s ({:.3} ms a frame)",
            frames.len(),
            args.character.display(),
            cloth.len(),
            cloth.body().len(),
            cape_options.stepping.substeps,
            args.out.display(),
            1e3 * simulating / args.frames as f64
        );
    }
    Ok(())
}
