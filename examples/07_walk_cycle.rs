//! A procedural walk: hip, knee and ankle angle curves drive a generated biped, the
//! pelvis moves at stride length over period, and two-bone IK plants each stance foot
//! (heel, then the whole sole, then the toe) while the curves shape the swing. Prints the
//! gait over one cycle and the checks that matter: how far planted points slide, how
//! high the swing foot clears the ground, and the IK residuals.
//!
//! `cargo run --release --example 07_walk_cycle [STRIDE_M] [CADENCE_STEPS_PER_MIN] [FOOT_LIFT_M]`

use sinew::geometry::Transform;
use sinew::geometry::glam::{DVec3, Vec3};
use sinew::solver::ik::walk::{Biped, BipedParams, FootContact, WalkCycle, WalkParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse::<f64>())
        .collect::<Result<_, _>>()?;
    let defaults = WalkParams::default();
    let params = WalkParams {
        stride_length: args.first().copied().unwrap_or(defaults.stride_length),
        cadence: args.get(1).copied().unwrap_or(defaults.cadence),
        foot_lift: args.get(2).copied().unwrap_or(defaults.foot_lift),
        ..defaults
    };
    let biped = Biped::new(BipedParams::default())?;
    let mut walk = WalkCycle::new(biped.clone(), params)?;
    let (low, high) = walk.pelvis_range();
    println!(
        "stride {:.2} m, cadence {:.0} steps/min: period {:.3} s, speed {:.3} m/s, pelvis {low:.3}..{high:.3} m, foot lift {:.3} m (+{:.3} m needed for clearance)",
        params.stride_length,
        params.cadence,
        walk.period(),
        walk.speed(),
        params.foot_lift,
        walk.base_lift()
    );
    println!(
        "foot pitch from the curves: {:.1} deg at heel strike, {:.1} deg at toe-off",
        walk.curve_pitch(0.0).to_degrees(),
        walk.curve_pitch(params.stance_fraction).to_degrees()
    );

    let skeleton = &biped.skeleton;
    let mut local = vec![Transform::IDENTITY; skeleton.joint_count()];
    let mut world = vec![Transform::IDENTITY; skeleton.joint_count()];
    let heel = Vec3::new(0.0, -biped.params.ankle_height as f32, 0.0);
    let per_cycle = 600;
    let dt = walk.period() / per_cycle as f64;
    println!(
        "\n  time   phase  contact   pelvis y  ankle (y, z)      toe y    knee   IK residual   | right contact"
    );
    // Planted points: the pivot (heel through heel strike and flat foot, then the toe)
    // and where it was when that pivot touched down.
    let mut anchor: [Option<(bool, DVec3)>; 2] = [None, None];
    let (mut slide, mut worst_ik, mut clearance) = (0.0f64, 0.0f64, f64::MAX);
    let mut peak = 0.0f64;
    for i in 0..=2 * per_cycle {
        let time = i as f64 * dt;
        let frame = walk.pose(time, &mut local)?;
        skeleton.forward_kinematics_transforms(&local, &mut world)?;
        for (leg, slot) in anchor.iter_mut().enumerate() {
            let joints = biped.legs[leg];
            let foot = frame.feet[leg];
            let ankle = world[joints.ankle];
            let heel_pos = (ankle.translation + ankle.rotation * heel).as_dvec3();
            let toe_pos = world[joints.toe].translation.as_dvec3();
            worst_ik = worst_ik.max(foot.status.residual());
            let pivot = match foot.contact {
                FootContact::Heel | FootContact::Flat => Some((false, heel_pos)),
                FootContact::Toe => Some((true, toe_pos)),
                FootContact::Swing => None,
            };
            match (pivot, *slot) {
                (Some((on_toe, p)), Some((was_toe, a))) if on_toe == was_toe => {
                    slide = slide.max((p - a).length());
                }
                (Some(pivot), _) => *slot = Some(pivot),
                (None, _) => {
                    *slot = None;
                    let u = (foot.phase - params.stance_fraction) / (1.0 - params.stance_fraction);
                    if (0.1..=0.9).contains(&u) {
                        clearance = clearance.min(heel_pos.y.min(toe_pos.y));
                    }
                    peak = peak.max(ankle.translation.y as f64 - biped.params.ankle_height);
                }
            }
        }
        if i % 50 == 0 && i <= per_cycle {
            let left = frame.feet[0];
            let a = world[biped.legs[0].ankle].translation;
            let knee = local[biped.legs[0].knee].rotation.to_axis_angle();
            println!(
                "  {time:.3}  {:.3}  {:<8}  {:.4}    ({:.3}, {:+.3})   {:+.4}  {:5.1}   {:.1e}      | {:?}",
                left.phase,
                format!("{:?}", left.contact),
                frame.pelvis.y,
                a.y,
                a.z - frame.pelvis.z as f32,
                world[biped.legs[0].toe].translation.y,
                knee.1.to_degrees() * knee.0.x.signum(),
                left.status.residual(),
                frame.feet[1].contact
            );
        }
    }
    println!("\nover two cycles (f32 forward kinematics of the skeleton):");
    println!("  largest slide of a planted heel or toe: {slide:.1e} m");
    println!(
        "  lowest heel or toe at mid-swing (u in [0.1, 0.9]): {clearance:.3} m above the ground"
    );
    println!("  highest swing ankle above its planted height: {peak:.3} m");
    println!("  largest two-bone IK residual: {worst_ik:.1e} m");
    Ok(())
}
