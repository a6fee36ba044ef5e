//! `sinew geodesic`, run as a user would: the written distances equal the library's,
//! one per line in vertex order; `--time` is honoured; bad sources fail clearly.

use sinew_testsupport::testdata;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinew::geometry::{generate, io};
use sinew::solver::deform::heat::HeatGeodesic;

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-geodesic-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(mesh: &Path, source: &str, out: &Path, extra: &[&str]) -> Output {
    sinew()
        .arg("geodesic")
        .arg(mesh)
        .args(["--source", source, "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn read_values(path: &Path) -> Vec<f64> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.trim().parse().unwrap())
        .collect()
}

#[test]
fn writes_the_library_distances_one_per_line() {
    let dir = scratch("sphere");
    let mesh = generate::icosphere(1.0, 3).unwrap();
    let path = dir.join("sphere.off");
    io::off::write_file(&path, &mesh).unwrap();
    let out = dir.join("d.txt");
    let result = run(&path, "17", &out, &[]);
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    // The file holds what was written to it: read it back from the OFF file the CLI read.
    let read_back = io::off::read(&path).unwrap();
    let mut expected = vec![0.0; read_back.vertex_count()];
    HeatGeodesic::new(&read_back, None)
        .unwrap()
        .distance(&[17], &mut expected)
        .unwrap();
    let values = read_values(&out);
    assert_eq!(values.len(), mesh.vertex_count());
    assert_eq!(
        values, expected,
        "the text must round-trip every f64 exactly"
    );
    assert_eq!(values[17], 0.0);
    // --time changes the answer, and matches the library with that time.
    let out_t = dir.join("d_t.txt");
    let result = run(&path, "17", &out_t, &["--time", "0.05"]);
    assert!(result.status.success());
    let mut expected_t = vec![0.0; read_back.vertex_count()];
    HeatGeodesic::new(&read_back, Some(0.05))
        .unwrap()
        .distance(&[17], &mut expected_t)
        .unwrap();
    assert_eq!(read_values(&out_t), expected_t);
    assert_ne!(expected_t, expected);
}

#[test]
fn out_of_range_source_and_bad_time_fail_clearly() {
    let dir = scratch("bad");
    let mesh = generate::icosphere(1.0, 1).unwrap();
    let path = dir.join("sphere.off");
    io::off::write_file(&path, &mesh).unwrap();
    let out = dir.join("d.txt");
    let result = run(&path, "42", &out, &[]);
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("--source 42 is out of range"), "{stderr}");
    assert!(stderr.contains("42 vertices"), "{stderr}");
    assert!(!out.exists());
    let result = run(&path, "-1", &out, &[]);
    assert!(!result.status.success());
    let result = run(&path, "0", &out, &["--time=-2"]);
    assert!(!result.status.success());
    assert!(String::from_utf8_lossy(&result.stderr).contains("time"));
}

#[test]
fn knight_matches_the_libigl_reference() {
    let (Some(mesh), Some(reference)) = (
        testdata::file("assets/mesh/decimated-knight.off"),
        testdata::file("reference/knight_heat_geodesic_from_v0.dmat"),
    ) else {
        return;
    };
    let dir = scratch("knight");
    let out = dir.join("d.txt");
    let result = run(&mesh, "0", &out, &[]);
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let values = read_values(&out);
    let reference = io::dmat::read(&reference).unwrap();
    assert_eq!(values.len(), reference.data().len());
    let scale = reference.data().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (a, b) in values.iter().zip(reference.data()) {
        assert!((a - b).abs() <= 1e-8 * scale, "{a} vs {b}");
    }
}
