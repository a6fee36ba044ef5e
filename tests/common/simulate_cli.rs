//! Running `sinew simulate` from the CLI tests of the mass-spring and FEM scenes.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `sinew` binary under test.
pub fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

/// A fresh folder for one test's files.
pub fn scratch(suite: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-{suite}-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `scene` as `DIR/NAME.json` and returns its path.
pub fn write_scene(dir: &Path, name: &str, scene: &serde_json::Value) -> PathBuf {
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, scene.to_string()).unwrap();
    path
}

/// `sinew simulate SCENE --frames N --quiet EXTRA...`.
pub fn simulate(scene: &Path, frames: usize, extra: &[&str]) -> Output {
    sinew()
        .arg("simulate")
        .arg(scene)
        .args(["--frames", &frames.to_string(), "--quiet"])
        .args(extra)
        .output()
        .unwrap()
}
