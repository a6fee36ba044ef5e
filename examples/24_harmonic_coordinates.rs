//! Harmonic coordinates (Joshi, Meyer, DeRose, Green and Sanocki 2007, "Harmonic
//! Coordinates for Character Articulation") against mean value coordinates (Ju, Schaefer
//! and Warren 2005) in a concave cage: an L-shaped prism. Prints the least coordinate of
//! each over points filling the L (mean value coordinates go negative, harmonic ones do
//! not), the partition of unity and linear precision of the harmonic ones against their
//! grid bound at three resolutions, one bend of the cage's arm with both, and the
//! timings of the precomputes and of a per-frame deformation.
//!
//! `cargo run --release --example 24_harmonic_coordinates`

use std::time::Instant;

use sinew::geometry::glam::{DQuat, DVec3, EulerRot};
use sinew::geometry::{TriMesh, generate};
use sinew::solver::deform::cage::{
    CageCoordinates, HarmonicCage, HarmonicCageOptions, MeanValueCage,
};

/// The L: `[0, 2] x [0, 1]` plus `[0, 1] x [1, 2]` in xy, from `z = 0` to `z = depth`.
const L: [(f64, f64); 6] = [
    (0.0, 0.0),
    (2.0, 0.0),
    (2.0, 1.0),
    (1.0, 1.0),
    (1.0, 2.0),
    (0.0, 2.0),
];

/// A prism over `L` with a cap centre at `(0.5, 0.5)` (inside the L's kernel).
fn l_prism(depth: f64) -> Result<TriMesh, Box<dyn std::error::Error>> {
    Ok(generate::polygon_prism(&L, (0.5, 0.5), depth)?)
}

/// Lattice points inside the L prism, `margin` from its faces.
fn points_in_l(depth: f64, step: f64, margin: f64) -> Vec<DVec3> {
    let mut out = Vec::new();
    let n = (2.0 / step) as usize;
    let nz = (depth / step) as usize;
    for iz in 0..=nz {
        for iy in 0..=n {
            for ix in 0..=n {
                let p = DVec3::new(ix as f64 * step, iy as f64 * step, iz as f64 * step);
                let inside = |lo: f64, hi: f64, v: f64| v > lo + margin && v < hi - margin;
                let in_l = (inside(0.0, 2.0, p.x) && inside(0.0, 1.0, p.y))
                    || (inside(0.0, 1.0, p.x) && inside(0.0, 2.0, p.y));
                if in_l && inside(0.0, depth, p.z) {
                    out.push(p);
                }
            }
        }
    }
    out
}

fn max_distance(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| x.distance(*y))
        .fold(0.0, f64::max)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let depth = 0.5;
    // The L is turned a little, so that the grid does not line up with its faces (an
    // aligned cage puts boundary nodes exactly on the faces, which hides the grid error).
    let turn_all = DQuat::from_euler(EulerRot::XYZ, 0.2, -0.3, 0.25);
    let local_cage = l_prism(depth)?;
    let mut cage = local_cage.clone();
    cage.map_positions(|p| turn_all * p)?;
    let local_points = points_in_l(depth, 0.025, 0.01);
    let points: Vec<DVec3> = local_points.iter().map(|&p| turn_all * p).collect();
    println!(
        "L-shaped prism cage: {} vertices, {} triangles; {} points inside",
        cage.vertex_count(),
        cage.triangle_count(),
        points.len()
    );

    let start = Instant::now();
    let mvc = MeanValueCage::new(&cage, &points)?;
    let mvc_time = start.elapsed().as_secs_f64();
    let (mvc_point, mvc_least) = mvc.min_weight().unwrap_or((0, 0.0));
    let negative = (0..points.len())
        .filter(|&i| mvc.point_min_weight(i).is_some_and(|w| w < 0.0))
        .count();
    println!(
        "mean value coordinates: {:.1} ms; least {mvc_least:.4e} at {:.3?} (in the L's frame); {negative} of {} points have a negative coordinate",
        mvc_time * 1e3,
        local_points[mvc_point],
        points.len()
    );

    // Harmonic coordinates at three resolutions.
    let mut finest = None;
    for resolution in [16, 32, 64] {
        let options = HarmonicCageOptions {
            resolution,
            ..HarmonicCageOptions::default()
        };
        let start = Instant::now();
        let hc = HarmonicCage::new(&cage, &points, &options)?;
        let time = start.elapsed().as_secs_f64();
        let grid = *hc.grid().ok_or("solved on a grid")?;
        let least_kept = (0..points.len())
            .filter_map(|i| hc.point_entries(i))
            .flat_map(|(_, values)| values.iter().copied())
            .fold(f64::INFINITY, f64::min);
        let mut out = vec![DVec3::ZERO; points.len()];
        hc.deform(cage.positions(), &mut out)?;
        let mut row = vec![0.0; cage.vertex_count()];
        let mut unity = 0.0f64;
        for i in 0..points.len() {
            hc.point_weights_into(i, &mut row)?;
            unity = unity.max((row.iter().sum::<f64>() - 1.0).abs());
        }
        println!(
            "harmonic, {resolution} cells (h = {:.4}, {} interior nodes, factor {} nonzeros): {:.0} ms; least kept coordinate {least_kept:.3e} ({} of {} kept); unity within {unity:.1e}; linear precision {:.3e} (bound {:.3e})",
            grid.spacing,
            grid.interior_nodes,
            grid.factor_nonzeros,
            time * 1e3,
            hc.stored_count(),
            points.len() * cage.vertex_count(),
            max_distance(&out, &points),
            grid.max_boundary_offset
        );
        finest = Some(hc);
    }
    let hc = finest.ok_or("no harmonic coordinates")?;

    // Bend the L's long arm (the vertices at x = 2) down by 60 degrees about the
    // inner corner's vertical edge, and compare where the short arm goes.
    let pivot = DVec3::new(1.0, 1.0, 0.0);
    let turn = DQuat::from_rotation_z(-std::f64::consts::FRAC_PI_3);
    let bent: Vec<DVec3> = local_cage
        .positions()
        .iter()
        .map(|&p| {
            turn_all
                * if p.x > 1.5 {
                    pivot + turn * (p - pivot)
                } else {
                    p
                }
        })
        .collect();
    let mut by_mvc = vec![DVec3::ZERO; points.len()];
    let mut by_hc = vec![DVec3::ZERO; points.len()];
    let start = Instant::now();
    let frames = 20;
    for _ in 0..frames {
        mvc.deform(&bent, &mut by_mvc)?;
    }
    let mvc_frame = start.elapsed().as_secs_f64() / frames as f64;
    let start = Instant::now();
    for _ in 0..frames {
        hc.deform(&bent, &mut by_hc)?;
    }
    let hc_frame = start.elapsed().as_secs_f64() / frames as f64;
    // How much the short arm's tip (y > 1.5), which the bend does not touch, moves from
    // where the rest cage puts it: the less, the more local the coordinates.
    let mut rest_mvc = vec![DVec3::ZERO; points.len()];
    let mut rest_hc = vec![DVec3::ZERO; points.len()];
    mvc.deform(cage.positions(), &mut rest_mvc)?;
    hc.deform(cage.positions(), &mut rest_hc)?;
    let short_arm: Vec<usize> = (0..points.len())
        .filter(|&i| local_points[i].y > 1.5)
        .collect();
    let drift = |out: &[DVec3], rest: &[DVec3]| {
        short_arm
            .iter()
            .map(|&i| out[i].distance(rest[i]))
            .fold(0.0, f64::max)
    };
    println!(
        "bend of the long arm: the short arm's tip ({} points) moves up to {:.4} with mean value, {:.4} with harmonic coordinates",
        short_arm.len(),
        drift(&by_mvc, &rest_mvc),
        drift(&by_hc, &rest_hc)
    );
    println!(
        "per-frame deformation of {} points: mean value {:.3} ms (dense), harmonic {:.3} ms ({} stored coordinates)",
        points.len(),
        mvc_frame * 1e3,
        hc_frame * 1e3,
        hc.stored_count()
    );
    Ok(())
}
