//! Sinew's `SparseCholesky::refactor` against faer's own `Llt::try_new_with_symbolic`,
//! interleaved in one process so that both see the same machine state (criterion runs
//! them minutes apart, and at 10k vertices their difference is below its run-to-run
//! spread). Sequential, `-L + M` on an icosphere.
//!
//! `cargo bench --bench cholesky_interleaved` prints the mean of each per round.

use faer::Side;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use sinew::geometry::generate;
use sinew::geometry::operators::{self, MassKind};
use sinew::solver::linalg::SparseCholesky;
use std::time::Instant;
fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    for k in [5, 7] {
        compare(k);
    }
}

fn compare(subdivisions: u32) {
    let mesh = generate::icosphere(1.0, subdivisions).unwrap();
    let reps = if subdivisions <= 5 { 30 } else { 5 };
    let l = operators::cotangent_laplacian(&mesh).unwrap();
    let m = operators::mass_matrix(&mesh, MassKind::Voronoi).unwrap();
    let a = &m - &l;
    let t: Vec<Triplet<usize, usize, f64>> = a
        .triplet_iter()
        .map(|(i, j, &v)| Triplet::new(i, j, v))
        .collect();
    let af = SparseColMat::try_new_from_triplets(a.nrows(), a.ncols(), &t).unwrap();
    let sym = SymbolicLlt::try_new(af.symbolic(), Side::Lower).unwrap();
    let mut chol = SparseCholesky::new(&a).unwrap();
    for round in 0..3 {
        let s = Instant::now();
        for _ in 0..reps {
            chol.refactor(&a).unwrap();
        }
        let ours = s.elapsed().as_secs_f64() / reps as f64;
        let s = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(
                Llt::try_new_with_symbolic(sym.clone(), af.as_ref(), Side::Lower).unwrap(),
            );
        }
        let raw = s.elapsed().as_secs_f64() / reps as f64;
        println!(
            "{} vertices, round {round}: sinew {:.2} ms, raw faer {:.2} ms",
            mesh.vertex_count(),
            ours * 1e3,
            raw * 1e3
        );
    }
}
