//! Bounded biharmonic weights (`rig::bounded_biharmonic_weights`, the whole computation:
//! boundary conditions, `Q = L M^-1 L`, the shared unbounded solve and every handle's
//! active set) on the generated meshes of `examples/23_bbw.rs`: the three-bone bent arm
//! of the libigl comparison and the 20-bone hand (7,211 vertices, 31,776 tets). libigl's
//! `bbw` on the same hand is timed by `tools/bbw-reference/run.sh timing`. The bent arm
//! also runs with the partition of unity as a constraint
//! (`PartitionOfUnity::Constrained`, `bbw/bent_arm_partition_of_unity`).
//!
//! `cargo bench --bench bbw`

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sinew::solver::rig::{BbwDomain, BbwOptions, PartitionOfUnity, bounded_biharmonic_weights};

#[path = "../examples/23_bbw.rs"]
#[allow(clippy::duplicate_mod)]
mod example;

fn bench_bbw(c: &mut Criterion) {
    let mut group = c.benchmark_group("bbw");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(100))
        .measurement_time(Duration::from_secs(5));
    let constrained = BbwOptions {
        partition_of_unity: PartitionOfUnity::Constrained,
        ..Default::default()
    };
    for (name, rig, options) in [
        (
            "bent_arm",
            example::bent_arm(example::ARM_CELL),
            BbwOptions::default(),
        ),
        (
            "bent_arm_partition_of_unity",
            example::bent_arm(example::ARM_CELL),
            constrained,
        ),
        (
            "hand_20_bones",
            example::hand(example::HAND_CELL),
            BbwOptions::default(),
        ),
    ] {
        let handles = rig.handles();
        let id = BenchmarkId::new(name, rig.mesh.vertex_count());
        group.bench_with_input(id, &rig, |b, rig| {
            b.iter(|| {
                black_box(
                    bounded_biharmonic_weights(
                        BbwDomain::Tetrahedra(&rig.mesh),
                        &handles,
                        &options,
                    )
                    .unwrap(),
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_bbw);
criterion_main!(benches);
