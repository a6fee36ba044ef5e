//! Motion benchmarks: forward kinematics of 10-, 100- and 1000-joint skeletons (binary
//! trees of rotated joints) into world matrices and into TRS transforms, and sampling a 60-joint
//! clip (rotation tracks on every joint, translation on the root, 30 keys a second for
//! 4 s, linear/slerp and Catmull-Rom) into a pose.
//!
//! `cargo bench --bench motion`

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sinew::geometry::clip::{Clip, Pose};
use sinew::geometry::curve::{Interpolation, Track};
use sinew::geometry::glam::{Mat4, Quat, Vec3};
use sinew::geometry::{Skeleton, Transform};

/// A tree of `n` joints: joint `i` hangs from joint `(i - 1) / 2` (every parent has two
/// children), 0.1 units along its rotated parent's y.
fn tree(n: usize) -> Skeleton {
    Skeleton::new(
        (0..n).map(|i| format!("joint{i}")).collect(),
        (0..n).map(|i| (i > 0).then(|| (i - 1) / 2)).collect(),
        (0..n)
            .map(|i| {
                Transform::from_translation_rotation(
                    Vec3::new(0.0, 0.1, 0.0),
                    Quat::from_rotation_z(0.1 * (i % 7) as f32),
                )
            })
            .collect(),
    )
    .expect("valid tree")
}

fn clip(joints: usize, interpolation: Interpolation) -> Clip {
    let keys = 120;
    let times: Vec<f32> = (0..keys).map(|k| k as f32 / 30.0).collect();
    let mut clip = Clip::new("bench", joints, 0);
    for j in 0..joints {
        let values: Vec<Quat> = times
            .iter()
            .map(|&t| {
                Quat::from_rotation_x((t * 3.0 + j as f32).sin())
                    * Quat::from_rotation_z(0.5 * (t * 2.0).cos())
            })
            .collect();
        let tracks = clip.joint_mut(j).expect("joint exists");
        tracks.rotation = Some(Track::new(times.clone(), values, interpolation).expect("track"));
        if j == 0 {
            let p: Vec<Vec3> = times.iter().map(|&t| Vec3::new(t, 1.0, 0.5 * t)).collect();
            tracks.translation = Some(Track::new(times.clone(), p, interpolation).expect("track"));
        }
    }
    clip
}

fn forward_kinematics(c: &mut Criterion) {
    let mut group = c.benchmark_group("forward_kinematics");
    for n in [10usize, 100, 1000] {
        let s = tree(n);
        let local = s.rest_local().to_vec();
        let mut world = vec![Mat4::IDENTITY; n];
        group.bench_with_input(BenchmarkId::new("mat4", n), &n, |b, _| {
            b.iter(|| {
                s.forward_kinematics(black_box(&local), &mut world)
                    .expect("sizes match");
                black_box(&world);
            })
        });
        let mut world_trs = vec![Transform::IDENTITY; n];
        group.bench_with_input(BenchmarkId::new("trs", n), &n, |b, _| {
            b.iter(|| {
                s.forward_kinematics_transforms(black_box(&local), &mut world_trs)
                    .expect("sizes match");
                black_box(&world_trs);
            })
        });
    }
    group.finish();
}

fn sample_clip(c: &mut Criterion) {
    let mut group = c.benchmark_group("sample_clip");
    let joints = 60;
    let s = tree(joints);
    for (name, interpolation) in [
        ("linear", Interpolation::Linear),
        ("catmull_rom", Interpolation::CatmullRom),
    ] {
        let clip = clip(joints, interpolation);
        let mut pose = Pose::rest(&s, 0);
        let mut t = 0.0f32;
        group.bench_with_input(BenchmarkId::new(name, joints), &joints, |b, _| {
            b.iter(|| {
                t = (t + 0.013) % 3.9;
                clip.sample(black_box(t), &mut pose).expect("sizes match");
                black_box(&pose);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, forward_kinematics, sample_clip);
criterion_main!(benches);
