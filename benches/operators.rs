//! Operator and sparse-solver benchmarks on icospheres (10,242 / 40,962 / 163,842 /
//! 655,362 vertices): cotangent-Laplacian assembly, numeric Cholesky factorization of
//! `-L + M` through `SparseCholesky` and through faer directly (the wrapper must cost
//! nothing), and a 3-right-hand-side solve.
//!
//! `cargo bench --bench operators` (figures in BENCHMARKS.md). Set
//! `SINEW_BENCH_LARGE=0` to skip the 655k-vertex mesh.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Side;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use nalgebra_sparse::CsrMatrix;
use sinew::geometry::operators::{self, MassKind};
use sinew::geometry::{TriMesh, generate};
use sinew::solver::linalg::{CholeskyOptions, Ordering, SparseCholesky, nested_dissection};
use std::hint::black_box;
use std::time::Duration;

fn subdivisions() -> Vec<u32> {
    let large = std::env::var("SINEW_BENCH_LARGE").map_or(true, |v| v != "0");
    if large {
        vec![5, 6, 7, 8]
    } else {
        vec![5, 6, 7]
    }
}

/// `-L + M` (cotangent Laplacian, Voronoi mass): the SPD system of harmonic editing
/// and of an implicit heat step.
fn system(mesh: &TriMesh) -> CsrMatrix<f64> {
    let l = operators::cotangent_laplacian(mesh).unwrap();
    let m = operators::mass_matrix(mesh, MassKind::Voronoi).unwrap();
    &m - &l
}

fn to_faer(a: &CsrMatrix<f64>) -> SparseColMat<usize, f64> {
    let triplets: Vec<Triplet<usize, usize, f64>> = a
        .triplet_iter()
        .map(|(i, j, &v)| Triplet::new(i, j, v))
        .collect();
    SparseColMat::try_new_from_triplets(a.nrows(), a.ncols(), &triplets).unwrap()
}

fn bench_operators(c: &mut Criterion) {
    let mut group = c.benchmark_group("cotangent_laplacian");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(4));
    for k in subdivisions() {
        let mesh = generate::icosphere(1.0, k).unwrap();
        group.bench_with_input(
            BenchmarkId::from_parameter(mesh.vertex_count()),
            &mesh,
            |b, m| b.iter(|| black_box(operators::cotangent_laplacian(m).unwrap())),
        );
    }
    group.finish();

    let mut group = c.benchmark_group("cholesky_numeric");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(6));
    for k in subdivisions().into_iter().filter(|&k| k != 6) {
        let mesh = generate::icosphere(1.0, k).unwrap();
        let n = mesh.vertex_count();
        let a = system(&mesh);
        for threads in [1usize, 2] {
            let options = CholeskyOptions {
                ordering: Ordering::Amd,
                threads,
                ..CholeskyOptions::default()
            };
            let mut chol = SparseCholesky::with_options(&a, &options).unwrap();
            group.bench_with_input(
                BenchmarkId::new(format!("sinew_{threads}t"), n),
                &a,
                |b, a| b.iter(|| chol.refactor(a).unwrap()),
            );
        }
        // Geometric nested dissection instead of AMD.
        let adjacency = sinew::geometry::topology::vertex_neighbors(&mesh);
        let nd = Ordering::Custom(nested_dissection(mesh.positions(), &adjacency));
        let amd = SparseCholesky::new(&a).unwrap();
        let mut chol = SparseCholesky::with_options(
            &a,
            &CholeskyOptions {
                ordering: nd,
                threads: 1,
                ..CholeskyOptions::default()
            },
        )
        .unwrap();
        eprintln!(
            "n = {n}: factor nonzeros AMD {} / nested dissection {}",
            amd.factor_nnz(),
            chol.factor_nnz()
        );
        group.bench_with_input(BenchmarkId::new("sinew_nd_1t", n), &a, |b, a| {
            b.iter(|| chol.refactor(a).unwrap())
        });
        // faer's own high-level API on the same matrix, sequential like sinew_1t.
        faer::set_global_parallelism(faer::Par::Seq);
        let af = to_faer(&a);
        let symbolic = SymbolicLlt::try_new(af.symbolic(), Side::Lower).unwrap();
        group.bench_with_input(BenchmarkId::new("faer_raw_1t", n), &af, |b, af| {
            b.iter(|| {
                black_box(
                    Llt::try_new_with_symbolic(symbolic.clone(), af.as_ref(), Side::Lower).unwrap(),
                )
            })
        });
        faer::set_global_parallelism(faer::Par::rayon(0));
    }
    group.finish();

    let mut group = c.benchmark_group("cholesky_solve_3rhs");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(4));
    for k in subdivisions().into_iter().filter(|&k| k != 6) {
        let mesh = generate::icosphere(1.0, k).unwrap();
        let n = mesh.vertex_count();
        let a = system(&mesh);
        let mut chol = SparseCholesky::new(&a).unwrap();
        let rhs = mesh.positions().to_vec();
        let mut out = rhs.clone();
        group.bench_function(BenchmarkId::new("interleaved_amd", n), |b| {
            b.iter(|| chol.solve_vec3(black_box(&rhs), &mut out).unwrap())
        });
        // The same factor through faer's k-column solve (three separate columns).
        let mut packed: Vec<f64> = (0..3).flat_map(|c| rhs.iter().map(move |v| v[c])).collect();
        group.bench_function(BenchmarkId::new("faer_columns_amd", n), |b| {
            b.iter(|| chol.solve_in_place(black_box(&mut packed), 3).unwrap())
        });
        let adjacency = sinew::geometry::topology::vertex_neighbors(&mesh);
        let nd = Ordering::Custom(nested_dissection(mesh.positions(), &adjacency));
        let mut chol = SparseCholesky::with_options(
            &a,
            &CholeskyOptions {
                ordering: nd,
                ..CholeskyOptions::default()
            },
        )
        .unwrap();
        group.bench_function(BenchmarkId::new("interleaved_nd", n), |b| {
            b.iter(|| chol.solve_vec3(black_box(&rhs), &mut out).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench_operators);
criterion_main!(benches);
