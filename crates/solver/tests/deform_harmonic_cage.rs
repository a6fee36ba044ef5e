//! Harmonic cage coordinates (Joshi et al. 2007) on a grid: partition of unity and linear
//! precision to the bound the discrete maximum principle gives, non-negativity in a
//! concave cage where mean value coordinates go negative, convergence under grid
//! refinement, the switchable deformer interface, allocation-free frames, and errors
//! for bad cages and options.

use sinew_testsupport::allocations;
sinew_testsupport::count_allocations!();

use glam::{DMat3, DQuat, DVec3};
use sinew_geometry::{TriMesh, generate};
use sinew_solver::Error;
use sinew_solver::deform::cage::{
    CageCoordinateKind, CageCoordinates, CageDeformer, HarmonicCage, HarmonicCageOptions,
    MeanValueCage, validate_cage,
};

/// A prism over a polygon that is star-shaped from the origin (counter-clockwise in xy),
/// from `z = 0` to `z = height`.
fn prism(polygon: &[(f64, f64)], height: f64) -> TriMesh {
    generate::polygon_prism(polygon, (0.0, 0.0), height).unwrap()
}

/// A five-pointed star prism: tips at radius 1, inner corners at radius 0.35.
fn star_prism() -> TriMesh {
    let polygon: Vec<(f64, f64)> = (0..10)
        .map(|i| {
            let r = if i % 2 == 0 { 1.0 } else { 0.35 };
            let a = std::f64::consts::PI * (0.5 + i as f64 / 5.0);
            (r * a.cos(), r * a.sin())
        })
        .collect();
    prism(&polygon, 0.5)
}

/// An L-shaped prism (the kernel of the L holds the origin).
fn l_prism() -> TriMesh {
    prism(
        &[
            (-0.5, -0.5),
            (1.5, -0.5),
            (1.5, 0.5),
            (0.5, 0.5),
            (0.5, 1.5),
            (-0.5, 1.5),
        ],
        0.6,
    )
}

/// Whether `(x, y)` is inside the polygon (even-odd rule).
fn in_polygon(polygon: &[(f64, f64)], x: f64, y: f64) -> bool {
    let mut inside = false;
    for i in 0..polygon.len() {
        let (a, b) = (polygon[i], polygon[(i + 1) % polygon.len()]);
        if (a.1 > y) != (b.1 > y) && x < a.0 + (y - a.1) * (b.0 - a.0) / (b.1 - a.1) {
            inside = !inside;
        }
    }
    inside
}

/// Points of a regular lattice strictly inside a prism cage (by its cap polygon), at
/// least `margin` from its caps.
fn points_inside(cage: &TriMesh, step: f64, margin: f64) -> Vec<DVec3> {
    let k = (cage.vertex_count() - 2) / 2;
    let polygon: Vec<(f64, f64)> = cage.positions()[..k].iter().map(|p| (p.x, p.y)).collect();
    let height = cage.positions()[k].z;
    let bounds = cage.bounds().unwrap();
    let mut out = Vec::new();
    let mut z = margin;
    while z < height - margin {
        let mut y = bounds.min.y + 0.5 * step;
        while y < bounds.max.y {
            let mut x = bounds.min.x + 0.5 * step;
            while x < bounds.max.x {
                if in_polygon(&polygon, x, y) {
                    out.push(DVec3::new(x, y, z));
                }
                x += step;
            }
            y += step;
        }
        z += step;
    }
    out
}

fn harmonic(cage: &TriMesh, points: &[DVec3], resolution: usize) -> HarmonicCage {
    HarmonicCage::new(
        cage,
        points,
        &HarmonicCageOptions {
            resolution,
            ..HarmonicCageOptions::default()
        },
    )
    .unwrap()
}

fn max_distance(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| x.distance(*y))
        .fold(0.0, f64::max)
}

/// Partition of unity to round-off, and linear precision within the maximum-principle
/// bound: the largest offset between a valued grid node and its closest cage point,
/// which is below `2h`.
#[test]
fn partition_of_unity_and_linear_precision_within_the_grid_bound() {
    for (name, cage) in [("star", star_prism()), ("L", l_prism())] {
        let points = points_inside(&cage, 0.05, 0.01);
        let hc = harmonic(&cage, &points, 32);
        let grid = *hc.grid().unwrap();
        let h = grid.spacing;
        assert!(grid.max_boundary_offset < 2.0 * h, "{name}: {grid:?}");
        let mut row = vec![0.0; cage.vertex_count()];
        let mut unity = 0.0f64;
        for i in 0..points.len() {
            hc.point_weights_into(i, &mut row).unwrap();
            unity = unity.max((row.iter().sum::<f64>() - 1.0).abs());
        }
        assert!(
            unity < 1e-12,
            "{name}: partition of unity off by {unity:.2e}"
        );
        let mut out = vec![DVec3::ZERO; points.len()];
        hc.deform(cage.positions(), &mut out).unwrap();
        let linear = max_distance(&out, &points);
        println!(
            "{name}: {} points, h = {h:.4}, linear precision {linear:.2e} <= bound {:.2e}, unity {unity:.1e}",
            points.len(),
            grid.max_boundary_offset
        );
        assert!(
            linear <= grid.max_boundary_offset + 1e-12,
            "{name}: linear precision {linear:.3e} above the bound {:.3e}",
            grid.max_boundary_offset
        );
        // An affine map of the cage: the same bound, scaled by the map's norm.
        let a = DMat3::from_cols(
            DVec3::new(1.2, 0.1, 0.0),
            DVec3::new(-0.2, 0.9, 0.3),
            DVec3::new(0.0, 0.1, 1.1),
        );
        let t = DVec3::new(0.3, -1.0, 2.0);
        let moved: Vec<DVec3> = cage.positions().iter().map(|&p| a * p + t).collect();
        hc.deform(&moved, &mut out).unwrap();
        let expected: Vec<DVec3> = points.iter().map(|&p| a * p + t).collect();
        let norm = [a.x_axis, a.y_axis, a.z_axis]
            .iter()
            .map(|c| c.length())
            .sum::<f64>();
        assert!(max_distance(&out, &expected) <= norm * grid.max_boundary_offset + 1e-12);
    }
}

/// At the cage's vertices the coordinate of that vertex tends to one, and on the cage's
/// faces the coordinates tend to the barycentric ones, as `O(h)`.
#[test]
fn points_on_the_cage_get_its_hat_functions_to_first_order() {
    let cage = star_prism();
    let m = cage.vertex_count();
    // The cage vertices and the centroids of its triangles.
    let mut points: Vec<DVec3> = cage.positions().to_vec();
    let mut expected: Vec<Vec<f64>> = (0..m)
        .map(|j| (0..m).map(|l| if l == j { 1.0 } else { 0.0 }).collect())
        .collect();
    for t in cage.triangles() {
        points.push(
            t.iter()
                .map(|&v| cage.positions()[v as usize])
                .sum::<DVec3>()
                / 3.0,
        );
        let mut row = vec![0.0; m];
        for &v in t {
            row[v as usize] = 1.0 / 3.0;
        }
        expected.push(row);
    }
    let mut errors = Vec::new();
    for resolution in [8, 16, 32] {
        let hc = harmonic(&cage, &points, resolution);
        let mut row = vec![0.0; m];
        let mut error = 0.0f64;
        for (i, e) in expected.iter().enumerate() {
            hc.point_weights_into(i, &mut row).unwrap();
            let l1: f64 = row.iter().zip(e).map(|(a, b)| (a - b).abs()).sum();
            error = error.max(l1);
        }
        println!(
            "resolution {resolution} (h = {:.4}): largest L1 distance to the hat functions {error:.3e}",
            hc.grid().unwrap().spacing
        );
        errors.push(error);
    }
    // First order: halving h at least roughly halves the error (rate above 0.7), and
    // on the finest grid the L1 distance is below a quarter of the coordinates' total
    // L1 distance range (2).
    for w in errors.windows(2) {
        let rate = (w[0] / w[1]).log2();
        assert!(rate > 0.7, "convergence rate {rate:.2} ({errors:?})");
    }
    assert!(errors[2] < 0.5, "{errors:?}");
}

/// Non-negative everywhere inside a concave cage, where mean value coordinates go
/// negative.
#[test]
fn harmonic_coordinates_stay_non_negative_where_mean_value_coordinates_do_not() {
    for (name, cage) in [("star", star_prism()), ("L", l_prism())] {
        let points = points_inside(&cage, 0.04, 0.01);
        let mvc = MeanValueCage::new(&cage, &points).unwrap();
        let hc = harmonic(&cage, &points, 32);
        let (mvc_point, mvc_min) = mvc.min_weight().unwrap();
        let (hc_point, hc_min) = CageCoordinates::min_weight(&hc).unwrap();
        println!(
            "{name} prism, {} points: least mean value coordinate {mvc_min:.4e} (point {mvc_point}), least harmonic coordinate {hc_min:.4e} (point {hc_point})",
            points.len()
        );
        assert!(
            mvc_min < -1e-3,
            "{name}: mean value coordinates are expected to go negative here"
        );
        assert!(hc_min >= 0.0, "{name}: harmonic coordinate {hc_min}");
        // Every kept coordinate is positive (dropped ones are zero).
        for i in 0..points.len() {
            let (_, values) = hc.point_entries(i).unwrap();
            assert!(values.iter().all(|&w| w > 0.0), "{name}: point {i}");
        }
    }
}

/// A nonlinear deformation (one cage vertex pulled out) converges under grid refinement:
/// errors against a finer grid (48 cells) at 6, 12 and 24 cells shrink at about first
/// order or better.
#[test]
fn the_deformation_converges_as_the_grid_is_refined() {
    let cage = generate::icosphere(1.0, 1).unwrap();
    let points: Vec<DVec3> = generate::icosphere(0.7, 2)
        .unwrap()
        .positions()
        .iter()
        .enumerate()
        .map(|(i, &p)| p * (0.3 + 0.7 * ((i * 37) % 10) as f64 / 10.0))
        .collect();
    let mut moved = cage.positions().to_vec();
    moved[0] *= 1.4;
    moved[5] += DVec3::new(0.2, -0.3, 0.1);
    let deform = |resolution| {
        let hc = harmonic(&cage, &points, resolution);
        let mut out = vec![DVec3::ZERO; points.len()];
        hc.deform(&moved, &mut out).unwrap();
        out
    };
    let reference = deform(48);
    let errors: Vec<f64> = [6, 12, 24]
        .iter()
        .map(|&r| max_distance(&deform(r), &reference))
        .collect();
    let rates: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("errors against resolution 48 at 6, 12, 24: {errors:.3?}, rates {rates:.2?}");
    // Against a finer grid the last rate is inflated (the reference's own error is not
    // zero), so each step must show at least first-order decay within 30%.
    for rate in &rates {
        assert!(*rate > 0.7, "rates {rates:?}, errors {errors:?}");
    }
}

/// A linear (affine) cage map has a closed-form answer: the error at 3 resolutions
/// decays at about first order and stays within the grid bound. The points are at most
/// 0.5 from the centre, so at least `2h` inside the cage at every resolution tested
/// (nearer the cage, a point's cell holds boundary nodes whose error is its own distance
/// to the cage until `h` falls below it).
#[test]
fn an_affine_cage_map_converges_to_the_closed_form() {
    let cage = generate::icosphere(1.0, 1).unwrap();
    let points: Vec<DVec3> = generate::icosphere(0.5, 2)
        .unwrap()
        .positions()
        .iter()
        .enumerate()
        .map(|(i, &p)| p * (0.2 + 0.8 * ((i * 37) % 10) as f64 / 10.0))
        .collect();
    let a = DMat3::from_cols(
        DVec3::new(0.8, 0.3, 0.0),
        DVec3::new(0.0, 1.3, -0.2),
        DVec3::new(0.1, 0.0, 0.7),
    );
    let t = DVec3::new(-1.0, 0.5, 0.25);
    let moved: Vec<DVec3> = cage.positions().iter().map(|&p| a * p + t).collect();
    let expected: Vec<DVec3> = points.iter().map(|&p| a * p + t).collect();
    let mut errors = Vec::new();
    for resolution in [8, 16, 32] {
        let hc = harmonic(&cage, &points, resolution);
        let mut out = vec![DVec3::ZERO; points.len()];
        hc.deform(&moved, &mut out).unwrap();
        let error = max_distance(&out, &expected);
        let norm = [a.x_axis, a.y_axis, a.z_axis]
            .iter()
            .map(|c| c.length())
            .sum::<f64>();
        assert!(error <= norm * hc.grid().unwrap().max_boundary_offset + 1e-12);
        errors.push(error);
    }
    let rates: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    println!("affine map errors at 8, 16, 32: {errors:.3?}, rates {rates:.2?}");
    for rate in &rates {
        assert!(*rate > 0.7, "rates {rates:?}, errors {errors:?}");
    }
}

#[test]
fn both_kinds_behind_one_interface_and_frames_do_not_allocate() {
    let cage = l_prism();
    let points = points_inside(&cage, 0.1, 0.05);
    let mut moved = cage.positions().to_vec();
    for p in &mut moved {
        *p += DVec3::new(0.5, 0.0, -0.25);
    }
    for kind in [
        CageCoordinateKind::MeanValue,
        CageCoordinateKind::Harmonic(HarmonicCageOptions::default()),
    ] {
        let deformer = CageDeformer::new(&kind, &cage, &points).unwrap();
        assert_eq!(deformer.point_count(), points.len());
        assert_eq!(deformer.cage_vertex_count(), cage.vertex_count());
        let mut rest = vec![DVec3::ZERO; points.len()];
        deformer.deform(cage.positions(), &mut rest).unwrap();
        let mut out = vec![DVec3::ZERO; points.len()];
        deformer.deform(&moved, &mut out).unwrap();
        let count = allocations::allocations_during(|| deformer.deform(&moved, &mut out).unwrap());
        assert_eq!(count, 0, "{kind:?}");
        // A translation of the cage translates the points exactly, for both kinds
        // (partition of unity), whatever the rest pose's own error.
        for (o, r) in out.iter().zip(&rest) {
            assert!(
                (*o - *r - DVec3::new(0.5, 0.0, -0.25)).length() < 1e-12,
                "{kind:?}"
            );
        }
        let mut row = vec![0.0; cage.vertex_count()];
        deformer.point_weights_into(0, &mut row).unwrap();
        assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(deformer.point_weights_into(points.len(), &mut row).is_err());
        let mut wrong = vec![DVec3::ZERO; points.len() + 1];
        assert!(matches!(
            deformer.deform(&moved, &mut wrong),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            deformer.deform(&moved[1..], &mut out),
            Err(Error::DimensionMismatch { .. })
        ));
    }
}

fn message(result: Result<HarmonicCage, Error>) -> String {
    match result {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_cages_options_and_points_are_refused_with_a_reason() {
    let cage = generate::icosphere(1.0, 1).unwrap();
    let points = [DVec3::ZERO, DVec3::new(0.2, 0.1, 0.0)];
    let options = HarmonicCageOptions::default();

    // An open cage: one triangle removed.
    let mut triangles = cage.triangles().to_vec();
    triangles.pop();
    let open = TriMesh::new(cage.positions().to_vec(), triangles).unwrap();
    let text = message(HarmonicCage::new(&open, &points, &options));
    assert!(text.contains("not closed"), "{text}");

    // A self-intersecting cage: one vertex pushed through the far side of the sphere.
    let mut crossing = cage.clone();
    let far = crossing.positions()[0] * -1.6;
    crossing.positions_mut()[0] = far;
    let text = message(HarmonicCage::new(&crossing, &points, &options));
    assert!(text.contains("self-intersecting"), "{text}");
    assert!(validate_cage(&crossing).is_err());
    assert!(MeanValueCage::new(&crossing, &points).is_err());

    // Two closed spheres overlapping, given as one cage.
    let mut p = cage.positions().to_vec();
    let n = p.len() as u32;
    p.extend(
        cage.positions()
            .iter()
            .map(|&q| q + DVec3::new(0.8, 0.0, 0.0)),
    );
    let mut t = cage.triangles().to_vec();
    t.extend(cage.triangles().iter().map(|tri| tri.map(|v| v + n)));
    let overlapping = TriMesh::new(p, t).unwrap();
    let text = message(HarmonicCage::new(&overlapping, &points, &options));
    assert!(text.contains("self-intersecting"), "{text}");

    // The same two spheres apart are a valid cage of two parts.
    let mut p = cage.positions().to_vec();
    p.extend(
        cage.positions()
            .iter()
            .map(|&q| q + DVec3::new(3.0, 0.0, 0.0)),
    );
    let apart = TriMesh::new(p, overlapping.triangles().to_vec()).unwrap();
    let two =
        HarmonicCage::new(&apart, &[DVec3::ZERO, DVec3::new(3.0, 0.0, 0.0)], &options).unwrap();
    // Each point's coordinates live on its own part only.
    for (i, part) in [(0usize, 0..n), (1, n..2 * n)] {
        let (columns, _) = two.point_entries(i).unwrap();
        assert!(columns.iter().all(|c| part.contains(c)), "point {i}");
    }

    // Options.
    for resolution in [0, 3, 513] {
        let text = message(HarmonicCage::new(
            &cage,
            &points,
            &HarmonicCageOptions {
                resolution,
                ..options
            },
        ));
        assert!(text.contains("resolution"), "{text}");
    }
    for drop_below in [-1.0, f64::NAN] {
        let text = message(HarmonicCage::new(
            &cage,
            &points,
            &HarmonicCageOptions {
                drop_below,
                ..options
            },
        ));
        assert!(text.contains("drop_below"), "{text}");
    }

    // Points: outside the cage, non-finite.
    let text = message(HarmonicCage::new(
        &cage,
        &[DVec3::ZERO, DVec3::new(1.5, 0.0, 0.0)],
        &options,
    ));
    assert!(
        text.contains("point 1") && text.contains("outside the cage"),
        "{text}"
    );
    assert!(matches!(
        HarmonicCage::new(&cage, &[DVec3::new(f64::NAN, 0.0, 0.0)], &options),
        Err(Error::NonFinite {
            what: "points",
            index: 0
        })
    ));
}

/// The unit cube `[0, 1]^3` as a cage (two triangles per face, split along the diagonals
/// that the Kuhn subdivision of `generate::tet_box` also uses) and its tet mesh with `k`
/// cells a side, both rotated by `rotation`.
fn cube_and_tets(k: usize, rotation: DQuat) -> (TriMesh, sinew_geometry::TetMesh) {
    let mut cage = generate::box_surface(DVec3::ZERO, DVec3::ONE).unwrap();
    for p in cage.positions_mut() {
        *p = rotation * *p;
    }
    let mut tets = generate::tet_box(DVec3::ONE, [k, k, k]).unwrap();
    for p in tets.positions_mut() {
        *p = rotation * *p;
    }
    (cage, tets)
}

fn cube_points(rotation: DQuat) -> Vec<DVec3> {
    let mut next = {
        let mut state = 12345u64;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        }
    };
    (0..300)
        .map(|_| {
            rotation
                * DVec3::new(
                    0.05 + 0.9 * next(),
                    0.05 + 0.9 * next(),
                    0.05 + 0.9 * next(),
                )
        })
        .collect()
}

/// On a tet mesh filling the cage, linear elements reproduce linear functions to
/// round-off; the Kuhn subdivision has no obtuse dihedral angle, so the coordinates are
/// non-negative too.
#[test]
fn on_a_tet_mesh_linear_functions_are_reproduced_to_round_off() {
    let rotation = DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.5, 0.8);
    let (cage, tets) = cube_and_tets(6, rotation);
    let points = cube_points(rotation);
    let hc = HarmonicCage::from_tet_mesh(&cage, &tets, &points, 0.0).unwrap();
    let report = *hc.tet_mesh().unwrap();
    assert!(hc.grid().is_none());
    assert_eq!(report.tets, 6 * 216);
    assert_eq!(report.interior_vertices, 125);
    assert_eq!(report.negative_weights, 0, "{report:?}");
    let mut out = vec![DVec3::ZERO; points.len()];
    hc.deform(cage.positions(), &mut out).unwrap();
    let linear = max_distance(&out, &points);
    let mut row = vec![0.0; 8];
    let mut unity = 0.0f64;
    let mut least = f64::INFINITY;
    for i in 0..points.len() {
        hc.point_weights_into(i, &mut row).unwrap();
        unity = unity.max((row.iter().sum::<f64>() - 1.0).abs());
        least = least.min(row.iter().copied().fold(f64::INFINITY, f64::min));
    }
    println!(
        "tet mesh: linear precision {linear:.2e}, unity {unity:.1e}, least coordinate {least:.3e}"
    );
    assert!(linear < 1e-12, "{linear}");
    assert!(unity < 1e-12, "{unity}");
    assert!(least >= -1e-14, "{least}");
}

/// Tet meshes of 4, 8 and 16 cells a side converge (first order or better against the
/// finest), and the grid solution approaches the finest tet solution as the grid is
/// refined: both discretize the same coordinates.
#[test]
fn tet_and_grid_coordinates_converge_to_the_same_deformation() {
    let rotation = DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.5, 0.8);
    let points = cube_points(rotation);
    let (cage, _) = cube_and_tets(1, rotation);
    let mut moved = cage.positions().to_vec();
    moved[7] += rotation * DVec3::new(0.5, 0.4, 0.3);
    moved[0] -= rotation * DVec3::new(0.2, 0.0, 0.3);
    let deform = |hc: &HarmonicCage| {
        let mut out = vec![DVec3::ZERO; points.len()];
        hc.deform(&moved, &mut out).unwrap();
        out
    };
    let by_tets: Vec<Vec<DVec3>> = [4, 8, 16]
        .iter()
        .map(|&k| {
            let (cage, tets) = cube_and_tets(k, rotation);
            deform(&HarmonicCage::from_tet_mesh(&cage, &tets, &points, 0.0).unwrap())
        })
        .collect();
    let e4 = max_distance(&by_tets[0], &by_tets[2]);
    let e8 = max_distance(&by_tets[1], &by_tets[2]);
    let grid_errors: Vec<f64> = [12, 24]
        .iter()
        .map(|&r| max_distance(&deform(&harmonic(&cage, &points, r)), &by_tets[2]))
        .collect();
    println!(
        "tets 4 / 8 against 16 cells: {e4:.3e} / {e8:.3e} (rate {:.2}); grids of 12 / 24 cells against tets of 16: {:.3e} / {:.3e}",
        (e4 / e8).log2(),
        grid_errors[0],
        grid_errors[1]
    );
    assert!((e4 / e8).log2() > 0.7, "{e4} {e8}");
    assert!(grid_errors[1] < 0.75 * grid_errors[0], "{grid_errors:?}");
}

#[test]
fn a_tet_mesh_that_does_not_fill_the_cage_is_refused() {
    let (cage, _) = cube_and_tets(1, DQuat::IDENTITY);
    let small = generate::tet_box(DVec3::splat(0.8), [2, 2, 2]).unwrap();
    let err = message(HarmonicCage::from_tet_mesh(
        &cage,
        &small,
        &[DVec3::splat(0.4)],
        0.0,
    ));
    assert!(err.contains("must fill the cage"), "{err}");
    let (cage, tets) = cube_and_tets(2, DQuat::IDENTITY);
    let err = message(HarmonicCage::from_tet_mesh(
        &cage,
        &tets,
        &[DVec3::splat(1.5)],
        0.0,
    ));
    assert!(err.contains("outside the cage"), "{err}");
}
