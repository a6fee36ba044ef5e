//! Laplacian mesh editing (Sorkine et al. 2004) on a bumpy cylinder: the bottom ring is
//! fixed, the top ring is moved sideways and turned by 90 degrees. Prints, for hard and
//! soft handles and for the rotation-aware variant, how well the handles are met and how
//! much the surface detail (the length of the differential coordinates) changes, then
//! the cost of a drag frame: a full re-solve against the precomputed affine drag.
//!
//! `cargo run --release --example 02_laplacian_edit`

use std::time::Instant;

use sinew::geometry::glam::{DAffine3, DQuat, DVec3};
use sinew::geometry::{TriMesh, generate, operators};
use sinew::solver::deform::laplacian::{
    HandleConstraints, LaplacianEditor, LaplacianOptions, LaplacianWeights,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // A cylinder with a bumpy surface, so that there is detail to preserve.
    let mut mesh = generate::cylinder(0.3, 2.0, 48, 80, false)?;
    mesh.map_positions(|p| {
        let bump = 1.0 + 0.08 * (12.0 * p.y).sin() * (6.0 * p.x.atan2(p.z)).cos();
        DVec3::new(p.x * bump, p.y, p.z * bump)
    })?;
    let n = mesh.vertex_count();
    let bottom: Vec<usize> = (0..n).filter(|&i| mesh.positions()[i].y < 0.05).collect();
    let top: Vec<usize> = (0..n).filter(|&i| mesh.positions()[i].y > 1.95).collect();
    let handles: Vec<usize> = bottom.iter().chain(&top).copied().collect();
    let group: Vec<usize> = (bottom.len()..handles.len()).collect();
    let rest: Vec<DVec3> = handles.iter().map(|&h| mesh.positions()[h]).collect();
    let edit = DAffine3::from_translation(DVec3::new(0.0, 2.0, 0.0))
        * DAffine3::from_rotation_translation(
            DQuat::from_rotation_z(-1.2),
            DVec3::new(0.6, -0.3, 0.0),
        )
        * DAffine3::from_translation(DVec3::new(0.0, -2.0, 0.0));
    let mut targets = rest.clone();
    for &g in &group {
        targets[g] = edit.transform_point3(rest[g]);
    }
    println!(
        "bumpy cylinder: {n} vertices, {} fixed and {} moved handle vertices",
        bottom.len(),
        top.len()
    );

    // Surface detail lives in the differential coordinates L x: for a smooth surface
    // they point along the normal. An edit that keeps the detail keeps them there; one
    // that does not rotate them with the surface tilts them against the new normals.
    let l = operators::cotangent_laplacian(&mesh)?;
    let misalignment = |x: &[DVec3]| -> Result<f64, Box<dyn std::error::Error>> {
        let deformed = TriMesh::new(x.to_vec(), mesh.triangles().to_vec())?;
        let normals = deformed.vertex_normals();
        let (offsets, columns, values) = l.csr_data();
        let mut sum = 0.0;
        let mut count = 0;
        for i in 0..n {
            let mut d = DVec3::ZERO;
            for e in offsets[i]..offsets[i + 1] {
                d += values[e] * x[columns[e]];
            }
            if d.length() > 1e-12 {
                sum += d
                    .normalize()
                    .dot(normals[i])
                    .abs()
                    .clamp(0.0, 1.0)
                    .acos()
                    .to_degrees();
                count += 1;
            }
        }
        Ok(sum / count.max(1) as f64)
    };
    println!(
        "rest shape: mean angle between L x and the normal {:.2} degrees",
        misalignment(mesh.positions())?
    );

    println!("\nvariant                             handle error   mean angle(L x, normal)");
    let mut out = vec![DVec3::ZERO; n];
    for (name, constraints, weights, rounds) in [
        (
            "hard, cotangent",
            HandleConstraints::Hard,
            LaplacianWeights::Cotangent,
            0,
        ),
        (
            "hard, uniform",
            HandleConstraints::Hard,
            LaplacianWeights::Uniform,
            0,
        ),
        (
            "soft w=10, cotangent",
            HandleConstraints::Soft { weight: 10.0 },
            LaplacianWeights::Cotangent,
            0,
        ),
        (
            "hard, cotangent, rotation-aware x5",
            HandleConstraints::Hard,
            LaplacianWeights::Cotangent,
            5,
        ),
    ] {
        let options = LaplacianOptions {
            weights,
            constraints,
        };
        let mut editor = LaplacianEditor::new(&mesh, &handles, &options)?;
        editor.solve_rotation_aware(&targets, rounds, &mut out)?;
        let handle_error = handles
            .iter()
            .zip(&targets)
            .map(|(&h, t)| (out[h] - *t).length())
            .fold(0.0, f64::max);
        println!(
            "{name:<37} {handle_error:>10.2e}   {:.2} degrees",
            misalignment(&out)?
        );
    }
    println!("(plain differential coordinates keep their rest directions while the top of the");
    println!(" cylinder turns by about 70 degrees; the rotation-aware variant turns them with it)");

    let mut editor = LaplacianEditor::new(&mesh, &handles, &LaplacianOptions::default())?;
    let frames = 50;
    let start = Instant::now();
    for frame in 0..frames {
        let t = frame as f64 / frames as f64;
        let step = DAffine3::from_translation(DVec3::new(0.5 * t, 0.0, 0.0));
        let mut moved = rest.clone();
        for &g in &group {
            moved[g] = step.transform_point3(rest[g]);
        }
        editor.solve(&moved, &mut out)?;
    }
    let resolve = start.elapsed().as_secs_f64() / frames as f64;
    let drag = editor.affine_drag(&group, &rest)?;
    let start = Instant::now();
    for frame in 0..frames {
        let t = frame as f64 / frames as f64;
        drag.apply(
            &DAffine3::from_translation(DVec3::new(0.5 * t, 0.0, 0.0)),
            &mut out,
        )?;
    }
    let affine = start.elapsed().as_secs_f64() / frames as f64;
    println!(
        "\ndrag frame: full re-solve {:.3} ms, precomputed affine drag {:.3} ms",
        resolve * 1e3,
        affine * 1e3
    );
    Ok(())
}
