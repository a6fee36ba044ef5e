//! `sinew skin` with libigl-style input on the arm (`$SINEW_TESTDATA/assets/skin`),
//! against libigl's LBS and DQS results, and its errors.

#[path = "common/testdata.rs"]
mod testdata;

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
