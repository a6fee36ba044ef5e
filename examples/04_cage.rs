//! Cage deformation with mean value coordinates (Ju, Schaefer, Warren 2005): an arm mesh
//! inside a coarse capped-cylinder cage. Shows the numbers that say the coordinates are
//! right (they reproduce the rest pose and every affine map of the cage to round-off,
//! and they interpolate the cage at its vertices), then bends the cage and reports how
//! the arm follows, with timings of the precompute and of a per-frame deformation.
//!
//! `cargo run --release --example 04_cage`

use std::time::Instant;

use sinew::geometry::glam::{DMat3, DQuat, DVec3};
use sinew::geometry::{TriMesh, generate};
use sinew::solver::deform::cage::MeanValueCage;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (length, radius) = (2.0, 0.3);
    let arm = generate::capsule_arm(length, radius, 2, 24, 32)?.mesh;
    // The cage: a capped cylinder of radius 0.55 around the Y axis, rotated onto +x and
    // reaching 0.5 past both ends of the arm.
    let mut cage: TriMesh = generate::cylinder(0.55, length + 1.0, 8, 6, true)?;
    cage.map_positions(|p| DVec3::new(p.y - 0.5, -p.x, p.z))?;
    println!(
        "arm: {} vertices; cage: {} vertices, {} triangles",
        arm.vertex_count(),
        cage.vertex_count(),
        cage.triangle_count()
    );

    let start = Instant::now();
    let mvc = MeanValueCage::new(&cage, arm.positions())?;
    println!(
        "mean value coordinates: {} x {} weights in {:.1} ms",
        mvc.point_count(),
        mvc.cage_vertex_count(),
        start.elapsed().as_secs_f64() * 1e3
    );

    // 1. Linear precision: the rest cage gives back the rest arm; partition of unity.
    let mut out = vec![DVec3::ZERO; arm.vertex_count()];
    mvc.deform(cage.positions(), &mut out)?;
    let rest_error = max_distance(&out, arm.positions());
    let unity = (0..mvc.point_count())
        .map(|i| (mvc.point_weights(i).unwrap().iter().sum::<f64>() - 1.0).abs())
        .fold(0.0, f64::max);
    println!("rest pose reproduced within {rest_error:.2e}; weights sum to 1 within {unity:.2e}");

    // 2. An affine map of the cage moves the arm by the same map.
    let a = DMat3::from_cols(
        DVec3::new(1.1, 0.2, 0.0),
        DVec3::new(-0.3, 0.8, 0.1),
        DVec3::new(0.0, 0.4, 1.3),
    );
    let t = DVec3::new(0.5, -2.0, 1.0);
    let moved: Vec<DVec3> = cage.positions().iter().map(|&p| a * p + t).collect();
    mvc.deform(&moved, &mut out)?;
    let expected: Vec<DVec3> = arm.positions().iter().map(|&p| a * p + t).collect();
    println!(
        "affine cage map reproduced within {:.2e}",
        max_distance(&out, &expected)
    );

    // 3. Interpolation: a point placed on a cage vertex has that vertex's unit weight.
    let on_vertex = MeanValueCage::new(&cage, &cage.positions()[..3])?;
    let exact = (0..3).all(|i| {
        on_vertex
            .point_weights(i)
            .unwrap()
            .iter()
            .enumerate()
            .all(|(j, &w)| w == if i == j { 1.0 } else { 0.0 })
    });
    println!("points on cage vertices get unit weights: {exact}");

    // 4. Bend: rotate each cage vertex about z by an angle growing along the arm (90
    //    degrees at the far end), around the shoulder.
    let bend = |p: DVec3| {
        let s = ((p.x + 0.5) / (length + 1.0)).clamp(0.0, 1.0);
        DQuat::from_rotation_z(s * std::f64::consts::FRAC_PI_2) * p
    };
    let bent: Vec<DVec3> = cage.positions().iter().map(|&p| bend(p)).collect();
    let frames = 100;
    let start = Instant::now();
    for _ in 0..frames {
        mvc.deform(&bent, &mut out)?;
    }
    let per_frame = start.elapsed().as_secs_f64() / frames as f64;
    let tip = (0..arm.vertex_count())
        .max_by(|&i, &j| arm.positions()[i].x.total_cmp(&arm.positions()[j].x))
        .unwrap();
    println!(
        "bent cage: arm tip {:.3?} -> {:.3?} (the cage's own map would put it at {:.3?})",
        arm.positions()[tip].to_array(),
        out[tip].to_array(),
        bend(arm.positions()[tip]).to_array()
    );
    let volume = |p: &[DVec3]| -> f64 {
        arm.triangles()
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| p[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    };
    println!(
        "arm volume {:.4} at rest, {:.4} bent",
        volume(arm.positions()),
        volume(&out)
    );
    println!(
        "deformation: {:.3} ms per frame ({} points x {} cage vertices)",
        per_frame * 1e3,
        mvc.point_count(),
        mvc.cage_vertex_count()
    );
    Ok(())
}

fn max_distance(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (*p - *q).length())
        .fold(0.0, f64::max)
}
