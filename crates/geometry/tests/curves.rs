//! Keyframe tracks, easing, clips and blending against closed forms written out here.

use sinew_geometry::Skeleton;
use sinew_geometry::clip::{Clip, JointMask, Pose, crossfade, crossfade_weight, twist_y};
use sinew_geometry::curve::{
    EaseFamily, EaseMode, Easing, Extrapolation, Interpolation, Track, nlerp, slerp,
};
use sinew_geometry::glam::{Quat, Vec3};
use sinew_geometry::transform::Transform;

fn vec_track(interpolation: Interpolation) -> Track<Vec3> {
    Track::new(
        vec![0.0, 1.0, 3.0, 4.0],
        vec![
            Vec3::new(0.0, 1.0, 2.0),
            Vec3::new(1.0, -1.0, 0.5),
            Vec3::new(4.0, 0.0, 0.0),
            Vec3::new(2.0, 2.0, 2.0),
        ],
        interpolation,
    )
    .unwrap()
}

#[test]
fn step_holds_the_previous_key_and_linear_interpolates() {
    let step = vec_track(Interpolation::Step);
    let lin = vec_track(Interpolation::Linear);
    for (t, k) in [
        (0.0, 0),
        (0.99, 0),
        (1.0, 1),
        (2.9, 1),
        (3.0, 2),
        (3.5, 2),
        (4.0, 3),
    ] {
        assert_eq!(step.sample(t), step.values()[k], "t = {t}");
    }
    // Segment [1, 3]: t = 2.5 is u = 0.75.
    let expected = Vec3::new(1.0, -1.0, 0.5) * 0.25 + Vec3::new(4.0, 0.0, 0.0) * 0.75;
    assert!(lin.sample(2.5).abs_diff_eq(expected, 1e-6));
    // Keys are hit exactly.
    for (t, v) in lin.times().iter().zip(lin.values()) {
        assert_eq!(lin.sample(*t), *v);
    }
}

/// The glTF 2.0 Appendix C cubic Hermite spline, in f64.
fn hermite_f64(v0: f64, b0: f64, v1: f64, a1: f64, td: f64, u: f64) -> f64 {
    let (u2, u3) = (u * u, u * u * u);
    (2.0 * u3 - 3.0 * u2 + 1.0) * v0
        + td * (u3 - 2.0 * u2 + u) * b0
        + (-2.0 * u3 + 3.0 * u2) * v1
        + td * (u3 - u2) * a1
}

#[test]
fn cubic_spline_follows_the_gltf_hermite_formula() {
    let times = vec![0.5f32, 1.25, 3.0];
    // Triplets (a_k, v_k, b_k) per key, glTF order.
    let a = [0.3f32, -2.0, 1.0];
    let v = [1.0f32, 4.0, -1.0];
    let b = [0.7f32, 0.5, -3.0];
    let triplets: Vec<f32> = (0..3).flat_map(|k| [a[k], v[k], b[k]]).collect();
    let track = Track::cubic_spline(times.clone(), &triplets).unwrap();
    for k in 0..2 {
        let td = f64::from(times[k + 1] - times[k]);
        for u in [0.0, 0.1, 0.5, 0.77, 1.0] {
            let t = times[k] + (u as f32) * (times[k + 1] - times[k]);
            let uu = f64::from((t - times[k]) / (times[k + 1] - times[k]));
            let want = hermite_f64(
                v[k].into(),
                b[k].into(),
                v[k + 1].into(),
                a[k + 1].into(),
                td,
                uu,
            );
            let got = f64::from(track.sample(t));
            assert!((got - want).abs() < 1e-5, "k {k} u {u}: {got} vs {want}");
        }
    }
    // The same data through Track::hermite.
    let h = Track::hermite(times, v.to_vec(), a.to_vec(), b.to_vec()).unwrap();
    assert_eq!(h, track);
    assert!(Track::<f32>::cubic_spline(vec![0.0, 1.0], &[0.0; 5]).is_err());
}

#[test]
fn catmull_rom_matches_the_uniform_matrix_form_and_reproduces_quadratics() {
    let p = [0.0f32, 2.0, 1.0, 5.0, 3.0];
    let times: Vec<f32> = (0..5).map(|k| k as f32).collect();
    let track = Track::new(times, p.to_vec(), Interpolation::CatmullRom).unwrap();
    // Catmull and Rom (1974), uniform:
    // q(u) = 0.5 (2 P1 + (P2 - P0) u + (2 P0 - 5 P1 + 4 P2 - P3) u^2 + (3 P1 - P0 - 3 P2 + P3) u^3)
    for k in 1..3 {
        let (p0, p1, p2, p3) = (p[k - 1], p[k], p[k + 1], p[k + 2]);
        for u in [0.0f32, 0.3, 0.5, 0.9] {
            let want = 0.5
                * (2.0 * p1
                    + (p2 - p0) * u
                    + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * u * u
                    + (3.0 * p1 - p0 - 3.0 * p2 + p3) * u * u * u);
            let got = track.sample(k as f32 + u);
            assert!((got - want).abs() < 1e-5, "k {k} u {u}: {got} vs {want}");
        }
    }
    // Central differences are exact for quadratics, so interior segments are exact.
    let f = |t: f32| 0.5 * t * t - t + 2.0;
    let times: Vec<f32> = (0..6).map(|k| k as f32 * 0.5).collect();
    let q = Track::new(
        times.clone(),
        times.iter().map(|&t| f(t)).collect(),
        Interpolation::CatmullRom,
    )
    .unwrap();
    for t in [0.6f32, 1.1, 1.9] {
        assert!((q.sample(t) - f(t)).abs() < 1e-5, "t {t}");
    }
}

#[test]
fn bezier_tracks_are_bernstein_cubics() {
    // One segment with control values 1, 3, -2, 0 over [2, 4].
    let track = Track::bezier(
        vec![2.0, 4.0],
        vec![1.0f32, 0.0],
        vec![0.0, -2.0],
        vec![3.0, 0.0],
    )
    .unwrap();
    for u in [0.0f32, 0.2, 0.5, 0.8, 1.0] {
        let r = 1.0 - u;
        let want =
            r * r * r * 1.0 + 3.0 * r * r * u * 3.0 + 3.0 * r * u * u * -2.0 + u * u * u * 0.0;
        let got = track.sample(2.0 + 2.0 * u);
        assert!((got - want).abs() < 1e-5, "u {u}: {got} vs {want}");
    }
}

#[test]
fn easings_match_penners_closed_forms() {
    use EaseFamily::*;
    use EaseMode::*;
    let (c1, c3) = (1.70158f32, 2.70158f32);
    let bounce = |x: f32| {
        let (n, d) = (7.5625f32, 2.75f32);
        if x < 1.0 / d {
            n * x * x
        } else if x < 2.0 / d {
            n * (x - 1.5 / d).powi(2) + 0.75
        } else if x < 2.5 / d {
            n * (x - 2.25 / d).powi(2) + 0.9375
        } else {
            n * (x - 2.625 / d).powi(2) + 0.984375
        }
    };
    let pi = std::f32::consts::PI;
    // Penner's Out and InOut forms written directly (not derived from the In forms).
    type Reference = Box<dyn Fn(f32) -> f32>;
    let cases: Vec<(Easing, Reference)> = vec![
        (
            Easing::Penner(Quad, Out),
            Box::new(|x| 1.0 - (1.0 - x) * (1.0 - x)),
        ),
        (
            Easing::Penner(Cubic, InOut),
            Box::new(|x| {
                if x < 0.5 {
                    4.0 * x * x * x
                } else {
                    1.0 - (-2.0 * x + 2.0).powi(3) / 2.0
                }
            }),
        ),
        (Easing::Penner(Quart, In), Box::new(|x| x.powi(4))),
        (
            Easing::Penner(Quint, Out),
            Box::new(|x| 1.0 - (1.0 - x).powi(5)),
        ),
        (
            Easing::Penner(Sine, InOut),
            Box::new(move |x| -((pi * x).cos() - 1.0) / 2.0),
        ),
        (
            Easing::Penner(Sine, Out),
            Box::new(move |x| (x * pi / 2.0).sin()),
        ),
        (
            Easing::Penner(Expo, Out),
            Box::new(|x| {
                if x >= 1.0 {
                    1.0
                } else {
                    1.0 - (-10.0 * x).exp2()
                }
            }),
        ),
        (
            Easing::Penner(Circ, Out),
            Box::new(|x| (1.0 - (x - 1.0).powi(2)).sqrt()),
        ),
        (
            Easing::Penner(Back, Out),
            Box::new(move |x| 1.0 + c3 * (x - 1.0).powi(3) + c1 * (x - 1.0).powi(2)),
        ),
        (
            Easing::Penner(Back, In),
            Box::new(move |x| c3 * x * x * x - c1 * x * x),
        ),
        (
            Easing::Penner(Elastic, Out),
            Box::new(move |x| {
                if x <= 0.0 {
                    0.0
                } else if x >= 1.0 {
                    1.0
                } else {
                    (-10.0 * x).exp2() * ((10.0 * x - 0.75) * (2.0 * pi / 3.0)).sin() + 1.0
                }
            }),
        ),
        (Easing::Penner(Bounce, Out), Box::new(bounce)),
        (
            Easing::Penner(Bounce, In),
            Box::new(move |x| 1.0 - bounce(1.0 - x)),
        ),
        (
            Easing::Penner(Quad, InOut),
            Box::new(|x| {
                if x < 0.5 {
                    2.0 * x * x
                } else {
                    1.0 - (-2.0 * x + 2.0).powi(2) / 2.0
                }
            }),
        ),
    ];
    for (easing, f) in &cases {
        for k in 0..=20 {
            let x = k as f32 / 20.0;
            let (got, want) = (easing.apply(x), f(x));
            assert!(
                (got - want).abs() < 2e-6,
                "{easing:?} at {x}: {got} vs {want}"
            );
        }
    }
    // Known values: bounce-out at 1/2 is 0.765625; back-in dips below 0.
    assert!((Easing::Penner(Bounce, Out).apply(0.5) - 0.765625).abs() < 1e-6);
    assert!(Easing::Penner(Back, In).apply(0.3) < 0.0);
    // Every family and mode starts at 0 and ends at 1.
    for family in [
        Sine, Quad, Cubic, Quart, Quint, Expo, Circ, Back, Elastic, Bounce,
    ] {
        for mode in [In, Out, InOut] {
            let e = Easing::Penner(family, mode);
            assert!(
                e.apply(0.0).abs() < 1e-6 && (e.apply(1.0) - 1.0).abs() < 1e-6,
                "{e:?}"
            );
        }
    }
}

#[test]
fn cubic_bezier_timing_inverts_x_and_eased_tracks_use_it() {
    let (x1, y1, x2, y2) = (0.25f64, 0.1, 0.25, 1.0); // the CSS `ease` curve
    let e = Easing::CubicBezier {
        x1: x1 as f32,
        y1: y1 as f32,
        x2: x2 as f32,
        y2: y2 as f32,
    };
    let bez = |p1: f64, p2: f64, s: f64| {
        3.0 * (1.0 - s).powi(2) * s * p1 + 3.0 * (1.0 - s) * s * s * p2 + s.powi(3)
    };
    for k in 0..=10 {
        let s = k as f64 / 10.0;
        let (x, y) = (bez(x1, x2, s), bez(y1, y2, s));
        assert!((f64::from(e.apply(x as f32)) - y).abs() < 1e-5, "s {s}");
    }
    let eased = Track::new(
        vec![0.0, 2.0],
        vec![0.0f32, 10.0],
        Interpolation::Eased(Easing::Penner(EaseFamily::Quad, EaseMode::In)),
    )
    .unwrap();
    assert!((eased.sample(1.0) - 2.5).abs() < 1e-6);
}

#[test]
fn slerp_has_constant_angular_rate_and_takes_the_short_arc() {
    let a = Quat::from_rotation_y(0.2);
    let b = Quat::from_axis_angle(Vec3::new(1.0, 1.0, 0.0).normalize(), 1.9);
    let theta = a.angle_between(b);
    for u in [0.1f32, 0.35, 0.5, 0.9] {
        let q = slerp(a, b, u);
        assert!((a.angle_between(q) - u * theta).abs() < 1e-5);
        assert!((q.angle_between(b) - (1.0 - u) * theta).abs() < 1e-5);
        // -b is the same rotation: same result (short arc).
        assert!(slerp(a, -b, u).dot(q).abs() > 1.0 - 1e-6);
        assert!(nlerp(a, -b, u).dot(nlerp(a, b, u)).abs() > 1.0 - 1e-6);
    }
}

#[test]
fn rotation_tracks_take_the_short_arc_for_every_interpolation() {
    let q = Quat::from_rotation_x(1.0);
    let r = Quat::from_rotation_x(1.4);
    for interpolation in [
        Interpolation::Linear,
        Interpolation::CatmullRom,
        Interpolation::Eased(Easing::Penner(EaseFamily::Cubic, EaseMode::InOut)),
    ] {
        // q then -q: the same rotation throughout.
        let same = Track::new(vec![0.0, 1.0, 2.0], vec![q, -q, q], interpolation).unwrap();
        for t in [0.0, 0.3, 0.5, 1.2, 2.0] {
            assert!(
                same.sample(t).dot(q).abs() > 1.0 - 1e-6,
                "{interpolation:?} t {t}"
            );
        }
        // q then -r samples as q then r.
        let flipped = Track::new(vec![0.0, 1.0], vec![q, -r], interpolation).unwrap();
        let plain = Track::new(vec![0.0, 1.0], vec![q, r], interpolation).unwrap();
        for t in [0.25, 0.5, 0.75] {
            let (x, y) = (flipped.sample(t), plain.sample(t));
            assert!(x.dot(y).abs() > 1.0 - 1e-6, "{interpolation:?} t {t}");
            // And stays between the keys: angle to q at most the key angle.
            assert!(q.angle_between(x) <= 0.4 + 1e-5);
        }
    }
    // Cubic q, -q with zero tangents: normalised cubic, still q (no pass through zero).
    let z = Quat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    let cubic = Track::hermite(vec![0.0, 1.0], vec![q, -q], vec![z, z], vec![z, z]).unwrap();
    assert!(cubic.sample(0.5).dot(q).abs() > 1.0 - 1e-6);
}

#[test]
fn extrapolation_modes() {
    let lin = vec_track(Interpolation::Linear)
        .with_extrapolation(Extrapolation::Linear, Extrapolation::Linear);
    // After the end: the last segment's slope ((2,2,2) - (4,0,0)) / 1.
    let slope = Vec3::new(-2.0, 2.0, 2.0);
    assert!(
        lin.sample(5.5)
            .abs_diff_eq(Vec3::new(2.0, 2.0, 2.0) + slope * 1.5, 1e-5)
    );
    // Before the start: the first segment's slope.
    let first = Vec3::new(1.0, -2.0, -1.5);
    assert!(
        lin.sample(-0.5)
            .abs_diff_eq(Vec3::new(0.0, 1.0, 2.0) - first * 0.5, 1e-5)
    );
    let constant = vec_track(Interpolation::Linear);
    assert_eq!(constant.sample(-3.0), constant.values()[0]);
    assert_eq!(constant.sample(9.0), constant.values()[3]);
    let cycle = vec_track(Interpolation::CatmullRom)
        .with_extrapolation(Extrapolation::Cycle, Extrapolation::Cycle);
    for t in [0.3f32, 1.7, 3.2] {
        assert!(cycle.sample(t + 4.0).abs_diff_eq(cycle.sample(t), 1e-5));
        assert!(cycle.sample(t - 8.0).abs_diff_eq(cycle.sample(t), 1e-5));
    }
    // A cubic track extrapolates linearly along its end tangent.
    let h = Track::hermite(
        vec![0.0, 1.0],
        vec![0.0f32, 1.0],
        vec![0.0, 3.0],
        vec![0.0, 3.0],
    )
    .unwrap()
    .with_extrapolation(Extrapolation::Constant, Extrapolation::Linear);
    assert!((h.sample(1.5) - 2.5).abs() < 1e-6);
    // Rotations continue at the end segment's rate about the same axis.
    let rot = Track::new(
        vec![0.0, 1.0],
        vec![Quat::IDENTITY, Quat::from_rotation_z(0.5)],
        Interpolation::Linear,
    )
    .unwrap()
    .with_extrapolation(Extrapolation::Linear, Extrapolation::Linear);
    assert!(rot.sample(2.0).dot(Quat::from_rotation_z(1.0)).abs() > 1.0 - 1e-6);
    assert!(rot.sample(-1.0).dot(Quat::from_rotation_z(-0.5)).abs() > 1.0 - 1e-6);
}

#[test]
fn invalid_tracks_are_rejected() {
    assert!(Track::new(vec![], Vec::<f32>::new(), Interpolation::Linear).is_err());
    assert!(Track::new(vec![0.0, 0.0], vec![1.0f32, 2.0], Interpolation::Linear).is_err());
    assert!(Track::new(vec![0.0, 1.0], vec![1.0f32], Interpolation::Linear).is_err());
    assert!(
        Track::new(
            vec![0.0, f32::NAN],
            vec![1.0f32, 2.0],
            Interpolation::Linear
        )
        .is_err()
    );
    assert!(
        Track::new(
            vec![0.0],
            vec![Quat::from_xyzw(0.0, 0.0, 0.0, 0.0)],
            Interpolation::Linear
        )
        .is_err()
    );
    assert!(Track::new(vec![0.0], vec![1.0f32], Interpolation::CubicHermite).is_err());
}

/// A three-joint chain along +x with unit bones.
fn chain() -> Skeleton {
    Skeleton::new(
        vec!["root".into(), "mid".into(), "tip".into()],
        vec![None, Some(0), Some(1)],
        vec![
            Transform::IDENTITY,
            Transform::from_translation(Vec3::X),
            Transform::from_translation(Vec3::X),
        ],
    )
    .unwrap()
}

fn rotation_clip(angle: f32) -> Clip {
    let mut clip = Clip::new("bend", 3, 1);
    clip.joint_mut(1).unwrap().rotation = Some(
        Track::new(
            vec![0.0, 1.0],
            vec![Quat::IDENTITY, Quat::from_rotation_z(angle)],
            Interpolation::Linear,
        )
        .unwrap(),
    );
    clip.set_weight(
        0,
        Track::new(vec![0.0, 1.0], vec![0.0, 1.0], Interpolation::Linear).unwrap(),
    )
    .unwrap();
    clip
}

#[test]
fn clips_sample_into_poses_and_blend() {
    let s = chain();
    let a = rotation_clip(1.0);
    let b = rotation_clip(-1.0);
    let rest = Pose::rest(&s, 1);
    let mut pose = rest.clone();
    a.sample(0.5, &mut pose).unwrap();
    assert!(
        pose.local[1]
            .rotation
            .abs_diff_eq(Quat::from_rotation_z(0.5), 1e-6)
    );
    assert_eq!(
        pose.local[0], rest.local[0],
        "untracked joints keep the pose"
    );
    assert!((pose.weights[0] - 0.5).abs() < 1e-6);
    assert_eq!(a.duration(), 1.0);

    let mut scratch = rest.clone();
    let mut out = rest.clone();
    for w in [0.0f32, 0.25, 1.0] {
        crossfade((&a, 1.0), (&b, 1.0), w, None, &rest, &mut scratch, &mut out).unwrap();
        // slerp between +1 and -1 rad about z: angle 1 - 2w.
        let want = Quat::from_rotation_z(1.0 - 2.0 * w);
        assert!(out.local[1].rotation.abs_diff_eq(want, 1e-5), "w {w}");
    }
    // A mask that excludes the bent joint keeps clip a there.
    let mask = JointMask::subtree(&s, 2);
    crossfade(
        (&a, 1.0),
        (&b, 1.0),
        1.0,
        Some(&mask),
        &rest,
        &mut scratch,
        &mut out,
    )
    .unwrap();
    assert!(
        out.local[1]
            .rotation
            .abs_diff_eq(Quat::from_rotation_z(1.0), 1e-6)
    );
    assert!(JointMask::new(vec![0.0, 2.0, 0.0]).is_err());
    assert!((crossfade_weight(1.5, 1.0, 1.0, Easing::Linear) - 0.5).abs() < 1e-6);
    assert_eq!(crossfade_weight(0.0, 1.0, 1.0, Easing::Linear), 0.0);
}

#[test]
fn additive_layers_add_differences() {
    let s = chain();
    let rest = Pose::rest(&s, 1);
    let mut target = rest.clone();
    target.local[1].rotation = Quat::from_rotation_y(0.6);
    target.local[2].translation = Vec3::new(1.0, 0.5, 0.0);
    target.weights[0] = 0.3;
    let mut delta = rest.clone();
    Pose::difference(&target, &rest, &mut delta).unwrap();
    // Full weight on the reference gives the target back.
    let mut p = rest.clone();
    p.add_layer(&delta, 1.0, None).unwrap();
    for (x, y) in p.local.iter().zip(&target.local) {
        assert!(x.translation.abs_diff_eq(y.translation, 1e-6));
        assert!(x.rotation.dot(y.rotation).abs() > 1.0 - 1e-6);
    }
    assert!((p.weights[0] - 0.3).abs() < 1e-6);
    // Half weight: half the angle, half the offset, on top of another base.
    let mut base = rest.clone();
    base.local[1].rotation = Quat::from_rotation_x(0.4);
    base.add_layer(&delta, 0.5, None).unwrap();
    let want = Quat::from_rotation_x(0.4) * Quat::from_rotation_y(0.3);
    assert!(base.local[1].rotation.dot(want).abs() > 1.0 - 1e-6);
    assert!(
        base.local[2]
            .translation
            .abs_diff_eq(Vec3::new(1.0, 0.25, 0.0), 1e-6)
    );
    // Masked out: unchanged.
    let mut masked = rest.clone();
    masked
        .add_layer(&delta, 1.0, Some(&JointMask::uniform(3, 0.0)))
        .unwrap();
    assert_eq!(masked.local, rest.local);
}

#[test]
fn root_motion_extraction_keeps_the_motion() {
    // A root walking along a curve while turning about Y and bobbing up and down.
    let times: Vec<f32> = (0..8).map(|k| k as f32 * 0.25).collect();
    let positions: Vec<Vec3> = times
        .iter()
        .map(|&t| {
            Vec3::new(
                2.0 + t.sin() * 3.0,
                1.0 + 0.1 * (6.0 * t).sin(),
                -1.0 + 2.0 * t,
            )
        })
        .collect();
    let rotations: Vec<Quat> = times
        .iter()
        .map(|&t| Quat::from_rotation_y(0.7 * t) * Quat::from_rotation_x(0.2 * (3.0 * t).sin()))
        .collect();
    let mut clip = Clip::new("walk", 1, 0);
    {
        let j = clip.joint_mut(0).unwrap();
        j.translation =
            Some(Track::new(times.clone(), positions.clone(), Interpolation::Linear).unwrap());
        j.rotation =
            Some(Track::new(times.clone(), rotations.clone(), Interpolation::Linear).unwrap());
    }
    let motion = clip
        .extract_root_motion(0, &Transform::IDENTITY, true)
        .unwrap();
    let j = clip.joint(0).unwrap();
    for (k, &t) in times.iter().enumerate() {
        let p = j.translation.as_ref().unwrap().sample(t);
        let r = j.rotation.as_ref().unwrap().sample(t);
        // In place: x and z stay at the first key; no heading left.
        assert!((p.x - positions[0].x).abs() < 1e-6 && (p.z - positions[0].z).abs() < 1e-6);
        assert!((p.y - positions[k].y).abs() < 1e-6);
        assert!(
            twist_y(r).angle_between(twist_y(rotations[0])) < 1e-4,
            "key {k}"
        );
        // M(t) * in_place(t) is the original root transform.
        let back = motion.transform(t) * Transform::from_translation_rotation(p, r);
        assert!(back.translation.abs_diff_eq(positions[k], 1e-5), "key {k}");
        assert!(
            back.rotation.dot(rotations[k]).abs() > 1.0 - 1e-6,
            "key {k}"
        );
    }
    // The travel between two times, in the frame of the first.
    let d = motion.delta(0.25, 1.0);
    let direct = motion.transform(0.25).inverse() * motion.transform(1.0);
    assert!(d.to_mat4().abs_diff_eq(direct.to_mat4(), 1e-6));
}
