//! A cape on a walking character: CesiumMan's own walk, looped for 10 s, with a cape of
//! 40 x 50 particles hung from its shoulders (the top row attached to the skin of the
//! torso), stepped by XPBD in 8 substeps a frame and colliding with capsules fitted to
//! the skin. Prints the capsules, the frame time (posing the character, and the cloth),
//! the deepest penetration into a capsule after any substep, and writes the cape's
//! motion as a baked GLB.
//!
//! `SINEW_TESTDATA=../shared cargo run --release --example 22_cape [-- OUT.glb]`

use std::path::PathBuf;
use std::time::Instant;

use sinew::geometry::glam::Vec3;
use sinew::geometry::io::gltf_bake::vertex_animation_document;
use sinew::geometry::io::gltf_skin;
use sinew::solver::motion::skinned_cloth::{BodyCapsules, CapeOptions, CapsuleFitOptions, cape};
use sinew::solver::rig::{GltfCharacter, SkinningMethod};

type Failure = Box<dyn std::error::Error>;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((q * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

fn main() -> Result<(), Failure> {
    let Some(data) = std::env::var_os("SINEW_TESTDATA").map(PathBuf::from) else {
        println!("22_cape: SINEW_TESTDATA is not set, so CesiumMan.glb is not available");
        return Ok(());
    };
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("cesium_man_cape.glb"));
    let scene = gltf_skin::read(&data.join("assets/gltf/CesiumMan.glb"))?;
    let mut character = GltfCharacter::new(scene)?;
    let started = Instant::now();
    let body = BodyCapsules::fit(&mut character, &CapsuleFitOptions::default())?;
    let options = CapeOptions::default();
    character.evaluate(Some(0), 0.0, SkinningMethod::Linear)?;
    let mut cloth = cape(&character, body, &options)?;
    println!(
        "cape: {} particles ({} x {}), {} attached to the skin, {} body capsules (radii {:.3}..{:.3} m), built in {:.1} ms",
        cloth.len(),
        options.columns,
        options.rows,
        cloth.attachments().len(),
        cloth.body().len(),
        cloth
            .body()
            .capsules()
            .iter()
            .map(|c| c.radius)
            .fold(f32::INFINITY, f32::min),
        cloth
            .body()
            .capsules()
            .iter()
            .map(|c| c.radius)
            .fold(0.0, f32::max),
        1e3 * started.elapsed().as_secs_f64()
    );
    cloth.set_measure_penetration(true);
    let duration = character.scene().animation.clips[0].duration();
    let dt = options.stepping.frame_dt;
    let frames = (10.0 / dt).round() as usize;
    let mut pose_ms = Vec::with_capacity(frames);
    let mut cloth_ms = Vec::with_capacity(frames);
    let mut baked: Vec<Vec<Vec3>> = vec![cloth.positions().iter().map(|&p| p.into()).collect()];
    for f in 1..=frames {
        let t = (f as f64 * dt) as f32 % duration;
        let a = Instant::now();
        character.evaluate(Some(0), t, SkinningMethod::Linear)?;
        let b = Instant::now();
        cloth.step(&character)?;
        let c = Instant::now();
        pose_ms.push(1e3 * (b - a).as_secs_f64());
        cloth_ms.push(1e3 * (c - b).as_secs_f64());
        if f % 2 == 0 {
            baked.push(cloth.positions().iter().map(|&p| p.into()).collect());
        }
    }
    // Penetration is measured in every substep above; time the cloth again without it.
    cloth.set_measure_penetration(false);
    let mut plain_ms = Vec::with_capacity(frames);
    for f in 1..=frames {
        let t = (f as f64 * dt) as f32 % duration;
        character.evaluate(Some(0), t, SkinningMethod::Linear)?;
        let b = Instant::now();
        cloth.step(&character)?;
        plain_ms.push(1e3 * b.elapsed().as_secs_f64());
    }
    for v in [&mut pose_ms, &mut cloth_ms, &mut plain_ms] {
        v.sort_by(f64::total_cmp);
    }
    println!(
        "{frames} frames of {:.1} ms ({} substeps x {} sweeps): posing the character median {:.3} ms; the cape median {:.3} ms, 99th percentile {:.3} ms, worst {:.3} ms (with the penetration measure: median {:.3} ms)",
        1e3 * dt,
        options.stepping.substeps,
        options.stepping.iterations,
        percentile(&pose_ms, 0.5),
        percentile(&plain_ms, 0.5),
        percentile(&plain_ms, 0.99),
        plain_ms[plain_ms.len() - 1],
        percentile(&cloth_ms, 0.5),
    );
    println!(
        "deepest penetration into a capsule after any substep: {:.3} mm; no NaN",
        1e3 * cloth.deepest_penetration()
    );
    let views: Vec<&[Vec3]> = baked.iter().map(|f| f.as_slice()).collect();
    let times: Vec<f32> = (0..baked.len())
        .map(|k| (2 * k) as f32 * dt as f32)
        .collect();
    let document = vertex_animation_document("cape", &views, cloth.triangles(), &times)?;
    document.write_file(&out)?;
    println!("wrote {} ({} frames at 30 Hz)", out.display(), baked.len());
    Ok(())
}
