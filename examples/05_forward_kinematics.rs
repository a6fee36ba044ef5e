//! Forward kinematics: joint angles in, world positions out, with the numbers that say
//! whether it is right: a planar three-link arm against its closed form, bone lengths
//! that no pose can change, and (given a BVH file) mocap playback with end-site tips.
//!
//! `cargo run --release --example 05_forward_kinematics [FILE.bvh]`

use std::time::Instant;

use sinew::geometry::glam::{Mat4, Quat, Vec3};
use sinew::geometry::io::bvh;
use sinew::geometry::{Skeleton, Transform};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // A planar arm in the XY plane: shoulder at the origin, links of 0.30, 0.25, 0.10 m.
    let lengths = [0.30f32, 0.25, 0.10];
    let arm = Skeleton::new(
        vec![
            "shoulder".into(),
            "elbow".into(),
            "wrist".into(),
            "fingertip".into(),
        ],
        vec![None, Some(0), Some(1), Some(2)],
        vec![
            Transform::IDENTITY,
            Transform::from_translation(Vec3::X * lengths[0]),
            Transform::from_translation(Vec3::X * lengths[1]),
            Transform::from_translation(Vec3::X * lengths[2]),
        ],
    )?;
    println!(
        "arm: {} joints, bone lengths {:?} m, end effectors {:?}",
        arm.joint_count(),
        arm.bone_lengths(),
        arm.end_effectors()
    );

    let angles = [0.6f32, -1.1, 0.4];
    let mut local = arm.rest_local().to_vec();
    for (k, a) in angles.iter().enumerate() {
        local[k].rotation = Quat::from_rotation_z(*a);
    }
    let mut world = vec![Mat4::IDENTITY; arm.joint_count()];
    arm.forward_kinematics(&local, &mut world)?;

    // Closed form: p_{k+1} = p_k + l_k (cos s_k, sin s_k), s_k = a_0 + ... + a_k.
    println!("\njoint       FK position              closed form              |error|");
    let mut p = Vec3::ZERO;
    let mut s = 0.0f32;
    let mut worst = 0.0f32;
    for (i, w) in Skeleton::positions(&world).enumerate() {
        if i > 0 {
            s += angles[i - 1];
            p += lengths[i - 1] * Vec3::new(s.cos(), s.sin(), 0.0);
        }
        let err = (w - p).length();
        worst = worst.max(err);
        println!(
            "{:10} ({:+.5}, {:+.5}, {:+.5})  ({:+.5}, {:+.5}, {:+.5})  {err:.1e}",
            arm.name(i).unwrap_or("?"),
            w.x,
            w.y,
            w.z,
            p.x,
            p.y,
            p.z
        );
    }
    println!("largest error {worst:.1e} m (f32)");

    // Bone lengths are invariant under any pose.
    let mut posed = arm.rest_local().to_vec();
    let mut max_change = 0.0f32;
    for trial in 0..100 {
        for (k, t) in posed.iter_mut().enumerate() {
            let a = (trial * 7 + k * 3) as f32 * 0.37;
            t.rotation = Quat::from_euler(
                sinew::geometry::glam::EulerRot::ZXY,
                a.sin() * 2.0,
                a.cos(),
                (a * 1.3).sin(),
            );
        }
        arm.forward_kinematics(&posed, &mut world)?;
        for i in 1..arm.joint_count() {
            let parent = arm.parent(i).unwrap_or(0);
            let d = world[i]
                .w_axis
                .truncate()
                .distance(world[parent].w_axis.truncate());
            max_change = max_change.max((d - lengths[i - 1]).abs());
        }
    }
    println!("100 random 3D poses: bone lengths change by at most {max_change:.1e} m");

    // Mocap playback through the same forward kinematics.
    if let Some(path) = std::env::args().nth(1) {
        let motion = bvh::read(std::path::Path::new(&path), &bvh::BvhReadOptions::default())?;
        for w in &motion.warnings {
            println!("warning: {w}");
        }
        let skeleton = motion.skeleton()?;
        println!(
            "\n{path}: {} joints, {} end sites, {} frames at {:.1} fps",
            skeleton.joint_count(),
            motion.end_sites().len(),
            motion.frame_count(),
            1.0 / motion.frame_time()
        );
        let mut local = skeleton.rest_local().to_vec();
        let mut world = vec![Mat4::IDENTITY; skeleton.joint_count()];
        let start = Instant::now();
        for f in 0..motion.frame_count() {
            motion.local_pose(f, &mut local)?;
            skeleton.forward_kinematics(&local, &mut world)?;
        }
        let elapsed = start.elapsed();
        println!(
            "played every frame in {:.2} ms ({:.2} us per frame, channels to world matrices)",
            elapsed.as_secs_f64() * 1e3,
            elapsed.as_secs_f64() * 1e6 / motion.frame_count().max(1) as f64
        );
        let last = motion.frame_count().saturating_sub(1);
        let mut shown = vec![0, motion.frame_count() / 2, last];
        shown.dedup();
        for f in shown {
            motion.local_pose(f, &mut local)?;
            skeleton.forward_kinematics(&local, &mut world)?;
            let tips = motion.end_site_positions(&world);
            let root = world[0].w_axis.truncate();
            println!("frame {f:5}: root at {root:.3}; end sites:");
            for (e, tip) in motion.end_sites().iter().zip(&tips) {
                println!("    {:20} {tip:.3}", skeleton.name(e.parent).unwrap_or("?"));
            }
        }
    }
    Ok(())
}
