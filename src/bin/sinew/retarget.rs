//! `sinew retarget MOTION.bvh --onto TARGET [--map MAP.json] [--source-up AXIS]
//! [--target-up AXIS] [--foot-lock] --out OUT.glb`: plays a BVH clip on another skeleton
//! (`sinew_solver::motion::retarget`) and writes the target with the new clip as glTF.
//! With `--foot-lock`, the feet stay where they land during the contacts found in the
//! source (`sinew_solver::motion::foot_lock`), and the sliding before and after is
//! printed, in the target's units per frame.
//!
//! - TARGET `.gltf`/`.glb`: the character (meshes, skins, its own clips) plus the new
//!   clip, named after the motion file. glTF is +Y up, so `--target-up` defaults to `y`.
//! - TARGET `.bvh`: its skeleton, with a bone mesh skinned to it, and the new clip
//!   instead of its own.
//!
//! Joint names of glTF nodes without names are `node_N`, as `sinew pose` prints them.
//! The command prints what was paired, the joints left at rest, the up axes and the
//! leg-length ratio that scales the root's motion.

use std::path::{Path, PathBuf};

use clap::Args;
use sinew::geometry::Skeleton;
use sinew::geometry::io::bvh::{self, BvhReadOptions};
use sinew::geometry::io::gltf_skin;
use sinew::geometry::io::gltf_write::{BvhExportOptions, GltfDocument};
use sinew::solver::motion::{
    Axis, ContactOptions, JointMap, Leg, RetargetOptions, Retargeter, UpSource, leg_contacts,
    lock_feet,
};

use crate::Failure;

/// Arguments of `sinew retarget`.
#[derive(Args)]
pub struct RetargetArgs {
    /// The motion: a BVH file.
    motion: PathBuf,
    /// The skeleton to play it on: a glTF character (.gltf, .glb) or a BVH.
    #[arg(long)]
    onto: PathBuf,
    /// JSON object of source joint name to target joint name; default: by naming scheme
    /// (CMU, Mixamo, the glTF sample figures) and by equal names.
    #[arg(long)]
    map: Option<PathBuf>,
    /// The source's up axis (x, y, z, -x, -y, -z); default: detected from the rest pose.
    #[arg(long)]
    source_up: Option<String>,
    /// The target's up axis; default: y for glTF, else detected.
    #[arg(long)]
    target_up: Option<String>,
    /// Hold the feet during the contacts found in the source (low and slow ankles).
    #[arg(long)]
    foot_lock: bool,
    /// Output .glb or .gltf.
    #[arg(long)]
    out: PathBuf,
}

fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

fn axis(text: Option<&str>) -> Result<Option<Axis>, Failure> {
    Ok(match text {
        Some(t) => Some(t.parse::<Axis>()?),
        None => None,
    })
}

/// Runs `sinew retarget`.
pub fn run(args: &RetargetArgs) -> Result<(), Failure> {
    if extension(&args.motion) != "bvh" {
        return Err(format!("{}: the motion must be a BVH file", args.motion.display()).into());
    }
    let motion = bvh::read(&args.motion, &BvhReadOptions::default())?;
    for w in &motion.warnings {
        eprintln!("warning: {}: {w}", args.motion.display());
    }
    let source = motion.skeleton()?;
    let target_ext = extension(&args.onto);
    let (target, mut document, node_of_joint, default_up): (Skeleton, GltfDocument, Vec<usize>, _) =
        match target_ext.as_str() {
            "gltf" | "glb" => {
                let scene = gltf_skin::read(&args.onto)?;
                let skeleton = scene.animation.nodes().clone();
                let nodes = (0..skeleton.joint_count())
                    .map(|j| {
                        scene
                            .animation
                            .node_of_joint(j)
                            .ok_or_else(|| format!("joint {j} of the target has no node"))
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                (
                    skeleton,
                    GltfDocument::from_scene(&scene)?,
                    nodes,
                    Some(Axis::Y),
                )
            }
            "bvh" => {
                let target = bvh::read(&args.onto, &BvhReadOptions::default())?;
                let skeleton = target.skeleton()?;
                let mut document =
                    GltfDocument::from_bvh(&target, &BvhExportOptions { bone_mesh: true })?;
                document.animations.clear();
                let nodes = (0..skeleton.joint_count()).collect();
                (skeleton, document, nodes, None)
            }
            other => {
                return Err(format!(
                    "{}: the target must be a glTF character or a BVH (got .{other})",
                    args.onto.display()
                )
                .into());
            }
        };
    let map = match &args.map {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("could not read the joint map {}: {e}", path.display()))?;
            Some(JointMap::from_json(&text).map_err(|e| format!("{}: {e}", path.display()))?)
        }
        None => None,
    };
    let options = RetargetOptions {
        map,
        source_up: axis(args.source_up.as_deref())?,
        target_up: axis(args.target_up.as_deref())?.or(default_up),
    };
    let mut retargeter = Retargeter::new(&source, &target, &options)?;
    let report = retargeter.report().clone();
    let times: Vec<f32> = (0..motion.frame_count())
        .map(|k| (k as f64 * motion.frame_time()) as f32)
        .collect();
    if times.len() < 2 {
        return Err(format!(
            "{}: the motion has fewer than two frames",
            args.motion.display()
        )
        .into());
    }
    let name = args
        .motion
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "retargeted".into());
    let mut frames = retargeter.retarget_frames(times.len(), |k, local| {
        motion.local_pose(k, local).map_err(Into::into)
    })?;
    let mut lock_lines = Vec::new();
    if args.foot_lock {
        let source_legs = Leg::both(&source)?;
        let target_legs = Leg::both(&target)?;
        let options = ContactOptions::default();
        let contacts = leg_contacts(
            &source,
            &source_legs,
            times.len(),
            motion.frame_time() as f32,
            report.source_up.0.vector(),
            &options,
            |k, local| motion.local_pose(k, local).map_err(Into::into),
        )?;
        let locks = lock_feet(&target, &target_legs, &contacts, &mut frames, &options)?;
        for (side, lock) in ["left", "right"].iter().zip(&locks) {
            lock_lines.push(format!(
                "foot lock, {side}: {} contact frames; sliding per frame mean {:.6}, worst {:.6} before; mean {:.6}, worst {:.6} after; {} frames out of reach",
                lock.contact_frames,
                lock.before.mean,
                lock.before.worst,
                lock.after.mean,
                lock.after.worst,
                lock.unreachable
            ));
        }
    }
    let clip = retargeter.clip_from_frames(&name, &times, &frames)?;
    document.add_clip(&clip, &node_of_joint)?;
    let warnings = document.write_file(&args.out)?;
    for w in warnings {
        eprintln!("warning: {w}");
    }

    let names = |s: &Skeleton, j: usize| s.names()[j].clone();
    let up = |(axis, from): (Axis, UpSource)| {
        format!(
            "{} ({})",
            axis.name(),
            match from {
                UpSource::Given => "given",
                UpSource::Detected => "detected",
            }
        )
    };
    println!(
        "retargeted {} frames of {} onto {}: {} joints paired, {} left at rest",
        times.len(),
        args.motion.display(),
        args.onto.display(),
        report.pairs.len(),
        report.unmapped_target.len()
    );
    for &(s, t) in &report.pairs {
        println!("  {} -> {}", names(&source, s), names(&target, t));
    }
    if !report.unmapped_target.is_empty() {
        let rest: Vec<String> = report
            .unmapped_target
            .iter()
            .map(|&t| names(&target, t))
            .collect();
        println!("  at rest: {}", rest.join(", "));
    }
    println!(
        "up: source {}, target {}; leg lengths {:.4} and {:.4}, root motion scaled by {:.5}",
        up(report.source_up),
        up(report.target_up),
        report.leg_lengths.0,
        report.leg_lengths.1,
        report.leg_ratio
    );
    for line in lock_lines {
        println!("{line}");
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
