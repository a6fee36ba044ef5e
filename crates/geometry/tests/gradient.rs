//! The per-face gradient and the integrated divergence: exactness on linear functions,
//! `G 1 = 0`, `Div G = L` entry by entry against the independently assembled cotangent
//! Laplacian, and finite results on degenerate triangles.

use glam::DVec3;
use nalgebra_sparse::CsrMatrix;
use sinew_geometry::operators::{self, MassKind};
use sinew_geometry::{TriMesh, generate};

fn jittered_sphere() -> TriMesh {
    let mut mesh = generate::icosphere(1.0, 3).unwrap();
    for (i, p) in mesh.positions_mut().iter_mut().enumerate() {
        let h = (i as f64 * 12.9898).sin() * 43758.5453;
        *p += 0.08 * DVec3::new(h.fract(), (h * 1.3).fract(), (h * 1.7).fract());
    }
    mesh
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

#[test]
fn gradient_of_a_linear_function_is_its_tangential_part() {
    // On the (planar) grid the gradient of a.x is exactly the in-plane part of a.
    let grid = generate::grid(7, 5, 2.0, 1.0).unwrap();
    let a = DVec3::new(0.7, -1.3, 2.5);
    let f: Vec<f64> = grid.positions().iter().map(|p| a.dot(*p) + 0.4).collect();
    let g = operators::gradient(&grid).unwrap();
    let faces = grid.triangle_count();
    assert_eq!((g.nrows(), g.ncols()), (3 * faces, grid.vertex_count()));
    let gf = operators::multiply(&g, &f).unwrap();
    for t in 0..faces {
        let v = DVec3::new(gf[t], gf[faces + t], gf[2 * faces + t]);
        assert!(
            (v - DVec3::new(a.x, a.y, 0.0)).length() < 1e-13,
            "face {t}: {v}"
        );
    }
    // On a curved mesh: the projection of a onto each face's plane.
    let mesh = jittered_sphere();
    let faces = mesh.triangle_count();
    let f: Vec<f64> = mesh.positions().iter().map(|p| a.dot(*p)).collect();
    let gf = operators::multiply(&operators::gradient(&mesh).unwrap(), &f).unwrap();
    for (t, n) in mesh.face_normals().iter().enumerate() {
        let expected = a - a.dot(*n) * *n;
        let v = DVec3::new(gf[t], gf[faces + t], gf[2 * faces + t]);
        assert!(
            (v - expected).length() < 1e-12,
            "face {t}: {v} vs {expected}"
        );
    }
    let ones = vec![1.0; mesh.vertex_count()];
    assert!(
        max_abs(&operators::multiply(&operators::gradient(&mesh).unwrap(), &ones).unwrap()) < 1e-12
    );
}

fn dense(a: &CsrMatrix<f64>, i: usize, j: usize) -> f64 {
    a.get_entry(i, j).map_or(0.0, |e| e.into_value())
}

#[test]
fn divergence_of_gradient_is_the_cotangent_laplacian() {
    for mesh in [
        jittered_sphere(),
        generate::grid(9, 6, 2.0, 1.5).unwrap(),
        generate::capsule_arm(2.0, 0.3, 2, 4, 12).unwrap().mesh,
    ] {
        let g = operators::gradient(&mesh).unwrap();
        let div = operators::divergence(&mesh).unwrap();
        assert_eq!((div.nrows(), div.ncols()), (mesh.vertex_count(), g.nrows()));
        let dg = &div * &g;
        let l = operators::cotangent_laplacian(&mesh).unwrap();
        let scale = max_abs(l.values());
        let mut worst = 0.0f64;
        for (i, j, &v) in l.triplet_iter() {
            worst = worst.max((v - dense(&dg, i, j)).abs());
        }
        for (i, j, &v) in dg.triplet_iter() {
            worst = worst.max((v - dense(&l, i, j)).abs());
        }
        assert!(worst <= 1e-13 * scale, "max |Div G - L| = {worst:e}");
        // Every column of Div sums to zero (1^T Div = -(G 1)^T A = 0): the integrated
        // divergence of any field sums to zero over the vertices.
        let ones = vec![1.0; mesh.vertex_count()];
        let col_sums = operators::multiply(&div.transpose(), &ones).unwrap();
        assert!(max_abs(&col_sums) < 1e-13 * scale.max(1.0));
    }
}

#[test]
fn degenerate_triangles_get_zero_gradients() {
    let p = vec![
        DVec3::ZERO,
        DVec3::X,
        DVec3::new(0.5, 1.0, 0.0),
        DVec3::new(2.0, 0.0, 0.0), // collinear with 0 and 1
    ];
    let mesh = TriMesh::new(p, vec![[0, 1, 2], [0, 3, 1]]).unwrap();
    assert_eq!(
        operators::degenerate_triangles(&mesh).unwrap(),
        vec![false, true]
    );
    let g = operators::gradient(&mesh).unwrap();
    assert!(g.values().iter().all(|v| v.is_finite()));
    for d in 0..3 {
        assert_eq!(g.row(d * 2 + 1).nnz(), 0);
        assert_eq!(g.row(d * 2).nnz(), 3);
    }
    let div = operators::divergence(&mesh).unwrap();
    assert!(div.values().iter().all(|v| v.is_finite()));
    // Mass and Laplacian agree that the degenerate triangle carries nothing.
    let mass = operators::mass_diagonal(&mesh, MassKind::Voronoi).unwrap();
    assert_eq!(mass[3], 0.0);
}

#[test]
fn mean_edge_length_counts_each_edge_once() {
    // Two unit right triangles sharing the diagonal: edges 1, 1, 1, 1, sqrt 2.
    let p = vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y];
    let mesh = TriMesh::new(p, vec![[0, 1, 2], [0, 2, 3]]).unwrap();
    let h = operators::mean_edge_length(&mesh).unwrap();
    assert!((h - (4.0 + 2f64.sqrt()) / 5.0).abs() < 1e-15);
    let empty = TriMesh::new(vec![DVec3::ZERO], vec![]).unwrap();
    assert!(operators::mean_edge_length(&empty).is_err());
}
