//! `CharacterSkinnerGpu` (the skinning step of a glTF character on the GPU) against the
//! CPU path `GltfCharacter::evaluate`, on the shared CesiumMan and RiggedFigure, with
//! LBS and DQS, at several times of the clip and with the meshes kept resident between
//! frames.
//!
//! Tolerance: 1e-4 of the character's bounding-box diagonal for positions, 1e-3 for unit
//! normals. Both paths are f32 with the same skinning matrices; the GPU evaluates the
//! same sums in a different order (and DQS normalizes with `inverseSqrt`), so they agree
//! to a few f32 ulps of the coordinates (CesiumMan is about 1.5 units tall: 1e-4 of it is
//! some 700 ulps).

use sinew_solver::geometry::io::gltf_skin;
use sinew_solver::gpu::character::CharacterSkinnerGpu;
use sinew_solver::rig::{GltfCharacter, SkinningMethod};
use sinew_testsupport::{gpu, testdata};

#[test]
fn gpu_skinning_of_a_character_matches_the_cpu() {
    let Some(ctx) = gpu::context() else { return };
    for name in ["CesiumMan.glb", "RiggedFigure.glb"] {
        let Some(path) = testdata::file(&format!("assets/gltf/{name}")) else {
            return;
        };
        let scene = gltf_skin::read(&path).unwrap();
        let mut cpu = GltfCharacter::new(scene.clone()).unwrap();
        let mut on_gpu = GltfCharacter::new(scene).unwrap();
        for method in [SkinningMethod::Linear, SkinningMethod::DualQuaternion] {
            let mut skinner = CharacterSkinnerGpu::new(&ctx, method).unwrap();
            assert_eq!(skinner.method(), method);
            for t in [0.0f32, 0.37, 1.1] {
                cpu.evaluate(Some(0), t, method).unwrap();
                skinner.evaluate(&ctx, &mut on_gpu, Some(0), t).unwrap();
                let (lo, hi) = cpu.bounds().unwrap();
                let diagonal = (hi - lo).length();
                let mut worst = (0.0f32, 0.0f32);
                for (a, b) in cpu.primitives().iter().zip(on_gpu.primitives()) {
                    assert_eq!(a.positions.len(), b.positions.len());
                    for (p, q) in a.positions.iter().zip(&b.positions) {
                        worst.0 = worst.0.max((*p - *q).length());
                    }
                    for (n, m) in a.normals.iter().zip(&b.normals) {
                        worst.1 = worst.1.max((*n - *m).length());
                    }
                }
                eprintln!(
                    "{name} {method:?} t = {t}: worst position {:.2e} (diagonal {diagonal:.3}), worst normal {:.2e}",
                    worst.0, worst.1
                );
                assert!(worst.0 <= 1e-4 * diagonal, "{name} {method:?} t = {t}");
                assert!(worst.1 <= 1e-3, "{name} {method:?} t = {t}");
            }
        }
    }
}
