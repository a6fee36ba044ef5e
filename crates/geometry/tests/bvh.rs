//! BVH import, playback and export against independent references.
//!
//! - World joint positions of the shared BVH files at several frames against the values
//!   the `bvhio` Python package computes (`tests/data/bvh_world_positions.txt`, written by
//!   `tests/data/bvh_world_positions.py`; bvhio reads position channels as replacing the
//!   OFFSET components and applies rotation channels intrinsically in file order, the
//!   conventions of `sinew_geometry::io::bvh`, so no conversion is needed). Tolerance
//!   1e-4 in the file's units: bvhio evaluates in f32, as Sinew does.
//! - `sinusoidal.bvh` against its closed form, derived by hand.
//! - parse -> write -> parse reproduces every channel (to 1e-6; in fact exactly).
//! - poses -> Euler channels -> file -> poses reproduces every rotation.
//! - Bad input gives line-numbered errors; extra motion rows give a warning.

use sinew_testsupport::testdata;

use std::collections::BTreeMap;

use sinew_geometry::Error;
use sinew_geometry::glam::{Mat4, Quat, Vec3};
use sinew_geometry::io::bvh::{self, Bvh, BvhReadOptions};
use sinew_geometry::transform::Transform;

const FILES: [&str; 3] = ["01_01.bvh", "bvhio_example.bvh", "sinusoidal.bvh"];

fn load(name: &str) -> Option<Bvh> {
    let path = testdata::file(&format!("assets/bvh/{name}"))?;
    Some(bvh::read(&path, &BvhReadOptions::default()).unwrap())
}

/// `(file, frame) -> [(joint, position)]` from the bvhio reference file.
fn bvhio_reference() -> BTreeMap<(String, usize), Vec<(String, Vec3)>> {
    let text = include_str!("data/bvh_world_positions.txt");
    let mut out: BTreeMap<(String, usize), Vec<(String, Vec3)>> = BTreeMap::new();
    for line in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f.len(), 6, "bad reference line {line:?}");
        let p = Vec3::new(
            f[3].parse().unwrap(),
            f[4].parse().unwrap(),
            f[5].parse().unwrap(),
        );
        out.entry((f[0].to_string(), f[1].parse().unwrap()))
            .or_default()
            .push((f[2].to_string(), p));
    }
    out
}

#[test]
fn world_positions_agree_with_bvhio() {
    let reference = bvhio_reference();
    assert!(
        reference.len() >= 13,
        "the reference has {} frames",
        reference.len()
    );
    let mut checked = 0;
    let mut worst = 0.0f32;
    for ((file, frame), joints) in &reference {
        let Some(bvh) = load(file) else { return };
        let names: Vec<&str> = bvh.joints().iter().map(|j| j.name.as_str()).collect();
        let expected_names: Vec<&str> = joints.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, expected_names, "{file}: joints in HIERARCHY order");
        let world = bvh.world_positions(*frame).unwrap();
        for ((name, expected), got) in joints.iter().zip(&world) {
            let err = (*got - *expected).abs().max_element();
            worst = worst.max(err);
            assert!(
                err <= 1e-4,
                "{file} frame {frame} joint {name}: {got} vs bvhio {expected} (error {err})"
            );
            checked += 1;
        }
    }
    println!("{checked} joint positions agree with bvhio; largest difference {worst:e}");
}

#[test]
fn sinusoidal_follows_its_closed_form() {
    let Some(bvh) = load("sinusoidal.bvh") else {
        return;
    };
    assert_eq!(bvh.frame_count(), 120);
    assert!((bvh.frame_time() - 1.0 / 60.0).abs() < 1e-15);
    // base at (-3, 6, 5); child1 = base + (0, 5, 0); child2 = child1 + (-5, 0, 0);
    // child2 rotates by theta about x (its Xrotation channel), so
    // child3 = child2 + Rx(theta) (0, 3, 0) = (-8, 11 + 3 cos theta, 5 + 3 sin theta).
    for frame in 0..bvh.frame_count() {
        let theta = (bvh.joint_channels(frame, 2).unwrap()[0] as f32).to_radians();
        let p = bvh.world_positions(frame).unwrap();
        let expected = [
            Vec3::new(-3.0, 6.0, 5.0),
            Vec3::new(-3.0, 11.0, 5.0),
            Vec3::new(-8.0, 11.0, 5.0),
            Vec3::new(-8.0, 11.0 + 3.0 * theta.cos(), 5.0 + 3.0 * theta.sin()),
        ];
        for (got, want) in p.iter().zip(expected) {
            assert!(
                got.abs_diff_eq(want, 1e-5),
                "frame {frame}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn import_export_import_reproduces_every_channel() {
    for name in FILES {
        let Some(first) = load(name) else { return };
        for scale in [1.0, 0.01] {
            let a = if scale == 1.0 {
                first.clone()
            } else {
                let path = testdata::file(&format!("assets/bvh/{name}")).unwrap();
                bvh::read(&path, &BvhReadOptions { scale }).unwrap()
            };
            let mut bytes = Vec::new();
            bvh::write(&mut bytes, &a).unwrap();
            let b = bvh::parse(&bytes, &BvhReadOptions::default()).unwrap();
            assert_eq!(a.joints(), b.joints(), "{name}: hierarchy");
            assert_eq!(a.end_sites(), b.end_sites(), "{name}: end sites");
            assert_eq!(a.frame_count(), b.frame_count());
            assert_eq!(a.frame_time(), b.frame_time());
            let worst = a
                .frames()
                .iter()
                .zip(b.frames())
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(worst <= 1e-6, "{name}: channel difference {worst}");
            assert!(b.warnings.is_empty());
        }
        // The scale applies to offsets and position channels only.
        let path = testdata::file(&format!("assets/bvh/{name}")).unwrap();
        let cm = bvh::read(&path, &BvhReadOptions { scale: 0.01 }).unwrap();
        let p1 = first.world_positions(0).unwrap();
        let p2 = cm.world_positions(0).unwrap();
        for (a, b) in p1.iter().zip(&p2) {
            assert!(
                (*a * 0.01).abs_diff_eq(*b, 1e-5),
                "{name}: scaled {a} vs {b}"
            );
        }
    }
}

fn same_rotation(a: Quat, b: Quat) -> bool {
    a.dot(b).abs() > 1.0 - 1e-6
}

#[test]
fn poses_survive_euler_export() {
    for name in FILES {
        let Some(a) = load(name) else { return };
        let n = a.joints().len();
        let frames: Vec<usize> = (0..a.frame_count()).step_by(97).collect();
        let poses: Vec<Vec<Transform>> = frames
            .iter()
            .map(|&f| {
                let mut local = vec![Transform::IDENTITY; n];
                a.local_pose(f, &mut local).unwrap();
                local
            })
            .collect();
        let rebuilt = a.with_poses(&poses, a.frame_time()).unwrap();
        let mut bytes = Vec::new();
        bvh::write(&mut bytes, &rebuilt).unwrap();
        let b = bvh::parse(&bytes, &BvhReadOptions::default()).unwrap();
        assert_eq!(b.frame_count(), frames.len());
        for (k, pose) in poses.iter().enumerate() {
            let mut back = vec![Transform::IDENTITY; n];
            b.local_pose(k, &mut back).unwrap();
            for (i, (x, y)) in pose.iter().zip(&back).enumerate() {
                assert!(
                    same_rotation(x.rotation, y.rotation),
                    "{name} frame {} joint {i}: {:?} vs {:?}",
                    frames[k],
                    x.rotation,
                    y.rotation
                );
                assert!(x.translation.abs_diff_eq(y.translation, 1e-5));
            }
        }
    }
}

#[test]
fn clip_playback_matches_the_frames() {
    let Some(a) = load("bvhio_example.bvh") else {
        return;
    };
    let skeleton = a.skeleton().unwrap();
    let clip = a.to_clip("take").unwrap();
    let n = skeleton.joint_count();
    assert!((clip.duration() - a.frame_time() as f32).abs() < 1e-7);
    let mut frame0 = vec![Transform::IDENTITY; n];
    let mut frame1 = vec![Transform::IDENTITY; n];
    a.local_pose(0, &mut frame0).unwrap();
    a.local_pose(1, &mut frame1).unwrap();
    let mut pose = sinew_geometry::clip::Pose::rest(&skeleton, 0);
    for (t, expected) in [(0.0, &frame0), (a.frame_time() as f32, &frame1)] {
        clip.sample(t, &mut pose).unwrap();
        for (x, y) in pose.local.iter().zip(expected.iter()) {
            assert!(same_rotation(x.rotation, y.rotation));
            assert!(x.translation.abs_diff_eq(y.translation, 1e-5));
        }
    }
    // Halfway: slerp of the two frames, and forward kinematics runs on it.
    clip.sample(0.5 * a.frame_time() as f32, &mut pose).unwrap();
    for i in 0..n {
        let half = frame0[i].rotation.slerp(frame1[i].rotation, 0.5);
        assert!(same_rotation(pose.local[i].rotation, half), "joint {i}");
    }
    let mut world = vec![Mat4::IDENTITY; n];
    skeleton
        .forward_kinematics(&pose.local, &mut world)
        .unwrap();
    let ends = a.end_site_positions(&world);
    assert_eq!(ends.len(), a.end_sites().len());
}

const SMALL: &str = "HIERARCHY
ROOT hip
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT knee
  {
    OFFSET 0 -1 0
    CHANNELS 3 Xrotation Yposition Zrotation
    End Site
    {
      OFFSET 0 -1 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 0 0 0 90 -2 0
1 2 3 0 0 0 0 -1 0
";

fn parse(text: &str) -> sinew_geometry::Result<Bvh> {
    bvh::parse(text.as_bytes(), &BvhReadOptions::default())
}

fn expect_line(text: &str, line: usize, needle: &str) {
    match parse(text) {
        Err(Error::Parse {
            line: l, message, ..
        }) if l == line && message.contains(needle) => {}
        other => panic!("expected a parse error at line {line} with {needle:?}, got {other:?}"),
    }
}

#[test]
fn position_channels_on_any_joint_replace_the_offset() {
    let b = parse(SMALL).unwrap();
    let p = b.world_positions(0).unwrap();
    // hip at (1, 2, 3); knee: Rx(90) then its Yposition -2 replaces the offset's y.
    assert!(p[0].abs_diff_eq(Vec3::new(1.0, 2.0, 3.0), 1e-6));
    assert!(p[1].abs_diff_eq(Vec3::new(1.0, 0.0, 3.0), 1e-6));
    let skeleton = b.skeleton().unwrap();
    let mut local = vec![Transform::IDENTITY; 2];
    b.local_pose(0, &mut local).unwrap();
    let mut world = vec![Mat4::IDENTITY; 2];
    skeleton.forward_kinematics(&local, &mut world).unwrap();
    // The end site hangs 1 below the knee in the knee's frame; Rx(90) maps (0, -1, 0)
    // to (0, -cos 90, -sin 90) = (0, 0, -1).
    let end = b.end_site_positions(&world)[0];
    assert!(end.abs_diff_eq(Vec3::new(1.0, 0.0, 2.0), 1e-6), "{end}");
}

#[test]
fn bad_input_names_the_line() {
    let replace = |from: &str, to: &str| SMALL.replacen(from, to, 1);
    expect_line(
        &replace("90 -2 0\n", "90 -2\n"),
        19,
        "frame 0 has 8 values, but the hierarchy has 9 channels",
    );
    expect_line(
        &replace("0 0 0 0 -1 0\n", "0 0 0 0 -1 0 7\n"),
        20,
        "frame 1 has 10 values",
    );
    expect_line(
        &replace("Xrotation Yposition", "Xrotation Wposition"),
        9,
        "unknown channel name 'Wposition'",
    );
    expect_line(
        &replace("CHANNELS 3 X", "CHANNELS 4 X"),
        9,
        "announces 4 channels but names 3",
    );
    expect_line(
        &replace("90 -2 0", "90 abc 0"),
        19,
        "expected a number for channel 7 of frame 0, found 'abc'",
    );
    expect_line(&replace("90 -2 0", "90 nan 0"), 19, "finite");
    expect_line(
        &replace("Frames: 2", "Frames: 3"),
        20,
        "ends after 2 of the 3 frames",
    );
    expect_line(&replace("Frames: 2", "Frames: two"), 17, "frame count");
    expect_line(
        &replace("OFFSET 0 -1 0\n    CHANNELS", "OFFSET 0 -1\n    CHANNELS"),
        8,
        "needs 3 values on its line, found 2",
    );
    expect_line(
        &SMALL[..SMALL.find("MOTION").unwrap()].replace("}\n}\n", "}\n"),
        14,
        "ends before",
    );
    expect_line("", 1, "ends before 'HIERARCHY'");
    expect_line(
        &replace("HIERARCHY", "HIERARCH"),
        1,
        "starts with 'HIERARCHY'",
    );
    expect_line(&replace("Frame Time: 0.5", "Frame Time: 0"), 18, "positive");
    expect_line(
        &replace(
            "      OFFSET 0 -1 0\n    }",
            "      OFFSET 0 -1 0\n      CHANNELS 1 Xrotation\n    }",
        ),
        13,
        "an End Site holds only an OFFSET",
    );
}

#[test]
fn extra_motion_rows_are_read_with_a_warning() {
    let text = format!("{SMALL}4 5 6 0 0 0 0 0 0\n\n7 8 9 0 0 0 0 0 0\n");
    let b = parse(&text).unwrap();
    assert_eq!(b.frame_count(), 2);
    assert_eq!(b.warnings.len(), 1);
    assert!(b.warnings[0].contains("2 more rows"), "{}", b.warnings[0]);
    assert!(b.warnings[0].contains("line 21"), "{}", b.warnings[0]);
    assert_eq!(b.frame(1).unwrap(), parse(SMALL).unwrap().frame(1).unwrap());
}

#[test]
fn mutated_files_never_panic_and_accepted_ones_round_trip() {
    // A deterministic stand-in for the fuzz target (`fuzz/fuzz_targets/bvh.rs`): random
    // byte edits of a valid file (linear congruential generator, fixed seed).
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = |n: usize| {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((state >> 33) as usize) % n.max(1)
    };
    let alphabet = b" \n\t{}-.0123456789eEXYZpositionrtaSEndJOINTROOTFrames:Time";
    let mut accepted = 0;
    for _ in 0..3000 {
        let mut bytes = SMALL.as_bytes().to_vec();
        for _ in 0..1 + next(4) {
            let at = next(bytes.len());
            match next(3) {
                0 => bytes[at] = alphabet[next(alphabet.len())],
                1 => {
                    bytes.remove(at);
                }
                _ => bytes.insert(at, alphabet[next(alphabet.len())]),
            }
        }
        let result = std::panic::catch_unwind(|| bvh::parse(&bytes, &BvhReadOptions::default()));
        let parsed = result.unwrap_or_else(|_| {
            panic!(
                "the parser panicked on {:?}",
                String::from_utf8_lossy(&bytes)
            )
        });
        if let Ok(a) = parsed {
            accepted += 1;
            let mut out = Vec::new();
            bvh::write(&mut out, &a).unwrap();
            let b = bvh::parse(&out, &BvhReadOptions::default()).unwrap();
            assert_eq!(a.joints(), b.joints());
            assert_eq!(a.frames(), b.frames());
            if a.frame_count() > 0 {
                a.world_positions(0).unwrap();
            }
        }
    }
    assert!(
        accepted > 0,
        "some mutations (e.g. of a value's digits) stay valid"
    );
}

#[test]
fn a_skeleton_and_its_poses_export_to_bvh() {
    // Export from a skeleton (the path for generated motion): a ZXY layout, the poses
    // of the original file, then the world positions of the written file must match.
    let Some(a) = load("bvhio_example.bvh") else {
        return;
    };
    let skeleton = a.skeleton().unwrap();
    let layout = Bvh::layout_for(&skeleton, [2, 0, 1]).unwrap();
    let n = skeleton.joint_count();
    let poses: Vec<Vec<Transform>> = (0..a.frame_count())
        .map(|f| {
            let mut local = vec![Transform::IDENTITY; n];
            a.local_pose(f, &mut local).unwrap();
            local
        })
        .collect();
    let out = layout.with_poses(&poses, a.frame_time()).unwrap();
    let mut bytes = Vec::new();
    bvh::write(&mut bytes, &out).unwrap();
    let b = bvh::parse(&bytes, &BvhReadOptions::default()).unwrap();
    assert_eq!(b.joints()[0].channels.len(), 6);
    assert_eq!(b.joints()[1].channels.len(), 3);
    for f in 0..a.frame_count() {
        let (p, q) = (a.world_positions(f).unwrap(), b.world_positions(f).unwrap());
        for (x, y) in p.iter().zip(&q) {
            assert!(x.abs_diff_eq(*y, 1e-4), "frame {f}: {x} vs {y}");
        }
    }
    assert!(Bvh::layout_for(&skeleton, [0, 0, 1]).is_err());
}
