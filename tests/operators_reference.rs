//! Conformance: Sinew's operators on the decimated knight against libigl 2.6.3
//! (`$SINEW_TESTDATA/reference/knight_*`), entry by entry, within 1e-10 of the largest
//! entry's magnitude.

use sinew_testsupport::testdata;

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra_sparse::CsrMatrix;
use sinew::geometry::io;
use sinew::geometry::operators::{self, MassKind};

const TOLERANCE: f64 = 1e-10;

/// Reads the reference sparse format: a `# rows cols nnz` header, then `i j value` lines.
fn read_triplets(path: &Path) -> (usize, usize, BTreeMap<(usize, usize), f64>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<usize> = lines
        .next()
        .unwrap()
        .trim_start_matches('#')
        .split_whitespace()
        .take(3)
        .map(|t| t.parse().unwrap())
        .collect();
    let mut entries = BTreeMap::new();
    for line in lines.filter(|l| !l.trim().is_empty()) {
        let t: Vec<&str> = line.split_whitespace().collect();
        let (i, j, v) = (
            t[0].parse().unwrap(),
            t[1].parse().unwrap(),
            t[2].parse::<f64>().unwrap(),
        );
        *entries.entry((i, j)).or_insert(0.0) += v;
    }
    assert_eq!(entries.len(), header[2], "{}: nnz", path.display());
    (header[0], header[1], entries)
}

fn assert_matches(name: &str, ours: &CsrMatrix<f64>, reference: &Path) {
    let (rows, cols, expected) = read_triplets(reference);
    assert_eq!((ours.nrows(), ours.ncols()), (rows, cols), "{name}: shape");
    let scale = expected.values().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut worst = 0.0f64;
    let mut seen = 0;
    for (i, j, &v) in ours.triplet_iter() {
        let e = expected.get(&(i, j)).copied().unwrap_or(0.0);
        if e != 0.0 || v.abs() > TOLERANCE * scale {
            seen += 1;
        }
        worst = worst.max((v - e).abs());
    }
    // Every reference entry must appear in our pattern.
    for &(i, j) in expected.keys() {
        assert!(
            ours.get_entry(i, j).is_some(),
            "{name}: entry ({i}, {j}) missing"
        );
    }
    assert_eq!(seen, expected.len(), "{name}: pattern size");
    eprintln!("{name}: max |ours - libigl| = {worst:.3e} (largest entry {scale:.3e})");
    assert!(
        worst <= TOLERANCE * scale,
        "{name}: {worst:e} > {TOLERANCE:e} x {scale:e}"
    );
}

fn assert_diagonal_matches(name: &str, ours: &[f64], reference: &Path) {
    let expected = io::dmat::read(reference).unwrap();
    assert_eq!(
        expected.rows() * expected.cols(),
        ours.len(),
        "{name}: size"
    );
    let scale = expected.data().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst = ours
        .iter()
        .zip(expected.data())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f64, f64::max);
    eprintln!("{name}: max |ours - libigl| = {worst:.3e} (largest entry {scale:.3e})");
    assert!(worst <= TOLERANCE * scale, "{name}: {worst:e}");
}

#[test]
fn knight_operators_match_libigl() {
    let Some(mesh_path) = testdata::file("assets/mesh/decimated-knight.off") else {
        return;
    };
    let reference = |name: &str| testdata::file(&format!("reference/{name}")).unwrap();
    let mesh = io::read_tri_mesh(&mesh_path).unwrap();
    assert_eq!(mesh.vertex_count(), 502);
    assert_matches(
        "cotangent Laplacian",
        &operators::cotangent_laplacian(&mesh).unwrap(),
        &reference("knight_cotmatrix.txt"),
    );
    assert_matches(
        "uniform Laplacian",
        &operators::uniform_laplacian(&mesh),
        &reference("knight_uniform_laplacian.txt"),
    );
    assert_diagonal_matches(
        "Voronoi mass",
        &operators::mass_diagonal(&mesh, MassKind::Voronoi).unwrap(),
        &reference("knight_mass_voronoi.dmat"),
    );
    assert_diagonal_matches(
        "barycentric mass",
        &operators::mass_diagonal(&mesh, MassKind::Barycentric).unwrap(),
        &reference("knight_mass_barycentric.dmat"),
    );
}
