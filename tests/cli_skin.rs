//! `sinew skin` with libigl-style input on the arm (`$SINEW_TESTDATA/assets/skin`),
//! against libigl's LBS and DQS results, and its errors.

use sinew_testsupport::testdata;

use std::process::Command;

use sinew::geometry::glam::DVec3;
use sinew::geometry::{generate, io};

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

#[test]
fn skins_the_arm_like_libigl() {
    let (Some(mesh), Some(tgf), Some(weights), Some(pose), Some(lbs), Some(dqs)) = (
        testdata::file("assets/skin/arm.obj"),
        testdata::file("assets/skin/arm.tgf"),
        testdata::file("assets/skin/arm-weights.dmat"),
        testdata::file("reference/arm_pose_local_rotations_xyzw.txt"),
        testdata::file("reference/arm_pose_lbs.dmat"),
        testdata::file("reference/arm_pose_dqs.dmat"),
    ) else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("sinew-cli-skin-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (method, reference) in [("lbs", lbs), ("dqs", dqs)] {
        let out_path = dir.join(format!("{method}.obj"));
        let out = sinew()
            .arg("skin")
            .arg(&mesh)
            .arg("--skeleton")
            .arg(&tgf)
            .arg("--weights")
            .arg(&weights)
            .arg("--pose")
            .arg(&pose)
            .args(["--method", method, "--out"])
            .arg(&out_path)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let m = io::dmat::read(&reference).unwrap();
        let expected: Vec<DVec3> = m
            .data()
            .chunks(3)
            .map(|c| DVec3::new(c[0], c[1], c[2]))
            .collect();
        let got = io::obj::read(&out_path).unwrap().positions().to_vec();
        assert_eq!(got.len(), expected.len());
        let error = got
            .iter()
            .zip(&expected)
            .map(|(a, b)| (*a - *b).abs().max_element())
            .fold(0.0, f64::max);
        assert!(error <= 1e-6, "{method}: {error}");
    }

    // Weights for another mesh: a clear error, not a panic.
    let sphere = dir.join("sphere.obj");
    io::obj::write_file(&sphere, &generate::icosphere(1.0, 1).unwrap()).unwrap();
    let out = sinew()
        .arg("skin")
        .arg(&sphere)
        .arg("--skeleton")
        .arg(&tgf)
        .arg("--weights")
        .arg(&weights)
        .arg("--pose")
        .arg(&pose)
        .arg("--out")
        .arg(dir.join("bad.obj"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("weights are 8311 x 4"));
}

/// The glTF form on CesiumMan (one skinned primitive) and AnimatedMorphCube (morphs):
/// the OBJ's vertices equal three.js's world-space positions
/// (`tests/data/gltf_three_reference.json`) within 1e-4 of the bounding-box diagonal.
#[test]
fn poses_gltf_characters_like_three_js() {
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/gltf_three_reference.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let dir = std::env::temp_dir().join(format!("sinew-cli-skin-gltf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for model in ["CesiumMan.glb", "AnimatedMorphCube.glb", "RiggedSimple.glb"] {
        let Some(file) = testdata::file(&format!("assets/gltf/{model}")) else {
            return;
        };
        let expected = &reference["models"][model];
        let time = expected["times"][2].as_f64().unwrap();
        for (label, args, frame) in [
            ("rest", vec!["--rest".to_string()], &expected["rest"]),
            (
                "clip",
                vec![
                    "--clip".into(),
                    "0".into(),
                    "--time".into(),
                    time.to_string(),
                ],
                &expected["frames"][2],
            ),
        ] {
            let out_path = dir.join(format!("{model}-{label}.obj"));
            let out = sinew()
                .arg("skin")
                .arg(&file)
                .args(&args)
                .arg("--out")
                .arg(&out_path)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let posed = io::obj::read(&out_path).unwrap();
            let bounds = posed.bounds().unwrap();
            let tolerance = 1e-4 * bounds.diagonal();
            let mut first = 0;
            for primitive in frame.as_array().unwrap() {
                let stride = primitive["stride"].as_u64().unwrap() as usize;
                let positions = primitive["positions"].as_array().unwrap();
                for (k, xyz) in positions.chunks(3).enumerate() {
                    let e = DVec3::new(
                        xyz[0].as_f64().unwrap(),
                        xyz[1].as_f64().unwrap(),
                        xyz[2].as_f64().unwrap(),
                    );
                    let got = posed.positions()[first + k * stride];
                    assert!(
                        (got - e).length() <= tolerance,
                        "{model} {label} vertex {}: {got} vs three.js {e}",
                        k * stride
                    );
                }
                first += primitive["count"].as_u64().unwrap() as usize;
            }
            assert_eq!(first, posed.vertex_count(), "{model}: vertex count");
        }
    }
    // Errors: an unknown clip names the ones there are; libigl options without the rest.
    let Some(file) = testdata::file("assets/gltf/CesiumMan.glb") else {
        return;
    };
    let out = sinew()
        .arg("skin")
        .arg(&file)
        .args(["--clip", "dance", "--out"])
        .arg(dir.join("x.obj"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let message = String::from_utf8_lossy(&out.stderr);
    assert!(
        message.contains("dance") && message.contains("0:"),
        "{message}"
    );
    let out = sinew()
        .arg("skin")
        .arg(&file)
        .args(["--rest", "--time", "1", "--out"])
        .arg(dir.join("x.obj"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let plain = generate::grid(3, 3, 1.0, 1.0).unwrap();
    let plain_path = dir.join("plain.obj");
    io::obj::write_file(&plain_path, &plain).unwrap();
    let out = sinew()
        .arg("skin")
        .arg(&plain_path)
        .args(["--out"])
        .arg(dir.join("x.obj"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--skeleton"));
}

/// `--gpu` gives the CPU's vertices (1e-5 of the model's size) with LBS and DQS.
#[test]
fn gpu_skinning_matches_the_cpu() {
    let Some(file) = testdata::file("assets/gltf/CesiumMan.glb") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("sinew-cli-skin-gpu-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for method in ["lbs", "dqs"] {
        let run = |gpu: bool| {
            let path = dir.join(format!("{method}-{gpu}.obj"));
            let mut command = sinew();
            command
                .arg("skin")
                .arg(&file)
                .args(["--time", "1.1", "--method", method, "--out"])
                .arg(&path);
            if gpu {
                command.arg("--gpu");
            }
            (command.output().unwrap(), path)
        };
        let (cpu, cpu_path) = run(false);
        assert!(
            cpu.status.success(),
            "{}",
            String::from_utf8_lossy(&cpu.stderr)
        );
        let (gpu, gpu_path) = run(true);
        let message = String::from_utf8_lossy(&gpu.stderr);
        if !gpu.status.success() && message.contains("no suitable GPU adapter") {
            assert!(
                std::env::var("SINEW_REQUIRE_GPU").as_deref() != Ok("1"),
                "SINEW_REQUIRE_GPU=1 but: {message}"
            );
            eprintln!("skipped: {message}");
            return;
        }
        assert!(gpu.status.success(), "{message}");
        let (a, b) = (
            io::obj::read(&cpu_path).unwrap(),
            io::obj::read(&gpu_path).unwrap(),
        );
        let size = a.bounds().unwrap().diagonal();
        let worst = a
            .positions()
            .iter()
            .zip(b.positions())
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f64::max);
        println!("{method}: max |GPU - CPU| = {worst:.2e} (diagonal {size:.3})");
        assert!(worst <= 1e-5 * size, "{method}: {worst}");
    }
}
