//! Mean value coordinates (Ju, Schaefer, Warren 2005): exact interpolation at cage
//! vertices, linear precision inside, on and outside the cage, affine invariance of the
//! deformation, robustness near faces, edges and vertices, and input validation.

use glam::{DMat3, DVec3};
use sinew_geometry::{TriMesh, generate};
use sinew_solver::Error;
use sinew_solver::deform::cage::{MeanValueCage, validate_cage};

/// A unit cube [0, 1]^3 with two outward-facing triangles per face (coplanar pairs).
fn cube() -> TriMesh {
    let mut p = Vec::new();
    for i in 0..8u32 {
        p.push(DVec3::new(
            (i & 1) as f64,
            ((i >> 1) & 1) as f64,
            ((i >> 2) & 1) as f64,
        ));
    }
    let quads = [
        [0, 2, 3, 1], // z = 0, normal -z
        [4, 5, 7, 6], // z = 1
        [0, 1, 5, 4], // y = 0
        [2, 6, 7, 3], // y = 1
        [0, 4, 6, 2], // x = 0
        [1, 3, 7, 5], // x = 1
    ];
    let mut t = Vec::new();
    for q in quads {
        t.push([q[0], q[1], q[2]]);
        t.push([q[0], q[2], q[3]]);
    }
    TriMesh::new(p, t).unwrap()
}

/// A deterministic pseudo-random generator in [0, 1).
fn rng(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Largest linear-precision error `|sum_j phi_j p_j - x|` and partition-of-unity error.
fn reproduction_error(cage: &TriMesh, points: &[DVec3]) -> (f64, f64) {
    let mvc = MeanValueCage::new(cage, points).unwrap();
    let mut out = vec![DVec3::ZERO; points.len()];
    mvc.deform(cage.positions(), &mut out).unwrap();
    let mut linear = 0.0f64;
    let mut unity = 0.0f64;
    for (i, (&x, &y)) in points.iter().zip(&out).enumerate() {
        linear = linear.max((x - y).length());
        let w = mvc.point_weights(i).unwrap();
        assert!(w.iter().all(|v| v.is_finite()), "point {i}");
        unity = unity.max((w.iter().sum::<f64>() - 1.0).abs());
    }
    (linear, unity)
}

fn cages() -> Vec<(&'static str, TriMesh)> {
    // A non-convex cage: a sphere with every other vertex pulled in.
    let mut star = generate::icosphere(1.0, 1).unwrap();
    for (i, p) in star.positions_mut().iter_mut().enumerate() {
        if i % 3 == 0 {
            *p *= 0.6;
        }
    }
    vec![
        ("cube", cube()),
        ("icosphere", generate::icosphere(1.0, 2).unwrap()),
        ("star", star),
        (
            "capsule",
            generate::capsule_arm(2.0, 0.4, 2, 3, 8).unwrap().mesh,
        ),
    ]
}

#[test]
fn cage_vertices_get_unit_weights() {
    for (name, cage) in cages() {
        let mvc = MeanValueCage::new(&cage, cage.positions()).unwrap();
        for i in 0..cage.vertex_count() {
            let w = mvc.point_weights(i).unwrap();
            for (j, &v) in w.iter().enumerate() {
                assert_eq!(
                    v,
                    if i == j { 1.0 } else { 0.0 },
                    "{name}: point {i}, weight {j}"
                );
            }
        }
    }
}

#[test]
fn linear_precision_inside_and_outside() {
    for (name, cage) in cages() {
        let b = cage.bounds().unwrap();
        let mut next = rng(7);
        // Points in a box twice the cage's size: inside and outside (and, for the
        // non-convex cages, in the concavities).
        let points: Vec<DVec3> = (0..400)
            .map(|_| {
                let u = DVec3::new(next(), next(), next());
                b.center() + (u - 0.5) * 2.0 * (b.max - b.min)
            })
            .collect();
        let (linear, unity) = reproduction_error(&cage, &points);
        eprintln!("{name}: linear {linear:.2e}, unity {unity:.2e}");
        assert!(linear <= 1e-12 * b.diagonal(), "{name}: {linear:e}");
        assert!(unity <= 1e-13, "{name}: {unity:e}");
        // Far outside, round-off grows like eps (R / r)^3 r at a distance R from a cage
        // of size r: the coordinates extrapolate (|phi| ~ R / r, summing front and back
        // faces that nearly cancel) and each wedge sum cancels to second order. The
        // bound is that growth with a constant 1e-14 (round-off times a small factor).
        for ratio in [10.0, 100.0, 1000.0] {
            let far: Vec<DVec3> = (0..20)
                .map(|_| {
                    let u = DVec3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize();
                    b.center() + ratio * b.diagonal() * u
                })
                .collect();
            let (linear, unity) = reproduction_error(&cage, &far);
            eprintln!("{name}: R = {ratio} diagonals: linear {linear:.2e}, unity {unity:.2e}");
            assert!(
                linear <= 1e-14 * ratio.powi(3) * b.diagonal(),
                "{name} far: {linear:e}"
            );
        }
    }
}

#[test]
fn points_on_faces_and_edges_get_barycentric_weights() {
    let cage = cube();
    let p = cage.positions();
    let mut next = rng(3);
    for (t, tri) in cage.triangles().iter().enumerate() {
        let [a, b, c] = tri.map(|i| p[i as usize]);
        // Interior of the face, the middle of each edge.
        let (r, s) = (next() * 0.5, next() * 0.5);
        let x = a + r * (b - a) + s * (c - a);
        let mvc = MeanValueCage::new(&cage, &[x, 0.5 * (a + b), 0.3 * b + 0.7 * c]).unwrap();
        let w = mvc.point_weights(0).unwrap();
        let expected = [1.0 - r - s, r, s];
        for k in 0..3 {
            assert!(
                (w[tri[k] as usize] - expected[k]).abs() < 1e-13,
                "triangle {t}"
            );
        }
        let others: f64 = (0..8)
            .filter(|j| !tri.contains(&(*j as u32)))
            .map(|j| w[j].abs())
            .sum();
        assert!(others < 1e-13, "triangle {t}: {others:e}");
        let w = mvc.point_weights(1).unwrap();
        assert!((w[tri[0] as usize] - 0.5).abs() < 1e-13);
        assert!((w[tri[1] as usize] - 0.5).abs() < 1e-13);
        let w = mvc.point_weights(2).unwrap();
        assert!((w[tri[1] as usize] - 0.3).abs() < 1e-13);
        assert!((w[tri[2] as usize] - 0.7).abs() < 1e-13);
    }
    // On the sphere cage's faces and edges: linear precision.
    let sphere = generate::icosphere(1.0, 2).unwrap();
    let q = sphere.positions();
    let points: Vec<DVec3> = sphere
        .triangles()
        .iter()
        .flat_map(|t| {
            let [a, b, c] = t.map(|i| q[i as usize]);
            [(a + b + c) / 3.0, 0.25 * a + 0.75 * b]
        })
        .collect();
    let (linear, unity) = reproduction_error(&sphere, &points);
    assert!(linear < 1e-14 && unity < 1e-14, "{linear:e} {unity:e}");
}

#[test]
fn points_near_faces_edges_vertices_and_face_planes_stay_accurate() {
    // Points approaching, from both sides, a face's interior, a face's diagonal, an
    // edge, a vertex, and the plane of a face away from the face (outside the cube), at
    // distances h from 1e-2 down to 1e-16. Above 1e-13 the formula itself must be
    // accurate to round-off; below, points are snapped to the cage (within 1e-14 of
    // the diagonal) or in-plane triangles skipped, which costs a few times h.
    let cage = cube();
    let targets = [
        (DVec3::new(0.3, 0.6, 1.0), DVec3::Z),
        (DVec3::new(0.5, 0.5, 1.0), DVec3::Z),
        (DVec3::new(0.4, 1.0, 1.0), DVec3::new(0.0, 1.0, 1.0)),
        (DVec3::new(0.4, 1.0, 1.0), DVec3::new(0.0, 1.0, 0.0)),
        (DVec3::new(1.0, 1.0, 1.0), DVec3::new(1.0, 1.0, 1.0)),
        (DVec3::new(1.0, 1.0, 1.0), DVec3::new(1.0, 0.2, 0.5)),
        (DVec3::new(0.7, 0.0, 0.25), DVec3::new(0.3, -1.0, 0.2)),
        (DVec3::new(2.0, 0.5, 1.0), DVec3::Z),
        (DVec3::new(2.0, 1.0, 1.0), DVec3::new(0.0, 1.0, 1.0)),
    ];
    let mut worst_formula = 0.0f64;
    for (target, direction) in targets {
        let direction = direction.normalize();
        for e in 2..=16 {
            let h = 10f64.powi(-e);
            let points = [target + h * direction, target - h * direction];
            let (linear, unity) = reproduction_error(&cage, &points);
            assert!(unity < 1e-14, "{target} +- {h:e}: {unity:e}");
            if e <= 13 {
                worst_formula = worst_formula.max(linear);
            } else {
                assert!(linear <= 4.0 * h + 1e-15, "{target} +- {h:e}: {linear:e}");
            }
        }
    }
    eprintln!("cube, 1e-2 .. 1e-13 from the surface and face planes: {worst_formula:.2e}");
    assert!(worst_formula <= 2e-15, "{worst_formula:e}");
    // The same on a curved cage: along face normals through centroids and edge points.
    let sphere = generate::icosphere(1.0, 2).unwrap();
    let q = sphere.positions();
    let mut worst = 0.0f64;
    for (t, n) in sphere
        .triangles()
        .iter()
        .zip(sphere.face_normals())
        .step_by(7)
    {
        let [a, b, c] = t.map(|i| q[i as usize]);
        for base in [(a + b + c) / 3.0, 0.6 * a + 0.4 * b] {
            for e in [3, 6, 9, 12] {
                let h = 10f64.powi(-e);
                let (linear, _) = reproduction_error(&sphere, &[base + h * n, base - h * n]);
                worst = worst.max(linear);
            }
        }
    }
    eprintln!("icosphere, 1e-3 .. 1e-12 from faces and edges: {worst:.2e}");
    assert!(worst <= 1e-14, "{worst:e}");
}

#[test]
fn deformation_follows_affine_maps_of_the_cage() {
    for (name, cage) in cages() {
        let b = cage.bounds().unwrap();
        let mut next = rng(11);
        let points: Vec<DVec3> = (0..200)
            .map(|_| b.min + DVec3::new(next(), next(), next()) * (b.max - b.min) * 1.4 - 0.2)
            .collect();
        let mvc = MeanValueCage::new(&cage, &points).unwrap();
        let a = DMat3::from_cols(
            DVec3::new(1.2, 0.3, -0.1),
            DVec3::new(-0.4, 0.9, 0.2),
            DVec3::new(0.1, 0.5, 1.7),
        );
        let t = DVec3::new(3.0, -1.0, 0.5);
        let moved: Vec<DVec3> = cage.positions().iter().map(|&p| a * p + t).collect();
        let mut out = vec![DVec3::ZERO; points.len()];
        mvc.deform(&moved, &mut out).unwrap();
        let worst = points
            .iter()
            .zip(&out)
            .fold(0.0f64, |m, (&x, &y)| m.max((a * x + t - y).length()));
        assert!(worst < 1e-11, "{name}: {worst:e}");
    }
}

#[test]
fn interior_coordinates_are_positive_for_a_convex_cage() {
    // For convex cages MVC are positive inside (Ju et al., section 3.2).
    let cage = generate::icosphere(1.0, 2).unwrap();
    let mut next = rng(5);
    let points: Vec<DVec3> = (0..100)
        .map(|_| 0.9 * (DVec3::new(next(), next(), next()) - 0.5))
        .collect();
    let mvc = MeanValueCage::new(&cage, &points).unwrap();
    assert!(mvc.weights().iter().all(|&w| w > 0.0));
}

#[test]
fn rejects_open_inconsistent_and_degenerate_cages_and_bad_input() {
    let cube = cube();
    // Open: drop a triangle.
    let mut t = cube.triangles().to_vec();
    t.pop();
    let open = TriMesh::new(cube.positions().to_vec(), t).unwrap();
    let err = validate_cage(&open).unwrap_err();
    assert!(err.to_string().contains("not closed"), "{err}");
    // Inconsistent orientation: flip one triangle.
    let mut t = cube.triangles().to_vec();
    t[3].swap(1, 2);
    let flipped = TriMesh::new(cube.positions().to_vec(), t).unwrap();
    assert!(matches!(
        MeanValueCage::new(&flipped, &[DVec3::splat(0.5)]),
        Err(Error::InvalidParameter { name: "cage", .. })
    ));
    // Degenerate: a tetrahedron squashed flat.
    let flat = TriMesh::new(
        vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::new(0.5, 0.5, 0.0)],
        vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]],
    )
    .unwrap();
    let err = validate_cage(&flat).unwrap_err();
    assert!(err.to_string().contains("degenerate"), "{err}");
    // NaN point, wrong lengths, NaN cage positions.
    assert!(matches!(
        MeanValueCage::new(&cube, &[DVec3::ZERO, DVec3::new(f64::NAN, 0.0, 0.0)]),
        Err(Error::NonFinite {
            what: "points",
            index: 1
        })
    ));
    let mvc = MeanValueCage::new(&cube, &[DVec3::splat(0.5)]).unwrap();
    let mut out = [DVec3::ZERO];
    assert!(matches!(
        mvc.deform(&cube.positions()[..7], &mut out),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        mvc.deform(cube.positions(), &mut [DVec3::ZERO; 2]),
        Err(Error::DimensionMismatch { .. })
    ));
    let mut bad = cube.positions().to_vec();
    bad[5].y = f64::INFINITY;
    assert!(matches!(
        mvc.deform(&bad, &mut out),
        Err(Error::NonFinite {
            what: "cage positions",
            index: 5
        })
    ));
    mvc.deform(cube.positions(), &mut out).unwrap();
    assert!((out[0] - DVec3::splat(0.5)).length() < 1e-15);
}
