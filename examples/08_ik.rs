//! Inverse kinematics: analytic two-bone with a pole vector, CCD, FABRIK and damped least
//! squares (Levenberg-Marquardt) on the same chains, with the numbers that say whether
//! they work: residuals, iterations, the pole plane, limits, the residual trace of DLS
//! (never rising), stillness at an unreachable target, weighted effectors, and a chain
//! built from a skeleton whose own forward kinematics confirms the solve.
//!
//! `cargo run --release --example 08_ik`

use std::time::Instant;

use sinew::geometry::Transform;
use sinew::geometry::glam::{DQuat, DVec3, EulerRot};
use sinew::solver::ik::walk::{Biped, BipedParams};
use sinew::solver::ik::{
    CcdSolver, Chain, DlsParams, DlsSolver, Effector, FabrikSolver, Frame, IkParams, IkStatus,
    JointKind, JointSpec, Limit, Target, TwoBoneIk,
};

/// A small deterministic generator (SplitMix64) for repeatable targets.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        lo + (hi - lo) * ((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn status(s: &IkStatus) -> String {
    match s {
        IkStatus::Converged {
            iterations,
            residual,
        } => format!("converged   in {iterations:>3} it, residual {residual:.2e} m"),
        IkStatus::Unreachable {
            iterations,
            residual,
        } => format!("unreachable in {iterations:>3} it, residual {residual:.2e} m"),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    two_bone()?;
    iterative()?;
    dls_with_limits()?;
    weighted_effectors()?;
    from_skeleton()?;
    Ok(())
}

fn two_bone() -> Result<(), Box<dyn std::error::Error>> {
    println!("== two-bone IK (hip ball joint, knee hinge; thigh 0.45 m, shin 0.42 m)");
    let joints = vec![
        JointSpec::new("hip", None, DVec3::ZERO, JointKind::ball()),
        JointSpec::new(
            "knee",
            Some(0),
            DVec3::new(0.0, -0.45, 0.0),
            JointKind::hinge(DVec3::X),
        ),
    ];
    let tip = Effector {
        joint: 1,
        offset: DVec3::new(0.0, -0.42, 0.0),
    };
    let mut leg = Chain::new(
        Frame::new(DVec3::new(0.0, 1.0, 0.0), DQuat::IDENTITY),
        joints,
        vec![tip],
    )?;
    let ik = TwoBoneIk::new(&leg, 0, 1, 0, IkParams::default())?;
    let root = leg.joint_position(0);
    let pole = root + DVec3::new(0.0, -0.4, 1.0);
    let cases = [
        ("forward and down", DVec3::new(0.1, -0.7, 0.3)),
        (
            "near full extension",
            DVec3::new(0.0, -0.87 * (1.0 - 1e-12), 0.0),
        ),
        ("out of reach", DVec3::new(0.0, -1.2, 0.5)),
        ("at the root", DVec3::ZERO),
        ("on the pole axis", DVec3::new(0.0, -0.4, 1.0) * 0.6),
    ];
    for (name, offset) in cases {
        let target = root + offset;
        let s = ik.solve(&mut leg, target, pole)?;
        let knee = leg.joint_position(1);
        let normal = (target - root).cross(pole - root);
        let off_plane = if normal.length() > 1e-12 {
            (knee - root).dot(normal.normalize()).abs()
        } else {
            0.0
        };
        println!(
            "  {name:<20} {}  knee {:.3?} off the pole plane {off_plane:.1e} m",
            status(&s),
            knee - root
        );
    }
    Ok(())
}

fn ball_chain(n: usize, length: f64) -> Result<Chain, sinew::solver::Error> {
    let offsets: Vec<DVec3> = (0..n)
        .map(|i| {
            if i == 0 {
                DVec3::ZERO
            } else {
                DVec3::Y * length / n as f64
            }
        })
        .collect();
    Chain::serial(
        Frame::IDENTITY,
        &offsets,
        &vec![JointKind::ball(); n],
        DVec3::Y * length / n as f64,
    )
}

fn iterative() -> Result<(), Box<dyn std::error::Error>> {
    println!("\n== CCD, FABRIK and DLS on an 8-joint ball chain (1 m), 100 reachable targets");
    let reference = ball_chain(8, 1.0)?;
    let mut rng = Rng(1);
    let tol = 1e-4;
    let params = IkParams {
        tolerance: tol,
        max_iterations: 500,
    };
    let mut rows = [("CCD", 0usize, 0usize, 0.0f64, 0.0f64); 3];
    rows[1].0 = "FABRIK";
    rows[2].0 = "DLS";
    for _ in 0..100 {
        let mut t = reference.clone();
        let angles: Vec<f64> = (0..t.dof_count()).map(|_| rng.uniform(-1.0, 1.0)).collect();
        t.set_angles(&angles)?;
        let target = t.effector_position(0);
        for (k, row) in rows.iter_mut().enumerate() {
            let mut chain = reference.clone();
            let start = Instant::now();
            let s = match k {
                0 => CcdSolver::new(&chain, 0, params)?.solve(&mut chain, target)?,
                1 => FabrikSolver::new(&chain, 0, params)?.solve(&mut chain, target)?,
                _ => DlsSolver::new(
                    &chain,
                    DlsParams {
                        tolerance: tol,
                        max_iterations: 500,
                        ..DlsParams::default()
                    },
                )?
                .solve(&mut chain, &[Target::new(target)])?,
            };
            row.3 += start.elapsed().as_secs_f64() * 1e6;
            row.1 += usize::from(s.is_converged());
            row.2 = row.2.max(s.iterations());
            row.4 = row.4.max(s.residual());
        }
    }
    for (name, converged, worst, micros, residual) in rows {
        println!(
            "  {name:<7} {converged:>3}/100 within {tol:.0e} m, worst {worst:>3} iterations, worst residual {residual:.1e} m, mean {:.1} us per solve (cold)",
            micros / 100.0
        );
    }
    let mut chain = reference.clone();
    let far = DVec3::new(0.8, 1.1, 0.0);
    let s = FabrikSolver::new(&chain, 0, params)?.solve(&mut chain, far)?;
    println!(
        "  FABRIK, target 1.36 m away: {} (best possible {:.4} m)",
        status(&s),
        far.length() - 1.0
    );
    Ok(())
}

fn limited_chain() -> Result<Chain, sinew::solver::Error> {
    let n = 10;
    let offsets: Vec<DVec3> = (0..n)
        .map(|i| if i == 0 { DVec3::ZERO } else { DVec3::Y * 0.1 })
        .collect();
    let kinds: Vec<JointKind> = (0..n)
        .map(|i| {
            if i % 2 == 0 {
                JointKind::Ball {
                    order: EulerRot::XYZ,
                    limits: [
                        Limit::degrees(-50.0, 50.0).unwrap(),
                        Limit::degrees(-30.0, 30.0).unwrap(),
                        Limit::degrees(-40.0, 60.0).unwrap(),
                    ],
                }
            } else {
                JointKind::Hinge {
                    axis: DVec3::X,
                    limit: Limit::degrees(-10.0, 90.0).unwrap(),
                }
            }
        })
        .collect();
    Chain::serial(Frame::IDENTITY, &offsets, &kinds, DVec3::Y * 0.1)
}

fn dls_with_limits() -> Result<(), Box<dyn std::error::Error>> {
    println!("\n== DLS / Levenberg-Marquardt, 10 joints (5 ball, 5 hinge) with limits");
    let mut chain = limited_chain()?;
    let mut reference = chain.clone();
    let mut rng = Rng(7);
    let angles: Vec<f64> = reference
        .limits()
        .iter()
        .map(|l| rng.uniform(0.9 * l.min, 0.9 * l.max))
        .collect();
    reference.set_angles(&angles)?;
    let target = [Target::new(reference.effector_position(0))];
    let mut solver = DlsSolver::new(&chain, DlsParams::default())?;
    let mut trace = Vec::new();
    let s = solver.solve_with(&mut chain, &target, |step| trace.push(*step))?;
    println!("  reachable target: {}", status(&s));
    let shown: Vec<String> = trace
        .iter()
        .take(12)
        .map(|t| {
            format!(
                "{:.1e}{}",
                t.residual,
                if t.accepted { "" } else { "(rejected)" }
            )
        })
        .collect();
    println!("  residual per step: {}", shown.join(" "));
    let rising = trace
        .windows(2)
        .filter(|w| w[1].residual > w[0].residual)
        .count();
    let inside = chain
        .angles()
        .iter()
        .zip(chain.limits())
        .all(|(a, l)| l.contains(*a));
    println!("  steps where the residual rose: {rising}; all angles inside their limits: {inside}");

    let far = [Target::new(DVec3::new(0.6, 1.2, -0.9))];
    for (name, second_order) in [
        ("hybrid DLS / Newton (default)", true),
        ("plain DLS (second_order: false)", false),
    ] {
        let mut chain = limited_chain()?;
        let mut solver = DlsSolver::new(
            &chain,
            DlsParams {
                second_order,
                ..DlsParams::default()
            },
        )?;
        let first = solver.solve(&mut chain, &far)?;
        let before = chain.angles().to_vec();
        let second = solver.solve(&mut chain, &far)?;
        let moved = before
            .iter()
            .zip(chain.angles())
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        println!("  unreachable target, {name}:");
        println!("    frame 1: {}", status(&first));
        println!(
            "    frame 2: {}; largest angle change {moved:.1e} rad",
            status(&second)
        );
    }

    // A single iteration on a 20-joint chain, the figure the benchmark measures.
    let mut long = ball_chain(20, 1.0)?;
    let mut solver = DlsSolver::new(&long, DlsParams::default())?;
    let target = [Target::new(DVec3::new(0.3, 0.6, 0.2))];
    let start = Instant::now();
    let iterations = 2000;
    for _ in 0..iterations {
        solver.iterate(&mut long, &target)?;
    }
    println!(
        "  one DLS iteration, 20 ball joints (60 angles): {:.2} us (unoptimised timing; see benches/ik.rs)",
        start.elapsed().as_secs_f64() * 1e6 / iterations as f64
    );
    Ok(())
}

fn weighted_effectors() -> Result<(), Box<dyn std::error::Error>> {
    println!("\n== two effectors on one tip, targets a (weight 3) and b (weight 1)");
    let joints: Vec<JointSpec> = (0..6usize)
        .map(|i| {
            JointSpec::new(
                format!("j{i}"),
                i.checked_sub(1),
                if i == 0 { DVec3::ZERO } else { DVec3::Y * 0.15 },
                JointKind::ball(),
            )
        })
        .collect();
    let tip = Effector {
        joint: 5,
        offset: DVec3::Y * 0.15,
    };
    let mut chain = Chain::new(Frame::IDENTITY, joints, vec![tip, tip])?;
    let (a, b) = (DVec3::new(0.4, 0.3, 0.1), DVec3::new(0.0, 0.5, -0.3));
    let mut solver = DlsSolver::new(
        &chain,
        DlsParams {
            max_iterations: 300,
            ..DlsParams::default()
        },
    )?;
    let s = solver.solve(
        &mut chain,
        &[Target::weighted(a, 3.0), Target::weighted(b, 1.0)],
    )?;
    let mean = (3.0 * a + b) / 4.0;
    println!(
        "  {} (the targets conflict); tip {:.6?}, weighted mean {mean:.6?}, apart {:.1e} m",
        status(&s),
        chain.effector_position(0),
        (chain.effector_position(0) - mean).length()
    );
    Ok(())
}

fn from_skeleton() -> Result<(), Box<dyn std::error::Error>> {
    println!("\n== a chain from a skeleton: the generated biped's left leg, hip to ankle");
    let biped = Biped::new(BipedParams::default())?;
    let leg = biped.legs[0];
    let mut chain = Chain::from_skeleton(&biped.skeleton, leg.hip, leg.ankle, |j, _| {
        if j == leg.knee {
            JointKind::Hinge {
                axis: DVec3::X,
                limit: Limit::degrees(0.0, 150.0).unwrap(),
            }
        } else if j == leg.ankle {
            JointKind::Fixed
        } else {
            JointKind::ball()
        }
    })?;
    let target = chain.joint_position(0) + DVec3::new(0.05, -0.7, 0.3);
    let mut solver = DlsSolver::new(&chain, DlsParams::default())?;
    let s = solver.solve(&mut chain, &[Target::new(target)])?;
    let mut pose = biped.skeleton.rest_local().to_vec();
    chain.write_skeleton_pose(&biped.skeleton, &mut pose)?;
    let mut world = vec![Transform::IDENTITY; pose.len()];
    biped
        .skeleton
        .forward_kinematics_transforms(&pose, &mut world)?;
    let ankle = world[leg.ankle].translation.as_dvec3();
    println!(
        "  DLS {}; the skeleton's forward kinematics puts the ankle {:.1e} m from the target",
        status(&s),
        (ankle - target).length()
    );
    Ok(())
}
