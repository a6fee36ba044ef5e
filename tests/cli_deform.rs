//! `sinew deform`, run as a user would: every method on a sphere, the output's vertex
//! order, and the errors for bad handle files.

use std::path::{Path, PathBuf};
use std::process::Command;

use sinew::geometry::glam::DVec3;
use sinew::geometry::{generate, io};

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-cli-deform-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write_handles(path: &Path, handles: &[(usize, DVec3)]) {
    let entries: Vec<serde_json::Value> = handles
        .iter()
        .map(|(v, p)| serde_json::json!({"vertex": v, "position": [p.x, p.y, p.z]}))
        .collect();
    std::fs::write(path, serde_json::json!({ "handles": entries }).to_string()).unwrap();
}

#[test]
fn every_method_meets_the_handles_and_keeps_the_vertex_order() {
    let dir = scratch("methods");
    let mesh = generate::icosphere(1.0, 2).unwrap();
    let mesh_path = dir.join("sphere.off");
    io::off::write_file(&mesh_path, &mesh).unwrap();
    let n = mesh.vertex_count();
    let handles: Vec<(usize, DVec3)> = (0..n)
        .filter(|&i| mesh.positions()[i].y.abs() > 0.9)
        .map(|i| {
            let p = mesh.positions()[i];
            (
                i,
                if p.y > 0.0 {
                    p + DVec3::new(0.0, 0.3, 0.0)
                } else {
                    p
                },
            )
        })
        .collect();
    let handles_path = dir.join("handles.json");
    write_handles(&handles_path, &handles);
    for method in [
        "laplacian",
        "laplacian-soft",
        "arap",
        "harmonic",
        "biharmonic",
        "triharmonic",
    ] {
        let out_path = dir.join(format!("{method}.obj"));
        let status = sinew()
            .args(["deform"])
            .arg(&mesh_path)
            .args(["--method", method, "--handles"])
            .arg(&handles_path)
            .arg("--out")
            .arg(&out_path)
            .args(["--iterations", "5"])
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{method}: {}",
            String::from_utf8_lossy(&status.stderr)
        );
        let text = std::fs::read_to_string(&out_path).unwrap();
        let vertices = io::obj::read(&out_path).unwrap().positions().to_vec();
        assert_eq!(vertices.len(), n, "{method}");
        assert_eq!(
            text.lines().filter(|l| l.starts_with("f ")).count(),
            mesh.triangle_count()
        );
        // Faces come after every vertex line.
        let first_face = text.lines().position(|l| l.starts_with("f ")).unwrap();
        let last_vertex = text
            .lines()
            .enumerate()
            .filter(|(_, l)| l.starts_with("v "))
            .map(|(i, _)| i)
            .last()
            .unwrap();
        assert!(last_vertex < first_face);
        let tolerance = if method == "laplacian-soft" {
            0.05
        } else {
            1e-9
        };
        for &(v, target) in &handles {
            assert!(
                (vertices[v] - target).length() < tolerance,
                "{method}: handle {v}"
            );
        }
        // The equator moved a little, never wildly.
        for (i, p) in vertices.iter().enumerate() {
            assert!(
                (*p - mesh.positions()[i]).length() < 0.5,
                "{method}: vertex {i}"
            );
        }
    }
}

#[test]
fn bad_handle_files_fail_with_a_message() {
    let dir = scratch("errors");
    let mesh = generate::icosphere(1.0, 1).unwrap();
    let mesh_path = dir.join("sphere.obj");
    io::obj::write_file(&mesh_path, &mesh).unwrap();
    let n = mesh.vertex_count();
    let cases: Vec<(&str, String, &str)> = vec![
        ("range", format!(r#"{{"handles": [{{"vertex": {n}, "position": [0, 0, 0]}}]}}"#), "out of range"),
        (
            "duplicate",
            r#"{"handles": [{"vertex": 1, "position": [0, 0, 0]}, {"vertex": 1, "position": [1, 0, 0]}]}"#.into(),
            "listed twice",
        ),
        ("empty", r#"{"handles": []}"#.into(), "no fixed vertex"),
        ("syntax", r#"{"handles": [{"vertex": 1}]}"#.into(), "position"),
        ("nan", r#"{"handles": [{"vertex": 1, "position": [NaN, 0, 0]}]}"#.into(), "handle file"),
    ];
    for (name, json, expected) in cases {
        let handles_path = dir.join(format!("{name}.json"));
        std::fs::write(&handles_path, json).unwrap();
        for method in ["arap", "biharmonic", "laplacian"] {
            let out = sinew()
                .arg("deform")
                .arg(&mesh_path)
                .args(["--method", method, "--handles"])
                .arg(&handles_path)
                .arg("--out")
                .arg(dir.join("out.obj"))
                .output()
                .unwrap();
            assert!(!out.status.success(), "{name}/{method} should fail");
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(stderr.contains(expected), "{name}/{method}: {stderr}");
        }
    }
}
