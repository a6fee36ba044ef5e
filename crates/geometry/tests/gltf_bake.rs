//! The streaming vertex-animation writer (`io::gltf_bake`) against Sinew's glTF reader.
//!
//! A bake is read back with [`gltf_skin::read`] and played as `sinew pose` and
//! `GltfCharacter` play it: the clip's morph weights sampled at time `t`
//! ([`GltfAnimation::world`]), then `p = p_0 + sum_j w_j d_j`, moved by the node's world
//! matrix. At every key the result must be the frame pushed, and half way between two
//! keys the mean of the two frames (linear weights), to `1e-6` of the frames' largest
//! coordinate: f32 stores the base and the displacements, each rounded to half an ulp
//! (6e-8 relative), and the sum rounds once more, so a correct file is within about
//! 2e-7 of that scale, while a wrong key, a wrong target or a wrong sign is off by the
//! motion itself (here 0.1 to 1).
//!
//! Also: the same bake twice gives the same bytes (GLB and `.gltf`), GLB and `.gltf`
//! play the same, a bake dropped or stopped part way is a valid file with the frames
//! done, the temporary file is gone in every case, pushing frames allocates nothing,
//! and bad input or an unwritable path is an error naming the problem.
//!
//! With `SINEW_GLTF_OUT` set, the files are written there (for the Khronos validator).

use std::path::{Path, PathBuf};

use sinew_geometry::Error;
use sinew_geometry::glam::Vec3;
use sinew_geometry::io::gltf_bake::{BakeMesh, BakeOptions, VertexAnimationWriter};
use sinew_geometry::io::gltf_skin;

sinew_testsupport::count_allocations!();

fn out_dir(sub: &str) -> PathBuf {
    let base = match std::env::var_os("SINEW_GLTF_OUT") {
        Some(dir) => PathBuf::from(dir),
        None => std::env::temp_dir().join(format!("sinew-gltf-bake-{}", std::process::id())),
    };
    let dir = base.join(sub);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A 6 x 5 grid of vertices in the xy plane and its triangles.
fn grid() -> BakeMesh {
    let (nx, ny) = (6u32, 5u32);
    let mut positions = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            positions.push(Vec3::new(i as f32 * 0.2, j as f32 * 0.25, 0.0));
        }
    }
    let mut triangles = Vec::new();
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let a = j * nx + i;
            triangles.push([a, a + 1, a + nx + 1]);
            triangles.push([a, a + nx + 1, a + nx]);
        }
    }
    BakeMesh::new(positions, triangles)
}

/// Frame `k` of a travelling wave over the grid, with a drift so that every vertex moves.
fn frame(base: &[Vec3], k: usize) -> Vec<Vec3> {
    let t = k as f32 * 0.37;
    base.iter()
        .map(|p| {
            Vec3::new(
                p.x + 0.1 * (t + p.y * 3.0).sin(),
                p.y - 0.05 * t,
                (2.0 * p.x + t).sin() * 0.8,
            )
        })
        .collect()
}

/// The positions of the bake's mesh at time `t`, played as the module documentation says.
struct Played {
    scene: gltf_skin::GltfScene,
}

impl Played {
    fn read(path: &Path) -> Self {
        let scene = gltf_skin::read(path).unwrap();
        assert_eq!(scene.instances.len(), 1, "one mesh node");
        assert_eq!(scene.instances[0].primitives.len(), 1, "one primitive");
        Played { scene }
    }

    fn keys(&self) -> Vec<f32> {
        self.scene.animation.key_times(0)
    }

    fn at(&self, t: f32) -> Vec<Vec3> {
        let anim = &self.scene.animation;
        let inst = &self.scene.instances[0];
        let prim = &inst.primitives[0];
        let mut pose = anim.rest_pose();
        let mut world = vec![sinew_geometry::glam::Mat4::IDENTITY; anim.nodes().joint_count()];
        let clip = (!anim.clips.is_empty()).then_some(0);
        anim.world(clip, t, &mut pose, &mut world).unwrap();
        let m = world[anim.joint_of_node(inst.node).unwrap()];
        let slots = anim.morph_weights().iter().find(|s| s.node == inst.node);
        prim.positions
            .iter()
            .enumerate()
            .map(|(v, p)| {
                let mut x = p.as_dvec3();
                if let Some(s) = slots {
                    for (j, target) in prim.targets.iter().enumerate() {
                        let w = f64::from(pose.weights[s.first + j]);
                        if w != 0.0 {
                            x += w * target.positions.as_ref().unwrap()[v].as_dvec3();
                        }
                    }
                }
                m.transform_point3(x.as_vec3())
            })
            .collect()
    }
}

fn scale(frames: &[Vec<Vec3>]) -> f32 {
    frames
        .iter()
        .flatten()
        .map(|p| p.abs().max_element())
        .fold(0.0, f32::max)
}

fn assert_close(got: &[Vec3], want: &[Vec3], tol: f32, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: vertex count");
    for (v, (g, w)) in got.iter().zip(want).enumerate() {
        let e = (*g - *w).abs().max_element();
        assert!(
            e <= tol,
            "{what}: vertex {v} is {g}, expected {w} (off by {e:e})"
        );
    }
}

const INTERVAL: f64 = 1.0 / 24.0;
const FRAMES: usize = 12;

fn bake(path: &Path, frames: &[Vec<Vec3>]) -> sinew_geometry::io::gltf_bake::BakeReport {
    let mesh = BakeMesh::new(frames[0].clone(), grid().triangles);
    let mut w = VertexAnimationWriter::begin(path, mesh, INTERVAL, BakeOptions::default()).unwrap();
    for f in &frames[1..] {
        w.push_frame(f).unwrap();
    }
    w.finish().unwrap()
}

fn frames() -> Vec<Vec<Vec3>> {
    let base = grid().positions;
    (0..FRAMES).map(|k| frame(&base, k)).collect()
}

/// Every key and every midpoint plays the frames pushed, for GLB and `.gltf`.
#[test]
fn keys_and_midpoints_play_the_frames_pushed() {
    let dir = out_dir("play");
    let frames = frames();
    let tol = 1e-6 * scale(&frames);
    for name in ["wave.glb", "wave.gltf"] {
        let path = dir.join(name);
        let report = bake(&path, &frames);
        assert_eq!(report.keys, FRAMES);
        assert_eq!(report.vertices, 30);
        assert!((report.duration - (FRAMES - 1) as f64 * INTERVAL).abs() < 1e-12);
        let on_disk = std::fs::metadata(&path).unwrap().len()
            + report
                .bin_path
                .as_ref()
                .map_or(0, |b| std::fs::metadata(b).unwrap().len());
        assert_eq!(report.bytes, on_disk, "{name}: reported size");
        let played = Played::read(&path);
        let keys = played.keys();
        assert_eq!(keys.len(), FRAMES, "{name}: key count");
        for (k, f) in frames.iter().enumerate() {
            assert!(
                (f64::from(keys[k]) - k as f64 * INTERVAL).abs() < 1e-7,
                "{name}: key {k} at {}",
                keys[k]
            );
            assert_close(&played.at(keys[k]), f, tol, &format!("{name} key {k}"));
        }
        for k in 0..FRAMES - 1 {
            let t = 0.5 * (keys[k] + keys[k + 1]);
            let mid: Vec<Vec3> = frames[k]
                .iter()
                .zip(&frames[k + 1])
                .map(|(a, b)| 0.5 * (*a + *b))
                .collect();
            assert_close(&played.at(t), &mid, tol, &format!("{name} midpoint {k}"));
        }
        // After the last key the player holds the last frame (glTF 2.0 section 3.11).
        assert_close(
            &played.at(keys[FRAMES - 1] + 1.0),
            &frames[FRAMES - 1],
            tol,
            &format!("{name} after the end"),
        );
        assert_eq!(
            played.scene.instances[0].primitives[0].triangles,
            grid().triangles,
            "{name}: triangles"
        );
    }
    assert!(no_temp_files(&dir), "a temporary file was left in {dir:?}");
}

fn no_temp_files(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .unwrap()
        .all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".bake"))
}

/// The same bake twice gives the same bytes.
#[test]
fn bakes_are_deterministic() {
    let dir = out_dir("determinism");
    let frames = frames();
    for ext in ["glb", "gltf"] {
        let a = dir.join(format!("a.{ext}"));
        let b = dir.join(format!("b.{ext}"));
        bake(&a, &frames);
        bake(&b, &frames);
        if ext == "glb" {
            assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        } else {
            // The JSON names its own .bin; apart from that name the documents agree.
            let ja = String::from_utf8(std::fs::read(&a).unwrap()).unwrap();
            let jb = String::from_utf8(std::fs::read(&b).unwrap()).unwrap();
            assert_eq!(ja.replace("a.bin", "X.bin"), jb.replace("b.bin", "X.bin"));
            assert_eq!(
                std::fs::read(a.with_extension("bin")).unwrap(),
                std::fs::read(b.with_extension("bin")).unwrap()
            );
        }
    }
}

/// A bake dropped part way, or stopped by a bad frame, leaves a valid file with the
/// frames done; the temporary file is removed.
#[test]
fn a_bake_stopped_part_way_keeps_the_frames_done() {
    let dir = out_dir("partial");
    let frames = frames();
    let tol = 1e-6 * scale(&frames);
    // Dropped without finish after 5 frames (keys 0..=4).
    let dropped = dir.join("dropped.glb");
    {
        let mesh = BakeMesh::new(frames[0].clone(), grid().triangles);
        let mut w =
            VertexAnimationWriter::begin(&dropped, mesh, INTERVAL, BakeOptions::default()).unwrap();
        for f in &frames[1..5] {
            w.push_frame(f).unwrap();
        }
    }
    // A non-finite frame is refused, naming the frame and the vertex; finishing keeps
    // the frames before it.
    let stopped = dir.join("stopped.glb");
    let mesh = BakeMesh::new(frames[0].clone(), grid().triangles);
    let mut w =
        VertexAnimationWriter::begin(&stopped, mesh, INTERVAL, BakeOptions::default()).unwrap();
    for f in &frames[1..7] {
        w.push_frame(f).unwrap();
    }
    let mut bad = frames[7].clone();
    bad[13].y = f32::NAN;
    let err = w.push_frame(&bad).unwrap_err().to_string();
    assert!(
        err.contains("frame 7") && err.contains("vertex 13"),
        "{err}"
    );
    let report = w.finish().unwrap();
    assert_eq!(report.keys, 7);
    for (path, keys) in [(dropped, 5), (stopped, 7)] {
        let played = Played::read(&path);
        let times = played.keys();
        assert_eq!(times.len(), keys, "{path:?}");
        for k in 0..keys {
            assert_close(
                &played.at(times[k]),
                &frames[k],
                tol,
                &format!("{path:?} key {k}"),
            );
        }
    }
    // A bake of the base frame alone is a static mesh.
    let lone = dir.join("lone.glb");
    let mesh = BakeMesh::new(frames[0].clone(), grid().triangles);
    let report = VertexAnimationWriter::begin(&lone, mesh, INTERVAL, BakeOptions::default())
        .unwrap()
        .finish()
        .unwrap();
    assert_eq!(report.keys, 1);
    let played = Played::read(&lone);
    assert!(played.scene.animation.clips.is_empty());
    assert_close(&played.at(0.0), &frames[0], tol, "lone");
    assert!(no_temp_files(&dir), "a temporary file was left in {dir:?}");
}

/// Normals: the base normals and each frame's, as morph displacements.
#[test]
fn normals_are_baked_as_morph_displacements() {
    let dir = out_dir("normals");
    let path = dir.join("normals.glb");
    let mut mesh = grid();
    let n = mesh.positions.len();
    let normal = |a: f32| Vec3::new(a.sin(), 0.0, a.cos());
    mesh.normals = Some(vec![normal(0.0); n]);
    let base = mesh.positions.clone();
    let mut w =
        VertexAnimationWriter::begin(&path, mesh, INTERVAL, BakeOptions::default()).unwrap();
    // push_frame without normals is refused for a bake with normals.
    assert!(matches!(
        w.push_frame(&base),
        Err(Error::InvalidParameter {
            name: "normals",
            ..
        })
    ));
    for k in 1..4 {
        w.push_frame_with_normals(&frame(&base, k), &vec![normal(0.3 * k as f32); n])
            .unwrap();
    }
    w.finish().unwrap();
    let played = Played::read(&path);
    let prim = &played.scene.instances[0].primitives[0];
    let n0 = prim.normals.as_ref().unwrap()[0];
    assert!((n0 - normal(0.0)).length() < 1e-6);
    for k in 1..4 {
        let d = prim.targets[k - 1].normals.as_ref().unwrap()[7];
        assert!(
            (n0 + d - normal(0.3 * k as f32)).length() < 1e-6,
            "frame {k}"
        );
    }
}

/// Pushing frames allocates nothing when the writer was told how many to expect.
#[test]
fn pushing_frames_allocates_nothing() {
    let dir = out_dir("alloc");
    let frames = frames();
    let mesh = BakeMesh::new(frames[0].clone(), grid().triangles);
    let options = BakeOptions {
        expected_frames: FRAMES,
        ..BakeOptions::default()
    };
    let mut w =
        VertexAnimationWriter::begin(&dir.join("alloc.glb"), mesh, INTERVAL, options).unwrap();
    let count = sinew_testsupport::allocations::allocations_during(|| {
        for f in &frames[1..] {
            w.push_frame(f).unwrap();
        }
    });
    assert_eq!(count, 0, "allocations while pushing {} frames", FRAMES - 1);
    w.finish().unwrap();
}

/// Bad input and unwritable paths are errors naming the problem; nothing is left behind.
#[test]
fn bad_input_and_unwritable_paths_are_errors() {
    let dir = out_dir("errors");
    let mesh = grid;
    let missing = dir.join("no-such-folder").join("out.glb");
    match VertexAnimationWriter::begin(&missing, mesh(), INTERVAL, BakeOptions::default()) {
        Err(Error::Io { path, .. }) => assert_eq!(path, missing),
        other => panic!("expected an I/O error naming the path, got {other:?}"),
    }
    let missing_gltf = dir.join("no-such-folder").join("out.gltf");
    let err = VertexAnimationWriter::begin(&missing_gltf, mesh(), INTERVAL, BakeOptions::default())
        .unwrap_err();
    assert!(err.to_string().contains("out.gltf"), "{err}");
    let err = VertexAnimationWriter::begin(
        &dir.join("out.obj"),
        mesh(),
        INTERVAL,
        BakeOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, Error::UnsupportedFormat(_)), "{err}");
    for interval in [0.0, -1.0, f64::NAN] {
        let err = VertexAnimationWriter::begin(
            &dir.join("i.glb"),
            mesh(),
            interval,
            BakeOptions::default(),
        )
        .unwrap_err();
        assert!(
            matches!(
                err,
                Error::InvalidParameter {
                    name: "interval",
                    ..
                }
            ),
            "{err}"
        );
    }
    let mut out_of_range = mesh();
    out_of_range.triangles[3] = [0, 1, 30];
    let err = VertexAnimationWriter::begin(
        &dir.join("t.glb"),
        out_of_range,
        INTERVAL,
        BakeOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("triangle 3") && err.contains("vertex 30"),
        "{err}"
    );
    let mut w =
        VertexAnimationWriter::begin(&dir.join("c.glb"), mesh(), INTERVAL, BakeOptions::default())
            .unwrap();
    let err = w
        .push_frame(&mesh().positions[..10])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("10 positions") && err.contains("30 vertices"),
        "{err}"
    );
    w.finish().unwrap();
    assert!(no_temp_files(&dir), "a temporary file was left in {dir:?}");
}

/// The in-memory form plays like the streamed file, at the same keys and midpoints, and
/// refuses what cannot be an animation.
#[test]
fn the_in_memory_document_plays_like_the_stream() {
    use sinew_geometry::io::gltf_bake::vertex_animation_document;
    let dir = out_dir("in_memory");
    let frames = frames();
    let tol = 1e-6 * scale(&frames);
    let streamed = dir.join("streamed.glb");
    bake(&streamed, &frames);
    let times: Vec<f32> = (0..FRAMES).map(|k| (k as f64 * INTERVAL) as f32).collect();
    let views: Vec<&[Vec3]> = frames.iter().map(Vec::as_slice).collect();
    let document = vertex_animation_document("wave", &views, &grid().triangles, &times).unwrap();
    let in_memory = dir.join("in_memory.glb");
    document.write_glb_file(&in_memory).unwrap();
    let (a, b) = (Played::read(&streamed), Played::read(&in_memory));
    assert_eq!(a.keys(), b.keys());
    for k in 0..FRAMES - 1 {
        for t in [times[k], 0.5 * (times[k] + times[k + 1])] {
            assert_close(&b.at(t), &a.at(t), tol, &format!("t = {t}"));
        }
    }
    assert_close(
        &b.at(times[FRAMES - 1]),
        &frames[FRAMES - 1],
        tol,
        "last key",
    );
    let tris = grid().triangles;
    assert!(vertex_animation_document("x", &views[..1], &tris, &times[..1]).is_err());
    assert!(vertex_animation_document("x", &views, &tris, &times[1..]).is_err());
    let short = &frames[1][..3];
    let uneven = [views[0], short];
    assert!(vertex_animation_document("x", &uneven, &tris, &times[..2]).is_err());
}
