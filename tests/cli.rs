//! The `sinew` command-line tool, run as a user would.

use sinew_testsupport::testdata;

use std::path::PathBuf;
use std::process::Command;

use sinew::geometry::io;
use sinew::geometry::operators::{self, MassKind};
use sinew::geometry::{TriMesh, generate};

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

/// Runs `sinew info PATH --json`, requires success and returns the parsed output.
fn info_json(path: &std::path::Path) -> serde_json::Value {
    let out = sinew()
        .arg("info")
        .arg(path)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sphere_file(dir: &std::path::Path) -> (TriMesh, PathBuf) {
    let mesh = generate::icosphere(1.0, 2).unwrap();
    let path = dir.join("sphere.off");
    io::off::write_file(&path, &mesh).unwrap();
    (mesh, path)
}

#[test]
fn info_reports_counts_and_bounds_as_json() {
    let dir = scratch("info");
    let (mesh, path) = sphere_file(&dir);
    let json = info_json(&path);
    assert_eq!(json["format"], "off");
    assert_eq!(json["vertices"], mesh.vertex_count());
    assert_eq!(json["triangles"], mesh.triangle_count());
    assert!((json["bounds"]["max"][1].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert_eq!(json["warnings"].as_array().unwrap().len(), 0);
    let text = sinew().arg("info").arg(&path).output().unwrap();
    assert!(String::from_utf8_lossy(&text.stdout).contains("vertices: 162"));
}

#[test]
fn info_on_a_tet_mesh_and_on_real_files() {
    let dir = scratch("info-tet");
    let path = dir.join("broken.off");
    std::fs::write(&path, "OFF\n3 1 0\n0 0 0\n1 0 0\n").unwrap();
    let out = sinew().arg("info").arg(&path).output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("line"), "{stderr}");
    if let Some(node) = testdata::file("assets/tet/armadillo_4k.node") {
        let json = info_json(&node);
        assert_eq!(json["mesh"], "tetrahedral");
        assert_eq!(json["vertices"], 1180);
        assert_eq!(json["tetrahedra"], 3717);
    }
}

#[test]
fn laplacian_writes_matrix_market_that_reads_back() {
    let dir = scratch("laplacian");
    let (mesh, path) = sphere_file(&dir);
    let l_path = dir.join("L.mtx");
    let m_path = dir.join("M.mtx");
    let out = sinew()
        .args(["laplacian"])
        .arg(&path)
        .args(["--kind", "cotan", "--out"])
        .arg(&l_path)
        .args(["--mass", "voronoi", "--mass-out"])
        .arg(&m_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&l_path).unwrap();
    assert!(text.starts_with("%%MatrixMarket matrix coordinate real general"));
    let l = io::mtx::read(&l_path).unwrap();
    let expected = operators::cotangent_laplacian(&mesh).unwrap();
    assert_eq!(l.nnz(), expected.nnz());
    for ((i, j, a), (p, q, b)) in l.triplet_iter().zip(expected.triplet_iter()) {
        assert_eq!((i, j), (p, q));
        assert!(
            (a - b).abs() <= 1e-15 * b.abs().max(1.0),
            "({i}, {j}): {a} vs {b}"
        );
    }
    let m = io::mtx::read(&m_path).unwrap();
    let mass = operators::mass_diagonal(&mesh, MassKind::Voronoi).unwrap();
    for (i, j, v) in m.triplet_iter() {
        assert_eq!(i, j);
        assert!((v - mass[i]).abs() <= 1e-15 * mass[i]);
    }
    // Symmetric storage: the lower triangle only, same matrix once read.
    let sym_path = dir.join("Ls.mtx");
    let out = sinew()
        .arg("laplacian")
        .arg(&path)
        .args(["--kind", "uniform", "--symmetric", "--out"])
        .arg(&sym_path)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(
        std::fs::read_to_string(&sym_path)
            .unwrap()
            .contains("symmetric")
    );
    let ls = io::mtx::read(&sym_path).unwrap();
    assert_eq!(ls.nnz(), operators::uniform_laplacian(&mesh).nnz());
}

#[test]
fn unknown_options_and_files_fail_cleanly() {
    let out = sinew()
        .args(["laplacian", "nope.off", "--kind", "fancy", "--out", "x.mtx"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let out = sinew()
        .args(["info", "does-not-exist.off"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("does-not-exist.off"));
}
