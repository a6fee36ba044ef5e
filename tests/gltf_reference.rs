//! Skinned and morphed glTF sample models against three.js.
//!
//! Six Khronos sample models and the ten skin edge cases of the glTF Asset Generator
//! (`Animation_Skin_00`-`09`). `tests/data/gltf_three_reference.json` holds world-space
//! vertex positions computed by three.js r170 (GLTFLoader, AnimationMixer,
//! `getVertexPosition`, which applies morph targets and skinning on the CPU) with `tools/gltf-reference/three_reference.mjs`: the
//! rest pose and four times inside the first clip, a sample of every primitive's
//! vertices and the bounds of all of them. Sinew's [`GltfCharacter`] must agree within
//! 1e-4 of the model's bounding-box diagonal (both evaluate in f32; the tolerance leaves
//! room for the order of operations, not for a different formula).

use sinew_testsupport::testdata;

use serde_json::Value;
use sinew::geometry::glam::Vec3;
use sinew::geometry::io::gltf_skin;
use sinew::solver::rig::{GltfCharacter, PosedPrimitive, SkinningMethod};

const RELATIVE_TOLERANCE: f32 = 1e-4;

fn reference() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/gltf_three_reference.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn vec3(v: &Value) -> Vec3 {
    let a: Vec<f32> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect();
    Vec3::new(a[0], a[1], a[2])
}

/// Largest distance between Sinew's posed primitives and one reference frame.
fn compare(model: &str, label: &str, posed: &[PosedPrimitive], frame: &Value) -> f32 {
    let frame = frame.as_array().unwrap();
    assert_eq!(
        posed.len(),
        frame.len(),
        "{model} {label}: primitive count differs from three.js"
    );
    let mut worst = 0.0f32;
    for (ours, theirs) in posed.iter().zip(frame) {
        assert_eq!(
            ours.node as u64,
            theirs["node"].as_u64().unwrap(),
            "{model}: node order"
        );
        assert_eq!(ours.primitive as u64, theirs["primitive"].as_u64().unwrap());
        assert_eq!(
            ours.positions.len() as u64,
            theirs["count"].as_u64().unwrap()
        );
        let stride = theirs["stride"].as_u64().unwrap() as usize;
        let expected = theirs["positions"].as_array().unwrap();
        for (k, xyz) in expected.chunks(3).enumerate() {
            let e = Vec3::new(
                xyz[0].as_f64().unwrap() as f32,
                xyz[1].as_f64().unwrap() as f32,
                xyz[2].as_f64().unwrap() as f32,
            );
            worst = worst.max((ours.positions[k * stride] - e).length());
        }
        // Bounds recomputed after skinning.
        let (lo, hi) = ours.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        worst = worst.max((lo - vec3(&theirs["min"])).abs().max_element());
        worst = worst.max((hi - vec3(&theirs["max"])).abs().max_element());
    }
    worst
}

#[test]
fn sample_models_match_three_js() {
    let reference = reference();
    let models = reference["models"].as_object().unwrap();
    assert_eq!(models.len(), 16);
    for (model, expected) in models {
        let Some(path) = testdata::file(&format!("assets/gltf/{model}")) else {
            return;
        };
        // Animation_Skin_03 is model 00 with the joints outside every scene: the asset's
        // README says it must look like 00, and the specification poses joints from the
        // node hierarchy whether or not a scene lists them. three.js r170 leaves such
        // bones at the identity, so 03 is compared with three.js's 00.
        let expected = if model.ends_with("Animation_Skin_03.gltf") {
            &models[&model.replace("_03.gltf", "_00.gltf")]
        } else {
            expected
        };
        let scene = gltf_skin::read(&path).unwrap();
        let mut character = GltfCharacter::new(scene).unwrap();
        character
            .evaluate(None, 0.0, SkinningMethod::Linear)
            .unwrap();
        let (lo, hi) = character.bounds().unwrap();
        let diagonal = (hi - lo).length();
        let tolerance = RELATIVE_TOLERANCE * diagonal;
        let rest = compare(model, "rest", character.primitives(), &expected["rest"]);
        println!("{model}: rest pose max error {rest:.3e} (diagonal {diagonal:.3})");
        assert!(rest <= tolerance, "{model} rest: {rest} > {tolerance}");
        let times = expected["times"].as_array().unwrap();
        for (t, frame) in times.iter().zip(expected["frames"].as_array().unwrap()) {
            let t = t.as_f64().unwrap() as f32;
            character
                .evaluate(Some(0), t, SkinningMethod::Linear)
                .unwrap();
            let error = compare(model, &format!("t = {t}"), character.primitives(), frame);
            println!("{model}: t = {t} max error {error:.3e}");
            assert!(
                error <= tolerance,
                "{model} at t = {t}: {error} > {tolerance}"
            );
        }
    }
}

/// DQS of the same frames: rigid skins agree with LBS where one joint dominates, and
/// every vertex stays finite and within the LBS bounds' neighbourhood.
#[test]
fn dual_quaternion_skinning_of_sample_models_is_finite() {
    for model in [
        "RiggedSimple.glb",
        "RiggedFigure.glb",
        "CesiumMan.glb",
        "SimpleSkin.gltf",
    ] {
        let Some(path) = testdata::file(&format!("assets/gltf/{model}")) else {
            return;
        };
        let mut character = GltfCharacter::new(gltf_skin::read(&path).unwrap()).unwrap();
        for t in [0.0, 0.5, 1.0] {
            character
                .evaluate(Some(0), t, SkinningMethod::Linear)
                .unwrap();
            let lbs: Vec<Vec<Vec3>> = character
                .primitives()
                .iter()
                .map(|p| p.positions.clone())
                .collect();
            let (lo, hi) = character.bounds().unwrap();
            let diagonal = (hi - lo).length();
            character
                .evaluate(Some(0), t, SkinningMethod::DualQuaternion)
                .unwrap();
            let mut worst = 0.0f32;
            for (p, l) in character.primitives().iter().zip(&lbs) {
                for (a, b) in p.positions.iter().zip(l) {
                    assert!(a.is_finite());
                    worst = worst.max((*a - *b).length());
                }
            }
            println!("{model} t = {t}: max |DQS - LBS| = {worst:.3e} (diagonal {diagonal:.3})");
            // The two blends differ only where joints mix, by much less than the model.
            assert!(
                worst < 0.1 * diagonal,
                "{model}: DQS far from LBS ({worst})"
            );
        }
    }
}
