//! Retargeting a motion capture onto a character and keeping its feet planted: the CMU
//! walk 01_01 (a BVH in inches, its own skeleton and names) onto CesiumMan (a glTF in
//! metres with 19 unnamed joints), then the feet locked during the contacts found in the
//! source. Prints what was paired, the leg ratio, and the foot sliding during the
//! contacts without and with the lock, in millimetres a frame; writes the result as GLB.
//!
//! `SINEW_TESTDATA=../shared cargo run --release --example 21_retarget [-- OUT.glb]`
//! (the shared data holds both files; without it the example says so and stops).

use std::path::PathBuf;
use std::time::Instant;

use sinew::geometry::glam::Vec3;
use sinew::geometry::io::bvh::{self, BvhReadOptions};
use sinew::geometry::io::gltf_skin;
use sinew::geometry::io::gltf_write::GltfDocument;
use sinew::solver::motion::{
    Axis, ContactOptions, Leg, RetargetOptions, Retargeter, leg_contacts, lock_feet,
};

type Failure = Box<dyn std::error::Error>;

fn main() -> Result<(), Failure> {
    let Some(data) = std::env::var_os("SINEW_TESTDATA").map(PathBuf::from) else {
        println!(
            "21_retarget: SINEW_TESTDATA is not set, so 01_01.bvh and CesiumMan.glb are not available"
        );
        return Ok(());
    };
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("01_01_on_cesium_man.glb"));
    let motion = bvh::read(
        &data.join("assets/bvh/01_01.bvh"),
        &BvhReadOptions::default(),
    )?;
    let scene = gltf_skin::read(&data.join("assets/gltf/CesiumMan.glb"))?;
    let source = motion.skeleton()?;
    let target = scene.animation.nodes().clone();

    let started = Instant::now();
    let options = RetargetOptions {
        target_up: Some(Axis::Y), // glTF is +Y up; the BVH's up is detected (hips to head)
        ..Default::default()
    };
    let mut retargeter = Retargeter::new(&source, &target, &options)?;
    let report = retargeter.report().clone();
    let n = motion.frame_count();
    let dt = motion.frame_time() as f32;
    let mut frames = retargeter.retarget_frames(n, |k, local| {
        motion.local_pose(k, local).map_err(Into::into)
    })?;
    let retarget_seconds = started.elapsed().as_secs_f64();
    println!(
        "01_01 onto CesiumMan: {} joints paired ({} of the target left at rest), up {} -> {}, \
         leg lengths {:.2} in and {:.3} m, root motion scaled by {:.5}",
        report.pairs.len(),
        report.unmapped_target.len(),
        report.source_up.0.name(),
        report.target_up.0.name(),
        report.leg_lengths.0,
        report.leg_lengths.1,
        report.leg_ratio
    );
    println!(
        "retargeted {n} frames in {:.1} ms ({:.1} us a frame)",
        1e3 * retarget_seconds,
        1e6 * retarget_seconds / n as f64
    );

    // Contacts: where the source's ankles are low and slow.
    let contact_options = ContactOptions::default();
    let contacts = leg_contacts(
        &source,
        &Leg::both(&source)?,
        n,
        dt,
        Vec3::Y,
        &contact_options,
        |k, local| motion.local_pose(k, local).map_err(Into::into),
    )?;
    let started = Instant::now();
    let locks = lock_feet(
        &target,
        &Leg::both(&target)?,
        &contacts,
        &mut frames,
        &contact_options,
    )?;
    let lock_seconds = started.elapsed().as_secs_f64();
    for (side, lock) in ["left", "right"].iter().zip(&locks) {
        println!(
            "{side} foot: {} contact frames; sliding mean {:.3} mm, worst {:.3} mm a frame \
             unlocked; mean {:.4} mm, worst {:.4} mm locked",
            lock.contact_frames,
            1e3 * lock.before.mean,
            1e3 * lock.before.worst,
            1e3 * lock.after.mean,
            1e3 * lock.after.worst
        );
    }
    println!(
        "foot lock: {:.1} ms for {n} frames ({:.1} us a frame)",
        1e3 * lock_seconds,
        1e6 * lock_seconds / n as f64
    );

    let times: Vec<f32> = (0..n).map(|k| k as f32 * dt).collect();
    let clip = retargeter.clip_from_frames("01_01", &times, &frames)?;
    let mut document = GltfDocument::from_scene(&scene)?;
    let nodes: Vec<usize> = (0..target.joint_count())
        .map(|j| {
            scene
                .animation
                .node_of_joint(j)
                .ok_or("a joint without a node")
        })
        .collect::<Result<_, _>>()?;
    document.add_clip(&clip, &nodes)?;
    document.write_file(&out)?;
    println!("wrote {} (play the clip \"01_01\")", out.display());
    Ok(())
}
