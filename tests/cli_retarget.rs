//! `sinew retarget`, run as a user would: 01_01 onto CesiumMan and onto its own BVH,
//! read back with `sinew pose`, against the library's retargeting and the source's own
//! poses; bad maps and targets give errors naming the problem.

use sinew_testsupport::testdata;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinew::geometry::glam::{Mat4, Vec3};
use sinew::geometry::io::bvh::{self, BvhReadOptions};
use sinew::geometry::io::{gltf_animation, gltf_skin};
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

/// 01_01 onto a TGF of its own skeleton (joints as libigl writes them: positions and
/// bones, no names), paired by a JSON map to `joint_N`: every joint follows the walk.
#[test]
fn the_cmu_walk_onto_a_tgf_of_its_skeleton_is_the_walk() {
    let Some(motion_path) = testdata::file("assets/bvh/01_01.bvh") else {
        return;
    };
    let motion = bvh::read(&motion_path, &BvhReadOptions::default()).unwrap();
    let skeleton = motion.skeleton().unwrap();
    let world = skeleton.rest_world();
    // The file lists the joints in the BVH's order; the bones from parent to child.
    let mut tgf = String::new();
    for (j, w) in world.iter().enumerate() {
        let p = w.w_axis;
        tgf.push_str(&format!("{} {} {} {}\n", j + 1, p.x, p.y, p.z));
    }
    tgf.push_str("#\n");
    for j in 0..skeleton.joint_count() {
        if let Some(p) = skeleton.parent(j) {
            tgf.push_str(&format!("{} {}\n", p + 1, j + 1));
        }
    }
    let tgf_path = temp("walk.tgf");
    std::fs::write(&tgf_path, tgf).unwrap();
    let map: serde_json::Map<String, serde_json::Value> = skeleton
        .names()
        .iter()
        .enumerate()
        .map(|(j, name)| (name.clone(), format!("joint_{}", j + 1).into()))
        .collect();
    let map_path = temp("walk_map.json");
    std::fs::write(&map_path, serde_json::to_string(&map).unwrap()).unwrap();
    let out = temp("walk_on_tgf.glb");
    let printed = run_ok(&[
        "retarget",
        motion_path.to_str().unwrap(),
        "--onto",
        tgf_path.to_str().unwrap(),
        "--map",
        map_path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        printed.contains(&format!(
            "{} joints paired, 0 left at rest",
            skeleton.joint_count()
        )),
        "{printed}"
    );
    let dt = motion.frame_time() as f32;
    for frame in [0usize, 10, 999] {
        let t = frame as f32 * dt;
        let expected = pose(&motion_path, None, t);
        let got = pose(&out, Some("01_01"), t);
        for (j, name) in skeleton.names().iter().enumerate() {
            let (_, p) = expected.iter().find(|(n, _)| n == name).unwrap();
            let tgf_name = format!("joint_{}", j + 1);
            let (_, q) = got.iter().find(|(n, _)| *n == tgf_name).unwrap();
            assert!(p.distance(*q) < 1e-4, "{name} at frame {frame}: {p} vs {q}");
        }
    }
    // Without a map nothing pairs: the error says so.
    let result = sinew(&[
        "retarget",
        motion_path.to_str().unwrap(),
        "--onto",
        tgf_path.to_str().unwrap(),
        "--out",
        out.with_extension("never.glb").to_str().unwrap(),
    ]);
    assert!(!result.status.success());
}

/// A glTF clip as the source: CesiumMan's walk sampled at 30 frames a second and
/// retargeted onto CesiumMan itself is CesiumMan's walk, at every joint.
#[test]
fn a_gltf_clip_onto_its_own_character_is_the_clip() {
    let Some(cesium) = testdata::file("assets/gltf/CesiumMan.glb") else {
        return;
    };
    let out = temp("cesium_on_cesium.glb");
    let printed = run_ok(&[
        "retarget",
        cesium.to_str().unwrap(),
        "--clip",
        "0",
        "--fps",
        "30",
        "--onto",
        cesium.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    // The skin's 19 joints pair; the nodes above them and the mesh node stay at rest.
    assert!(
        printed.contains("19 joints paired, 3 left at rest"),
        "{printed}"
    );
    // The new clip (clip 1 of the output) follows CesiumMan's own at its frames: the
    // root joint where it is, every bone pointing where it points (the lengths are the
    // target's rest lengths, which the clip's own translation keys stretch by up to a
    // millimetre).
    let doc = gltf_animation::read(&cesium).unwrap();
    let skin = doc.skin_skeleton(0).unwrap().skeleton;
    for t in [0.0f32, 0.5, 1.0, 1.9] {
        let expected = pose(&cesium, Some("0"), t);
        let got = pose(&out, Some("1"), t);
        assert_eq!(expected.len(), got.len());
        let at =
            |poses: &[(String, Vec3)], name: &str| poses.iter().find(|(n, _)| n == name).unwrap().1;
        for j in 0..skin.joint_count() {
            let name = &skin.names()[j];
            let Some(parent) = skin.parent(j) else {
                let (p, q) = (at(&expected, name), at(&got, name));
                assert!(p.distance(q) < 1e-5, "root {name} at {t} s: {p} vs {q}");
                continue;
            };
            // The children of a branching joint are fitted together (Kabsch), so where
            // the clip stretches them each points only nearly where it did.
            if skin.children(parent).len() > 1 {
                continue;
            }
            let parent = &skin.names()[parent];
            let d = at(&expected, name) - at(&expected, parent);
            let e = at(&got, name) - at(&got, parent);
            if d.length() > 1e-3 {
                let angle = d.angle_between(e);
                assert!(angle < 1e-3, "{name} at {t} s: off by {angle} rad");
            }
        }
    }
    // A glTF clip that keeps its bone lengths (01_01 converted by `sinew convert`) onto
    // the BVH it came from: every joint where the BVH puts it.
    if let Some(motion_path) = testdata::file("assets/bvh/01_01.bvh") {
        let walk = temp("walk_converted.glb");
        run_ok(&[
            "convert",
            motion_path.to_str().unwrap(),
            "--mesh",
            "bones",
            "--out",
            walk.to_str().unwrap(),
        ]);
        let motion = bvh::read(&motion_path, &BvhReadOptions::default()).unwrap();
        let fps = (1.0 / motion.frame_time()).to_string();
        let back = temp("walk_back.glb");
        run_ok(&[
            "retarget",
            walk.to_str().unwrap(),
            "--fps",
            &fps,
            "--onto",
            motion_path.to_str().unwrap(),
            "--out",
            back.to_str().unwrap(),
        ]);
        let dt = motion.frame_time() as f32;
        for frame in [0usize, 10, 999] {
            let t = frame as f32 * dt;
            let expected = pose(&motion_path, None, t);
            let got = pose(&back, Some("0"), t);
            for (name, p) in &expected {
                let (_, q) = got.iter().find(|(n, _)| n == name).unwrap();
                assert!(p.distance(*q) < 1e-4, "{name} at frame {frame}: {p} vs {q}");
            }
        }
    }
    // A clip that does not exist is named, with the ones that do.
    let result = sinew(&[
        "retarget",
        cesium.to_str().unwrap(),
        "--clip",
        "run",
        "--onto",
        cesium.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        !result.status.success() && stderr.contains("no clip 'run'"),
        "{stderr}"
    );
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

/// `--reach node_15=X,Y,Z@T0:T1`: CesiumMan's right hand is on the point through the
/// hold, read back with `sinew pose`, and the feet stay locked; a joint that does not
/// exist is an error naming it.
#[test]
fn reach_holds_a_hand_on_a_point() {
    let (Some(motion_path), Some(target_path)) = (
        testdata::file("assets/bvh/01_01.bvh"),
        testdata::file("assets/gltf/CesiumMan.glb"),
    ) else {
        return;
    };
    let plain = temp("plain.glb");
    let args = |out: &Path, extra: &[String]| -> Vec<String> {
        let mut a: Vec<String> = [
            "retarget",
            motion_path.to_str().unwrap(),
            "--onto",
            target_path.to_str().unwrap(),
            "--foot-lock",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        a.extend(extra.iter().cloned());
        a
    };
    let run = |v: Vec<String>| run_ok(&v.iter().map(String::as_str).collect::<Vec<_>>());
    run(args(&plain, &[]));
    let at = |file: &Path, t: f32, name: &str| {
        pose(file, Some("01_01"), t)
            .into_iter()
            .find(|(n, _)| n == name)
            .unwrap()
            .1
    };
    let chest = at(&plain, 11.5, "node_12");
    let point = chest + Vec3::new(0.3, 0.05, 0.05);
    let reached = temp("reached.glb");
    let spec = format!("node_15={},{},{}@11:12", point.x, point.y, point.z);
    let printed = run(args(&reached, &["--reach".into(), spec.clone()]));
    assert!(printed.contains(&format!("reach {spec}")), "{printed}");
    for t in [11.25f32, 11.5, 11.75] {
        let hand = at(&reached, t, "node_15");
        assert!(
            hand.distance(point) <= 2e-3,
            "t = {t}: hand {hand}, target {point}"
        );
        // The legs are outside the chain: the feet are where the foot lock put them.
        for foot in ["node_5", "node_9"] {
            let moved = at(&reached, t, foot).distance(at(&plain, t, foot));
            assert!(moved <= 1e-5, "t = {t}: {foot} moved {moved}");
        }
    }
    let result = sinew(
        &args(&reached, &["--reach".into(), "Hand=0,0,0@1:2".into()])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        !result.status.success() && stderr.contains("no joint 'Hand'"),
        "{stderr}"
    );
}
