//! Meshes as scanned: unreferenced vertices, holes, duplicate (split) vertices, zero-area
//! faces, non-manifold edges and several components, built in the test from a clean
//! mesh (an icosphere, and the shared Stanford bunny when `SINEW_TESTDATA` is set).
//!
//! For each defect: the defect report names it, and every operator (uniform and
//! cotangent Laplacians, barycentric and Voronoi mass, gradient, divergence) gives its
//! documented result, finite everywhere, compared with an independent expectation
//! (the compacted mesh, the mesh without the defect, the pieces computed alone).

// Index loops over several parallel arrays read like the expectations they check.
#![allow(clippy::needless_range_loop)]

use sinew_testsupport::testdata;

use sinew_testsupport::scanned_mesh;

use scanned_mesh::{
    add_fin, add_zero_area, punch_holes, split_vertices, two_components, with_unreferenced,
};

use std::collections::{BTreeMap, BTreeSet};

use glam::DVec3;
use sinew_geometry::TriMesh;
use sinew_geometry::defects::{DuplicateFace, defects};
use sinew_geometry::generate;
use sinew_geometry::nalgebra_sparse::CsrMatrix;
use sinew_geometry::operators::{self, MassKind};

// ---------- building defective meshes ----------

fn sphere() -> TriMesh {
    generate::icosphere(1.0, 3).unwrap()
}

// ---------- comparing operators ----------

/// The nonzero entries of a sparse matrix (explicit zeros dropped).
fn entries(a: &CsrMatrix<f64>) -> BTreeMap<(usize, usize), f64> {
    a.triplet_iter()
        .filter(|(_, _, v)| **v != 0.0)
        .map(|(i, j, &v)| ((i, j), v))
        .collect()
}

fn assert_finite(a: &CsrMatrix<f64>, what: &str) {
    assert!(
        a.values().iter().all(|v| v.is_finite()),
        "{what} has a non-finite entry"
    );
}

/// Every entry of `a` equals the entry of `b` at the mapped position, and `a` has no
/// other nonzero entry. `map` sends rows/columns of `b` to those of `a`.
fn assert_embedded_exactly(a: &CsrMatrix<f64>, b: &CsrMatrix<f64>, map: &[usize], what: &str) {
    let ea = entries(a);
    let eb: BTreeMap<(usize, usize), f64> = entries(b)
        .into_iter()
        .map(|((i, j), v)| ((map[i], map[j]), v))
        .collect();
    assert_eq!(ea, eb, "{what}");
}

fn assert_close(a: &BTreeMap<(usize, usize), f64>, b: &BTreeMap<(usize, usize), f64>, tol: f64) {
    let keys: BTreeSet<_> = a.keys().chain(b.keys()).collect();
    for k in keys {
        let (x, y) = (
            a.get(k).copied().unwrap_or(0.0),
            b.get(k).copied().unwrap_or(0.0),
        );
        assert!((x - y).abs() <= tol, "entry {k:?}: {x} vs {y}");
    }
}

/// `L 1 = 0`, symmetric, finite.
fn assert_laplacian_properties(l: &CsrMatrix<f64>, what: &str) {
    assert_finite(l, what);
    let e = entries(l);
    for (&(i, j), &v) in &e {
        let t = e.get(&(j, i)).copied().unwrap_or(0.0);
        assert!(
            (v - t).abs() <= 1e-12 * v.abs().max(1.0),
            "{what}: not symmetric at ({i}, {j})"
        );
    }
    let ones = vec![1.0; l.ncols()];
    let row_sums = operators::multiply(l, &ones).unwrap();
    let scale = e.values().fold(0.0f64, |m, v| m.max(v.abs())).max(1.0);
    assert!(
        row_sums.iter().all(|s| s.abs() <= 1e-12 * scale),
        "{what}: L 1 != 0"
    );
}

/// `Div G = L` (cotangent) and `G 1 = 0`, all finite.
fn assert_gradient_properties(m: &TriMesh) {
    let g = operators::gradient(m).unwrap();
    let div = operators::divergence(m).unwrap();
    assert_finite(&g, "gradient");
    assert_finite(&div, "divergence");
    let l = operators::cotangent_laplacian(m).unwrap();
    let dg = &div * &g;
    let scale = l
        .values()
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()))
        .max(1.0);
    assert_close(&entries(&dg), &entries(&l), 1e-10 * scale);
    let ones = vec![1.0; m.vertex_count()];
    assert!(
        operators::multiply(&g, &ones)
            .unwrap()
            .iter()
            .all(|v| v.abs() < 1e-9)
    );
}

/// All operators of `m`, checked finite and well formed.
fn check_all_operators(m: &TriMesh) {
    assert_laplacian_properties(&operators::uniform_laplacian(m), "uniform Laplacian");
    assert_laplacian_properties(
        &operators::cotangent_laplacian(m).unwrap(),
        "cotangent Laplacian",
    );
    for kind in [MassKind::Barycentric, MassKind::Voronoi] {
        let mass = operators::mass_diagonal(m, kind).unwrap();
        assert!(mass.iter().all(|x| x.is_finite() && *x >= 0.0), "{kind:?}");
        let total: f64 = mass.iter().sum();
        assert!(
            (total - m.area()).abs() <= 1e-12 * m.area().max(1.0),
            "{kind:?}: {total} vs {}",
            m.area()
        );
    }
    assert_gradient_properties(m);
}

// ---------- unreferenced vertices ----------

#[test]
fn unreferenced_vertices_are_reported_and_get_empty_rows_and_zero_mass() {
    let base = sphere();
    let (m, new_index, loose) = with_unreferenced(&base, 100);
    let d = defects(&m).unwrap();
    assert_eq!(
        d.unreferenced_vertices,
        loose.iter().map(|&v| v as u32).collect::<Vec<_>>()
    );
    assert!(d.duplicate_vertices.is_empty() && d.boundary_loops.is_empty());
    assert_eq!(
        d.components.len(),
        1,
        "unreferenced vertices are not components"
    );
    assert!(d.lines(8)[0].starts_with("100 unreferenced vertices: "));

    // Restricted to the referenced vertices, each operator is the compacted mesh's,
    // exactly; the unreferenced rows and columns are empty.
    for (a, b, what) in [
        (
            operators::uniform_laplacian(&m),
            operators::uniform_laplacian(&base),
            "uniform",
        ),
        (
            operators::cotangent_laplacian(&m).unwrap(),
            operators::cotangent_laplacian(&base).unwrap(),
            "cotangent",
        ),
    ] {
        assert_embedded_exactly(&a, &b, &new_index, what);
        assert_laplacian_properties(&a, what);
    }
    for kind in [MassKind::Barycentric, MassKind::Voronoi] {
        let mass = operators::mass_diagonal(&m, kind).unwrap();
        let compact = operators::mass_diagonal(&base, kind).unwrap();
        for &v in &loose {
            assert_eq!(mass[v], 0.0, "{kind:?}: unreferenced vertex {v}");
        }
        for (v, &i) in new_index.iter().enumerate() {
            assert_eq!(mass[i], compact[v]);
        }
    }
    // Gradient: same rows, columns mapped; no entry in an unreferenced column.
    let g = operators::gradient(&m).unwrap();
    let gc = operators::gradient(&base).unwrap();
    let mapped: BTreeMap<(usize, usize), f64> = entries(&gc)
        .into_iter()
        .map(|((r, c), v)| ((r, new_index[c]), v))
        .collect();
    assert_eq!(entries(&g), mapped);
    let div = operators::divergence(&m).unwrap();
    let divc = operators::divergence(&base).unwrap();
    let mapped: BTreeMap<(usize, usize), f64> = entries(&divc)
        .into_iter()
        .map(|((r, c), v)| ((new_index[r], c), v))
        .collect();
    assert_eq!(entries(&div), mapped);
    check_all_operators(&m);
}

// ---------- holes ----------

#[test]
fn holes_are_reported_with_their_sizes_and_operators_stay_well_formed() {
    let base = sphere();
    let (m, removed) = punch_holes(&base, 5);
    let d = defects(&m).unwrap();
    assert_eq!(d.boundary_loops.len(), 5);
    assert_eq!(d.boundary_loop_sizes(), vec![3; 5]);
    // Each hole's rim is the removed face's three vertices.
    for &t in &removed {
        let mut b = base.triangles()[t].to_vec();
        b.sort_unstable();
        assert!(d.boundary_loops.iter().any(|l| {
            let mut l = l.clone();
            l.sort_unstable();
            l == b
        }));
    }
    assert!(d.unreferenced_vertices.is_empty() && d.non_manifold_edges.is_empty());
    assert!(d.is_consistently_oriented());
    // Independent expectation: L(holed) = L(closed) - L(removed faces alone).
    let removed_only = TriMesh::new(
        base.positions().to_vec(),
        removed.iter().map(|&t| base.triangles()[t]).collect(),
    )
    .unwrap();
    let lc = entries(&operators::cotangent_laplacian(&base).unwrap());
    let lr = entries(&operators::cotangent_laplacian(&removed_only).unwrap());
    let mut expected = lc.clone();
    for (k, v) in lr {
        *expected.entry(k).or_insert(0.0) -= v;
    }
    expected.retain(|_, v| *v != 0.0);
    assert_close(
        &entries(&operators::cotangent_laplacian(&m).unwrap()),
        &expected,
        1e-12,
    );
    let mc = operators::mass_diagonal(&base, MassKind::Barycentric).unwrap();
    let mr = operators::mass_diagonal(&removed_only, MassKind::Barycentric).unwrap();
    let mh = operators::mass_diagonal(&m, MassKind::Barycentric).unwrap();
    for v in 0..m.vertex_count() {
        assert!((mh[v] - (mc[v] - mr[v])).abs() <= 1e-15);
    }
    check_all_operators(&m);
}

// ---------- duplicate (split) vertices ----------

#[test]
fn duplicate_vertices_are_separate_vertices_whose_rows_sum_to_the_merged_row() {
    let base = sphere();
    let (m, pairs) = split_vertices(&base, 6);
    let d = defects(&m).unwrap();
    let groups: Vec<Vec<u32>> = pairs
        .iter()
        .map(|&(a, b)| vec![a as u32, b as u32])
        .collect();
    assert_eq!(d.duplicate_vertices, groups);
    // Each split opens a slit: a boundary loop of four edges.
    assert_eq!(d.boundary_loop_sizes(), vec![4; 6]);
    assert!(d.non_manifold_vertices.is_empty() && d.non_manifold_edges.is_empty());
    assert_eq!(d.components.len(), 1);
    // Merging each copy back into its original (P^T L P) gives the closed mesh's
    // Laplacian: the split vertices are separate vertices with their own rows.
    let mut merge: Vec<usize> = (0..m.vertex_count()).collect();
    for &(a, b) in &pairs {
        merge[b] = a;
    }
    for (split, closed, what) in [
        (
            operators::uniform_laplacian(&m),
            operators::uniform_laplacian(&base),
            "uniform",
        ),
        (
            operators::cotangent_laplacian(&m).unwrap(),
            operators::cotangent_laplacian(&base).unwrap(),
            "cotangent",
        ),
    ] {
        let mut merged: BTreeMap<(usize, usize), f64> = BTreeMap::new();
        for ((i, j), v) in entries(&split) {
            *merged.entry((merge[i], merge[j])).or_insert(0.0) += v;
        }
        if what == "uniform" {
            // The graph Laplacian counts the slit's two edges (v, a) and (copy, a)
            // separately: merged, they count twice. Check the pattern instead.
            let pattern_a: BTreeSet<_> = merged.keys().copied().collect();
            let pattern_b: BTreeSet<_> = entries(&closed).keys().copied().collect();
            assert_eq!(pattern_a, pattern_b);
        } else {
            merged.retain(|_, v| v.abs() > 1e-13);
            assert_close(&merged, &entries(&closed), 1e-12);
        }
        assert!(!split.values().iter().any(|v| v.is_nan()), "{what}");
    }
    for kind in [MassKind::Barycentric, MassKind::Voronoi] {
        let ms = operators::mass_diagonal(&m, kind).unwrap();
        let mc = operators::mass_diagonal(&base, kind).unwrap();
        for &(a, b) in &pairs {
            assert!(ms[a] > 0.0 && ms[b] > 0.0);
            assert!((ms[a] + ms[b] - mc[a]).abs() <= 1e-15, "{kind:?}");
        }
    }
    check_all_operators(&m);
}

// ---------- zero-area faces ----------

#[test]
fn zero_area_faces_contribute_nothing_to_the_cotangent_operators() {
    let base = sphere();
    let (m, added) = add_zero_area(&base, 4);
    let d = defects(&m).unwrap();
    assert_eq!(d.degenerate_faces, added);
    // Each zero-area face sits on an edge that already had two faces.
    assert_eq!(d.non_manifold_edges.len(), 4);
    for e in &d.non_manifold_edges {
        assert_eq!(e.faces.len(), 3);
        assert!(added.contains(&e.faces[2]));
    }
    // The mesh without those faces (same vertices: the midpoints unreferenced).
    let without = TriMesh::new(m.positions().to_vec(), base.triangles().to_vec()).unwrap();
    let lm = operators::cotangent_laplacian(&m).unwrap();
    assert_eq!(
        entries(&lm),
        entries(&operators::cotangent_laplacian(&without).unwrap())
    );
    assert!(lm.values().iter().all(|v| v.is_finite()));
    assert_eq!(
        operators::corner_cotangents(&m).unwrap()[added[0]],
        [0.0; 3],
        "no 0/0 cotangent"
    );
    assert_eq!(
        operators::mass_diagonal(&m, MassKind::Voronoi).unwrap(),
        operators::mass_diagonal(&without, MassKind::Voronoi).unwrap()
    );
    let mb = operators::mass_diagonal(&m, MassKind::Barycentric).unwrap();
    let wb = operators::mass_diagonal(&without, MassKind::Barycentric).unwrap();
    for v in 0..m.vertex_count() {
        assert!((mb[v] - wb[v]).abs() <= 1e-15, "vertex {v}");
    }
    // Gradient: empty rows for the degenerate faces, the other rows unchanged.
    let g = operators::gradient(&m).unwrap();
    let f = m.triangle_count();
    for &t in &added {
        for dim in 0..3 {
            assert_eq!(g.row(dim * f + t).nnz(), 0);
        }
    }
    let gw = operators::gradient(&without).unwrap();
    let fw = without.triangle_count();
    for dim in 0..3 {
        for t in 0..fw {
            assert_eq!(g.row(dim * f + t).values(), gw.row(dim * fw + t).values());
        }
    }
    // The uniform Laplacian is the graph Laplacian: the zero-area faces' edges count.
    let lu = entries(&operators::uniform_laplacian(&m));
    for &t in &added {
        let [a, b, c] = m.triangles()[t];
        assert_eq!(lu[&(a as usize, c as usize)], 1.0);
        assert_eq!(lu[&(b as usize, c as usize)], 1.0);
        assert_eq!(lu[&(c as usize, c as usize)], -2.0);
    }
    check_all_operators(&m);
}

// ---------- non-manifold edges ----------

#[test]
fn a_non_manifold_fin_adds_exactly_its_own_triangle() {
    let base = sphere();
    let (m, edge) = add_fin(&base);
    let d = defects(&m).unwrap();
    assert_eq!(d.non_manifold_edges.len(), 1);
    assert_eq!(d.non_manifold_edges[0].edge, edge);
    assert_eq!(d.non_manifold_edges[0].faces.len(), 3);
    assert!(d.lines(8).iter().any(|l| l.contains("non-manifold edges")));
    // L(fin mesh) = L(base, padded) + L(fin triangle alone).
    let fin = m.triangle_count() - 1;
    let fin_only = TriMesh::new(m.positions().to_vec(), vec![m.triangles()[fin]]).unwrap();
    let padded = TriMesh::new(m.positions().to_vec(), base.triangles().to_vec()).unwrap();
    let sum = |b: &CsrMatrix<f64>, c: &CsrMatrix<f64>| {
        let mut expected = entries(b);
        for (k, v) in entries(c) {
            *expected.entry(k).or_insert(0.0) += v;
        }
        expected
    };
    let cotangent = sum(
        &operators::cotangent_laplacian(&padded).unwrap(),
        &operators::cotangent_laplacian(&fin_only).unwrap(),
    );
    assert_close(
        &entries(&operators::cotangent_laplacian(&m).unwrap()),
        &cotangent,
        1e-12,
    );
    // Uniform: the shared edge is one edge of the graph, weight 1 (not 1 + 1).
    let mut uniform = sum(
        &operators::uniform_laplacian(&padded),
        &operators::uniform_laplacian(&fin_only),
    );
    let (i, j) = (edge[0] as usize, edge[1] as usize);
    uniform.insert((i, j), 1.0);
    uniform.insert((j, i), 1.0);
    *uniform.get_mut(&(i, i)).unwrap() += 1.0;
    *uniform.get_mut(&(j, j)).unwrap() += 1.0;
    assert_eq!(entries(&operators::uniform_laplacian(&m)), uniform);
    check_all_operators(&m);
}

// ---------- several components ----------

#[test]
fn two_components_give_block_diagonal_operators() {
    let base = sphere();
    let (m, moved) = two_components(&base, DVec3::new(3.0, 0.5, -1.0));
    let d = defects(&m).unwrap();
    assert_eq!(d.components.len(), 2);
    assert_eq!(d.components[0].vertices, base.vertex_count());
    assert_eq!(d.components[1].first_vertex as usize, base.vertex_count());
    assert_eq!(d.components[1].faces, base.triangle_count());
    assert!(
        d.lines(8)
            .iter()
            .any(|l| l.starts_with("2 connected components"))
    );
    let n = base.vertex_count();
    let first: Vec<usize> = (0..n).collect();
    let second: Vec<usize> = (n..2 * n).collect();
    let l = entries(&operators::cotangent_laplacian(&m).unwrap());
    let mut expected = BTreeMap::new();
    for (part, map) in [(&base, &first), (&moved, &second)] {
        for ((i, j), v) in entries(&operators::cotangent_laplacian(part).unwrap()) {
            expected.insert((map[i], map[j]), v);
        }
    }
    assert_eq!(l, expected);
    let mass = operators::mass_diagonal(&m, MassKind::Voronoi).unwrap();
    assert_eq!(
        mass[..n],
        operators::mass_diagonal(&base, MassKind::Voronoi).unwrap()[..]
    );
    assert_eq!(
        mass[n..],
        operators::mass_diagonal(&moved, MassKind::Voronoi).unwrap()[..]
    );
    check_all_operators(&m);
}

// ---------- the rest of the report ----------

#[test]
fn duplicate_faces_flipped_faces_and_bowties_are_reported() {
    let base = sphere();
    // A face listed twice.
    let mut triangles = base.triangles().to_vec();
    triangles.push(base.triangles()[7]);
    let m = TriMesh::new(base.positions().to_vec(), triangles).unwrap();
    let d = defects(&m).unwrap();
    assert_eq!(
        d.duplicate_faces,
        vec![DuplicateFace {
            face: base.triangle_count(),
            first: 7
        }]
    );
    assert_eq!(d.non_manifold_edges.len(), 3);
    check_all_operators(&m);
    // A flipped face: its three edges are traversed the same way by both neighbours.
    let mut triangles = base.triangles().to_vec();
    triangles[3].swap(0, 1);
    let m = TriMesh::new(base.positions().to_vec(), triangles).unwrap();
    let d = defects(&m).unwrap();
    assert_eq!(d.inconsistent_edges.len(), 3);
    assert!(!d.is_consistently_oriented());
    assert!(
        d.lines(8)
            .iter()
            .any(|l| l.starts_with("inconsistent orientation"))
    );
    check_all_operators(&m);
    // Two spheres sharing one vertex: a bowtie (non-manifold) vertex.
    let (two, _) = two_components(&base, DVec3::new(2.0, 0.0, 0.0));
    let n = base.vertex_count() as u32;
    // Vertex 0 of the copy is glued to vertex 0 of the first sphere.
    let triangles = two
        .triangles()
        .iter()
        .map(|t| t.map(|v| if v == n { 0 } else { v }))
        .collect();
    let m = TriMesh::new(two.positions().to_vec(), triangles).unwrap();
    let d = defects(&m).unwrap();
    assert_eq!(d.non_manifold_vertices, vec![0]);
    assert_eq!(d.unreferenced_vertices, vec![n]);
    assert_eq!(d.components.len(), 1);
    check_all_operators(&m);
}

/// The bunny as scanned: 1,113 unreferenced vertices, five holes, split vertices,
/// zero-area faces, a fin and a second component, all at once.
#[test]
fn the_bunny_as_scanned() {
    let (base, name) = match testdata::file("assets/mesh/bunny.off") {
        Some(path) => (sinew_geometry::io::off::read(&path).unwrap(), "bunny"),
        None => (sphere(), "icosphere"),
    };
    let clean = defects(&base).unwrap();
    let (m, _) = punch_holes(&base, 5);
    let (m, pairs) = split_vertices(&m, 3);
    let (m, zero) = add_zero_area(&m, 2);
    let (m, _) = add_fin(&m);
    let (m, _) = two_components(
        &m,
        DVec3::new(0.0, 0.0, 4.0 * base.bounds().unwrap().diagonal()),
    );
    let (m, _, loose) = with_unreferenced(&m, 1113);
    let d = defects(&m).unwrap();
    assert_eq!(
        d.unreferenced_vertices.len(),
        2 * clean.unreferenced_vertices.len() + 1113,
        "{name}"
    );
    assert!(
        loose
            .iter()
            .all(|&v| d.unreferenced_vertices.contains(&(v as u32)))
    );
    assert_eq!(d.components.len(), 2 * clean.components.len());
    // (Planted defects may merge with the clean mesh's own: lower bounds.)
    assert!(d.degenerate_faces.len() >= 2 * zero.len());
    assert!(d.duplicate_vertices.len() >= 2 * pairs.len());
    assert!(d.boundary_loops.len() > 2 * clean.boundary_loops.len());
    assert!(d.non_manifold_edges.len() > 2 * clean.non_manifold_edges.len());
    let lines = d.lines(8);
    for kind in [
        "unreferenced vertices",
        "duplicate vertices",
        "degenerate",
        "non-manifold edges",
        "boundary loops",
        "connected components",
    ] {
        assert!(lines.iter().any(|l| l.contains(kind)), "{kind}: {lines:?}");
    }
    check_all_operators(&m);
}
