//! The soft-tissue layer on CesiumMan's belly (`sinew_solver::motion::soft_tissue`).
//!
//! CesiumMan stands in a T-pose at rest, 1.51 m tall, facing +x, its arms along ±z; its
//! clip 0 is a 2 s walk in place. The region is a box over the front of the torso,
//! found from the rest-pose bounds: the band of heights 45% to 61% of the figure (the
//! belly, between the pelvis and the chest joints), from a little inside the torso's
//! front surface to a little in front of it, 80% of the torso's half width to each side.
//!
//! Frames are 1/60 s. For two damping rates (2 and 8 1/s) the walk plays for 1 s, then
//! the pose is held (the clip evaluated at the same time every frame) and:
//!
//! 1. the lag `max |d|` reaches `1e-6` of the region's size (its box diagonal) within
//!    the time the damping gives, `(2 / alpha) ln(A_0 / tol)` for an amplitude `A_0`
//!    at the start of the hold, and the drawn region is then the skinned surface to that
//!    tolerance (plus the f32 rounding of the drawn positions);
//! 2. the lag rises above a floor during the walk, and over the hold `ln E` falls with
//!    slope `-alpha` (mass-proportional damping takes every mode's energy as
//!    `exp(-alpha t)`; Newmark's average acceleration adds no numerical damping);
//! 3. no lattice tet inverts at any frame;
//! 4. bad parameters and mismatched counts are errors that say what is wrong;
//! 5. a frame of the layer (step and surface mapping) allocates nothing.

use sinew_testsupport::allocations;
sinew_testsupport::count_allocations!();

use glam::{DVec3, Vec3};
use sinew_solver::Error;
use sinew_solver::geometry::io::gltf_skin;
use sinew_solver::motion::soft_tissue::{
    LatticeDynamics, SoftRegion, SoftTissue, SoftTissueParams,
};
use sinew_solver::rig::{GltfCharacter, SkinningMethod};
use sinew_testsupport::testdata;

const FRAME: f64 = 1.0 / 60.0;
/// Frames of walking before the hold (1 s).
const WALK_FRAMES: usize = 60;

/// CesiumMan evaluated at its rest pose, or `None` (skipped) without the shared data.
fn cesium_man() -> Option<GltfCharacter> {
    let path = testdata::file("assets/gltf/CesiumMan.glb")?;
    let scene = gltf_skin::read(&path).unwrap();
    let mut character = GltfCharacter::new(scene).unwrap();
    character
        .evaluate(None, 0.0, SkinningMethod::Linear)
        .unwrap();
    Some(character)
}

/// The belly box (see the module documentation): center and half extents.
fn belly_box(rest: &[Vec3]) -> (DVec3, DVec3) {
    let (lo, hi) = rest.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let height = f64::from(hi.y - lo.y);
    let (y0, y1) = (
        f64::from(lo.y) + 0.47 * height,
        f64::from(lo.y) + 0.60 * height,
    );
    // The torso in that band: the vertices within 10% of the height of the mid plane
    // z = 0 (the arms of the T-pose are further out).
    let torso: Vec<DVec3> = rest
        .iter()
        .map(|p| p.as_dvec3())
        .filter(|p| p.y >= y0 && p.y <= y1 && p.z.abs() <= 0.1 * height)
        .collect();
    assert!(
        torso.len() >= 20,
        "{} torso vertices in the band",
        torso.len()
    );
    let (tlo, thi) = torso.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let depth = thi.x - tlo.x;
    let (x0, x1) = (thi.x - 0.3 * depth, thi.x + 0.2 * depth);
    let half_width = 0.55 * 0.5 * (thi.z - tlo.z);
    let center = DVec3::new(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (thi.z + tlo.z));
    let half = DVec3::new(0.5 * (x1 - x0), 0.5 * (y1 - y0), half_width);
    (center, half)
}

fn belly_region(character: &GltfCharacter) -> SoftRegion {
    let rest = &character.primitives()[0].positions;
    let (center, half) = belly_box(rest);
    SoftRegion::around(rest, center, half, [6, 10, 8]).unwrap()
}

fn params(damping: f64) -> SoftTissueParams {
    SoftTissueParams {
        damping,
        ..SoftTissueParams::default()
    }
}

/// What one walk-then-hold run measured, per frame from the first.
struct Run {
    lag: Vec<f64>,
    energy: Vec<f64>,
    min_volume_ratio: f64,
    /// The hold frame (counted from the hold's start) at which the lag reached the
    /// tolerance.
    settled: Option<usize>,
    /// `max |drawn - skinned|` over the embedded vertices at that frame (m).
    drawn_error: f64,
    /// `max |skinned|` of the embedded vertices (m), for the f32 rounding allowance.
    drawn_scale: f64,
    layer: SoftTissue,
}

fn walk_then_hold(
    character: &mut GltfCharacter,
    region: &SoftRegion,
    damping: f64,
    tol: f64,
    max_hold: usize,
) -> Run {
    character
        .evaluate(None, 0.0, SkinningMethod::Linear)
        .unwrap();
    let layer = SoftTissue::on_character(character, 0, region, &params(damping), FRAME).unwrap();
    let mut drawn = vec![Vec3::ZERO; character.primitives()[0].positions.len()];
    let embedded: Vec<usize> = layer.embedding().embedded_vertices().collect();
    let mut run = Run {
        lag: Vec::new(),
        energy: Vec::new(),
        min_volume_ratio: f64::INFINITY,
        settled: None,
        drawn_error: f64::INFINITY,
        drawn_scale: 0.0,
        layer,
    };
    for f in 0..WALK_FRAMES + max_hold {
        let t = (f.min(WALK_FRAMES) as f64 * FRAME) as f32;
        character
            .evaluate(Some(0), t, SkinningMethod::Linear)
            .unwrap();
        let report = run.layer.step_character(character).unwrap();
        run.lag.push(report.max_deviation);
        run.energy.push(report.energy);
        run.min_volume_ratio = run.min_volume_ratio.min(report.min_volume_ratio);
        if f > WALK_FRAMES && report.max_deviation <= tol {
            let skinned = &character.primitives()[0].positions;
            run.layer.apply_to_surface(skinned, &mut drawn).unwrap();
            run.drawn_error = skinned
                .iter()
                .zip(&drawn)
                .map(|(s, d)| f64::from((*s - *d).length()))
                .fold(0.0, f64::max);
            run.drawn_scale = embedded
                .iter()
                .map(|&v| f64::from(skinned[v].length()))
                .fold(0.0, f64::max);
            run.settled = Some(f - WALK_FRAMES);
            break;
        }
    }
    run
}

/// Least-squares slope of `y` against `x`.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    points.iter().map(|(x, y)| (x - mx) * (y - my)).sum::<f64>()
        / points.iter().map(|(x, _)| (x - mx).powi(2)).sum::<f64>()
}

/// Checks 1, 2 and 3 of the module documentation for damping rates 2 and 8 1/s.
#[test]
fn the_belly_lags_in_the_walk_and_settles_at_the_damping_rate() {
    let Some(mut character) = cesium_man() else {
        return;
    };
    let rest = character.primitives()[0].positions.clone();
    let (center, half) = belly_box(&rest);
    let region = belly_region(&character);
    let size = region.diagonal();
    let tol = 1e-6 * size;
    eprintln!(
        "belly box: center {center:.3}, half extents {half:.3} (m), diagonal {size:.3} m; \
         lattice {} vertices ({} free), {} tets",
        region.lattice().vertex_count(),
        region.free_count(),
        region.lattice().tet_count()
    );
    for damping in [2.0, 8.0] {
        // At most three times the time this damping needs from a 1 m lag.
        let max_hold = (3.0 * (2.0 / damping) * (1.0 / tol).ln() / FRAME) as usize;
        let run = walk_then_hold(&mut character, &region, damping, tol, max_hold);
        let dynamics = run.layer.dynamics();
        let h_omega = dynamics.substep_dt() * dynamics.frequency_bound();
        let walk_lag = run.lag[..=WALK_FRAMES].iter().copied().fold(0.0, f64::max);
        eprintln!(
            "alpha {damping}: {} skin vertices embedded, substep {:.2} ms, h omega_max <= {h_omega:.2}; \
             lag in the walk up to {:.2} mm ({:.1e} of the size), min volume ratio {:.4}",
            run.layer.embedding().embedded_count(),
            1e3 * dynamics.substep_dt(),
            1e3 * walk_lag,
            walk_lag / size,
            run.min_volume_ratio
        );
        // 2a. The walk makes the belly lag: measured 5.7 mm (2.3e-2 of the size) at
        // alpha = 2 and 5.0 mm at alpha = 8. The floor, 1e-3 of the size (0.25 mm), is
        // a twentieth of that: far above what rounding makes (a constant-velocity
        // motion lags by under 1e-12 m) and below the lag of any walk that bobs the
        // torso by centimetres at two steps a second (a few m/s^2 against the lattice's
        // omega_1^2 of about 2000 1/s^2: millimetres).
        assert!(
            walk_lag > 1e-3 * size,
            "alpha {damping}: lag {walk_lag} in the walk"
        );
        // 3. No tet inverts.
        assert!(
            run.min_volume_ratio > 0.0,
            "alpha {damping}: min volume ratio {}",
            run.min_volume_ratio
        );
        // 1. Settling. The amplitude at the start of the hold: the largest lag in its
        // first 0.3 s (more than one period of the slowest mode, about 0.2 s), whose
        // envelope then decays as exp(-alpha t / 2).
        let hold = &run.lag[WALK_FRAMES..];
        let amplitude = hold[..18].iter().copied().fold(0.0, f64::max);
        let predicted = (2.0 / damping) * (amplitude / tol).ln();
        let settled = run
            .settled
            .unwrap_or_else(|| panic!("alpha {damping}: not settled in {max_hold} frames"));
        let seconds = settled as f64 * FRAME;
        eprintln!(
            "alpha {damping}: hold amplitude {:.2} mm, settled to {tol:.2e} m in {seconds:.2} s \
             (predicted (2/alpha) ln(A0/tol) = {predicted:.2} s); drawn - skinned {:.2e} m",
            1e3 * amplitude,
            run.drawn_error
        );
        // Upper bound: the envelope, slowed by at most the factor 1 + h^2 omega_max^2 / 4
        // by which the trapezoidal rule under-resolves the damping of the fastest modes
        // (module documentation), plus 0.25 s (more than a period of the slowest mode)
        // for where on an oscillation the threshold is crossed. Lower bound, 0.75 of the
        // prediction: the lag that remains late is the slowest modes' share of A_0, so
        // settling comes earlier than the envelope of all of A_0 says (measured: 0.87 and
        // 0.94 of it), but a damping even 1.33 times too strong would settle sooner.
        let slowest = 1.0 + 0.25 * h_omega * h_omega;
        assert!(
            seconds <= slowest * predicted + 0.25 && seconds >= 0.75 * predicted,
            "alpha {damping}: settled in {seconds} s, predicted {predicted} s"
        );
        // The drawn region is the skinned surface: to the tolerance, plus half an f32
        // ulp of the coordinates for rounding `skinned + offset` to f32.
        let rounding = 0.5 * f64::from(f32::EPSILON) * run.drawn_scale.max(1.0);
        assert!(
            run.drawn_error <= tol + rounding,
            "alpha {damping}: drawn region {} from the skinned one",
            run.drawn_error
        );
        // 2b. Energy decay over the hold: from two frames after its start (when the
        // skin's acceleration is zero) to the settling frame.
        let fit: Vec<(f64, f64)> = run.energy[WALK_FRAMES + 2..]
            .iter()
            .enumerate()
            .map(|(k, e)| (k as f64 * FRAME, e.ln()))
            .collect();
        let rate = slope(&fit);
        let decades = (fit[0].1 - fit[fit.len() - 1].1) / std::f64::consts::LN_10;
        eprintln!(
            "alpha {damping}: ln E slope over the hold {rate:.3} 1/s against -alpha = {:.1} \
             ({:.1}%), over {:.2} s and {decades:.1} decades of energy",
            -damping,
            100.0 * (rate + damping) / damping,
            fit.len() as f64 * FRAME
        );
        // Tolerance 3%: the energy of a damped mode oscillates about its exp(-alpha t)
        // envelope with relative amplitude about alpha / (2 omega_1) (0.09 for alpha = 8
        // and omega_1 about 43 rad/s), which over a window of ten or more periods moves
        // the fitted slope by about 1%; the trapezoidal rule lowers the rate of the
        // slowest mode by the factor 1 / (1 + h^2 omega_1^2 / 4), about 0.8% here
        // (h omega_1 about 0.18). Measured: 1.1% and 1.3% below alpha.
        assert!(
            (rate + damping).abs() <= 0.03 * damping,
            "alpha {damping}: ln E slope {rate}"
        );
    }
}

/// Check 4: bad parameters and mismatched counts are errors naming the problem.
#[test]
fn bad_input_is_an_error_that_names_it() {
    let Some(character) = cesium_man() else {
        return;
    };
    let region = belly_region(&character);
    let base = SoftTissueParams::default();
    let bad = [
        (
            SoftTissueParams {
                shear_modulus: 0.0,
                ..base
            },
            "shear_modulus",
        ),
        (
            SoftTissueParams {
                density: -1000.0,
                ..base
            },
            "density",
        ),
        (
            SoftTissueParams {
                damping: f64::NAN,
                ..base
            },
            "damping",
        ),
        (
            SoftTissueParams {
                substeps: 0,
                ..base
            },
            "substeps",
        ),
        (
            SoftTissueParams {
                neighbors: 0,
                ..base
            },
            "neighbors",
        ),
    ];
    for (p, name) in bad {
        let error = SoftTissue::on_character(&character, 0, &region, &p, FRAME).unwrap_err();
        let message = error.to_string();
        eprintln!("{name}: {message}");
        assert!(
            matches!(error, Error::InvalidParameter { name: n, .. } if n == name),
            "{message}"
        );
        assert!(message.contains(name), "{message}");
    }
    let error = SoftTissue::on_character(&character, 0, &region, &base, -FRAME).unwrap_err();
    assert!(error.to_string().contains("frame_dt"), "{error}");
    let error = SoftTissue::on_character(&character, 7, &region, &base, FRAME).unwrap_err();
    assert!(error.to_string().contains("primitive 7"), "{error}");
    // A box that misses the body.
    let rest = &character.primitives()[0].positions;
    let error = SoftRegion::around(
        rest,
        DVec3::new(5.0, 0.0, 0.0),
        DVec3::splat(0.1),
        [4, 4, 4],
    )
    .unwrap_err();
    eprintln!("{error}");
    assert!(error.to_string().contains("holds none"), "{error}");

    // Wrong target count for the lattice, and a non-finite one.
    let mut dynamics = LatticeDynamics::new(&region, &base, FRAME).unwrap();
    let n = region.lattice().vertex_count();
    let error = dynamics
        .step(&region.lattice().positions()[..n - 3])
        .unwrap_err();
    eprintln!("{error}");
    assert!(
        matches!(error, Error::DimensionMismatch { expected, got, .. } if expected == n && got == n - 3)
    );
    assert!(error.to_string().contains("lattice targets"), "{error}");
    let mut targets = region.lattice().positions().to_vec();
    targets[1].x = f64::NAN;
    let error = dynamics.step(&targets).unwrap_err();
    assert!(
        matches!(error, Error::NonFinite { index: 1, .. }),
        "{error}"
    );

    // Wrong matrix count, wrong surface length.
    let mut layer = SoftTissue::on_character(&character, 0, &region, &base, FRAME).unwrap();
    let skin = layer.skin_index().unwrap();
    let matrices = character.skinning_matrices(skin).unwrap();
    let error = layer.step(&matrices[1..]).unwrap_err();
    eprintln!("{error}");
    assert!(error.to_string().contains("skinning matrices"), "{error}");
    let mut short = vec![Vec3::ZERO; 10];
    let error = layer.apply_to_surface(&rest[..10], &mut short).unwrap_err();
    eprintln!("{error}");
    assert!(error.to_string().contains("skinned positions"), "{error}");
    // The failed calls left the layer usable.
    layer.step(matrices).unwrap();
}

/// Check 5: once built, a frame of the layer allocates nothing.
#[test]
fn a_frame_of_the_layer_allocates_nothing() {
    let Some(mut character) = cesium_man() else {
        return;
    };
    let region = belly_region(&character);
    let mut layer = SoftTissue::on_character(&character, 0, &region, &params(4.0), FRAME).unwrap();
    let mut drawn = vec![Vec3::ZERO; character.primitives()[0].positions.len()];
    for f in 0..5 {
        character
            .evaluate(Some(0), f as f32 * FRAME as f32, SkinningMethod::Linear)
            .unwrap();
        layer.step_character(&character).unwrap();
    }
    character
        .evaluate(Some(0), 0.5, SkinningMethod::Linear)
        .unwrap();
    let count = allocations::allocations_during(|| {
        layer.step_character(&character).unwrap();
        layer
            .apply_to_surface(&character.primitives()[0].positions, &mut drawn)
            .unwrap();
    });
    assert_eq!(count, 0, "a frame allocated {count} times");
    // The counter counts: an allocation in the same kind of closure is seen.
    let seen = allocations::allocations_during(|| {
        std::hint::black_box(vec![0u8; 16]);
    });
    assert!(seen >= 1, "the counting allocator is not installed");
}
