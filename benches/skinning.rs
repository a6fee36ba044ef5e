//! Real-time CPU skinning throughput against the memory bandwidth of the same machine.
//!
//! For 100k, 1M and 10M vertices, 4 and 8 influences per vertex, a 64-bone palette and
//! 1 and 2 threads: linear blend skinning and dual quaternion skinning of positions
//! (vertices per second), and a STREAM-style triad `a = b + s c` over f32 arrays whose
//! total size equals the skinning working set (`12 + 12 + 8 * influences` bytes per
//! vertex: rest position in, skinned position out, u32 joint and f32 weight per slot),
//! with the same threads. `BENCHMARKS.md` divides the two.
//!
//! Two more groups give the other side of the roofline and the bind-time cost:
//! `skinning/fma_peak` runs independent chains of 256-bit fused multiply-adds on 1 and 2
//! threads (throughput in f32 multiply-adds per second: LBS with `k` influences needs at
//! least `12 k` per vertex, one per matrix entry and influence), and `skinning/bind`
//! times `Influences::from_raw`, which also builds the lane groups the SIMD kernels use.
//!
//! `skinning/cesium_man` skins a real character's influences: CesiumMan's 3273
//! vertices (from `$SINEW_TESTDATA/assets/gltf/CesiumMan.glb`; skipped, saying so, when
//! the variable is unset) repeated 300 times, about 1M vertices, under random rigid bone
//! transforms.
//!
//! `cargo bench --bench skinning` (all) or e.g. `cargo bench --bench skinning -- 1000000`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::{Mat4, Quat, Vec3};
use rayon::prelude::*;
use sinew::geometry::io::gltf_skin::RawInfluences;
use sinew::solver::rig::{BonePalette, Influences, dual_quaternion_skin, linear_blend_skin};

const BONES: usize = 64;
const SIZES: [usize; 3] = [100_000, 1_000_000, 10_000_000];

fn stream(seed: u64) -> impl FnMut() -> f32 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Rest positions and influences: each vertex's joints are neighbours in a chain of
/// bones (as on a real character) with random weights.
fn fixture(n: usize, width: usize) -> (Vec<Vec3>, Influences) {
    let mut rnd = stream(n as u64 + width as u64);
    let rest: Vec<Vec3> = (0..n).map(|_| Vec3::new(rnd(), rnd(), rnd())).collect();
    let mut joints = Vec::with_capacity(n * width);
    let mut weights = Vec::with_capacity(n * width);
    for v in 0..n {
        let base = (v * BONES / n).min(BONES - 1);
        let mut w: Vec<f32> = (0..width).map(|_| rnd() + 0.01).collect();
        let sum: f32 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= sum);
        for (k, x) in w.into_iter().enumerate() {
            joints.push(((base + k) % BONES) as u32);
            weights.push(x);
        }
    }
    let raw = RawInfluences {
        slots: width,
        joints,
        weights,
    };
    let (influences, _) = Influences::from_raw(&raw, BONES).expect("valid influences");
    (rest, influences)
}

fn palette() -> Vec<Mat4> {
    let mut rnd = stream(99);
    (0..BONES)
        .map(|_| {
            Mat4::from_rotation_translation(
                Quat::from_axis_angle(Vec3::new(rnd(), rnd(), rnd() + 0.1).normalize(), rnd()),
                Vec3::new(rnd(), rnd(), rnd()),
            )
        })
        .collect()
}

fn triad(a: &mut [f32], b: &[f32], c: &[f32], s: f32) {
    a.par_chunks_mut(1 << 16)
        .zip(b.par_chunks(1 << 16))
        .zip(c.par_chunks(1 << 16))
        .for_each(|((a, b), c)| {
            for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                *a = b + s * c;
            }
        });
}

/// `chains` independent multiply-add chains of eight lanes, `rounds` times.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn fma_chains(rounds: usize) -> f32 {
    use std::arch::x86_64::*;
    const CHAINS: usize = 12;
    let (m, a) = (_mm256_set1_ps(0.999_999), _mm256_set1_ps(1e-7));
    let mut acc = [_mm256_set1_ps(1.0); CHAINS];
    for _ in 0..rounds {
        for x in acc.iter_mut() {
            *x = _mm256_fmadd_ps(*x, m, a);
        }
    }
    let mut lanes = [0.0f32; 8];
    let sum = acc
        .iter()
        .fold(_mm256_setzero_ps(), |s, &x| _mm256_add_ps(s, x));
    // SAFETY: eight floats.
    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), sum) };
    lanes.iter().sum()
}

/// The machine's multiply-add throughput on 1 and 2 threads.
#[cfg(target_arch = "x86_64")]
fn fma_peak(c: &mut Criterion) {
    if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
        eprintln!("skinning/fma_peak skipped: the CPU has no AVX2/FMA");
        return;
    }
    let rounds = 1 << 20;
    let mut group = c.benchmark_group("skinning/fma_peak");
    group.sample_size(10);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        group.throughput(Throughput::Elements((rounds * 12 * 8 * threads) as u64));
        group.bench_function(format!("t{threads}"), |bench| {
            pool.install(|| {
                bench.iter(|| {
                    let sums: Vec<f32> = (0..threads)
                        .into_par_iter()
                        // SAFETY: AVX2 and FMA were detected above.
                        .map(|_| unsafe { fma_chains(black_box(rounds)) })
                        .collect();
                    black_box(sums)
                })
            })
        });
    }
    group.finish();
}

#[cfg(not(target_arch = "x86_64"))]
fn fma_peak(_: &mut Criterion) {}

/// Building the influences (repairs and lane groups) of 100k and 1M vertices.
fn bind(c: &mut Criterion) {
    let mut group = c.benchmark_group("skinning/bind");
    group.sample_size(10);
    for n in [100_000usize, 1_000_000] {
        let (_, influences) = fixture(n, 4);
        let raw = RawInfluences {
            slots: 4,
            joints: influences.joints().to_vec(),
            weights: influences.weights().to_vec(),
        };
        group.throughput(Throughput::Elements(n as u64));
        group.bench_function(format!("{n}/w4"), |bench| {
            bench.iter(|| black_box(Influences::from_raw(&raw, BONES).expect("valid")))
        });
    }
    group.finish();
}

/// `lbs/t{threads}` and `dqs/t{threads}` of one mesh in `group`, on `pool`.
fn lbs_and_dqs(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    pool: &rayon::ThreadPool,
    threads: usize,
    (rest, influences): (&[Vec3], &Influences),
    palette: &BonePalette,
    out: &mut [Vec3],
) {
    group.bench_function(BenchmarkId::new("lbs", format!("t{threads}")), |bench| {
        pool.install(|| {
            bench.iter(|| {
                linear_blend_skin(rest, influences, palette, out).unwrap();
                black_box(&out);
            })
        })
    });
    group.bench_function(BenchmarkId::new("dqs", format!("t{threads}")), |bench| {
        pool.install(|| {
            bench.iter(|| {
                dual_quaternion_skin(rest, influences, palette, out).unwrap();
                black_box(&out);
            })
        })
    });
}

/// LBS and DQS of CesiumMan's influences, repeated to about 1M vertices.
fn cesium_man(c: &mut Criterion) {
    let Some(root) = std::env::var_os("SINEW_TESTDATA") else {
        eprintln!("skinning/cesium_man skipped: SINEW_TESTDATA is not set");
        return;
    };
    let path = std::path::Path::new(&root).join("assets/gltf/CesiumMan.glb");
    let scene = sinew::geometry::io::gltf_skin::read(&path).expect("CesiumMan.glb");
    let primitive = scene
        .instances
        .iter()
        .flat_map(|i| &i.primitives)
        .find(|p| p.influences.is_some())
        .expect("a skinned primitive");
    let one = primitive.influences.as_ref().expect("influences");
    let copies = 300;
    let joints_used = one.joints.iter().copied().max().unwrap_or(0) as usize + 1;
    let raw = RawInfluences {
        slots: one.slots,
        joints: one.joints.repeat(copies),
        weights: one.weights.repeat(copies),
    };
    let (influences, _) = Influences::from_raw(&raw, joints_used).expect("valid influences");
    let rest: Vec<Vec3> = (0..copies)
        .flat_map(|k| {
            primitive
                .positions
                .iter()
                .map(move |p| *p + Vec3::X * k as f32)
        })
        .collect();
    let matrices: Vec<Mat4> = palette().into_iter().cycle().take(joints_used).collect();
    let mut palette = BonePalette::new(joints_used);
    palette.set_matrices(&matrices).expect("rigid palette");
    let mut out = vec![Vec3::ZERO; rest.len()];
    let mut group = c.benchmark_group("skinning/cesium_man");
    group.sample_size(10);
    group.throughput(Throughput::Elements(rest.len() as u64));
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        lbs_and_dqs(
            &mut group,
            &pool,
            threads,
            (&rest, &influences),
            &palette,
            &mut out,
        );
    }
    group.finish();
}

fn bench(c: &mut Criterion) {
    let matrices = palette();
    let mut palette = BonePalette::new(BONES);
    palette.set_matrices(&matrices).expect("rigid palette");
    for &n in &SIZES {
        for width in [4usize, 8] {
            let (rest, influences) = fixture(n, width);
            let mut out = vec![Vec3::ZERO; n];
            let bytes_per_vertex = 24 + 8 * width;
            let floats = n * bytes_per_vertex / 4 / 3;
            let (mut a, b, cc) = (
                vec![0.0f32; floats],
                vec![1.0f32; floats],
                vec![2.0f32; floats],
            );
            let mut group = c.benchmark_group(format!("skinning/{n}/w{width}"));
            group.sample_size(10);
            if n >= 10_000_000 {
                group.measurement_time(std::time::Duration::from_secs(4));
            }
            for threads in [1usize, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("thread pool");
                group.throughput(Throughput::Elements(n as u64));
                lbs_and_dqs(
                    &mut group,
                    &pool,
                    threads,
                    (&rest, &influences),
                    &palette,
                    &mut out,
                );
                group.throughput(Throughput::Bytes((floats * 12) as u64));
                group.bench_function(BenchmarkId::new("triad", format!("t{threads}")), |bench| {
                    pool.install(|| {
                        bench.iter(|| {
                            triad(&mut a, &b, &cc, 3.0);
                            black_box(&a);
                        })
                    })
                });
            }
            group.finish();
        }
    }
}

criterion_group!(benches, fma_peak, bind, cesium_man, bench);
criterion_main!(benches);
