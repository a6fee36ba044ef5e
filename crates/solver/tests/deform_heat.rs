//! The heat method: libigl's reference on the decimated knight, great-circle distances on
//! icospheres, bad input; heat-diffusion weights: partition of unity, bounds, handle
//! values, the equilibrium residual, sparsification.

use sinew_testsupport::testdata;

use glam::DVec3;
use sinew_geometry::operators;
use sinew_geometry::{TriMesh, generate, io};
use sinew_solver::Error;
use sinew_solver::deform::heat::{HeatGeodesic, HeatWeightsOptions, heat_weights};

#[test]
fn matches_libigl_on_the_knight() {
    let (Some(mesh_path), Some(reference_path)) = (
        testdata::file("assets/mesh/decimated-knight.off"),
        testdata::file("reference/knight_heat_geodesic_from_v0.dmat"),
    ) else {
        return;
    };
    let mesh = io::read_tri_mesh(&mesh_path).unwrap();
    let reference = io::dmat::read(&reference_path).unwrap();
    assert_eq!(reference.data().len(), mesh.vertex_count());
    let mut heat = HeatGeodesic::new(&mesh, None).unwrap();
    let h = operators::mean_edge_length(&mesh).unwrap();
    assert!((heat.time() - h * h).abs() <= 1e-15 * h * h);
    assert!(!heat.has_boundary());
    let mut d = vec![0.0; mesh.vertex_count()];
    heat.distance(&[0], &mut d).unwrap();
    let scale = reference.data().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = d
        .iter()
        .zip(reference.data())
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!("knight heat geodesic: max |ours - libigl| = {worst:.3e} (max distance {scale:.4})");
    assert!(worst <= 1e-8 * scale, "{worst:e}");
}

/// Max and mean absolute error of the heat distance from vertex 0 against the
/// great-circle distance on a unit icosphere.
fn sphere_errors(subdivisions: u32) -> (f64, f64, Vec<f64>) {
    let mesh = generate::icosphere(1.0, subdivisions).unwrap();
    let mut heat = HeatGeodesic::new(&mesh, None).unwrap();
    let mut d = vec![0.0; mesh.vertex_count()];
    heat.distance(&[0], &mut d).unwrap();
    let p0 = mesh.positions()[0];
    let (mut max, mut sum) = (0.0f64, 0.0);
    for (p, &v) in mesh.positions().iter().zip(&d) {
        let exact = p.dot(p0).clamp(-1.0, 1.0).acos();
        max = max.max((v - exact).abs());
        sum += (v - exact).abs();
    }
    (max, sum / d.len() as f64, d)
}

#[test]
fn approximates_great_circle_distance_on_icospheres() {
    let mut previous = f64::INFINITY;
    for k in [3, 4, 5] {
        let (max, mean, d) = sphere_errors(k);
        eprintln!("icosphere {k}: max error {max:.4} (of pi), mean {mean:.5}");
        assert_eq!(d[0], 0.0);
        assert!(d.iter().all(|&v| v >= 0.0 && v.is_finite()));
        // The error shrinks with refinement (t = h^2 shrinks with h).
        assert!(max < previous, "no convergence at {k}: {max} >= {previous}");
        previous = max;
    }
    // On the 10,242-vertex sphere: within 1% of the largest distance, pi, everywhere
    // (the accuracy Crane et al. report for t = h^2).
    assert!(previous < 0.01 * std::f64::consts::PI, "{previous}");
}

#[test]
fn planar_patch_with_boundary_converges_to_euclidean_distance() {
    // Flat grids over [0, 2] x [-2, 0]: the geodesic distance is Euclidean. The boundary
    // makes the heat method average its Neumann and Dirichlet solutions.
    let mut previous = f64::INFINITY;
    for n in [21, 41, 81] {
        let mesh = generate::grid(n, n, 2.0, 2.0).unwrap();
        let mut heat = HeatGeodesic::new(&mesh, None).unwrap();
        assert!(heat.has_boundary());
        let centre = (n / 2) * n + n / 2;
        let mut d = vec![0.0; mesh.vertex_count()];
        heat.distance(&[centre], &mut d).unwrap();
        let c = mesh.positions()[centre];
        let max = mesh
            .positions()
            .iter()
            .zip(&d)
            .fold(0.0f64, |m, (p, &v)| m.max((v - (*p - c).length()).abs()));
        eprintln!("grid {n} x {n}: max error {max:.4} (largest distance 1.414)");
        assert_eq!(d[centre], 0.0);
        assert!(d.iter().all(|&v| v >= 0.0));
        assert!(max < previous, "no convergence at {n}");
        previous = max;
    }
    assert!(previous < 0.02 * 2f64.sqrt(), "{previous}");
}

#[test]
fn repeated_calls_and_multiple_sources() {
    let mesh = generate::icosphere(1.0, 3).unwrap();
    let mut heat = HeatGeodesic::new(&mesh, None).unwrap();
    let nv = mesh.vertex_count();
    let (mut a, mut b, mut both) = (vec![0.0; nv], vec![0.0; nv], vec![0.0; nv]);
    heat.distance(&[0], &mut a).unwrap();
    heat.distance(&[3], &mut b).unwrap();
    heat.distance(&[0, 3], &mut both).unwrap();
    let mut again = vec![0.0; nv];
    heat.distance(&[0], &mut again).unwrap();
    assert_eq!(a, again, "a second call must give the same answer");
    // Two antipodal-ish sources: the distance is about the smaller of the two.
    let worst = (0..nv)
        .map(|v| (both[v] - a[v].min(b[v])).abs())
        .fold(0.0f64, f64::max);
    eprintln!("two sources vs min of one-source distances: {worst:.4}");
    assert!(worst < 0.1, "{worst}");
    assert!(both[0].abs() < 0.05 && both[3].abs() < 0.05);
}

#[test]
fn bad_input_is_rejected() {
    let mesh = generate::icosphere(1.0, 2).unwrap();
    let mut heat = HeatGeodesic::new(&mesh, None).unwrap();
    let mut d = vec![0.0; mesh.vertex_count()];
    let err = heat.distance(&[mesh.vertex_count()], &mut d).unwrap_err();
    assert!(
        matches!(
            err,
            Error::InvalidParameter {
                name: "sources",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("162"), "{err}");
    assert!(heat.distance(&[], &mut d).is_err());
    assert!(matches!(
        heat.distance(&[0], &mut d[1..]),
        Err(Error::DimensionMismatch { .. })
    ));
    for t in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            HeatGeodesic::new(&mesh, Some(t)),
            Err(Error::InvalidParameter { name: "time", .. })
        ));
    }
    let mut nan = mesh.clone();
    nan.positions_mut()[4].x = f64::NAN;
    assert!(HeatGeodesic::new(&nan, None).is_err());
}

/// Two unit squares side by side (each split in two) plus a zero-area triangle whose
/// third vertex sits on an edge, an isolated vertex and a separate triangle.
fn awkward_mesh() -> TriMesh {
    let p = vec![
        DVec3::new(0.0, 0.0, 0.0), // 0
        DVec3::new(1.0, 0.0, 0.0), // 1
        DVec3::new(2.0, 0.0, 0.0), // 2
        DVec3::new(0.0, 1.0, 0.0), // 3
        DVec3::new(1.0, 1.0, 0.0), // 4
        DVec3::new(2.0, 1.0, 0.0), // 5
        DVec3::new(0.5, 0.0, 0.0), // 6: on edge 0-1, only in the zero-area triangle
        DVec3::new(9.0, 9.0, 9.0), // 7: isolated
        DVec3::new(5.0, 0.0, 0.0), // 8..10: a separate triangle
        DVec3::new(6.0, 0.0, 0.0),
        DVec3::new(5.0, 1.0, 0.0),
    ];
    let t = vec![
        [0, 1, 4],
        [0, 4, 3],
        [1, 2, 5],
        [1, 5, 4],
        [0, 6, 1], // zero area
        [8, 9, 10],
    ];
    TriMesh::new(p, t).unwrap()
}

#[test]
fn degenerate_triangles_and_disconnected_parts_never_give_nan() {
    let mesh = awkward_mesh();
    let mut heat = HeatGeodesic::new(&mesh, None).unwrap();
    let mut d = vec![0.0; mesh.vertex_count()];
    heat.distance(&[0], &mut d).unwrap();
    assert!(d.iter().all(|v| !v.is_nan()), "{d:?}");
    assert_eq!(d[0], 0.0);
    // Vertex 6 takes the distance of its nearest active neighbour (0, at 0.5) plus 0.5.
    assert!((d[6] - (d[0] + 0.5)).abs() < 1e-15, "{}", d[6]);
    assert!(d[1] > 0.5 && d[2] > d[1], "{d:?}");
    assert_eq!(d[7], f64::INFINITY);
    assert!(d[8..].iter().all(|&v| v == f64::INFINITY));
    // A source on the inactive vertex 6 emits from its anchor and is itself at zero.
    heat.distance(&[6], &mut d).unwrap();
    assert_eq!(d[6], 0.0);
    assert!(d.iter().all(|v| !v.is_nan()));
    // A source in each part.
    heat.distance(&[2, 9], &mut d).unwrap();
    assert_eq!(d[2], 0.0);
    assert!(d[9].abs() < 1e-12 && d[8].is_finite() && d[8] > 0.0);
    // Only zero-area triangles: a typed error.
    let flat = TriMesh::new(vec![DVec3::ZERO, DVec3::X, 2.0 * DVec3::X], vec![[0, 1, 2]]).unwrap();
    assert!(HeatGeodesic::new(&flat, None).is_err());
}

/// Max over vertices of |sum_k w_k - 1|.
fn unity_error(w: &sinew_solver::deform::heat::HandleWeights) -> f64 {
    (0..w.vertex_count())
        .map(|v| (w.vertex(v).unwrap().iter().sum::<f64>() - 1.0).abs())
        .fold(0.0, f64::max)
}

fn sphere_handles(mesh: &TriMesh) -> Vec<Vec<usize>> {
    // Three handle sets: the vertices nearest +x, +y (two vertices) and -z.
    let nearest = |dir: DVec3, count: usize| {
        let mut order: Vec<usize> = (0..mesh.vertex_count()).collect();
        order.sort_by(|&a, &b| {
            let da = (mesh.positions()[a] - dir).length();
            let db = (mesh.positions()[b] - dir).length();
            da.total_cmp(&db)
        });
        order[..count].to_vec()
    };
    vec![
        nearest(DVec3::X, 1),
        nearest(DVec3::Y, 2),
        nearest(-DVec3::Z, 1),
    ]
}

#[test]
fn heat_weights_are_a_non_negative_partition_of_unity() {
    let mesh = generate::icosphere(1.0, 4).unwrap();
    let handles = sphere_handles(&mesh);
    for strength in [1.0, 0.0] {
        let options = HeatWeightsOptions {
            strength,
            ..Default::default()
        };
        let w = heat_weights(&mesh, &handles, &options).unwrap();
        assert_eq!(w.handle_count(), 3);
        let unity = unity_error(&w);
        eprintln!(
            "strength {strength}: partition of unity {unity:.2e}, clamped {}",
            w.clamped()
        );
        assert!(unity <= 1e-12, "{unity:e}");
        assert!(
            w.as_slice()
                .iter()
                .all(|&v| (0.0..=1.0 + 1e-12).contains(&v))
        );
        // The icosphere's cotangent weights are all positive: no clamping needed.
        assert_eq!(w.clamped(), 0);
        for (k, set) in handles.iter().enumerate() {
            for &v in set {
                let row = w.vertex(v).unwrap();
                for (j, &x) in row.iter().enumerate() {
                    assert_eq!(x, if j == k { 1.0 } else { 0.0 });
                }
            }
        }
        // Each function is largest near its own handles: at the handle's antipode the
        // own weight is below the far handles' combined weight.
        let f0 = w.handle(0).unwrap();
        let antipode = (0..mesh.vertex_count())
            .min_by(|&a, &b| mesh.positions()[a].x.total_cmp(&mesh.positions()[b].x))
            .unwrap();
        assert!(f0[antipode] < 0.5, "{}", f0[antipode]);
    }
}

#[test]
fn heat_weights_solve_the_equilibrium_away_from_handles() {
    // Residuals recomputed from the operators and independent heat-method distances.
    let mesh = generate::icosphere(1.0, 3).unwrap();
    let nv = mesh.vertex_count();
    let handles = sphere_handles(&mesh);
    let is_handle = |v: usize| handles.iter().any(|s| s.contains(&v));
    let l = operators::cotangent_laplacian(&mesh).unwrap();
    let mass = operators::mass_diagonal(&mesh, operators::MassKind::Voronoi).unwrap();
    let scale = l.values().iter().fold(0.0f64, |m, v| m.max(v.abs()));

    // Harmonic: L w_k = 0 at every free vertex.
    let harmonic = heat_weights(
        &mesh,
        &handles,
        &HeatWeightsOptions {
            strength: 0.0,
            time: None,
        },
    )
    .unwrap();
    for k in 0..3 {
        let lw = operators::multiply(&l, &harmonic.handle(k).unwrap()).unwrap();
        let worst = (0..nv)
            .filter(|&v| !is_handle(v))
            .map(|v| lw[v].abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-12 * scale, "harmonic residual {worst:e}");
    }

    // Heat equilibrium: (-L + M H) w_k = M H p_k, H = 1 / d^2 to the nearest handle.
    let w = heat_weights(&mesh, &handles, &HeatWeightsOptions::default()).unwrap();
    let mut heat = HeatGeodesic::new(&mesh, None).unwrap();
    let mut per_set = vec![vec![0.0; nv]; 3];
    for (k, set) in handles.iter().enumerate() {
        heat.distance(set, &mut per_set[k]).unwrap();
    }
    for k in 0..3 {
        let wk = w.handle(k).unwrap();
        let lw = operators::multiply(&l, &wk).unwrap();
        let mut worst = 0.0f64;
        for v in (0..nv).filter(|&v| !is_handle(v)) {
            let (nearest, d) = (0..3)
                .map(|j| (j, per_set[j][v]))
                .fold((0, f64::INFINITY), |b, c| if c.1 < b.1 { c } else { b });
            let mh = mass[v] / (d * d);
            let p = if nearest == k { 1.0 } else { 0.0 };
            worst = worst.max((-lw[v] + mh * wk[v] - mh * p).abs());
        }
        assert!(worst <= 1e-12 * scale, "heat residual {worst:e}");
        // And the heat weights are not harmonic (the screening term acts).
        let harmonic_k = harmonic.handle(k).unwrap();
        let diff = wk
            .iter()
            .zip(&harmonic_k)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(diff > 1e-3);
    }
}

#[test]
fn heat_weights_validate_handles_and_sparsify() {
    let mesh = generate::icosphere(1.0, 2).unwrap();
    let options = HeatWeightsOptions::default();
    let err = heat_weights(&mesh, &[vec![0, 1], vec![1]], &options).unwrap_err();
    assert!(
        err.to_string().contains("vertex 1 is a handle twice"),
        "{err}"
    );
    let err = heat_weights(&mesh, &[vec![0, 0]], &options).unwrap_err();
    assert!(err.to_string().contains("twice"), "{err}");
    let err = heat_weights(&mesh, &[vec![0], vec![500]], &options).unwrap_err();
    assert!(err.to_string().contains("500"), "{err}");
    assert!(heat_weights(&mesh, &[], &options).is_err());
    assert!(heat_weights(&mesh, &[vec![0], vec![]], &options).is_err());
    assert!(
        heat_weights(
            &mesh,
            &[vec![0]],
            &HeatWeightsOptions {
                strength: f64::NAN,
                time: None
            }
        )
        .is_err()
    );
    // Parts without a handle are named.
    let err = heat_weights(&awkward_mesh(), &[vec![0], vec![5]], &options).unwrap_err();
    assert!(matches!(err, Error::Unconstrained { .. }), "{err}");

    // Five handles, sparsified to two influences per vertex.
    let handles: Vec<Vec<usize>> = (0..5).map(|i| vec![i * 30]).collect();
    let w = heat_weights(&mesh, &handles, &options).unwrap();
    let sparse = w.sparsify(2).unwrap();
    assert_eq!(sparse.influences(), 2);
    for v in 0..mesh.vertex_count() {
        let (idx, wt) = sparse.vertex(v).unwrap();
        assert!((wt[0] + wt[1] - 1.0).abs() < 1e-15);
        assert!(wt[0] >= wt[1] && wt[1] >= 0.0);
        let dense = w.vertex(v).unwrap();
        // The kept handles are the two largest.
        let mut sorted: Vec<f64> = dense.to_vec();
        sorted.sort_by(|a, b| b.total_cmp(a));
        assert_eq!(dense[idx[0] as usize], sorted[0]);
        assert_eq!(dense[idx[1] as usize], sorted[1]);
        assert!((wt[0] - sorted[0] / (sorted[0] + sorted[1])).abs() < 1e-15);
    }
    // More influences than handles: padded with zero weights.
    let padded = w.sparsify(7).unwrap();
    let (_, wt) = padded.vertex(0).unwrap();
    assert_eq!(&wt[5..], &[0.0, 0.0]);
    assert!(w.sparsify(0).is_err());
}

#[test]
fn heat_weights_on_a_mesh_with_a_zero_area_triangle() {
    let mesh = awkward_mesh();
    // Both triangle parts have a handle, but the isolated vertex 7 cannot have one
    // (it lies on no triangle).
    let w = heat_weights(
        &mesh,
        &[vec![0, 8], vec![5]],
        &HeatWeightsOptions::default(),
    );
    // Vertex 7 is isolated: a typed error, not NaN.
    let err = w.unwrap_err();
    assert!(matches!(err, Error::Unconstrained { vertex: 7 }), "{err}");
    let mut p = mesh.positions().to_vec();
    p.truncate(7);
    let t: Vec<[u32; 3]> = mesh.triangles()[..5].to_vec();
    let mesh = TriMesh::new(p, t).unwrap();
    let w = heat_weights(&mesh, &[vec![0], vec![5]], &HeatWeightsOptions::default()).unwrap();
    assert!(w.as_slice().iter().all(|v| v.is_finite() && *v >= 0.0));
    assert!(unity_error(&w) <= 1e-12);
    // Vertex 6 (on the zero-area triangle only) copies its anchor, vertex 0 or 1.
    assert!(w.vertex(6) == w.vertex(0) || w.vertex(6) == w.vertex(1));
}
