//! A skinned, morphed, animated character built in code and written as GLB.
//!
//! The character is a generated capsule arm (`generate::capsule_arm`) with three bones
//! in a chain (shoulder, elbow, wrist), bound by bone-heat weights (Baran and Popovic
//! 2007, `rig::bone_heat_weights`) and turned into a glTF document by
//! `rig::tgf_rig_document` (joint nodes at the bones' tails, inverse bind matrices, the
//! skinned mesh node). Then the example adds, by hand:
//!
//! - a morph target, `bulge`: every vertex of the middle bone pushed out radially by
//!   up to 30% of the radius, most at the middle of the bone (`d = 0.3 r sin(pi s) n_r`
//!   with `s` the position along the bone and `n_r` the radial direction);
//! - one clip, `wave`, with every interpolation glTF has (glTF 2.0 section 3.11): the
//!   shoulder's translation (LINEAR) and rotation (LINEAR, slerped), the elbow's rotation
//!   (CUBICSPLINE, cubic Hermite with tangents, Appendix C), the wrist's scale (STEP) and
//!   the bulge's weight (CUBICSPLINE).
//!
//! `cargo run --release --example 19_export_gltf [-- OUT_DIR]` writes
//! `OUT_DIR/export_character.glb` (with `SINEW_GLTF_OUT` set and no argument, into that
//! folder, where the glTF validator and the three.js playback check read it; else into
//! the system's temporary folder) and prints what it wrote. `tests/gltf_export_checks.rs`
//! builds the same document through [`character`].

use std::path::PathBuf;

use sinew::geometry::curve::{Interpolation, Track};
use sinew::geometry::generate;
use sinew::geometry::glam::{Quat, Vec3};
use sinew::geometry::io::gltf_skin::MorphTarget;
use sinew::geometry::io::gltf_write::{
    ChannelPath, DocumentAnimation, DocumentChannel, GltfDocument, KeySampler,
};
use sinew::geometry::io::tgf::Tgf;
use sinew::solver::rig::{self, BoneHeatOptions, TgfRigOptions};

type Failure = Box<dyn std::error::Error>;

/// Length of the arm (metres).
const LENGTH: f64 = 0.9;
/// Radius of the arm.
const RADIUS: f64 = 0.06;

/// The character's document (see the module documentation).
pub fn character() -> Result<GltfDocument, Failure> {
    let arm = generate::capsule_arm(LENGTH, RADIUS, 3, 6, 16)?;
    let tgf = Tgf {
        joints: arm.joints.clone(),
        bones: arm.bones.clone(),
    };
    let segments = rig::tgf_bone_segments(&tgf)?;
    let options = BoneHeatOptions {
        influences: 4,
        ..Default::default()
    };
    let (weights, _) = rig::bone_heat_weights(&arm.mesh, &segments, &options)?;
    let (mut doc, _) =
        rig::tgf_rig_document(&arm.mesh, &tgf, &weights, &[], &TgfRigOptions::default())?;
    for (b, name) in ["shoulder", "elbow", "wrist"].iter().enumerate() {
        doc.nodes[b].name = (*name).to_string();
    }
    let mesh_node = doc.nodes.len() - 1;
    doc.nodes[mesh_node].name = "arm".into();

    // The bulge: the middle bone's vertices pushed out radially.
    let (a, b) = (arm.joints[1].x, arm.joints[2].x);
    let bulge: Vec<Vec3> = arm
        .mesh
        .positions()
        .iter()
        .map(|p| {
            let s = (p.x - a) / (b - a);
            if (0.0..=1.0).contains(&s) {
                let radial = sinew::geometry::glam::DVec3::new(0.0, p.y, p.z).normalize_or_zero();
                (0.3 * RADIUS * (std::f64::consts::PI * s).sin() * radial).as_vec3()
            } else {
                Vec3::ZERO
            }
        })
        .collect();
    doc.meshes[0].primitives[0].targets.push(MorphTarget {
        positions: Some(bulge),
        normals: None,
    });
    doc.meshes[0].weights = vec![0.0];

    let shoulder_translation = Track::new(
        vec![0.0, 1.0, 2.0],
        vec![Vec3::ZERO, Vec3::new(0.0, 0.1, 0.05), Vec3::ZERO],
        Interpolation::Linear,
    )?;
    let shoulder_rotation = Track::new(
        vec![0.0, 0.5, 1.0, 1.5, 2.0],
        vec![
            Quat::IDENTITY,
            Quat::from_rotation_z(0.6),
            Quat::from_rotation_z(1.1) * Quat::from_rotation_x(0.4),
            Quat::from_rotation_z(0.5),
            Quat::IDENTITY,
        ],
        Interpolation::Linear,
    )?;
    let elbow_rotation = Track::hermite(
        vec![0.0, 0.8, 2.0],
        vec![
            Quat::IDENTITY,
            Quat::from_rotation_z(1.3),
            Quat::from_rotation_y(0.3),
        ],
        vec![
            Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
            Quat::from_xyzw(0.0, 0.0, 0.4, -0.1),
            Quat::from_xyzw(0.0, 0.1, 0.0, 0.0),
        ],
        vec![
            Quat::from_xyzw(0.0, 0.0, 0.5, 0.0),
            Quat::from_xyzw(0.0, 0.0, -0.2, 0.0),
            Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
        ],
    )?;
    let wrist_scale = Track::new(
        vec![0.0, 0.7, 1.4],
        vec![Vec3::ONE, Vec3::new(1.3, 0.8, 0.8), Vec3::ONE],
        Interpolation::Step,
    )?;
    let bulge_weight = Track::hermite(
        vec![0.0, 1.0, 2.0],
        vec![0.0f32, 1.0, 0.0],
        vec![0.0, 0.0, -1.0],
        vec![2.0, 0.0, 0.0],
    )?;
    let channels = vec![
        DocumentChannel {
            node: 0,
            path: ChannelPath::Translation,
            sampler: KeySampler::from_track(&shoulder_translation)?,
        },
        DocumentChannel {
            node: 0,
            path: ChannelPath::Rotation,
            sampler: KeySampler::from_track(&shoulder_rotation)?,
        },
        DocumentChannel {
            node: 1,
            path: ChannelPath::Rotation,
            sampler: KeySampler::from_track(&elbow_rotation)?,
        },
        DocumentChannel {
            node: 2,
            path: ChannelPath::Scale,
            sampler: KeySampler::from_track(&wrist_scale)?,
        },
        DocumentChannel {
            node: mesh_node,
            path: ChannelPath::Weights,
            sampler: KeySampler::from_weight_tracks(&[&bulge_weight])?,
        },
    ];
    doc.animations.push(DocumentAnimation {
        name: "wave".into(),
        channels,
    });
    Ok(doc)
}

fn main() -> Result<(), Failure> {
    let dir = match std::env::args_os().nth(1) {
        Some(d) => PathBuf::from(d),
        None => std::env::var_os("SINEW_GLTF_OUT")
            .map(PathBuf::from)
            .unwrap_or_else(std::env::temp_dir),
    };
    std::fs::create_dir_all(&dir)?;
    let doc = character()?;
    let path = dir.join("export_character.glb");
    let warnings = doc.write_file(&path)?;
    for w in &warnings {
        println!("warning: {w}");
    }
    let prim = &doc.meshes[0].primitives[0];
    let slots = prim.influences.as_ref().map_or(0, |i| i.slots);
    println!("wrote {}", path.display());
    println!(
        "  {} nodes ({}), 1 skin of {} joints",
        doc.nodes.len(),
        doc.nodes
            .iter()
            .map(|n| n.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        doc.skins[0].joints.len()
    );
    println!(
        "  mesh: {} vertices, {} triangles, {slots} influence slots, {} morph target",
        prim.positions.len(),
        prim.triangles.len(),
        prim.targets.len()
    );
    for anim in &doc.animations {
        println!("  clip '{}':", anim.name);
        for ch in &anim.channels {
            println!(
                "    node {} ({}) {:?}: {:?}, {} keys from {} s to {} s",
                ch.node,
                doc.nodes[ch.node].name,
                ch.path,
                ch.sampler.interpolation,
                ch.sampler.times.len(),
                ch.sampler.times[0],
                ch.sampler.times[ch.sampler.times.len() - 1]
            );
        }
    }
    Ok(())
}
