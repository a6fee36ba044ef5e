//! `sinew simulate` on mass-spring scenes, run as a user would: cloth, rope and mesh
//! scenes, per-frame output, statistics, the blow-up error and bad input.

use std::path::{Path, PathBuf};

#[path = "common/simulate_cli.rs"]
mod simulate_cli;

use simulate_cli::{simulate, write_scene};
use sinew::geometry::glam::DVec3;
use sinew::geometry::{generate, io};

fn scratch(name: &str) -> PathBuf {
    simulate_cli::scratch("cli-simulate-springs", name)
}

fn cloth_scene(integrator: &str) -> serde_json::Value {
    serde_json::json!({
        "object": {"cloth": {"resolution": [8, 6], "size": [1.0, 0.8]}},
        "material": {"stretch": 1000.0, "shear": 100.0, "bend": 1.0, "damping": 0.5, "mass": 0.01},
        "pins": ["top-left", "top-right"],
        "colliders": [
            {"plane": {"point": [0, -1, 0], "normal": [0, 1, 0]}},
            {"sphere": {"center": [0.5, -0.6, 0], "radius": 0.2}, "friction": 0.3},
            {"capsule": {"a": [0, -0.9, -1], "b": [1, -0.9, 1], "radius": 0.05}, "restitution": 0.1}
        ],
        "gravity": [0, -9.81, 0],
        "drag": 0.001,
        "wind": [0, 0, 1],
        "integrator": integrator, "dt": 0.02, "substeps": 4, "iterations": 10
    })
}

#[test]
fn cloth_scene_writes_positions_faces_and_stats_for_every_integrator() {
    let dir = scratch("cloth");
    let grid = generate::grid(8, 6, 1.0, 0.8).unwrap();
    for integrator in [
        "explicit-euler",
        "symplectic-euler",
        "verlet",
        "rk4",
        "implicit-euler",
        "xpbd",
        "projective",
    ] {
        // The explicit schemes need small steps for these springs.
        let mut scene = cloth_scene(integrator);
        if !["implicit-euler", "xpbd", "projective"].contains(&integrator) {
            scene["substeps"] = 40.into();
        }
        let scene_path = write_scene(&dir, integrator, &scene);
        let out = dir.join(format!("{integrator}.obj"));
        let stats = dir.join(format!("{integrator}.stats.json"));
        // The seven f64 integrators (the default f32 paths are compared to them below).
        let result = simulate(
            &scene_path,
            10,
            &[
                "--precision",
                "f64",
                "--out",
                out.to_str().unwrap(),
                "--stats",
                stats.to_str().unwrap(),
            ],
        );
        assert!(
            result.status.success(),
            "{integrator}: {}",
            String::from_utf8_lossy(&result.stderr)
        );
        let mesh = io::obj::read(&out).unwrap();
        assert_eq!(mesh.vertex_count(), 48, "{integrator}");
        assert_eq!(mesh.triangles(), grid.triangles(), "{integrator}");
        // The pinned corners stay where they were; the free corner swung (gravity, wind).
        let p = mesh.positions();
        assert!((p[0] - DVec3::ZERO).length() < 1e-12);
        assert!((p[7] - DVec3::new(1.0, 0.0, 0.0)).length() < 1e-12);
        let moved = (p[47] - grid.positions()[47]).length();
        assert!(moved > 1e-3 && moved < 0.5, "{integrator}: {}", p[47]);
        let stats: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        assert_eq!(stats["path"], format!("{integrator}-f64").as_str());
        let frames = stats["frames"].as_array().unwrap();
        assert_eq!(frames.len(), 10);
        for (k, f) in frames.iter().enumerate() {
            assert!((f["time"].as_f64().unwrap() - 0.02 * (k + 1) as f64).abs() < 1e-9);
            let (ke, pe, total) = (
                f["kinetic"].as_f64().unwrap(),
                f["potential"].as_f64().unwrap(),
                f["total"].as_f64().unwrap(),
            );
            assert!(ke >= 0.0 && (ke + pe - total).abs() < 1e-9 * (1.0 + total.abs()));
            assert!(f["max_strain"].as_f64().unwrap() >= 0.0);
            assert_eq!(f["finite"], true);
        }
    }
}

/// The default precision runs symplectic Euler and XPBD on the f32 real-time paths, and
/// they follow the f64 integrators: a hanging cloth without contact (contact is a
/// discrete event that rounding can move by a substep), 25 frames of 4 substeps. f32
/// rounds each position update to about 6e-8 of the cloth's 1 m extent; over these 100
/// substeps the rounding adds up as a random walk, damped by the cloth, to well below
/// 1e-5 m, and XPBD's velocity `(p - x) / h` amplifies position rounding by about
/// `|x| / (|v| h)` (a few hundred at the start of the fall), so 1e-4 m (the bound of the
/// solver's own f32-against-f64 tests) separates rounding from any error in the
/// formulas, which moves the cloth by centimetres. Implicit Euler has no f32 path and
/// runs in f64 either way.
#[test]
fn default_f32_paths_agree_with_f64() {
    let dir = scratch("precision");
    for (integrator, substeps) in [("symplectic-euler", 40), ("xpbd", 4), ("implicit-euler", 4)] {
        let mut scene = cloth_scene(integrator);
        scene["colliders"] = serde_json::json!([]);
        scene["substeps"] = substeps.into();
        let path = write_scene(&dir, integrator, &scene);
        let mut outs = Vec::new();
        for precision in ["default", "f64"] {
            let out = dir.join(format!("{integrator}-{precision}.obj"));
            let stats = dir.join(format!("{integrator}-{precision}.json"));
            let mut args = vec![
                "--out",
                out.to_str().unwrap(),
                "--stats",
                stats.to_str().unwrap(),
            ];
            if precision == "f64" {
                args.extend(["--precision", "f64"]);
            }
            let result = simulate(&path, 25, &args);
            assert!(
                result.status.success(),
                "{integrator} {precision}: {}",
                String::from_utf8_lossy(&result.stderr)
            );
            let doc: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
            let expected = if precision == "f64" || integrator == "implicit-euler" {
                format!("{integrator}-f64")
            } else {
                format!("{integrator}-f32")
            };
            assert_eq!(doc["path"], expected.as_str(), "{integrator} {precision}");
            outs.push(read_vertices(&out));
        }
        let worst = outs[0]
            .iter()
            .zip(&outs[1])
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max);
        println!("{integrator}: f32 against f64, largest difference {worst:e} m");
        assert!(
            worst <= 1e-4,
            "{integrator}: f32 and f64 differ by {worst:e} m"
        );
        // It moved: the comparison is not of two resting cloths.
        let rest = generate::grid(8, 6, 1.0, 0.8).unwrap().positions()[47];
        assert!(
            (outs[1][47] - rest).length() > 1e-2,
            "{integrator}: did not move"
        );
    }
}

#[test]
fn out_dir_gets_one_obj_per_frame() {
    let dir = scratch("frames");
    let scene = write_scene(&dir, "scene", &cloth_scene("xpbd"));
    let frames_dir = dir.join("frames");
    let result = simulate(&scene, 5, &["--out-dir", frames_dir.to_str().unwrap()]);
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    for k in 0..5 {
        let mesh = io::obj::read(&frames_dir.join(format!("frame_{k:04}.obj"))).unwrap();
        assert_eq!(mesh.vertex_count(), 48);
    }
    assert!(!frames_dir.join("frame_0005.obj").exists());
    // Later frames have fallen further.
    let y = |k: usize| {
        io::obj::read(&frames_dir.join(format!("frame_{k:04}.obj")))
            .unwrap()
            .positions()[40]
            .y
    };
    assert!(y(4) < y(0));
}

fn read_vertices(path: &Path) -> Vec<DVec3> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let c: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            DVec3::new(c[0], c[1], c[2])
        })
        .collect()
}

#[test]
fn rope_pinned_at_its_first_vertex_hangs_straight_down() {
    let dir = scratch("rope");
    let scene = serde_json::json!({
        "object": {"rope": {"segments": 5, "length": 1.0}},
        "material": {"stretch": 500.0, "bend": 0.0, "damping": 2.0, "mass": 0.02},
        "pins": [0],
        "drag": 0.05,
        "integrator": "implicit-euler", "dt": 0.05, "iterations": 20
    });
    let path = write_scene(&dir, "rope", &scene);
    let out = dir.join("rope.obj");
    let result = simulate(&path, 1500, &["--out", out.to_str().unwrap()]);
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let v = read_vertices(&out);
    assert_eq!(v.len(), 6);
    // Hanging at rest: straight down, segment s stretched by the weight of the particles
    // below it (default gravity 9.81).
    let mut y = 0.0;
    for s in 0..5 {
        y -= 0.2 + (5 - s) as f64 * 0.02 * 9.81 / 500.0;
        assert!(v[s + 1].x.abs() < 1e-6, "{:?}", v);
        assert!(
            (v[s + 1].y - y).abs() < 1e-6,
            "vertex {}: {} vs {y}",
            s + 1,
            v[s + 1].y
        );
    }
}

#[test]
fn mesh_scene_reads_the_mesh_beside_the_scene() {
    let dir = scratch("mesh");
    let mesh = generate::grid(5, 5, 1.0, 1.0).unwrap();
    io::obj::write_file(&dir.join("sheet.obj"), &mesh).unwrap();
    let scene = serde_json::json!({
        "object": {"mesh": "sheet.obj"},
        "material": {"stretch": 200.0, "bend": 0.5, "damping": 0.1, "mass": 0.01},
        "pins": [0, 4],
        "integrator": "projective", "dt": 0.02, "iterations": 10
    });
    let path = write_scene(&dir, "scene", &scene);
    let out = dir.join("out.obj");
    let result = simulate(&path, 20, &["--out", out.to_str().unwrap()]);
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let got = io::obj::read(&out).unwrap();
    assert_eq!(got.vertex_count(), 25);
    assert_eq!(got.triangles(), mesh.triangles());
    assert!((got.positions()[4] - mesh.positions()[4]).length() < 1e-12);
    assert!(got.positions()[24].y < -1.0);
}

#[test]
fn explicit_blow_up_exits_with_the_critical_time_step() {
    let dir = scratch("blowup");
    let mut scene = cloth_scene("explicit-euler");
    scene["substeps"] = 1.into();
    scene["dt"] = 0.05.into();
    let path = write_scene(&dir, "scene", &scene);
    let stats = dir.join("stats.json");
    let out = dir.join("out.obj");
    let result = simulate(
        &path,
        100,
        &[
            "--stats",
            stats.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("critical time step"), "{stderr}");
    assert!(stderr.contains("explicit-euler"), "{stderr}");
    // The frames before the failure are in the statistics; no final OBJ is written.
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert!(stats["frames"].as_array().unwrap().len() < 100);
    assert!(!out.exists());
}

/// A change to a valid scene that makes it invalid.
type SceneEdit = Box<dyn Fn(&mut serde_json::Value)>;

#[test]
fn bad_input_names_the_field() {
    let dir = scratch("bad");
    let cases: Vec<(&str, SceneEdit, &str)> = vec![
        (
            "mass-zero",
            Box::new(|s| s["material"]["mass"] = 0.0.into()),
            "material.mass",
        ),
        (
            "mass-negative",
            Box::new(|s| s["material"]["mass"] = (-1.0).into()),
            "material.mass",
        ),
        (
            "stretch",
            Box::new(|s| s["material"]["stretch"] = (-5.0).into()),
            "material.stretch",
        ),
        (
            "shear",
            Box::new(|s| s["material"]["shear"] = (-5.0).into()),
            "material.shear",
        ),
        ("dt-zero", Box::new(|s| s["dt"] = 0.0.into()), "dt"),
        ("dt-negative", Box::new(|s| s["dt"] = (-0.1).into()), "dt"),
        (
            "pin-range",
            Box::new(|s| s["pins"] = serde_json::json!(["top-left", 3, 48])),
            "pins[2]",
        ),
        (
            "pin-name",
            Box::new(|s| s["pins"] = serde_json::json!(["middle"])),
            "pins[0]",
        ),
        (
            "integrator",
            Box::new(|s| s["integrator"] = "leapfrog".into()),
            "integrator",
        ),
        (
            "sphere",
            Box::new(|s| {
                s["colliders"] =
                    serde_json::json!([{"sphere": {"center": [0, 0, 0], "radius": -1}}])
            }),
            "colliders[0]",
        ),
        (
            "unknown-key",
            Box::new(|s| s["gravty"] = serde_json::json!([0, -1, 0])),
            "gravty",
        ),
    ];
    for (name, edit, field) in cases {
        let mut scene = cloth_scene("implicit-euler");
        edit(&mut scene);
        let path = write_scene(&dir, name, &scene);
        let result = simulate(&path, 2, &[]);
        assert!(!result.status.success(), "{name} should fail");
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert!(stderr.contains(&format!("`{field}`")), "{name}: {stderr}");
    }
    // A missing mesh file names the object.
    let path = write_scene(
        &dir,
        "missing",
        &serde_json::json!({"object": {"mesh": "nope.obj"}}),
    );
    let result = simulate(&path, 2, &[]);
    assert!(!result.status.success());
    assert!(String::from_utf8_lossy(&result.stderr).contains("object.mesh"));
}
