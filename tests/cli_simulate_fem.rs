//! `sinew simulate` on FEM scenes, run as a user would: a clamped beam sagging under
//! gravity (static and dynamic), a tet file relative to the scene, per-frame outputs and
//! statistics, and errors that name the scene field.

use std::path::PathBuf;

#[path = "common/simulate_cli.rs"]
mod simulate_cli;

use simulate_cli::simulate;
use sinew::geometry::glam::DVec3;
use sinew::geometry::{generate, io};

fn scratch(name: &str) -> PathBuf {
    simulate_cli::scratch("cli-fem", name)
}

fn beam_scene(integrator: &str) -> serde_json::Value {
    serde_json::json!({
        "object": {"beam": {"size": [1.0, 0.1, 0.1], "resolution": [10, 2, 2]}},
        "material": {"model": "stable-neo-hookean", "youngs_modulus": 1e5, "poisson_ratio": 0.3, "density": 1000.0},
        "fixed": [{"below": {"axis": "x", "value": 1e-6}}],
        "gravity": [0.0, -9.81, 0.0],
        "integrator": integrator, "dt": 0.01, "iterations": 50, "tolerance": 1e-8
    })
}

#[test]
fn static_beam_sags_and_writes_obj_and_stats() {
    let dir = scratch("static");
    let scene = dir.join("beam.json");
    std::fs::write(&scene, beam_scene("static").to_string()).unwrap();
    let (out, stats) = (dir.join("out.obj"), dir.join("stats.json"));
    let result = simulate(
        &scene,
        2,
        &[
            "--out",
            out.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ],
    );
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let rest = generate::tet_box(DVec3::new(1.0, 0.1, 0.1), [10, 2, 2]).unwrap();
    let obj = io::obj::read(&out).unwrap();
    assert_eq!(
        obj.vertex_count(),
        rest.vertex_count(),
        "every node, in node order"
    );
    assert_eq!(obj.triangles(), rest.boundary_triangles().as_slice());
    for (p, r) in obj.positions().iter().zip(rest.positions()) {
        if r.x <= 1e-6 {
            assert!((*p - *r).length() < 1e-12, "clamped node moved");
        }
    }
    let tip = obj
        .positions()
        .iter()
        .zip(rest.positions())
        .filter(|(_, r)| r.x > 0.999)
        .map(|(p, r)| p.y - r.y)
        .sum::<f64>();
    assert!(tip < 0.0, "the free end sags");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let frames = doc["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 2);
    for f in frames {
        assert_eq!(f["finite"], true);
        assert_eq!(f["converged"], true);
        assert_eq!(f["inverted"], 0);
        assert!(f["min_det_f"].as_f64().unwrap() > 0.0);
        assert!(f["residual"].as_f64().is_some() && f["max_strain"].as_f64().unwrap() > 0.0);
        for key in ["time", "kinetic", "potential", "total", "iterations"] {
            assert!(f[key].is_number(), "{key}");
        }
    }
    // Static equilibrium under gravity: potential below the rest state's zero.
    assert!(frames[1]["potential"].as_f64().unwrap() < 0.0);
}

#[test]
fn dynamic_integrators_write_one_obj_per_frame() {
    for integrator in ["implicit-euler", "lbfgs", "explicit"] {
        let dir = scratch(integrator);
        let scene = dir.join("beam.json");
        let mut doc = beam_scene(integrator);
        if integrator == "explicit" {
            doc["dt"] = serde_json::json!(1e-5);
        }
        // Rayleigh damping, both parts, goes through every integrator.
        doc["damping"] = serde_json::json!(0.5);
        doc["stiffness_damping"] = serde_json::json!(1e-4);
        std::fs::write(&scene, doc.to_string()).unwrap();
        let frames = dir.join("frames");
        let stats = dir.join("stats.json");
        let result = simulate(
            &scene,
            3,
            &[
                "--out-dir",
                frames.to_str().unwrap(),
                "--stats",
                stats.to_str().unwrap(),
            ],
        );
        assert!(
            result.status.success(),
            "{integrator}: {}",
            String::from_utf8_lossy(&result.stderr)
        );
        for k in 0..3 {
            assert!(
                frames.join(format!("frame_{k:04}.obj")).exists(),
                "{integrator}: frame {k}"
            );
        }
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        let last = &doc["frames"][2];
        assert!(
            last["kinetic"].as_f64().unwrap() > 0.0,
            "{integrator}: it moves"
        );
        assert!((last["time"].as_f64().unwrap() - 3.0 * doc_dt(integrator)).abs() < 1e-12);
    }
}

fn doc_dt(integrator: &str) -> f64 {
    if integrator == "explicit" { 1e-5 } else { 0.01 }
}

/// A TetGen pair next to the scene, named relative to it, with explicit fixed vertices
/// moved by an offset: those end exactly at rest + offset.
#[test]
fn tet_file_relative_to_the_scene_with_prescribed_offsets() {
    let dir = scratch("tetfile");
    let mesh = generate::tet_box(DVec3::splat(0.2), [2, 2, 2]).unwrap();
    let mut node = format!("{} 3 0 0\n", mesh.vertex_count());
    for (i, p) in mesh.positions().iter().enumerate() {
        node += &format!("{i} {} {} {}\n", p.x, p.y, p.z);
    }
    let mut ele = format!("{} 4 0\n", mesh.tet_count());
    for (i, t) in mesh.tets().iter().enumerate() {
        ele += &format!("{i} {} {} {} {}\n", t[0], t[1], t[2], t[3]);
    }
    std::fs::create_dir_all(dir.join("meshes")).unwrap();
    std::fs::write(dir.join("meshes/cube.node"), node).unwrap();
    std::fs::write(dir.join("meshes/cube.ele"), ele).unwrap();
    let top: Vec<usize> = (0..mesh.vertex_count())
        .filter(|&v| mesh.positions()[v].y > 0.199)
        .collect();
    let scene = serde_json::json!({
        "object": {"tet_mesh": "meshes/cube.node"},
        "material": {"model": "neo-hookean", "lambda": 4e4, "mu": 2e4},
        "fixed": [{"vertices": top, "offset": [0.0, 0.02, 0.0]}, {"below": {"axis": "y", "value": 1e-6}}],
        "integrator": "static"
    });
    let path = dir.join("scene.json");
    std::fs::write(&path, scene.to_string()).unwrap();
    let (out, stats) = (dir.join("out.obj"), dir.join("stats.json"));
    let result = simulate(
        &path,
        1,
        &[
            "--out",
            out.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ],
    );
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    // The frame moved the targets from rest: it started from the elastic extension of
    // the offsets and reports its load steps.
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let frame = &doc["frames"][0];
    assert_eq!(frame["extension"], true, "{frame}");
    assert!(frame["load_steps"].as_u64().unwrap() >= 1, "{frame}");
    assert!(frame["rejected_load_steps"].as_u64().is_some(), "{frame}");
    assert_eq!(frame["converged"], true, "{frame}");
    let x = io::obj::read(&out).unwrap().positions().to_vec();
    for &v in &top {
        assert!((x[v] - (mesh.positions()[v] + DVec3::new(0.0, 0.02, 0.0))).length() < 1e-12);
    }
    // The middle layer is stretched upwards, by less than the top.
    let mid = (0..x.len())
        .find(|&v| (mesh.positions()[v].y - 0.1).abs() < 1e-9)
        .unwrap();
    let dy = x[mid].y - mesh.positions()[mid].y;
    assert!(dy > 0.0 && dy < 0.02, "{dy}");
}

#[test]
fn errors_name_the_scene_field() {
    let dir = scratch("errors");
    let cases: Vec<(&str, serde_json::Value, &str)> = vec![
        (
            "nu",
            serde_json::json!({"material": {"youngs_modulus": 1e5, "poisson_ratio": 0.5}}),
            "material.poisson_ratio",
        ),
        (
            "young",
            serde_json::json!({"material": {"youngs_modulus": -1.0, "poisson_ratio": 0.3}}),
            "material.youngs_modulus",
        ),
        (
            "model",
            serde_json::json!({"material": {"model": "mooney-rivlin", "youngs_modulus": 1e5, "poisson_ratio": 0.3}}),
            "material.model",
        ),
        (
            "axis",
            serde_json::json!({"fixed": [{"vertices": [0]}, {"below": {"axis": "w", "value": 0.0}}]}),
            "fixed[1].below.axis",
        ),
        (
            "vertex",
            serde_json::json!({"fixed": [{"vertices": [0, 100000]}]}),
            "fixed[0].vertices[1]",
        ),
        (
            "integrator",
            serde_json::json!({"integrator": "rk4"}),
            "integrator",
        ),
        ("dt", serde_json::json!({"dt": -1.0}), "dt"),
        (
            "stiffness_damping",
            serde_json::json!({"integrator": "implicit-euler", "stiffness_damping": -0.01}),
            "stiffness_damping",
        ),
    ];
    for (name, patch, expected) in cases {
        let mut scene = beam_scene("static");
        for (k, v) in patch.as_object().unwrap() {
            scene[k] = v.clone();
        }
        let path = dir.join(format!("{name}.json"));
        std::fs::write(&path, scene.to_string()).unwrap();
        let result = simulate(&path, 1, &[]);
        assert!(!result.status.success(), "{name} should fail");
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert!(
            stderr.contains(expected),
            "{name}: expected `{expected}` in: {stderr}"
        );
    }
}

/// An inverted rest tet in the input file: the error names the element.
#[test]
fn inverted_rest_tet_is_named() {
    let dir = scratch("inverted");
    std::fs::write(
        dir.join("bad.node"),
        "5 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 0 1\n4 1 1 1\n",
    )
    .unwrap();
    std::fs::write(dir.join("bad.ele"), "2 4 0\n0 0 1 2 3\n1 1 3 2 4\n").unwrap();
    let scene = serde_json::json!({
        "object": {"tet_mesh": "bad.node"},
        "material": {"youngs_modulus": 1e5, "poisson_ratio": 0.3},
    });
    let path = dir.join("scene.json");
    std::fs::write(&path, scene.to_string()).unwrap();
    let result = simulate(&path, 1, &[]);
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("tetrahedron 1"), "{stderr}");
}
