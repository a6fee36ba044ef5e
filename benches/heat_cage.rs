//! Heat-method geodesics and mean value coordinates: `HeatGeodesic::new` (operators plus
//! the factorizations of the heat and Poisson systems) and one `distance` solve on
//! icospheres of 10,242 and 40,962 vertices; the dense MVC weights of 10,242 points
//! inside a 482-vertex (960-triangle) UV-sphere cage; harmonic coordinates (Joshi et al.
//! 2007) of the same points in the same cage on grids of 24 and 32 cells (the grid, one
//! factorization, 482 solves, interpolation), and the per-frame deformation of each.
//!
//! `cargo bench --bench heat_cage`

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sinew::geometry::generate;
use sinew::solver::deform::cage::{HarmonicCage, HarmonicCageOptions, MeanValueCage};
use sinew::solver::deform::heat::HeatGeodesic;

fn bench_heat(c: &mut Criterion) {
    let mut group = c.benchmark_group("heat_geodesic");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    for k in [5, 6] {
        let mesh = generate::icosphere(1.0, k).unwrap();
        let n = mesh.vertex_count();
        group.bench_with_input(BenchmarkId::new("precompute", n), &mesh, |b, m| {
            b.iter(|| black_box(HeatGeodesic::new(m, None).unwrap()))
        });
        let mut heat = HeatGeodesic::new(&mesh, None).unwrap();
        let mut d = vec![0.0; n];
        group.bench_function(BenchmarkId::new("distance", n), |b| {
            b.iter(|| {
                heat.distance(black_box(&[0]), &mut d).unwrap();
                black_box(d[n - 1])
            })
        });
    }
    group.finish();
}

fn bench_mvc(c: &mut Criterion) {
    let mut group = c.benchmark_group("mean_value_coordinates");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10));
    let cage = generate::uv_sphere(1.0, 32, 16).unwrap();
    let points: Vec<_> = generate::icosphere(0.8, 5)
        .unwrap()
        .positions()
        .iter()
        .enumerate()
        .map(|(i, &p)| p * (0.2 + 0.8 * ((i * 7919) % 1000) as f64 / 1000.0))
        .collect();
    let id = format!("{}pts_{}cage", points.len(), cage.vertex_count());
    group.bench_function(BenchmarkId::new("weights", id), |b| {
        b.iter(|| black_box(MeanValueCage::new(&cage, &points).unwrap()))
    });
    let mvc = MeanValueCage::new(&cage, &points).unwrap();
    let mut out = vec![Default::default(); points.len()];
    group.bench_function("deform", |b| {
        b.iter(|| mvc.deform(black_box(cage.positions()), &mut out).unwrap())
    });
    group.finish();
}

fn bench_harmonic(c: &mut Criterion) {
    let mut group = c.benchmark_group("harmonic_coordinates");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    let cage = generate::uv_sphere(1.0, 32, 16).unwrap();
    let points: Vec<_> = generate::icosphere(0.8, 5)
        .unwrap()
        .positions()
        .iter()
        .enumerate()
        .map(|(i, &p)| p * (0.2 + 0.8 * ((i * 7919) % 1000) as f64 / 1000.0))
        .collect();
    for resolution in [24, 32] {
        let options = HarmonicCageOptions {
            resolution,
            ..HarmonicCageOptions::default()
        };
        let id = format!(
            "{}pts_{}cage_res{resolution}",
            points.len(),
            cage.vertex_count()
        );
        group.bench_function(BenchmarkId::new("precompute", &id), |b| {
            b.iter(|| black_box(HarmonicCage::new(&cage, &points, &options).unwrap()))
        });
        let hc = HarmonicCage::new(&cage, &points, &options).unwrap();
        let mut out = vec![Default::default(); points.len()];
        group.bench_function(BenchmarkId::new("deform", &id), |b| {
            b.iter(|| hc.deform(black_box(cage.positions()), &mut out).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench_heat, bench_mvc, bench_harmonic);
criterion_main!(benches);
