//! `sinew retarget`, run as a user would: 01_01 onto CesiumMan and onto its own BVH,
//! read back with `sinew pose`, against the library's retargeting and the source's own
//! poses; bad maps and targets give errors naming the problem.

use sinew_testsupport::testdata;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinew::geometry::glam::{Mat4, Vec3};
use sinew::geometry::io::bvh::{self, BvhReadOptions};
use sinew::geometry::io::gltf_skin;
use sinew::solver::motion::{Axis, RetargetOptions, Retargeter};

fn sinew(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
        .args(args)
        .output()
        .unwrap()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-cli-retarget-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// `sinew pose FILE --clip C --time T --json`: joint names and world positions.
fn pose(file: &Path, clip: Option<&str>, time: f32) -> Vec<(String, Vec3)> {
    let time = time.to_string();
    let mut args = vec!["pose", file.to_str().unwrap(), "--time", &time, "--json"];
    if let Some(c) = clip {
        args.extend(["--clip", c]);
    }
    let out = sinew(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    json["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| {
            let p = &j["position"];
            let f = |k: usize| p[k].as_f64().unwrap() as f32;
            (
                j["name"].as_str().unwrap().to_owned(),
                Vec3::new(f(0), f(1), f(2)),
            )
        })
        .collect()
}

fn run_ok(args: &[&str]) -> String {
    let out = sinew(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn the_cmu_walk_onto_cesium_man_plays_as_the_library_retargets_it() {
    let (Some(motion_path), Some(target_path)) = (
        testdata::file("assets/bvh/01_01.bvh"),
        testdata::file("assets/gltf/CesiumMan.glb"),
    ) else {
        return;
    };
    let out = temp("cesium_walk.glb");
    let printed = run_ok(&[
        "retarget",
        motion_path.to_str().unwrap(),
        "--onto",
        target_path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(printed.contains("19 joints paired"), "{printed}");
    assert!(printed.contains("LeftFoot -> node_9"), "{printed}");
    // The same retargeting in the library.
    let motion = bvh::read(&motion_path, &BvhReadOptions::default()).unwrap();
    let source = motion.skeleton().unwrap();
    let scene = gltf_skin::read(&target_path).unwrap();
    let target = scene.animation.nodes().clone();
    let options = RetargetOptions {
        target_up: Some(Axis::Y),
        ..Default::default()
    };
    let mut retargeter = Retargeter::new(&source, &target, &options).unwrap();
    let mut local = source.rest_local().to_vec();
    let mut target_local = target.rest_local().to_vec();
    let mut world = vec![Mat4::IDENTITY; target.joint_count()];
    let dt = motion.frame_time() as f32;
    let mut worst = 0.0f32;
    for frame in [0, 400, 1377, motion.frame_count() - 1] {
        motion.local_pose(frame, &mut local).unwrap();
        retargeter.retarget_pose(&local, &mut target_local).unwrap();
        target
            .forward_kinematics(&target_local, &mut world)
            .unwrap();
        for (name, p) in pose(&out, Some("01_01"), frame as f32 * dt) {
            let j = target.find(&name).unwrap();
            worst = worst.max(p.distance(world[j].w_axis.truncate()));
        }
    }
    // CesiumMan is 1.2 m tall; the file stores f32 keys, read back and interpolated.
    assert!(worst < 1e-5, "{worst}");
}

#[test]
fn the_cmu_walk_onto_its_own_bvh_is_the_walk() {
    let Some(motion_path) = testdata::file("assets/bvh/01_01.bvh") else {
        return;
    };
    let out = temp("self.glb");
    run_ok(&[
        "retarget",
        motion_path.to_str().unwrap(),
        "--onto",
        motion_path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let motion = bvh::read(&motion_path, &BvhReadOptions::default()).unwrap();
    let dt = motion.frame_time() as f32;
    for frame in [0usize, 10, 999] {
        let t = frame as f32 * dt;
        let expected = pose(&motion_path, None, t);
        let got = pose(&out, Some("01_01"), t);
        for (name, p) in &expected {
            let (_, q) = got.iter().find(|(n, _)| n == name).unwrap();
            assert!(p.distance(*q) < 1e-4, "{name} at frame {frame}: {p} vs {q}");
        }
    }
}

#[test]
fn foot_lock_holds_the_feet_and_says_by_how_much() {
    let (Some(motion_path), Some(target_path)) = (
        testdata::file("assets/bvh/01_01.bvh"),
        testdata::file("assets/gltf/CesiumMan.glb"),
    ) else {
        return;
    };
    let out = temp("locked.glb");
    let printed = run_ok(&[
        "retarget",
        motion_path.to_str().unwrap(),
        "--onto",
        target_path.to_str().unwrap(),
        "--foot-lock",
        "--out",
        out.to_str().unwrap(),
    ]);
    let lines: Vec<&str> = printed
        .lines()
        .filter(|l| l.starts_with("foot lock"))
        .collect();
    assert_eq!(lines.len(), 2, "{printed}");
    for line in lines {
        // "... worst W after; ..." in metres a frame.
        let after = line.split(" before; ").nth(1).unwrap();
        let worst: f32 = after
            .split("worst ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(worst <= 5e-4, "{line}");
    }
    // A skeleton without legs cannot lock feet.
    let legless = temp("legless.bvh");
    std::fs::write(
        &legless,
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n JOINT Head\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 2 0\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.033333\n0 0 0 0 0 0 0 0 0\n"
    )
    .unwrap();
    let result = sinew(&[
        "retarget",
        motion_path.to_str().unwrap(),
        "--onto",
        legless.to_str().unwrap(),
        "--foot-lock",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        !result.status.success() && stderr.contains("two legs"),
        "{stderr}"
    );
}

#[test]
fn bad_maps_and_targets_are_errors_naming_them() {
    let (Some(motion_path), Some(target_path)) = (
        testdata::file("assets/bvh/01_01.bvh"),
        testdata::file("assets/gltf/CesiumMan.glb"),
    ) else {
        return;
    };
    let map = temp("map.json");
    std::fs::write(&map, r#"{"Hips": "node_2", "LeftFoot": "LeftAnkle"}"#).unwrap();
    let out = temp("never.glb");
    let result = sinew(&[
        "retarget",
        motion_path.to_str().unwrap(),
        "--onto",
        target_path.to_str().unwrap(),
        "--map",
        map.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success());
    assert!(
        stderr.contains("\"LeftAnkle\"") && stderr.contains("target"),
        "{stderr}"
    );
    assert!(!out.exists(), "nothing is written on error");
    let tgf = temp("skeleton.off");
    std::fs::write(&tgf, "OFF\n0 0 0\n").unwrap();
    let result = sinew(&[
        "retarget",
        motion_path.to_str().unwrap(),
        "--onto",
        tgf.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        !result.status.success() && stderr.contains("skeleton.off"),
        "{stderr}"
    );
    let result = sinew(&[
        "retarget",
        motion_path.to_str().unwrap(),
        "--onto",
        target_path.to_str().unwrap(),
        "--source-up",
        "up",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        !result.status.success() && stderr.contains("\"up\""),
        "{stderr}"
    );
}
