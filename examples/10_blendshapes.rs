//! Delta blendshapes: targets stored as sparse displacements from a base mesh and mixed
//! with weights, `V = V_0 + sum_b w_b (V_b - V_0)`.
//!
//! A sphere gets three targets: a bulge on one side (sparse: only the vertices it moves
//! are stored), a squash along y (dense) and a twist of the top cap. The example checks
//! the delta form against blending whole shapes, shows extrapolation (weights outside
//! [0, 1]) and times a pose on a 160k-vertex sphere. With `SINEW_TESTDATA` set it also
//! plays the morph weights of glTF's AnimatedMorphCube.
//!
//! `cargo run --release --example 10_blendshapes`

use std::time::Instant;

use sinew::geometry::glam::{Quat, Vec3};
use sinew::geometry::{generate, io};
use sinew::solver::rig::{Blendshapes, GltfCharacter, SkinningMethod};

fn targets(base: &[Vec3]) -> (Vec<Vec3>, Vec<Vec3>, Vec<Vec3>) {
    let bulge = base
        .iter()
        .map(|p| {
            let near = (p.x - 0.8).max(0.0) / 0.2;
            *p + *p * 0.4 * near * near
        })
        .collect();
    let squash = base
        .iter()
        .map(|p| Vec3::new(p.x * 1.2, p.y * 0.6, p.z * 1.2))
        .collect();
    let twist = base
        .iter()
        .map(|p| {
            if p.y > 0.5 {
                Quat::from_rotation_y((p.y - 0.5) * 1.5) * *p
            } else {
                *p
            }
        })
        .collect();
    (bulge, squash, twist)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let sphere = generate::uv_sphere(1.0, 96, 48)?;
    let base: Vec<Vec3> = sphere.positions().iter().map(|p| p.as_vec3()).collect();
    let (bulge, squash, twist) = targets(&base);
    let mut shapes = Blendshapes::new(base.len());
    for shape in [&bulge, &squash, &twist] {
        shapes.add_shape(&base, shape)?;
    }
    println!("sphere: {} vertices", base.len());
    for (b, name) in ["bulge", "squash", "twist"].iter().enumerate() {
        println!(
            "  target {name:<6}: {:>6} moved vertices stored",
            shapes.stored_vertices(b).unwrap_or(0)
        );
    }
    let mut out = vec![Vec3::ZERO; base.len()];
    println!("\nweights (bulge, squash, twist) | max |delta form - whole-shape blend|");
    for w in [
        [1.0f32, 0.0, 0.0],
        [0.5, 0.5, 0.0],
        [0.3, 0.8, 1.0],
        [1.5, -0.5, 0.25],
    ] {
        shapes.apply(&base, &w, &mut out)?;
        let mut worst = 0.0f32;
        for v in 0..base.len() {
            // Blending whole shapes: (1 - sum w) V0 + sum w_b V_b, the same affine mix.
            let whole = (1.0 - w.iter().sum::<f32>()) * base[v]
                + w[0] * bulge[v]
                + w[1] * squash[v]
                + w[2] * twist[v];
            worst = worst.max((out[v] - whole).length());
        }
        println!("  {w:?} | {worst:.2e}");
    }

    let big = generate::uv_sphere(1.0, 400, 400)?;
    let big_base: Vec<Vec3> = big.positions().iter().map(|p| p.as_vec3()).collect();
    let (b1, b2, b3) = targets(&big_base);
    let mut big_shapes = Blendshapes::new(big_base.len());
    for shape in [&b1, &b2, &b3] {
        big_shapes.add_shape(&big_base, shape)?;
    }
    let mut big_out = vec![Vec3::ZERO; big_base.len()];
    let frames = 50;
    let start = Instant::now();
    for f in 0..frames {
        let t = f as f32 / frames as f32;
        big_shapes.apply(&big_base, &[t, 1.0 - t, 0.5], &mut big_out)?;
    }
    let per = start.elapsed().as_secs_f64() / frames as f64;
    println!(
        "\n{} vertices, 3 targets: {:.2} ms per pose ({:.0} M vertices/s)",
        big_base.len(),
        per * 1e3,
        big_base.len() as f64 / per / 1e6
    );

    if let Some(dir) = std::env::var_os("SINEW_TESTDATA") {
        let path = std::path::Path::new(&dir).join("assets/gltf/AnimatedMorphCube.glb");
        let mut cube = GltfCharacter::new(io::gltf_skin::read(&path)?)?;
        println!("\nAnimatedMorphCube (glTF morph targets, animated weights):");
        for t in [0.0f32, 1.0, 2.0, 3.0] {
            cube.evaluate(Some(0), t, SkinningMethod::Linear)?;
            let (lo, hi) = cube.bounds().ok_or("no vertices")?;
            println!(
                "  t = {t:.1} s: weights {:?}, bounds {:.3?} .. {:.3?}",
                cube.pose().weights,
                lo,
                hi
            );
        }
    }
    Ok(())
}
