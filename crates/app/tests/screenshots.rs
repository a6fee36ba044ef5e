//! Screenshot test: every scene renders in a real window.
//!
//! Runs `sinew-app --list-scenes`, then `sinew-app --scene NAME --frames N --screenshot
//! OUT.png` for each scene, and checks each PNG: the window size, the viewport is not
//! blank (a good share of its pixels differ from the clear colour), and the scene drew
//! geometry (coloured pixels: lit or colour-mapped surfaces, handles, bones; the clear
//! colour, the grid and the UI are grey).
//!
//! Needs a display (`DISPLAY`, e.g. Xvfb) and a Vulkan or GL driver (a software one
//! works). Without `DISPLAY` it prints why it skips, unless `SINEW_REQUIRE_DISPLAY=1`
//! makes that a failure. The PNGs are kept in `SINEW_SCREENSHOT_DIR` (default: a
//! folder under Cargo's target tmp dir) for a look.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Frames rendered before the screenshot.
const FRAMES: &str = "4";

/// Longest time one scene may take (start, frames, screenshot), seconds.
const SCENE_TIMEOUT: Duration = Duration::from_secs(90);

/// The clear colour of the viewport (`ViewSettings::default().background`).
const BACKGROUND: [u8; 3] = [38, 42, 52];

fn app() -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_sinew-app"));
    if std::env::var_os("WGPU_BACKEND").is_none() {
        command.env("WGPU_BACKEND", "vulkan");
    }
    command.env("SINEW_LOG", "warn");
    command
}

fn display_available() -> bool {
    let has_display = std::env::var_os("DISPLAY").is_some_and(|d| !d.is_empty());
    if has_display {
        return true;
    }
    let required = std::env::var("SINEW_REQUIRE_DISPLAY").is_ok_and(|v| v == "1");
    assert!(
        !required,
        "SINEW_REQUIRE_DISPLAY=1 but DISPLAY is not set: start Xvfb and export DISPLAY"
    );
    eprintln!("skipping the screenshot test: DISPLAY is not set (run it under Xvfb)");
    false
}

/// Decoded RGBA8 image.
struct Image {
    width: usize,
    height: usize,
    rgba: Vec<u8>,
}

fn read_png(path: &Path) -> Image {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoder = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buffer = vec![0; reader.output_buffer_size().expect("buffer size")];
    let info = reader
        .next_frame(&mut buffer)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(info.color_type, png::ColorType::Rgba, "the app writes RGBA");
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    buffer.truncate(info.buffer_size());
    Image {
        width: info.width as usize,
        height: info.height as usize,
        rgba: buffer,
    }
}

/// Share of viewport pixels that differ from the clear colour, and share that are
/// clearly coloured (not grey).
fn viewport_statistics(image: &Image) -> (f64, f64) {
    // The side panel is on the left, the timeline and status line at the bottom.
    let (x0, x1) = ((image.width as f64 * 0.4) as usize, image.width);
    let (y0, y1) = (0, image.height.saturating_sub(70));
    let (mut differ, mut colored, mut total) = (0usize, 0usize, 0usize);
    for y in y0..y1 {
        for x in x0..x1 {
            let i = 4 * (y * image.width + x);
            let [r, g, b] = [image.rgba[i], image.rgba[i + 1], image.rgba[i + 2]];
            total += 1;
            let distance = (i32::from(r) - i32::from(BACKGROUND[0])).abs()
                + (i32::from(g) - i32::from(BACKGROUND[1])).abs()
                + (i32::from(b) - i32::from(BACKGROUND[2])).abs();
            if distance > 24 {
                differ += 1;
            }
            let spread = r.max(g).max(b) - r.min(g).min(b);
            if spread > 45 {
                colored += 1;
            }
        }
    }
    let total = total.max(1) as f64;
    (differ as f64 / total, colored as f64 / total)
}

fn output_dir() -> PathBuf {
    let dir = std::env::var_os("SINEW_SCREENSHOT_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("sinew-screenshots"));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    dir
}

fn file_name(scene: &str) -> String {
    let stem: String = scene
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    format!("{stem}.png")
}

/// Runs one scene to a screenshot; returns an error text on failure or timeout.
fn render_scene(scene: &str, out: &Path) -> Result<(), String> {
    let _ = std::fs::remove_file(out);
    let mut child = app()
        .args(["--scene", scene, "--frames", FRAMES, "--screenshot"])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("could not start the app: {e}"))?;
    let started = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if started.elapsed() > SCENE_TIMEOUT => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(format!("timed out after {SCENE_TIMEOUT:?}"));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => return Err(e.to_string()),
        }
    }
    let output = child.wait_with_output().map_err(|e| e.to_string())?;
    if !output.status.success() {
        return Err(format!(
            "exit status {}: {}",
            output.status,
            String::from_utf8_lossy(&output.stderr)
        ));
    }
    Ok(())
}

#[test]
fn every_scene_renders_something_in_a_window() {
    if !display_available() {
        return;
    }
    let listed = app()
        .arg("--list-scenes")
        .output()
        .expect("run sinew-app --list-scenes");
    assert!(listed.status.success(), "--list-scenes failed");
    let names: Vec<String> = String::from_utf8_lossy(&listed.stdout)
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(str::to_owned)
        .collect();
    assert!(names.len() >= 8, "expected the scene list, got {names:?}");

    let dir = output_dir();
    let mut failures = Vec::new();
    for name in &names {
        let out = dir.join(file_name(name));
        let started = Instant::now();
        if let Err(message) = render_scene(name, &out) {
            failures.push(format!("{name}: {message}"));
            continue;
        }
        let image = read_png(&out);
        let (differ, colored) = viewport_statistics(&image);
        eprintln!(
            "{name}: {}x{}, {:.1}% of the viewport drawn, {:.2}% coloured, {:.1} s -> {}",
            image.width,
            image.height,
            100.0 * differ,
            100.0 * colored,
            started.elapsed().as_secs_f64(),
            out.display()
        );
        if image.width < 600 || image.height < 380 {
            failures.push(format!(
                "{name}: the screenshot is {}x{}",
                image.width, image.height
            ));
        }
        if differ < 0.05 {
            failures.push(format!(
                "{name}: the viewport is blank ({:.2}% drawn)",
                100.0 * differ
            ));
        }
        if colored < 0.002 {
            failures.push(format!(
                "{name}: no scene geometry drawn ({:.3}% coloured pixels)",
                100.0 * colored
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "screenshot failures:\n{}",
        failures.join("\n")
    );
}

#[test]
fn a_malformed_file_shows_an_error_and_the_app_keeps_running() {
    if !display_available() {
        return;
    }
    let dir = output_dir();
    let bad = dir.join("malformed.obj");
    std::fs::write(&bad, "v 0 0 0\nv 1 0 0\nf 1 2 7\nthis is not obj\n").expect("write");
    let out = dir.join("malformed_file.png");
    let _ = std::fs::remove_file(&out);
    let status = dir.join("malformed_file.json");
    let output = app()
        .args(["--frames", "3", "--screenshot"])
        .arg(&out)
        .arg("--open")
        .arg(&bad)
        .arg("--status")
        .arg(&status)
        .output()
        .expect("run sinew-app");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "the app must not fail: {stderr}");
    assert!(
        stderr.contains("could not open"),
        "the error is reported: {stderr}"
    );
    // It kept rendering after the error: the screenshot exists and the scene drew.
    let image = read_png(&out);
    let (differ, colored) = viewport_statistics(&image);
    assert!(differ > 0.05 && colored > 0.002, "{differ} {colored}");
    // The status says so, and the scene still holds its built-in model.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&status).expect("status")).expect("JSON");
    assert!(
        json["error"].as_str().is_some_and(|e| e.contains("line 3")),
        "{json:#}"
    );
    let held = &json["files"][0];
    assert!(
        held["name"]
            .as_str()
            .is_some_and(|n| n.starts_with("built-in")),
        "{json:#}"
    );
    assert!(held["vertices"].as_u64().is_some_and(|v| v > 0), "{json:#}");
}

/// The Character lab on the user's files, as a user starts it:
/// `--scene "Character lab" --open CesiumMan.glb --open 01_01.bvh --status ST.json`.
/// The status names what was put on what and no error; the picture shows the
/// character (and its cape). A BVH that is not one keeps the scene and reports why.
#[test]
fn the_character_lab_puts_a_bvh_on_a_gltf_character() {
    if !display_available() {
        return;
    }
    let (Some(character), Some(motion)) = (
        sinew_testsupport::testdata::file("assets/gltf/CesiumMan.glb"),
        sinew_testsupport::testdata::file("assets/bvh/01_01.bvh"),
    ) else {
        return;
    };
    let dir = output_dir();
    let out = dir.join("character_lab_cesium_man.png");
    let status = dir.join("character_lab_cesium_man.json");
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(&status);
    let output = app()
        .args(["--scene", "Character lab", "--frames", "30", "--screenshot"])
        .arg(&out)
        .arg("--open")
        .arg(&character)
        .arg("--open")
        .arg(&motion)
        .arg("--status")
        .arg(&status)
        .output()
        .expect("run sinew-app");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&status).expect("the status file"))
            .expect("JSON");
    eprintln!("{json:#}");
    assert_eq!(json["scene"], "Character lab");
    assert!(json["file_error"].is_null(), "{}", json["file_error"]);
    let summary = json["file_summary"].as_str().expect("a summary");
    assert!(
        summary.starts_with("01_01.bvh on CesiumMan.glb"),
        "{summary}"
    );
    assert!(json["error"].is_null(), "{}", json["error"]);
    let files = json["files"].as_array().expect("files");
    assert_eq!(files[0]["name"], "CesiumMan.glb");
    assert_eq!(files[0]["vertices"], 3273);
    assert_eq!(files[0]["triangles"], 4672);
    assert_eq!(files[0]["joints"], 19);
    assert_eq!(files[1]["name"], "01_01.bvh");
    assert_eq!(files[1]["joints"], 31);
    assert_eq!(files[2]["vertices"], 2000, "the cape");
    assert!(json["precompute_ms"].as_f64().is_some_and(|ms| ms > 0.0));
    let image = read_png(&out);
    let (differ, colored) = viewport_statistics(&image);
    assert!(differ > 0.05 && colored > 0.002, "{differ} {colored}");

    // A broken BVH: the error is reported, the lab keeps CesiumMan.
    let bad = dir.join("broken.bvh");
    std::fs::write(&bad, "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n").expect("write");
    let output = app()
        .args(["--scene", "Character lab", "--frames", "3", "--status"])
        .arg(&status)
        .arg("--open")
        .arg(&character)
        .arg("--open")
        .arg(&bad)
        .output()
        .expect("run sinew-app");
    assert!(output.status.success());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&status).expect("status")).expect("JSON");
    assert!(
        json["file_error"]
            .as_str()
            .is_some_and(|e| e.contains("broken.bvh")),
        "{json:#}"
    );
}
