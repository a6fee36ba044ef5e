//! As-rigid-as-possible deformation (Sorkine and Alexa 2007) of a cylinder bent by 90
//! degrees: the bottom ring is fixed, the top ring turned and moved. Prints the energy of
//! every iteration (non-increasing), compares the edge-length distortion with the
//! biharmonic field through the same handles, and times warm-started frames of a drag.
//!
//! `cargo run --release --example 03_arap`

use std::time::Instant;

use sinew::geometry::glam::{DAffine3, DQuat, DVec3};
use sinew::geometry::{TriMesh, generate};
use sinew::solver::deform::arap::{ArapDeformer, ArapEnergy, ArapOptions};
use sinew::solver::deform::harmonic::HarmonicDeformer;

/// Mean relative change of edge lengths.
fn edge_distortion(mesh: &TriMesh, x: &[DVec3]) -> f64 {
    let mut sum = 0.0;
    let mut count = 0;
    for t in mesh.triangles() {
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            let rest = (mesh.positions()[a] - mesh.positions()[b]).length();
            sum += ((x[a] - x[b]).length() - rest).abs() / rest;
            count += 1;
        }
    }
    sum / count as f64
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mesh = generate::cylinder(0.25, 2.0, 40, 60, true)?;
    let n = mesh.vertex_count();
    let bottom: Vec<usize> = (0..n).filter(|&i| mesh.positions()[i].y < 1e-9).collect();
    let top: Vec<usize> = (0..n)
        .filter(|&i| mesh.positions()[i].y > 2.0 - 1e-9)
        .collect();
    let handles: Vec<usize> = bottom.iter().chain(&top).copied().collect();
    let rest: Vec<DVec3> = handles.iter().map(|&h| mesh.positions()[h]).collect();
    // Bend: the top cap turns 90 degrees about z and moves to where a bent rod's end goes.
    let bend = |angle: f64| {
        let radius = 2.0 / angle.max(1e-9);
        let end = DVec3::new(radius * (1.0 - angle.cos()), radius * angle.sin(), 0.0);
        DAffine3::from_rotation_translation(DQuat::from_rotation_z(-angle), end)
            * DAffine3::from_translation(DVec3::new(0.0, -2.0, 0.0))
    };
    let targets_at = |angle: f64| -> Vec<DVec3> {
        let transform = bend(angle);
        handles
            .iter()
            .zip(&rest)
            .map(|(&h, &p)| {
                if mesh.positions()[h].y > 1.0 {
                    transform.transform_point3(p)
                } else {
                    p
                }
            })
            .collect()
    };
    let targets = targets_at(std::f64::consts::FRAC_PI_2);
    println!(
        "capped cylinder: {n} vertices, {} handle vertices (both caps)",
        handles.len()
    );

    for energy in [ArapEnergy::SpokesAndRims, ArapEnergy::Spokes] {
        let start = Instant::now();
        let mut arap = ArapDeformer::new(&mesh, &handles, &ArapOptions { energy })?;
        let precompute = start.elapsed();
        let mut x = mesh.positions().to_vec();
        let start = Instant::now();
        let report = arap.solve(&targets, 50, &mut x)?;
        let solve = start.elapsed();
        println!(
            "\n{energy:?}: precompute {:.1} ms, 50 iterations {:.1} ms",
            precompute.as_secs_f64() * 1e3,
            solve.as_secs_f64() * 1e3
        );
        for (k, e) in report.energies.iter().enumerate() {
            if k < 5 || k % 10 == 0 {
                println!("  iteration {k:>2}: energy {e:.6e}");
            }
        }
        let rises = report
            .energies
            .windows(2)
            .filter(|w| w[1] > w[0] * (1.0 + 1e-12))
            .count();
        println!(
            "  energy increases: {rises}; edge-length distortion {:.4}",
            edge_distortion(&mesh, &x)
        );
    }

    let mut biharmonic = HarmonicDeformer::new(&mesh, 2, &handles)?;
    let mut y = vec![DVec3::ZERO; n];
    biharmonic.solve(&targets, &mut y)?;
    println!(
        "\nbiharmonic field through the same handles: edge-length distortion {:.4} (no rotations: the tube shears and thins)",
        edge_distortion(&mesh, &y)
    );

    // A drag: the bend grows over 30 frames, 3 warm-started iterations per frame.
    let mut arap = ArapDeformer::new(&mesh, &handles, &ArapOptions::default())?;
    let mut x = mesh.positions().to_vec();
    let start = Instant::now();
    let mut last = 0.0;
    for frame in 1..=30 {
        let report = arap.solve(
            &targets_at(frame as f64 / 30.0 * std::f64::consts::FRAC_PI_2),
            3,
            &mut x,
        )?;
        last = *report.energies.last().unwrap_or(&0.0);
    }
    println!(
        "drag: 30 frames x 3 warm-started iterations, {:.2} ms per frame, final energy {last:.6e}",
        start.elapsed().as_secs_f64() * 1e3 / 30.0
    );
    Ok(())
}
