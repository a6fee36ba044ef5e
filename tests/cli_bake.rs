//! `sinew bake` and `sinew skin --bake`, run as a user would, read back with Sinew's glTF
//! reader and played as `GltfCharacter` plays a file (morph weights of the clip at the
//! key time, then `p_0 + sum_j w_j d_j`).
//!
//! The references are independent runs of other commands: `sinew simulate --out-dir`
//! (the frames of the same scene, written as OBJ with every digit of the f64 value) and
//! `sinew skin --time T --out` (the character posed at each key time). The baked file
//! stores f32: the base rounded once and each displacement once, the sum once more, so
//! a correct key is within about 2e-7 of the scene's size; the tolerance is
//! `1e-6 * max(1, largest coordinate)`, while a wrong key order or a frame off by one
//! moves the vertices by the motion of a frame (millimetres to centimetres here).

use std::path::{Path, PathBuf};

#[path = "common/playback.rs"]
mod playback;
#[path = "common/simulate_cli.rs"]
mod simulate_cli;

use simulate_cli::{simulate, sinew, write_scene};
use sinew::geometry::glam::{DVec3, Vec3};
use sinew::geometry::io::gltf_skin;
use sinew::geometry::{generate, io};
use sinew::solver::rig::{GltfCharacter, SkinningMethod};
use sinew_testsupport::testdata;

fn scratch(name: &str) -> PathBuf {
    simulate_cli::scratch("cli-bake", name)
}

fn cloth_scene(integrator: &str) -> serde_json::Value {
    serde_json::json!({
        "object": {"cloth": {"resolution": [8, 6], "size": [1.0, 0.8]}},
        "material": {"stretch": 1000.0, "shear": 100.0, "bend": 1.0, "damping": 0.5, "mass": 0.01},
        "pins": ["top-left", "top-right"],
        "colliders": [{"sphere": {"center": [0.5, -0.6, 0], "radius": 0.2}, "friction": 0.3}],
        "gravity": [0, -9.81, 0],
        "wind": [0, 0, 1],
        "integrator": integrator, "dt": 0.02, "substeps": 4, "iterations": 10
    })
}

fn beam_scene() -> serde_json::Value {
    serde_json::json!({
        "object": {"beam": {"size": [1.0, 0.1, 0.1], "resolution": [6, 2, 2]}},
        "material": {"model": "stable-neo-hookean", "youngs_modulus": 1e5, "poisson_ratio": 0.3, "density": 1000.0},
        "fixed": [{"below": {"axis": "x", "value": 1e-6}}],
        "gravity": [0.0, -9.81, 0.0],
        "integrator": "implicit-euler", "dt": 0.01, "iterations": 50, "tolerance": 1e-8
    })
}

fn bake(scene: &Path, frames: usize, out: &Path, extra: &[&str]) -> std::process::Output {
    sinew()
        .arg("bake")
        .arg(scene)
        .args(["--frames", &frames.to_string(), "--quiet", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// A baked file, played.
struct Played {
    character: GltfCharacter,
    keys: Vec<f32>,
}

impl Played {
    fn read(path: &Path) -> Self {
        let scene = gltf_skin::read(path).unwrap();
        let keys = if scene.animation.clips.is_empty() {
            vec![0.0]
        } else {
            scene.animation.key_times(0)
        };
        Played {
            character: GltfCharacter::new(scene).unwrap(),
            keys,
        }
    }

    fn at(&mut self, t: f32) -> Vec<Vec3> {
        let clip = (!self.character.scene().animation.clips.is_empty()).then_some(0);
        self.character
            .evaluate(clip, t, SkinningMethod::Linear)
            .unwrap();
        self.character
            .primitives()
            .iter()
            .flat_map(|p| p.positions.iter().copied())
            .collect()
    }

    fn triangles(&self) -> Vec<[u32; 3]> {
        self.character.primitives()[0].triangles.clone()
    }
}

fn assert_close(got: &[Vec3], want: &[DVec3], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: vertex count");
    let scale = want
        .iter()
        .map(|p| p.abs().max_element())
        .fold(1.0, f64::max);
    let tol = 1e-6 * scale;
    for (v, (g, w)) in got.iter().zip(want).enumerate() {
        let e = (g.as_dvec3() - *w).abs().max_element();
        assert!(
            e <= tol,
            "{what}: vertex {v} is {g}, expected {w} (off by {e:e})"
        );
    }
}

fn frame_obj(dir: &Path, k: usize) -> Vec<DVec3> {
    io::obj::read(&dir.join(format!("frame_{k:04}.obj")))
        .unwrap()
        .positions()
        .to_vec()
}

fn ok(out: &std::process::Output, what: &str) {
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A bake case: scene, initial positions, faces, precision, `--every`.
type Case<'a> = (&'a Path, &'a [DVec3], Vec<[u32; 3]>, &'a str, usize);

/// Cloth (the default f32 XPBD path and the f64 reference) and FEM: key `k` is the state
/// after `k * every` frames, as `simulate --out-dir` writes it; key 0 the initial state.
#[test]
fn keys_are_the_frames_simulate_writes() {
    let dir = scratch("keys");
    let cloth = write_scene(&dir, "cloth", &cloth_scene("xpbd"));
    let beam = write_scene(&dir, "beam", &beam_scene());
    let grid = generate::grid(8, 6, 1.0, 0.8).unwrap();
    let body = generate::tet_box(DVec3::new(1.0, 0.1, 0.1), [6, 2, 2]).unwrap();
    let cases: [Case; 4] = [
        (
            &cloth,
            grid.positions(),
            grid.triangles().to_vec(),
            "f32",
            1,
        ),
        (
            &cloth,
            grid.positions(),
            grid.triangles().to_vec(),
            "f64",
            1,
        ),
        (
            &cloth,
            grid.positions(),
            grid.triangles().to_vec(),
            "f32",
            3,
        ),
        (&beam, body.positions(), body.boundary_triangles(), "f64", 2),
    ];
    let frames = 7;
    for (n, (scene, rest, faces, precision, every)) in cases.into_iter().enumerate() {
        let what = format!("case {n} ({precision}, every {every})");
        let frames_dir = dir.join(format!("frames-{n}"));
        ok(
            &simulate(
                scene,
                frames,
                &[
                    "--precision",
                    precision,
                    "--out-dir",
                    frames_dir.to_str().unwrap(),
                ],
            ),
            &what,
        );
        let out = dir.join(format!("bake-{n}.glb"));
        let stats = dir.join(format!("stats-{n}.json"));
        let every_arg = every.to_string();
        ok(
            &bake(
                scene,
                frames,
                &out,
                &[
                    "--precision",
                    precision,
                    "--every",
                    &every_arg,
                    "--stats",
                    stats.to_str().unwrap(),
                ],
            ),
            &what,
        );
        let mut played = Played::read(&out);
        let keys = frames / every + 1;
        assert_eq!(played.keys.len(), keys, "{what}: keys");
        let dt = if n == 3 { 0.01 } else { 0.02 };
        // The three.js check plays the default cloth bake and the FEM bake against the
        // frames `simulate` wrote, at every key and halfway between keys.
        if n == 0 || n == 3 {
            let key_frame = |k: usize| -> Vec<Vec3> {
                let frame = if k == 0 {
                    rest.to_vec()
                } else {
                    frame_obj(&frames_dir, k * every - 1)
                };
                frame.iter().map(|p| p.as_vec3()).collect()
            };
            let (mut times, mut expected) = (Vec::new(), Vec::new());
            for k in 0..keys {
                times.push(played.keys[k]);
                expected.push(key_frame(k));
                if k + 1 < keys {
                    times.push(0.5 * (played.keys[k] + played.keys[k + 1]));
                    expected.push(playback::halfway(&key_frame(k), &key_frame(k + 1)));
                }
            }
            let name = if n == 0 {
                "bake_cloth_xpbd_f32"
            } else {
                "bake_fem_beam"
            };
            playback::leave_for_playback(name, &out, &times, &expected);
        }
        for k in 0..keys {
            let t = played.keys[k];
            assert!(
                (f64::from(t) - (k * every) as f64 * dt).abs() < 1e-6,
                "{what}: key {k} at {t}"
            );
            let want = if k == 0 {
                rest.to_vec()
            } else {
                frame_obj(&frames_dir, k * every - 1)
            };
            assert_close(&played.at(t), &want, &format!("{what} key {k}"));
        }
        assert_eq!(played.triangles(), faces, "{what}: faces");
        let stats: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        let path = if n == 3 {
            "fem-implicit-euler-f64".to_string()
        } else {
            format!("xpbd-{precision}")
        };
        assert_eq!(stats["path"], path.as_str(), "{what}");
        assert_eq!(stats["frames"].as_array().unwrap().len(), frames, "{what}");
    }
}

/// A simulation that blows up part way leaves a valid file with the frames done, and the
/// error names the frame; `simulate` stops at the same frame.
#[test]
fn a_failing_simulation_leaves_the_frames_done() {
    let dir = scratch("partial");
    let mut scene = cloth_scene("symplectic-euler");
    // Far beyond the critical time step (about 6 ms for these springs): it diverges.
    scene["dt"] = 0.05.into();
    scene["substeps"] = 1.into();
    let scene = write_scene(&dir, "blowup", &scene);
    let frames_dir = dir.join("frames");
    let sim = simulate(&scene, 200, &["--out-dir", frames_dir.to_str().unwrap()]);
    assert!(!sim.status.success());
    let out = dir.join("partial.glb");
    let result = bake(&scene, 200, &out, &[]);
    assert!(!result.status.success(), "the bake should fail");
    let stderr = String::from_utf8_lossy(&result.stderr);
    let mut played = Played::read(&out);
    let keys = played.keys.len();
    assert!(keys > 1 && keys < 200, "{keys} keys; {stderr}");
    // Key k is frame k; frame `keys` failed.
    assert!(
        stderr.contains(&format!("simulation stopped in frame {keys} of 200")),
        "{stderr}"
    );
    assert!(stderr.contains("partial.glb"), "{stderr}");
    assert!(
        String::from_utf8_lossy(&sim.stderr)
            .contains(&format!("simulation stopped in frame {keys} of 200")),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    for k in 1..keys {
        let t = played.keys[k];
        assert_close(
            &played.at(t),
            &frame_obj(&frames_dir, k - 1),
            &format!("key {k}"),
        );
    }
    assert!(
        !frames_dir
            .join(format!("frame_{:04}.obj", keys - 1))
            .exists()
    );
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".bake"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// A rope, which has no faces, bakes as a tube around its particles: the centre of ring
/// `r` (the mean of its 8 vertices) is particle `r` as `simulate --out-dir` writes it.
#[test]
fn a_rope_bakes_as_a_tube_around_its_particles() {
    let dir = scratch("rope");
    let rope = write_scene(
        &dir,
        "rope",
        &serde_json::json!({
            "object": {"rope": {"segments": 6, "length": 1.2}},
            "pins": ["first"],
            "gravity": [0, -9.81, 0],
            "integrator": "xpbd", "dt": 0.02, "substeps": 4, "iterations": 10
        }),
    );
    let frames = 5;
    let frames_dir = dir.join("frames");
    ok(
        &simulate(&rope, frames, &["--out-dir", frames_dir.to_str().unwrap()]),
        "rope simulate",
    );
    let out = dir.join("rope.glb");
    ok(&bake(&rope, frames, &out, &[]), "rope bake");
    let mut played = Played::read(&out);
    assert_eq!(played.keys.len(), frames + 1);
    let particles = |k: usize| -> Vec<DVec3> {
        let text = std::fs::read_to_string(frames_dir.join(format!("frame_{k:04}.obj"))).unwrap();
        text.lines()
            .filter_map(|l| l.strip_prefix("v "))
            .map(|l| {
                let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
                DVec3::new(v[0], v[1], v[2])
            })
            .collect()
    };
    for k in 1..=frames {
        let t = played.keys[k];
        let rings: Vec<Vec3> = played
            .at(t)
            .chunks_exact(8)
            .map(|ring| ring.iter().copied().sum::<Vec3>() / 8.0)
            .collect();
        assert_close(&rings, &particles(k - 1), &format!("rope key {k}"));
    }
    assert_eq!(played.triangles().len(), 2 * 8 * 6, "a tube of 7 rings");
}

/// An unwritable output path and `--every 0` are errors naming them.
#[test]
fn bad_outputs_are_errors() {
    let dir = scratch("errors");
    let cloth = write_scene(&dir, "cloth", &cloth_scene("xpbd"));
    let missing = dir.join("no-such-folder").join("out.glb");
    let result = bake(&cloth, 2, &missing, &[]);
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains(missing.to_str().unwrap()), "{stderr}");
    let result = bake(&cloth, 2, &dir.join("every.glb"), &["--every", "0"]);
    assert!(!result.status.success());
    assert!(String::from_utf8_lossy(&result.stderr).contains("--every"));
}

/// `sinew skin --bake` with DQS: the key at `T` is what `sinew skin --time T --out` poses.
#[test]
fn skin_bake_keys_equal_skin_at_those_times() {
    let Some(file) = testdata::file("assets/gltf/CesiumMan.glb") else {
        println!("skipped: SINEW_TESTDATA is not set");
        return;
    };
    let dir = scratch("skin");
    let out = dir.join("cesium_dqs.glb");
    let result = sinew()
        .arg("skin")
        .arg(&file)
        .args(["--method", "dqs", "--fps", "8", "--bake"])
        .arg(&out)
        .output()
        .unwrap();
    ok(&result, "skin --bake");
    let mut played = Played::read(&out);
    let keys = played.keys.clone();
    let scene = gltf_skin::read(&file).unwrap();
    let end = scene.animation.clips[0].time_range().unwrap().1;
    assert!(
        *keys.last().unwrap() >= end - 1e-6,
        "the bake covers the clip"
    );
    assert!(keys[keys.len() - 2] < end, "one key at most past the end");
    let (mut times, mut expected) = (Vec::new(), Vec::new());
    for k in [0, 1, keys.len() / 2, keys.len() - 1] {
        let t = keys[k];
        let obj = dir.join(format!("key{k}.obj"));
        let posed = sinew()
            .arg("skin")
            .arg(&file)
            .args(["--method", "dqs", "--time", &t.to_string(), "--out"])
            .arg(&obj)
            .output()
            .unwrap();
        ok(&posed, "skin --time");
        let want = io::obj::read(&obj).unwrap();
        assert_close(
            &played.at(t),
            want.positions(),
            &format!("key {k} at {t} s"),
        );
        times.push(t);
        expected.push(want.positions().iter().map(|p| p.as_vec3()).collect());
        if k == 0 {
            assert_eq!(played.triangles(), want.triangles(), "triangles");
        }
    }
    assert_eq!(played.character.primitives().len(), 1, "one primitive");
    playback::leave_for_playback("skin_bake_cesium_dqs", &out, &times, &expected);
    // An unknown clip names it.
    let result = sinew()
        .arg("skin")
        .arg(&file)
        .args(["--clip", "dance", "--bake"])
        .arg(dir.join("x.glb"))
        .output()
        .unwrap();
    assert!(!result.status.success());
    assert!(String::from_utf8_lossy(&result.stderr).contains("dance"));
}

/// `sinew skin --bake --gpu` bakes the CPU's keys (1e-5 of the model's size, as
/// `tests/cli_skin.rs` holds the GPU skinning to), with DQS.
#[test]
fn skin_bake_on_the_gpu_matches_the_cpu() {
    let Some(file) = testdata::file("assets/gltf/CesiumMan.glb") else {
        println!("skipped: SINEW_TESTDATA is not set");
        return;
    };
    let dir = scratch("skin-gpu");
    let run = |gpu: bool| {
        let out = dir.join(format!("dqs-{gpu}.glb"));
        let mut command = sinew();
        command
            .arg("skin")
            .arg(&file)
            .args(["--method", "dqs", "--fps", "5", "--bake"])
            .arg(&out);
        if gpu {
            command.arg("--gpu");
        }
        (command.output().unwrap(), out)
    };
    let (cpu, cpu_out) = run(false);
    ok(&cpu, "CPU bake");
    let (gpu, gpu_out) = run(true);
    let message = String::from_utf8_lossy(&gpu.stderr);
    if !gpu.status.success() && message.contains("no suitable GPU adapter") {
        assert!(
            std::env::var("SINEW_REQUIRE_GPU").as_deref() != Ok("1"),
            "SINEW_REQUIRE_GPU=1 but: {message}"
        );
        println!("skipped: {message}");
        return;
    }
    ok(&gpu, "GPU bake");
    let (mut a, mut b) = (Played::read(&cpu_out), Played::read(&gpu_out));
    assert_eq!(a.keys, b.keys);
    let keys = a.keys.clone();
    for t in keys {
        let (p, q) = (a.at(t), b.at(t));
        let (lo, hi) = p
            .iter()
            .fold((p[0], p[0]), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
        let size = (hi - lo).length();
        let worst = p
            .iter()
            .zip(&q)
            .map(|(x, y)| (*x - *y).length())
            .fold(0.0, f32::max);
        assert!(
            worst <= 1e-5 * size,
            "key at {t} s: {worst:e} (size {size})"
        );
    }
}

/// `sinew bake cape.json --character CesiumMan.glb`: the file plays CesiumMan's walk,
/// looped over the bake, and the cape as the library simulates it. The reference is
/// an independent run of the library in this test: the character posed on the input
/// file at the looped clip time, and the same cape stepped frame by frame.
#[test]
fn a_character_bakes_with_its_cape() {
    use sinew::solver::motion::skinned_cloth::{
        BodyCapsules, CapeOptions, CapsuleFitOptions, cape,
    };
    let Some(input) = testdata::file("assets/gltf/CesiumMan.glb") else {
        return;
    };
    let dir = scratch("character");
    let scene = dir.join("cape.json");
    std::fs::write(
        &scene,
        r#"{"cape": {"columns": 20, "rows": 24}, "fps": 60}"#,
    )
    .unwrap();
    let out = dir.join("cape.glb");
    let (frames, every) = (150, 3);
    let result = sinew()
        .arg("bake")
        .arg(&scene)
        .arg("--character")
        .arg(&input)
        .args([
            "--frames",
            &frames.to_string(),
            "--every",
            &every.to_string(),
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    ok(&result, "bake --character");

    // The library's run.
    let mut character = GltfCharacter::new(gltf_skin::read(&input).unwrap()).unwrap();
    let duration = character.scene().animation.clips[0].duration();
    let body = BodyCapsules::fit(&mut character, &CapsuleFitOptions::default()).unwrap();
    let options = CapeOptions {
        columns: 20,
        rows: 24,
        ..Default::default()
    };
    let dt = 1.0 / 60.0;
    let time_of = |f: usize| ((f as f64 * dt) as f32) % duration;
    character
        .evaluate(Some(0), time_of(0), SkinningMethod::Linear)
        .unwrap();
    let mut cloth = cape(&character, body, &options).unwrap();
    let mut want_body = Vec::new();
    let mut want_cape = Vec::new();
    for f in 0..=frames {
        if f > 0 {
            character
                .evaluate(Some(0), time_of(f), SkinningMethod::Linear)
                .unwrap();
            cloth.step(&character).unwrap();
        }
        if f % every == 0 {
            want_body.push(character.primitives()[0].positions.clone());
            want_cape.push(
                cloth
                    .positions()
                    .iter()
                    .map(|&p| p.into())
                    .collect::<Vec<Vec3>>(),
            );
        }
    }

    // The file, played.
    let mut played = Played::read(&out);
    assert_eq!(played.keys.len(), frames / every + 1);
    assert!(
        (played.keys[played.keys.len() - 1] - (frames as f64 * dt) as f32).abs() < 1e-4,
        "the animation covers the whole bake, looping the 2 s walk"
    );
    let cape_node = played
        .character
        .primitives()
        .iter()
        .position(|p| p.positions.len() == 20 * 24)
        .expect("a cape primitive");
    let body_node = 1 - cape_node;
    let keys = played.keys.clone();
    for (k, &t) in keys.iter().enumerate() {
        played.at(t);
        let prims = played.character.primitives();
        let want_b: Vec<DVec3> = want_body[k].iter().map(|p| p.as_dvec3()).collect();
        let want_c: Vec<DVec3> = want_cape[k].iter().map(|p| p.as_dvec3()).collect();
        assert_close(
            &prims[body_node].positions,
            &want_b,
            &format!("body at key {k}"),
        );
        assert_close(
            &prims[cape_node].positions,
            &want_c,
            &format!("cape at key {k}"),
        );
    }
    // Three.js plays the same file (CI).
    let nodes: Vec<usize> = played
        .character
        .primitives()
        .iter()
        .map(|p| p.node)
        .collect();
    let expected: Vec<Vec<(usize, usize, &[Vec3])>> = (0..keys.len())
        .map(|k| {
            vec![
                (nodes[body_node], 0, want_body[k].as_slice()),
                (nodes[cape_node], 0, want_cape[k].as_slice()),
            ]
        })
        .collect();
    playback::leave_primitives_for_playback("character_cape", &out, &keys, &expected);

    // Bad input: a scene without secondary motion, a clip that does not exist, a
    // misspelt field, a character that is no humanoid (a cape needs shoulders).
    std::fs::write(&scene, r#"{"fps": 60}"#).unwrap();
    let result = bake(&scene, 10, &out, &["--character", input.to_str().unwrap()]);
    assert!(!result.status.success());
    assert!(String::from_utf8_lossy(&result.stderr).contains("names no secondary motion"));
    std::fs::write(&scene, r#"{"cape": {}}"#).unwrap();
    let result = bake(
        &scene,
        10,
        &out,
        &["--character", input.to_str().unwrap(), "--clip", "run"],
    );
    assert!(String::from_utf8_lossy(&result.stderr).contains("no clip 'run'"));
    std::fs::write(&scene, r#"{"cape": {"colums": 3}}"#).unwrap();
    let result = bake(&scene, 10, &out, &["--character", input.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&result.stderr).contains("unknown field `colums`"));
    std::fs::write(&scene, r#"{"cape": {}}"#).unwrap();
    let simple = testdata::file("assets/gltf/RiggedSimple.glb").unwrap();
    let result = bake(&scene, 10, &out, &["--character", simple.to_str().unwrap()]);
    let message = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success());
    assert!(message.contains("follow no known scheme"), "{message}");
}
