//! `sinew pose`, run as a user would, against independent values: bvhio's world
//! positions and hand-derived rotations for BVH, the specification-derived world
//! matrices for glTF (see `crates/geometry/tests/data/`).

use sinew_testsupport::testdata;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinew::geometry::glam::{Mat4, Quat, Vec3};

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

fn run(args: &[&str]) -> Output {
    sinew().arg("pose").args(args).output().unwrap()
}

struct Joint {
    name: String,
    position: Vec3,
    rotation: Quat,
}

/// Runs `sinew pose ... --json`, requires success, returns the joints and stderr.
fn pose_json(file: &Path, args: &[&str]) -> (Vec<Joint>, String) {
    let out = sinew()
        .arg("pose")
        .arg(file)
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let joints = json["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| {
            let f = |v: &serde_json::Value, k: usize| v[k].as_f64().unwrap() as f32;
            let (p, r) = (&j["position"], &j["rotation"]);
            Joint {
                name: j["name"].as_str().unwrap().to_string(),
                position: Vec3::new(f(p, 0), f(p, 1), f(p, 2)),
                rotation: Quat::from_xyzw(f(r, 0), f(r, 1), f(r, 2), f(r, 3)),
            }
        })
        .collect();
    (joints, stderr)
}

fn bvh_reference(file: &str, frame: usize) -> Vec<(String, Vec3)> {
    include_str!("../crates/geometry/tests/data/bvh_world_positions.txt")
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|f| f[0] == file && f[1] == frame.to_string())
        .map(|f| {
            let c = |k: usize| f[k].parse::<f32>().unwrap();
            (f[2].to_string(), Vec3::new(c(3), c(4), c(5)))
        })
        .collect()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-cli-pose-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn bvh_frames_match_bvhio_in_hierarchy_order() {
    for (file, frame) in [
        ("01_01.bvh", 777),
        ("bvhio_example.bvh", 1),
        ("sinusoidal.bvh", 45),
    ] {
        let Some(path) = testdata::file(&format!("assets/bvh/{file}")) else {
            return;
        };
        let (joints, _) = pose_json(&path, &["--frame", &frame.to_string()]);
        let reference = bvh_reference(file, frame);
        assert!(!reference.is_empty());
        assert_eq!(
            joints.len(),
            reference.len(),
            "{file}: one entry per joint, no End Sites"
        );
        for (j, (name, p)) in joints.iter().zip(&reference) {
            assert_eq!(&j.name, name);
            assert!(
                j.position.abs_diff_eq(*p, 1e-4),
                "{file} {name}: {} vs {p}",
                j.position
            );
            assert!((j.rotation.length() - 1.0).abs() < 1e-5 && j.rotation.w >= 0.0);
        }
    }
}

#[test]
fn bvh_rotations_and_times() {
    let Some(path) = testdata::file("assets/bvh/sinusoidal.bvh") else {
        return;
    };
    // Frame 45: child2 (and child3 under it) rotated -45 degrees about x; base and
    // child1 unrotated. q = (sin(-22.5 deg), 0, 0, cos(22.5 deg)).
    let (frame, _) = pose_json(&path, &["--frame", "45"]);
    let half = (-45.0f32).to_radians() / 2.0;
    let rx = Quat::from_xyzw(half.sin(), 0.0, 0.0, half.cos());
    for (j, want) in frame.iter().zip([Quat::IDENTITY, Quat::IDENTITY, rx, rx]) {
        assert!(
            j.rotation.abs_diff_eq(want, 1e-6),
            "{}: {:?}",
            j.name,
            j.rotation
        );
    }
    // --time at frame 45's time gives frame 45.
    let dt = 1.0f64 / 60.0;
    let (at_time, _) = pose_json(&path, &["--time", &(45.0 * dt).to_string()]);
    for (a, b) in frame.iter().zip(&at_time) {
        assert!(a.position.abs_diff_eq(b.position, 1e-4));
        assert!(a.rotation.dot(b.rotation).abs() > 1.0 - 1e-6);
    }
    // Halfway between frames 10 (-80 deg) and 11 (-79 deg): slerp gives -79.5 deg, so
    // child3 = (-8, 11 + 3 cos a, 5 + 3 sin a).
    let (mid, _) = pose_json(&path, &["--time", &(10.5 * dt).to_string()]);
    let a = (-79.5f32).to_radians();
    let want = Vec3::new(-8.0, 11.0 + 3.0 * a.cos(), 5.0 + 3.0 * a.sin());
    assert!(
        mid[3].position.abs_diff_eq(want, 1e-4),
        "{} vs {want}",
        mid[3].position
    );
}

#[test]
fn bvh_row_count_rules() {
    let dir = scratch("rows");
    let text = "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1 2 3\n4 5 6\n";
    let extra = dir.join("extra.bvh");
    std::fs::write(&extra, format!("{text}7 8 9\n")).unwrap();
    let (joints, stderr) = pose_json(&extra, &["--frame", "1"]);
    assert!(
        stderr.contains("warning:") && stderr.contains("1 more rows"),
        "{stderr}"
    );
    assert!(
        joints[0]
            .position
            .abs_diff_eq(Vec3::new(4.0, 5.0, 6.0), 0.0)
    );
    let out = run(&[extra.to_str().unwrap(), "--frame", "2"]);
    assert!(!out.status.success(), "only the declared frames are read");

    let fewer = dir.join("fewer.bvh");
    std::fs::write(&fewer, text.replace("Frames: 2", "Frames: 3")).unwrap();
    let out = run(&[fewer.to_str().unwrap(), "--frame", "0"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("line 11") && stderr.contains("2 of the 3 frames"),
        "{stderr}"
    );
    // Text output: one line per joint after a header.
    let out = run(&[extra.to_str().unwrap(), "--frame", "0"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.lines().nth(1).unwrap(), "a\t1 2 3\t0 0 0 1");
    // --frame or --time is required, not both.
    assert!(!run(&[extra.to_str().unwrap()]).status.success());
    assert!(
        !run(&[extra.to_str().unwrap(), "--frame", "0", "--time", "0"])
            .status
            .success()
    );
    assert!(
        !run(&[extra.to_str().unwrap(), "--frame", "0", "--clip", "walk"])
            .status
            .success()
    );
}

/// `(node, world)` rows of the glTF reference at `(file, animation, time)`.
fn gltf_reference(file: &str, time: &str) -> Vec<(usize, Mat4)> {
    include_str!("../crates/geometry/tests/data/gltf_animation_reference.txt")
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|f| f[0] == file && f[2] == time)
        .map(|f| {
            let mut m = [0.0f32; 16];
            for (k, v) in m.iter_mut().enumerate() {
                *v = f[4 + k].parse().unwrap();
            }
            (f[3].parse().unwrap(), Mat4::from_cols_array(&m))
        })
        .collect()
}

#[test]
fn gltf_joints_follow_the_skin_order_and_the_specification() {
    for (file, time) in [
        ("RiggedSimple.glb", "1.04166698"),
        ("CesiumMan.glb", "1.01389003"),
        (
            "asset-generator/Animation_Skin/Animation_Skin_01.gltf",
            "0.5",
        ),
    ] {
        let Some(path) = testdata::file(&format!("assets/gltf/{file}")) else {
            return;
        };
        let reference = gltf_reference(file, time);
        assert!(!reference.is_empty(), "{file} at {time}");
        let (joints, _) = pose_json(&path, &["--time", time, "--clip", "0"]);
        assert_eq!(joints.len(), reference.len(), "{file}: the skin's joints");
        for (j, (node, m)) in joints.iter().zip(&reference) {
            let (_, r, t) = m.to_scale_rotation_translation();
            assert!(
                j.position.abs_diff_eq(t, 1e-4),
                "{file} node {node}: {} vs {t}",
                j.position
            );
            assert!(j.rotation.dot(r).abs() > 1.0 - 1e-5, "{file} node {node}");
        }
    }
    // --frame N is the N-th key time; --clip by index.
    let Some(path) =
        testdata::file("assets/gltf/asset-generator/Animation_Node/Animation_Node_00.gltf")
    else {
        return;
    };
    let (by_frame, _) = pose_json(&path, &["--frame", "1"]);
    let (by_time, _) = pose_json(&path, &["--time", "1", "--clip", "0"]);
    let reference = gltf_reference("asset-generator/Animation_Node/Animation_Node_00.gltf", "1");
    assert_eq!(by_frame.len(), 1, "no skin: every node");
    assert!(by_frame[0].position.abs_diff_eq(by_time[0].position, 0.0));
    assert!(
        by_frame[0]
            .position
            .abs_diff_eq(reference[0].1.w_axis.truncate(), 1e-5)
    );
    let out = run(&[
        path.to_str().unwrap(),
        "--time",
        "0",
        "--clip",
        "no such clip",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no clip 'no such clip'"));
}
