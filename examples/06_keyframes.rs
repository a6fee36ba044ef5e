//! Keyframe curves side by side: step, linear, Catmull-Rom, cubic Hermite (glTF
//! CUBICSPLINE) and eased interpolation of the same keys; Penner's easing families;
//! rotations that take the short arc; a crossfade, an additive layer and root motion.
//!
//! `cargo run --release --example 06_keyframes`

use sinew::geometry::Skeleton;
use sinew::geometry::clip::{Clip, JointMask, Pose, crossfade, twist_y};
use sinew::geometry::curve::{
    EaseFamily, EaseMode, Easing, Extrapolation, Interpolation, Track, slerp,
};
use sinew::geometry::glam::{Quat, Vec3};
use sinew::geometry::transform::Transform;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let times = vec![0.0f32, 1.0, 2.0, 3.0];
    let values = vec![0.0f32, 1.0, 0.25, 1.0];
    let step = Track::new(times.clone(), values.clone(), Interpolation::Step)?;
    let linear = Track::new(times.clone(), values.clone(), Interpolation::Linear)?;
    let catmull = Track::new(times.clone(), values.clone(), Interpolation::CatmullRom)?;
    // Zero tangents: a smooth stop at every key (glTF CUBICSPLINE with a_k = b_k = 0).
    let hermite = Track::hermite(times.clone(), values.clone(), vec![0.0; 4], vec![0.0; 4])?;
    let eased = Track::new(
        times.clone(),
        values.clone(),
        Interpolation::Eased(Easing::Penner(EaseFamily::Back, EaseMode::Out)),
    )?;
    println!("keys at t = 0, 1, 2, 3 with values 0, 1, 0.25, 1\n");
    println!("   t    step  linear  catmull  hermite  back-out");
    for k in 0..=12 {
        let t = k as f32 * 0.25;
        println!(
            "{t:5.2} {:6.3} {:7.3} {:8.3} {:8.3} {:9.3}",
            step.sample(t),
            linear.sample(t),
            catmull.sample(t),
            hermite.sample(t),
            eased.sample(t)
        );
    }

    println!("\nPenner easings e(u) at u = 0.25, 0.5, 0.75 (In / Out / InOut)");
    use EaseFamily::*;
    for family in [
        Sine, Quad, Cubic, Quart, Quint, Expo, Circ, Back, Elastic, Bounce,
    ] {
        let row: Vec<String> = [EaseMode::In, EaseMode::Out, EaseMode::InOut]
            .iter()
            .map(|&m| {
                let e = Easing::Penner(family, m);
                format!(
                    "{:+.3} {:+.3} {:+.3}",
                    e.apply(0.25),
                    e.apply(0.5),
                    e.apply(0.75)
                )
            })
            .collect();
        println!("{:8} {}", format!("{family:?}"), row.join(" | "));
    }
    let css_ease = Easing::CubicBezier {
        x1: 0.25,
        y1: 0.1,
        x2: 0.25,
        y2: 1.0,
    };
    println!(
        "cubic-bezier(0.25, 0.1, 0.25, 1) at 0.5: {:.4}",
        css_ease.apply(0.5)
    );

    // Rotations: keys q and -q are the same orientation; the track stays put.
    let q = Quat::from_rotation_y(1.0);
    let rot = Track::new(vec![0.0, 1.0], vec![q, -q], Interpolation::Linear)?;
    println!(
        "\nkeys q, -q: angle from q at t = 0.5 is {:.2e} rad (short arc)",
        rot.sample(0.5).angle_between(q)
    );
    let a = Quat::IDENTITY;
    let b = Quat::from_rotation_z(2.0);
    println!(
        "slerp(I, Rz(2), u): angles {:?} rad (uniform rate, Shoemake 1985)",
        [0.25f32, 0.5, 0.75].map(|u| (slerp(a, b, u).angle_between(a) * 1e4).round() / 1e4)
    );
    let cyc = Track::new(vec![0.0, 1.0], vec![0.0f32, 2.0], Interpolation::Linear)?
        .with_extrapolation(Extrapolation::Cycle, Extrapolation::Linear);
    println!(
        "extrapolation: cycle before (t = -0.25) {:.2}, linear after (t = 1.5) {:.2}",
        cyc.sample(-0.25),
        cyc.sample(1.5)
    );

    // Clips on a two-joint arm: a wave and a bend, crossfaded, plus an additive nod.
    let arm = Skeleton::new(
        vec!["shoulder".into(), "elbow".into()],
        vec![None, Some(0)],
        vec![
            Transform::IDENTITY,
            Transform::from_translation(Vec3::X * 0.3),
        ],
    )?;
    let clip = |name: &str, angle: f32| -> Result<Clip, Box<dyn std::error::Error>> {
        let mut c = Clip::new(name, 2, 0);
        c.joint_mut(1)?.rotation = Some(Track::new(
            vec![0.0, 1.0],
            vec![Quat::IDENTITY, Quat::from_rotation_z(angle)],
            Interpolation::Linear,
        )?);
        Ok(c)
    };
    let wave = clip("wave", 1.2)?;
    let bend = clip("bend", -0.8)?;
    let rest = Pose::rest(&arm, 0);
    let (mut scratch, mut out) = (rest.clone(), rest.clone());
    println!("\ncrossfade wave -> bend at t = 1: elbow angle about z");
    for w in [0.0f32, 0.25, 0.5, 0.75, 1.0] {
        crossfade(
            (&wave, 1.0),
            (&bend, 1.0),
            w,
            None,
            &rest,
            &mut scratch,
            &mut out,
        )?;
        let (axis, angle) = out.local[1].rotation.to_axis_angle();
        println!("  w = {w:.2}: {:+.3} rad", angle * axis.z.signum());
    }
    let mut nod = rest.clone();
    nod.local[0].rotation = Quat::from_rotation_x(0.3);
    let mut delta = rest.clone();
    Pose::difference(&nod, &rest, &mut delta)?;
    let mut layered = out.clone();
    layered.add_layer(&delta, 0.5, Some(&JointMask::subtree(&arm, 0)))?;
    println!(
        "additive nod at half weight on the shoulder: {:.3} rad about x",
        layered.local[0].rotation.to_axis_angle().1
    );

    // Root motion: a root that walks 2 m forward while turning 0.5 rad.
    let mut walk = Clip::new("walk", 1, 0);
    let t: Vec<f32> = (0..5).map(|k| k as f32 * 0.25).collect();
    walk.joint_mut(0)?.translation = Some(Track::new(
        t.clone(),
        t.iter()
            .map(|&s| Vec3::new(0.2 * s, 1.0, 2.0 * s))
            .collect(),
        Interpolation::Linear,
    )?);
    walk.joint_mut(0)?.rotation = Some(Track::new(
        t.clone(),
        t.iter().map(|&s| Quat::from_rotation_y(0.5 * s)).collect(),
        Interpolation::Linear,
    )?);
    let motion = walk.extract_root_motion(0, &Transform::IDENTITY, true)?;
    let d = motion.delta(0.0, 1.0);
    let j = walk.joint(0).ok_or("no joint")?;
    println!(
        "\nroot motion over the clip: travel {:.3}, heading {:.3} rad; in-place root at t = 1: {:.3}, heading {:.3} rad",
        d.translation,
        twist_y(d.rotation).to_axis_angle().1,
        j.translation.as_ref().ok_or("no track")?.sample(1.0),
        twist_y(j.rotation.as_ref().ok_or("no track")?.sample(1.0))
            .to_axis_angle()
            .1
    );
    Ok(())
}
