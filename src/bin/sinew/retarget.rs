//! `sinew retarget MOTION.bvh|MOTION.glb [--clip C] [--fps F] --onto TARGET [--map
//! MAP.json] [--source-up AXIS] [--target-up AXIS] [--foot-lock] --out OUT.glb`: plays a
//! BVH clip, or a glTF clip sampled at `--fps` (default 30, from 0 to the clip's end), on
//! another skeleton (`sinew_solver::motion::retarget`) and writes the target with the new
//! clip as glTF. A glTF source is +Y up; its skeleton is its first skin's joints (the
//! nodes above them folded in), or every node when it has no skin.
//! With `--foot-lock`, the feet stay where they land during the contacts found in the
//! source (`sinew_solver::motion::foot_lock`), and the sliding before and after is
//! printed, in the target's units per frame. `--reach JOINT=X,Y,Z@T0:T1` (repeatable)
//! holds a hand or a foot on a point for a while (`sinew_solver::motion::reach`).
//!
//! - TARGET `.gltf`/`.glb`: the character (meshes, skins, its own clips) plus the new
//!   clip, named after the motion file. glTF is +Y up, so `--target-up` defaults to `y`.
//! - TARGET `.bvh`: its skeleton, with a bone mesh skinned to it, and the new clip
//!   instead of its own.
//! - TARGET `.tgf`: a libigl skeleton as joint nodes (`Tgf::skeleton`: joint `N` of the
//!   file is named `joint_N`, its rest pose the file's positions), with a bone mesh and
//!   the new clip. A TGF has no joint names, so `--map` pairs the source's joints with
//!   `joint_N`; the up axis is detected unless `--target-up` is given.
//!
//! Joint names of glTF nodes without names are `node_N`, as `sinew pose` prints them.
//! The command prints what was paired, the joints left at rest, the up axes and the
//! leg-length ratio that scales the root's motion.

use std::path::{Path, PathBuf};

use clap::Args;
use sinew::geometry::clip::Pose;
use sinew::geometry::glam::Mat4;
use sinew::geometry::io::bvh::{self, Bvh, BvhReadOptions};
use sinew::geometry::io::gltf_animation::{self, GltfAnimation, SkinSkeleton};
use sinew::geometry::io::gltf_write::{BvhExportOptions, GltfDocument};
use sinew::geometry::io::{self, gltf_skin};
use sinew::geometry::{Skeleton, Transform};
use sinew::solver::motion::{
    Axis, ContactOptions, HumanJoint, JointMap, NamingScheme, ReachGoal, RetargetOptions,
    SourceFrames, UpSource, retarget_clip,
};

use crate::Failure;

/// Arguments of `sinew retarget`.
#[derive(Args)]
pub struct RetargetArgs {
    /// The motion: a BVH file, or a glTF file with animations.
    motion: PathBuf,
    /// glTF motion: the clip, by name or index (default: the first).
    #[arg(long)]
    clip: Option<String>,
    /// glTF motion: frames per second to sample the clip at (default 30).
    #[arg(long)]
    fps: Option<f64>,
    /// The skeleton to play it on: a glTF character (.gltf, .glb), a BVH or a TGF.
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
    /// A hand or foot target, `JOINT=X,Y,Z@T0:T1`: the target joint JOINT is brought to
    /// the world point (X, Y, Z) (the target's units) from T0 to T1 seconds, blending
    /// over 8 frames on each side, by the IK module's Jacobian solver on the chain
    /// from below the hips (or below the nearest joint with two children: the chain
    /// starts at the spine for a hand, the thigh for a foot) down to it. Repeatable; applied after
    /// the foot lock.
    #[arg(long, value_name = "JOINT=X,Y,Z@T0:T1")]
    reach: Vec<String>,
    /// Output .glb or .gltf.
    #[arg(long)]
    out: PathBuf,
}

/// Frames of blending on each side of a `--reach` hold.
const REACH_BLEND_FRAMES: usize = 8;

/// A `--reach JOINT=X,Y,Z@T0:T1` on `target`, whose frames are at `times`.
fn reach_goal(text: &str, target: &Skeleton, times: &[f32]) -> Result<ReachGoal, Failure> {
    let bad = || format!("--reach {text}: expected JOINT=X,Y,Z@T0:T1 (seconds)");
    let (joint, rest) = text.split_once('=').ok_or_else(bad)?;
    let (point, span) = rest.split_once('@').ok_or_else(bad)?;
    let xyz: Vec<f32> = point
        .split(',')
        .map(|v| v.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    let (t0, t1) = span.split_once(':').ok_or_else(bad)?;
    let (t0, t1): (f32, f32) = (
        t0.trim().parse().map_err(|_| bad())?,
        t1.trim().parse().map_err(|_| bad())?,
    );
    let [x, y, z] = xyz[..] else {
        return Err(bad().into());
    };
    let effector = target.find(joint.trim()).ok_or_else(|| {
        format!(
            "--reach {text}: the target has no joint '{}' (its joints: {})",
            joint.trim(),
            target.names().join(", ")
        )
    })?;
    // The chain starts below the hips (found by the naming schemes), or else below
    // the nearest joint with two children: the spine for a hand, the thigh for a foot,
    // so the hips and the other limbs keep the clip's rotations and the feet stay
    // locked.
    let mut path = vec![effector];
    while let Some(p) = target.parent(path[path.len() - 1]) {
        path.push(p);
    }
    let hips = NamingScheme::detect(target).and_then(|s| s.find(target, HumanJoint::Hips));
    let stop = hips
        .and_then(|h| path.iter().position(|&j| j == h))
        .or_else(|| {
            path.iter()
                .skip(1)
                .position(|&j| target.children(j).len() >= 2)
                .map(|i| i + 1)
        });
    let below = match stop {
        Some(i) if i > 0 => path[i - 1],
        _ => path[path.len().saturating_sub(2)],
    };
    if below == effector {
        return Err(format!(
            "--reach {text}: '{}' has no joint above it to move",
            joint.trim()
        )
        .into());
    }
    let first = times.iter().position(|&t| t >= t0);
    let end = times.iter().rposition(|&t| t <= t1).map(|k| k + 1);
    let (Some(first), Some(end)) = (first, end) else {
        return Err(format!("--reach {text}: {t0}..{t1} s holds no frame of the clip").into());
    };
    if first >= end {
        return Err(format!("--reach {text}: {t0}..{t1} s holds no frame of the clip").into());
    }
    Ok(ReachGoal {
        effector,
        root: below,
        position: sinew::geometry::glam::Vec3::new(x, y, z),
        frames: first..end,
        blend_frames: REACH_BLEND_FRAMES,
    })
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

/// The source motion: a BVH, or one clip of a glTF file sampled at a fixed rate.
enum SourceMotion {
    Bvh(Bvh),
    Gltf {
        doc: Box<GltfAnimation>,
        clip: usize,
        fps: f64,
        frames: usize,
        /// The first skin's joints as a skeleton (ancestors folded in), and each of its
        /// joints' index in the document's nodes; `None` without a skin (every node).
        skin: Option<(SkinSkeleton, Vec<usize>)>,
        pose: Pose,
        world: Vec<Mat4>,
    },
}

impl SourceMotion {
    fn read(path: &Path, clip: Option<&str>, fps: Option<f64>) -> Result<Self, Failure> {
        match extension(path).as_str() {
            "bvh" => {
                if clip.is_some_and(|c| c != "0") || fps.is_some() {
                    return Err(
                        "--clip and --fps are for a glTF motion; a BVH has one clip at \
                                its own frame rate"
                            .into(),
                    );
                }
                let motion = bvh::read(path, &BvhReadOptions::default())?;
                for w in &motion.warnings {
                    eprintln!("warning: {}: {w}", path.display());
                }
                Ok(SourceMotion::Bvh(motion))
            }
            "gltf" | "glb" => {
                let doc = gltf_animation::read(path)?;
                for w in &doc.warnings {
                    eprintln!("warning: {}: {w}", path.display());
                }
                let names: Vec<String> = doc.clips.iter().map(|c| c.name.clone()).collect();
                let index = match clip {
                    Some(c) => doc.find_clip(c).ok_or_else(|| {
                        format!(
                            "{}: no clip '{c}'; the file has {} ({})",
                            path.display(),
                            names.len(),
                            names.join(", ")
                        )
                    })?,
                    None if names.is_empty() => {
                        return Err(format!("{}: the file has no animation", path.display()).into());
                    }
                    None => 0,
                };
                let fps = fps.unwrap_or(30.0);
                if !(fps.is_finite() && fps > 0.0) {
                    return Err(format!("--fps must be positive, got {fps}").into());
                }
                let duration = f64::from(doc.clips[index].duration());
                let frames = (duration * fps + 1e-6).floor() as usize + 1;
                // The skin's joints are the skeleton the clip moves: the nodes above
                // them (a Z-up root, an armature) are not joints of the character.
                let skin = match doc.skins.first() {
                    Some(skin) => {
                        let skeleton = doc.skin_skeleton(0)?;
                        let nodes = skeleton
                            .skin_joint
                            .iter()
                            .map(|&k| {
                                doc.joint_of_node(skin.joints[k])
                                    .ok_or_else(|| format!("skin joint {k} has no node"))
                            })
                            .collect::<Result<Vec<_>, _>>()?;
                        Some((skeleton, nodes))
                    }
                    None => None,
                };
                let pose = doc.rest_pose();
                let world = vec![Mat4::IDENTITY; doc.nodes().joint_count()];
                Ok(SourceMotion::Gltf {
                    doc: Box::new(doc),
                    clip: index,
                    fps,
                    frames,
                    skin,
                    pose,
                    world,
                })
            }
            other => Err(format!(
                "{}: the motion must be a BVH or a glTF file (got .{other})",
                path.display()
            )
            .into()),
        }
    }

    fn skeleton(&self) -> Result<Skeleton, Failure> {
        Ok(match self {
            SourceMotion::Bvh(motion) => motion.skeleton()?,
            SourceMotion::Gltf {
                skin: Some((skin, _)),
                ..
            } => skin.skeleton.clone(),
            SourceMotion::Gltf { doc, .. } => doc.nodes().clone(),
        })
    }

    /// The up axis the format defines: +Y for glTF, none for BVH.
    fn format_up(&self) -> Option<Axis> {
        match self {
            SourceMotion::Bvh(_) => None,
            SourceMotion::Gltf { .. } => Some(Axis::Y),
        }
    }

    fn frame_count(&self) -> usize {
        match self {
            SourceMotion::Bvh(motion) => motion.frame_count(),
            SourceMotion::Gltf { frames, .. } => *frames,
        }
    }

    fn frame_time(&self) -> f64 {
        match self {
            SourceMotion::Bvh(motion) => motion.frame_time(),
            SourceMotion::Gltf { fps, .. } => 1.0 / fps,
        }
    }

    /// The clip's name in the output: the BVH's file stem, or the glTF clip's name.
    fn clip_name(&self, path: &Path) -> String {
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "retargeted".into());
        match self {
            SourceMotion::Gltf { doc, clip, .. } if !doc.clips[*clip].name.is_empty() => {
                doc.clips[*clip].name.clone()
            }
            _ => stem,
        }
    }

    /// The local pose of frame `k`.
    fn local_pose(&mut self, k: usize, local: &mut [Transform]) -> sinew::solver::Result<()> {
        match self {
            SourceMotion::Bvh(motion) => motion.local_pose(k, local).map_err(Into::into),
            SourceMotion::Gltf {
                doc,
                clip,
                fps,
                skin,
                pose,
                world,
                ..
            } => {
                let t = (k as f64 / *fps) as f32;
                doc.world(Some(*clip), t, pose, world)?;
                let Some((skin, nodes)) = skin else {
                    local.copy_from_slice(&pose.local);
                    return Ok(());
                };
                // Each skin joint relative to its joint parent (a root: its world).
                for (i, out) in local.iter_mut().enumerate() {
                    let m = match skin.skeleton.parent(i) {
                        Some(p) => world[nodes[p]].inverse() * world[nodes[i]],
                        None => world[nodes[i]],
                    };
                    *out = Transform::from_mat4(&m).ok_or_else(|| {
                        sinew::solver::Error::invalid_parameter(
                            "motion",
                            format!("joint {i} has a transform that is not a TRS at {t} s"),
                        )
                    })?;
                }
                Ok(())
            }
        }
    }
}

/// Runs `sinew retarget`.
pub fn run(args: &RetargetArgs) -> Result<(), Failure> {
    let mut motion = SourceMotion::read(&args.motion, args.clip.as_deref(), args.fps)?;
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
            "tgf" => {
                let tgf = io::tgf::read(&args.onto)?;
                let (skeleton, _) = tgf
                    .skeleton()
                    .map_err(|e| format!("{}: {e}", args.onto.display()))?;
                let document = GltfDocument::from_skeleton(&skeleton, true)?;
                let nodes = (0..skeleton.joint_count()).collect();
                (skeleton, document, nodes, None)
            }
            other => {
                return Err(format!(
                    "{}: the target must be a glTF character, a BVH or a TGF skeleton (got \
                     .{other})",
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
        source_up: axis(args.source_up.as_deref())?.or(motion.format_up()),
        target_up: axis(args.target_up.as_deref())?.or(default_up),
    };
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
    let name = motion.clip_name(&args.motion);
    let mut source_frames = Vec::with_capacity(times.len());
    let mut local = source.rest_local().to_vec();
    for k in 0..times.len() {
        motion.local_pose(k, &mut local)?;
        source_frames.push(local.clone());
    }
    let reaches = args
        .reach
        .iter()
        .map(|text| reach_goal(text, &target, &times))
        .collect::<Result<Vec<_>, _>>()?;
    let contact_options = ContactOptions::default();
    let made = retarget_clip(
        SourceFrames {
            skeleton: &source,
            frames: &source_frames,
            dt: motion.frame_time(),
        },
        &target,
        &options,
        args.foot_lock.then_some(&contact_options),
        &reaches,
        &name,
    )?;
    let report = made.report;
    let mut lock_lines = Vec::new();
    for (side, lock) in ["left", "right"].iter().zip(&made.locks) {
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
    for (text, r) in args.reach.iter().zip(&made.reaches) {
        lock_lines.push(format!(
            "reach {text}: {} frames solved, the joint at most {:.6} from its target while held",
            r.frames, r.worst_distance
        ));
    }
    let clip = made.clip;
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
