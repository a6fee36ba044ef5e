//! `sinew pose FILE [--clip NAME|INDEX] (--frame N | --time T) [--json]`: world-space
//! position and rotation of every joint of a BVH or glTF file at a frame or a time.
//!
//! - Joints in file order: BVH in HIERARCHY order without End Sites; glTF the first
//!   skin's `joints` order, or every node in index order when there is no skin.
//! - Positions in the file's units; rotations as world quaternions `x y z w`, on the
//!   `w >= 0` hemisphere (glTF: the rotation of the world matrix, its scale divided out).
//! - BVH: `--frame N` is the N-th motion row (0-based); `--time T` interpolates the rows
//!   (`T / frame_time`, rotations by slerp); `--clip` may only name clip 0. glTF:
//!   `--clip` picks an animation by name or index (default: the first; a file without
//!   animations gives its rest pose); `--frame N` is the clip's N-th distinct key time.
//! - Warnings about the input (e.g. more BVH motion rows than `Frames:`) go to stderr.

use std::path::Path;

use sinew::geometry::glam::{Mat4, Quat, Vec3};
use sinew::geometry::io::{bvh, gltf_animation};
use sinew::geometry::transform::Transform;

use crate::Failure;

/// When to pose.
#[derive(Clone, Copy, Debug)]
pub enum At {
    /// A frame (BVH row, glTF key time) index.
    Frame(usize),
    /// A time in seconds.
    Time(f32),
}

struct JointPose {
    name: String,
    position: Vec3,
    rotation: Quat,
}

fn canonical(q: Quat) -> Quat {
    let q = q.normalize();
    if q.w < 0.0 { -q } else { q }
}

/// An f32 as the f64 with the same shortest decimal form (so JSON shows `0.1`, not
/// `0.10000000149011612`).
fn number(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}

pub fn pose(file: &Path, clip: Option<&str>, at: At, json: bool) -> Result<(), Failure> {
    let extension = file
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let (joints, warnings) = match extension.as_str() {
        "bvh" => bvh_pose(file, clip, at)?,
        "gltf" | "glb" => gltf_pose(file, clip, at)?,
        other => {
            return Err(format!(
                "{}: unknown extension '{other}' (expected bvh, gltf or glb)",
                file.display()
            )
            .into());
        }
    };
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    if json {
        let list: Vec<serde_json::Value> = joints
            .iter()
            .map(|j| {
                serde_json::json!({
                    "name": j.name,
                    "position": j.position.to_array().map(number),
                    "rotation": j.rotation.to_array().map(number),
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "joints": list }))?
        );
    } else {
        println!("# joint\tposition x y z\trotation x y z w");
        for j in &joints {
            let p = j.position;
            let q = j.rotation;
            println!(
                "{}\t{} {} {}\t{} {} {} {}",
                j.name, p.x, p.y, p.z, q.x, q.y, q.z, q.w
            );
        }
    }
    Ok(())
}

fn bvh_pose(
    file: &Path,
    clip: Option<&str>,
    at: At,
) -> Result<(Vec<JointPose>, Vec<String>), Failure> {
    let motion = bvh::read(file, &bvh::BvhReadOptions::default())?;
    if let Some(c) = clip
        && c != "0"
    {
        return Err(format!("a BVH file has one clip, 0; there is no clip '{c}'").into());
    }
    let skeleton = motion.skeleton()?;
    let n = skeleton.joint_count();
    let mut local = skeleton.rest_local().to_vec();
    match at {
        At::Frame(f) => motion.local_pose(f, &mut local)?,
        At::Time(t) => {
            if motion.frame_count() == 0 {
                return Err("the BVH file has no frames".into());
            }
            let clip = motion.to_clip("motion")?;
            let mut pose = sinew::geometry::clip::Pose {
                local,
                weights: Vec::new(),
            };
            clip.sample(t, &mut pose)?;
            local = pose.local;
        }
    }
    let mut world = vec![Transform::IDENTITY; n];
    skeleton.forward_kinematics_transforms(&local, &mut world)?;
    let joints = world
        .iter()
        .zip(skeleton.names())
        .map(|(w, name)| JointPose {
            name: name.clone(),
            position: w.translation,
            rotation: canonical(w.rotation),
        })
        .collect();
    Ok((joints, motion.warnings.clone()))
}

fn gltf_pose(
    file: &Path,
    clip: Option<&str>,
    at: At,
) -> Result<(Vec<JointPose>, Vec<String>), Failure> {
    let doc = gltf_animation::read(file)?;
    let names: Vec<String> = doc.clips.iter().map(|c| c.name.clone()).collect();
    let clip_index = match clip {
        Some(c) => Some(doc.find_clip(c).ok_or_else(|| {
            format!(
                "no clip '{c}': the file has {} ({})",
                names.len(),
                names
                    .iter()
                    .enumerate()
                    .map(|(i, n)| format!("{i}: {n}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?),
        None => (!doc.clips.is_empty()).then_some(0),
    };
    let t = match (at, clip_index) {
        (At::Time(t), _) => t,
        (At::Frame(0), None) => 0.0,
        (At::Frame(f), None) => {
            return Err(format!(
                "the file has no animation, so only frame 0 (the rest pose) exists, not {f}"
            )
            .into());
        }
        (At::Frame(f), Some(c)) => {
            let keys = doc.key_times(c);
            *keys.get(f).ok_or_else(|| {
                format!(
                    "frame {f} does not exist: clip {c} has {} key times",
                    keys.len()
                )
            })?
        }
    };
    let mut pose = doc.rest_pose();
    let mut world = vec![Mat4::IDENTITY; doc.nodes().joint_count()];
    doc.world(clip_index, t, &mut pose, &mut world)?;
    let nodes: Vec<usize> = match doc.skins.first() {
        Some(skin) => skin.joints.clone(),
        None => (0..doc.nodes().joint_count()).collect(),
    };
    let joints = nodes
        .iter()
        .filter_map(|&node| {
            let j = doc.joint_of_node(node)?;
            let (_, rotation, position) = world[j].to_scale_rotation_translation();
            Some(JointPose {
                name: doc.nodes().names()[j].clone(),
                position,
                rotation: canonical(rotation),
            })
        })
        .collect();
    Ok((joints, doc.warnings.clone()))
}
