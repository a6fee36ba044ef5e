//! Deformation benchmarks (issue 3): ARAP precompute and iterations, the Laplacian-editing
//! drag update, and the k-harmonic solve, on icospheres of 10k, 41k and 164k vertices
//! with about 5% of the vertices as handles (two polar caps; the top one is dragged).
//!
//! `cargo bench --bench deform`; `SINEW_BENCH_LARGE=0` skips the 164k mesh.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sinew::geometry::glam::{DAffine3, DQuat, DVec3};
use sinew::geometry::{TriMesh, generate};
use sinew::solver::deform::arap::{ArapDeformer, ArapOptions};
use sinew::solver::deform::harmonic::HarmonicDeformer;
use sinew::solver::deform::laplacian::{LaplacianEditor, LaplacianOptions};

fn subdivisions() -> Vec<u32> {
    let large = std::env::var("SINEW_BENCH_LARGE").map_or(true, |v| v != "0");
    if large { vec![5, 6, 7] } else { vec![5, 6] }
}

/// The handle set: the caps `y > 0.95` (dragged) and `y < -0.95` (fixed), about 5% of
/// the vertices; returns the handles, their rest positions and the dragged entries.
fn caps(mesh: &TriMesh) -> (Vec<usize>, Vec<DVec3>, Vec<usize>) {
    let mut handles = Vec::new();
    let mut group = Vec::new();
    for (i, p) in mesh.positions().iter().enumerate() {
        if p.y > 0.95 {
            group.push(handles.len());
            handles.push(i);
        } else if p.y < -0.95 {
            handles.push(i);
        }
    }
    let rest = handles.iter().map(|&h| mesh.positions()[h]).collect();
    (handles, rest, group)
}

fn drag(frame: usize) -> DAffine3 {
    let t = frame as f64 * 0.01;
    DAffine3::from_rotation_translation(
        DQuat::from_rotation_z(0.5 * t.sin()),
        DVec3::new(0.3 * t.sin(), 0.2 * t.cos(), 0.0),
    )
}

fn moved_targets(rest: &[DVec3], group: &[usize], transform: &DAffine3) -> Vec<DVec3> {
    let mut targets = rest.to_vec();
    for &g in group {
        targets[g] = transform.transform_point3(rest[g]);
    }
    targets
}

fn bench_deform(c: &mut Criterion) {
    let meshes: Vec<TriMesh> = subdivisions()
        .into_iter()
        .map(|k| generate::icosphere(1.0, k).unwrap())
        .collect();
    for mesh in &meshes {
        let (handles, _, _) = caps(mesh);
        eprintln!(
            "mesh: {} vertices, {} handles ({:.1}%)",
            mesh.vertex_count(),
            handles.len(),
            100.0 * handles.len() as f64 / mesh.vertex_count() as f64
        );
    }

    let mut group = c.benchmark_group("arap_precompute");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    for mesh in &meshes {
        let (handles, _, _) = caps(mesh);
        group.bench_function(BenchmarkId::from_parameter(mesh.vertex_count()), |b| {
            b.iter(|| {
                ArapDeformer::new(black_box(mesh), &handles, &ArapOptions::default()).unwrap()
            })
        });
    }
    group.finish();

    // Warm-started solves of 1 and 11 iterations per sample. Each solve call also fits
    // the rotations once more at the end for the final energy, so the per-iteration
    // cost is the difference over ten: (t(11) - t(1)) / 10.
    let mut group = c.benchmark_group("arap_iterations");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(8));
    for mesh in &meshes {
        let (handles, rest, dragged) = caps(mesh);
        let mut arap = ArapDeformer::new(mesh, &handles, &ArapOptions::default()).unwrap();
        let mut x = mesh.positions().to_vec();
        let mut frame = 0;
        for iterations in [1usize, 11] {
            group.bench_function(
                BenchmarkId::new(format!("{iterations}"), mesh.vertex_count()),
                |b| {
                    b.iter(|| {
                        frame += 1;
                        let targets = moved_targets(&rest, &dragged, &drag(frame));
                        arap.solve(&targets, iterations, &mut x).unwrap()
                    })
                },
            );
        }
    }
    group.finish();

    // A drag frame of Laplacian editing (hard handles, cotangent weights): the general
    // re-solve with new handle positions, and the precomputed affine drag of the group.
    let mut group = c.benchmark_group("laplacian_drag");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(5));
    for mesh in &meshes {
        let (handles, rest, dragged) = caps(mesh);
        let mut editor =
            LaplacianEditor::new(mesh, &handles, &LaplacianOptions::default()).unwrap();
        let mut out = vec![DVec3::ZERO; mesh.vertex_count()];
        let n = mesh.vertex_count();
        let mut frame = 0;
        group.bench_function(BenchmarkId::new("resolve", n), |b| {
            b.iter(|| {
                frame += 1;
                let targets = moved_targets(&rest, &dragged, &drag(frame));
                editor.solve(&targets, &mut out).unwrap()
            })
        });
        let affine = editor.affine_drag(&dragged, &rest).unwrap();
        group.bench_function(BenchmarkId::new("affine_drag", n), |b| {
            b.iter(|| {
                frame += 1;
                affine.apply(&drag(frame), &mut out).unwrap()
            })
        });
    }
    group.finish();

    // libigl's min_quad_with_fixed solve with three right-hand sides is the harmonic
    // (k = 1) solve; biharmonic for comparison.
    let mut group = c.benchmark_group("harmonic_solve");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(5));
    for mesh in &meshes {
        let (handles, rest, dragged) = caps(mesh);
        let n = mesh.vertex_count();
        let mut out = vec![DVec3::ZERO; n];
        for k in [1u32, 2] {
            let mut deformer = HarmonicDeformer::new(mesh, k, &handles).unwrap();
            let mut frame = 0;
            group.bench_function(BenchmarkId::new(format!("k{k}"), n), |b| {
                b.iter(|| {
                    frame += 1;
                    let targets = moved_targets(&rest, &dragged, &drag(frame));
                    deformer.solve(&targets, &mut out).unwrap()
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_deform);
criterion_main!(benches);
