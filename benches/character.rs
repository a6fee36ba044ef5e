//! Secondary motion on a skinned character: one 60 Hz frame of a cape on CesiumMan
//! walking (40 x 50 = 2000 particles, XPBD in 8 substeps of 2 sweeps, collisions with
//! the body's capsules after every substep). `character/cape_frame` times the whole
//! frame: the clip sampled, the skin posed by LBS (3273 vertices), the capsules and the
//! attachments updated, then the cloth's substeps.
//!
//! Needs `$SINEW_TESTDATA/assets/gltf/CesiumMan.glb` (skipped, saying so, when the
//! variable is unset). `cargo bench --bench character`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use sinew::solver::motion::skinned_cloth::{BodyCapsules, CapeOptions, CapsuleFitOptions, cape};
use sinew::solver::rig::{GltfCharacter, SkinningMethod};

fn cape_frame(c: &mut Criterion) {
    let Some(root) = std::env::var_os("SINEW_TESTDATA") else {
        eprintln!("character/cape_frame skipped: SINEW_TESTDATA is not set");
        return;
    };
    let path = std::path::Path::new(&root).join("assets/gltf/CesiumMan.glb");
    let scene = sinew::geometry::io::gltf_skin::read(&path).expect("CesiumMan.glb");
    let mut character = GltfCharacter::new(scene).expect("character");
    let body = BodyCapsules::fit(&mut character, &CapsuleFitOptions::default()).expect("capsules");
    let options = CapeOptions::default();
    character
        .evaluate(Some(0), 0.0, SkinningMethod::Linear)
        .expect("pose");
    let mut cloth = cape(&character, body, &options).expect("cape");
    let duration = character.scene().animation.clips[0].duration();
    let dt = options.stepping.frame_dt as f32;
    // Settle the cape into the walk first.
    let mut t = 0.0f32;
    for _ in 0..120 {
        t = (t + dt) % duration;
        character
            .evaluate(Some(0), t, SkinningMethod::Linear)
            .expect("pose");
        cloth.step(&character).expect("step");
    }
    let mut group = c.benchmark_group("character");
    group.bench_function("cape_frame", |b| {
        b.iter(|| {
            t = (t + dt) % duration;
            character
                .evaluate(Some(0), t, SkinningMethod::Linear)
                .expect("pose");
            cloth.step(black_box(&character)).expect("step");
        })
    });
    group.finish();
}

criterion_group!(benches, cape_frame);
criterion_main!(benches);
