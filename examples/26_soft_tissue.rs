//! A soft belly on CesiumMan: a tet lattice over the front of the torso rides on the
//! skinned character as an elastic layer (Capell et al. 2002), lagging behind the walk
//! and ringing out when the pose is held. The walk plays for 3 s (the 2 s clip looped),
//! then the pose is held for 2 s, with two damping rates. Prints the lattice, the
//! precompute time, the cost of a frame of the layer (its step and the mapping onto the
//! drawn mesh, apart from the skinning), the smallest tet volume ratio, and the lag
//! `max |d|` over time as an ASCII plot.
//!
//! `SINEW_TESTDATA=../shared cargo run --release --example 26_soft_tissue [-- CesiumMan.glb]`
//! (without a path the file is taken from the shared data; with neither the example says
//! so and stops).

use std::path::PathBuf;
use std::time::Instant;

use sinew::geometry::glam::{DVec3, Vec3};
use sinew::geometry::io::gltf_skin;
use sinew::solver::motion::soft_tissue::{SoftRegion, SoftTissue, SoftTissueParams};
use sinew::solver::rig::{GltfCharacter, SkinningMethod};

type Failure = Box<dyn std::error::Error>;

const FRAME: f64 = 1.0 / 60.0;
const WALK_SECONDS: f64 = 3.0;
const HOLD_SECONDS: f64 = 2.0;

/// The belly: heights 47% to 60% of the figure, from 30% of the torso's depth inside its
/// front surface to 20% in front of it, 55% of the torso's half width to each side
/// (the T-pose's arms and the skin weighted to them stay out, so the skinned lattice
/// does not shear with the shoulders).
fn belly_box(rest: &[Vec3]) -> Result<(DVec3, DVec3), Failure> {
    let (lo, hi) = rest.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let height = f64::from(hi.y - lo.y);
    let (y0, y1) = (
        f64::from(lo.y) + 0.47 * height,
        f64::from(lo.y) + 0.60 * height,
    );
    let torso: Vec<DVec3> = rest
        .iter()
        .map(|p| p.as_dvec3())
        .filter(|p| p.y >= y0 && p.y <= y1 && p.z.abs() <= 0.1 * height)
        .collect();
    if torso.is_empty() {
        return Err("no torso vertices in the belly band (is this CesiumMan?)".into());
    }
    let (tlo, thi) = torso.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let depth = thi.x - tlo.x;
    let (x0, x1) = (thi.x - 0.3 * depth, thi.x + 0.2 * depth);
    let center = DVec3::new(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (thi.z + tlo.z));
    let half = DVec3::new(
        0.5 * (x1 - x0),
        0.5 * (y1 - y0),
        0.55 * 0.5 * (thi.z - tlo.z),
    );
    Ok((center, half))
}

/// What one run measured.
struct Run {
    lag: Vec<f64>,
    layer_ms: Vec<f64>,
    skin_ms: Vec<f64>,
    min_volume_ratio: f64,
    precompute_ms: f64,
    layer: SoftTissue,
}

fn run(character: &mut GltfCharacter, region: &SoftRegion, damping: f64) -> Result<Run, Failure> {
    character.evaluate(None, 0.0, SkinningMethod::Linear)?;
    let params = SoftTissueParams {
        damping,
        ..SoftTissueParams::default()
    };
    let started = Instant::now();
    let layer = SoftTissue::on_character(character, 0, region, &params, FRAME)?;
    let precompute_ms = 1e3 * started.elapsed().as_secs_f64();
    let duration = f64::from(character.scene().animation.clips[0].duration());
    let mut drawn = vec![Vec3::ZERO; character.primitives()[0].positions.len()];
    let mut out = Run {
        lag: Vec::new(),
        layer_ms: Vec::new(),
        skin_ms: Vec::new(),
        min_volume_ratio: f64::INFINITY,
        precompute_ms,
        layer,
    };
    let walk = (WALK_SECONDS / FRAME).round() as usize;
    let frames = walk + (HOLD_SECONDS / FRAME).round() as usize;
    for f in 0..frames {
        // The clip loops during the walk; the hold keeps the walk's last pose.
        let t = (f.min(walk) as f64 * FRAME) % duration;
        let started = Instant::now();
        character.evaluate(Some(0), t as f32, SkinningMethod::Linear)?;
        out.skin_ms.push(1e3 * started.elapsed().as_secs_f64());
        let started = Instant::now();
        let report = out.layer.step_character(character)?;
        out.layer
            .apply_to_surface(&character.primitives()[0].positions, &mut drawn)?;
        out.layer_ms.push(1e3 * started.elapsed().as_secs_f64());
        out.lag.push(report.max_deviation);
        out.min_volume_ratio = out.min_volume_ratio.min(report.min_volume_ratio);
    }
    Ok(out)
}

/// Median, 95th percentile and worst.
fn percentiles(values: &[f64]) -> (f64, f64, f64) {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    (
        sorted[n / 2],
        sorted[(95 * n / 100).min(n - 1)],
        sorted[n - 1],
    )
}

/// The lag of every run in one plot: a column per `columns`-th of the time (the largest
/// lag in it), `rows` rows from 0 to the largest lag; each run has its own mark, `#`
/// where they meet.
fn plot(runs: &[(f64, &[f64], char)], columns: usize, rows: usize) {
    let frames = runs[0].1.len();
    let top = runs
        .iter()
        .flat_map(|(_, lag, _)| lag.iter())
        .fold(0.0f64, |a, &b| a.max(b));
    let per_column = frames.div_ceil(columns);
    let mut grid = vec![vec![' '; columns]; rows];
    for (_, lag, mark) in runs {
        for (c, chunk) in lag.chunks(per_column).enumerate() {
            let peak = chunk.iter().fold(0.0f64, |a, &b| a.max(b));
            let height = ((peak / top) * rows as f64).round() as usize;
            for row in grid.iter_mut().rev().take(height) {
                row[c] = match row[c] {
                    ' ' => *mark,
                    m if m == *mark => m,
                    _ => '#',
                };
            }
        }
    }
    let legend: Vec<String> = runs
        .iter()
        .map(|(alpha, _, mark)| format!("{mark} alpha = {alpha} 1/s"))
        .collect();
    println!("\nlag max|d| (mm) against time (s), {}:", legend.join(", "));
    for (r, row) in grid.iter().enumerate() {
        let value = 1e3 * top * (rows - r) as f64 / rows as f64;
        println!("{value:6.2} |{}", row.iter().collect::<String>());
    }
    let hold = ((WALK_SECONDS / FRAME) as usize).div_ceil(per_column);
    let mut axis = vec!['-'; columns];
    axis[hold.min(columns - 1)] = '+';
    println!("{:6} +{}", "", axis.iter().collect::<String>());
    let seconds = frames as f64 * FRAME;
    let mut labels = String::new();
    let mut s = 0.0;
    while s <= seconds + 1e-9 {
        let at = ((s / seconds) * columns as f64) as usize;
        while labels.len() < at {
            labels.push(' ');
        }
        labels.push_str(&format!("{s:.0}"));
        s += 1.0;
    }
    println!("{:7} {labels}", "");
    println!("{:8}{}^ hold", "", " ".repeat(hold));
}

fn main() -> Result<(), Failure> {
    let path = match std::env::args().nth(1) {
        Some(p) => PathBuf::from(p),
        None => match std::env::var_os("SINEW_TESTDATA") {
            Some(data) => PathBuf::from(data).join("assets/gltf/CesiumMan.glb"),
            None => {
                println!(
                    "26_soft_tissue: SINEW_TESTDATA is not set and no path was given, so \
                     CesiumMan.glb is not available"
                );
                return Ok(());
            }
        },
    };
    if !path.exists() {
        return Err(format!("{} does not exist", path.display()).into());
    }
    let scene = gltf_skin::read(&path)?;
    let mut character = GltfCharacter::new(scene)?;
    character.evaluate(None, 0.0, SkinningMethod::Linear)?;
    let rest = character.primitives()[0].positions.clone();
    let (center, half) = belly_box(&rest)?;
    let started = Instant::now();
    let region = SoftRegion::around(&rest, center, half, [6, 10, 8])?;
    let region_ms = 1e3 * started.elapsed().as_secs_f64();
    println!(
        "{}: {} vertices; belly box center {center:.3} m, half extents {half:.3} m \
         (diagonal {:.3} m)",
        path.display(),
        rest.len(),
        region.diagonal()
    );
    println!(
        "lattice: {} vertices ({} free, the rest on its surface and pinned), {} tets",
        region.lattice().vertex_count(),
        region.free_count(),
        region.lattice().tet_count()
    );

    let mut runs = Vec::new();
    for damping in [2.0, 8.0] {
        runs.push((damping, run(&mut character, &region, damping)?));
    }
    let first = &runs[0].1.layer;
    let dynamics = first.dynamics();
    println!(
        "{} skin vertices embedded in the lattice; frame {:.2} ms in {} substeps of {:.2} ms \
         (h omega_max <= {:.2}), free mass {:.3} kg",
        first.embedding().embedded_count(),
        1e3 * FRAME,
        (dynamics.frame_dt() / dynamics.substep_dt()).round(),
        1e3 * dynamics.substep_dt(),
        dynamics.substep_dt() * dynamics.frequency_bound(),
        dynamics.free_mass()
    );
    for (damping, r) in &runs {
        let (layer_median, layer_p95, layer_worst) = percentiles(&r.layer_ms);
        let (skin_median, _, skin_worst) = percentiles(&r.skin_ms);
        let walk = (WALK_SECONDS / FRAME).round() as usize;
        let walk_lag = r.lag[..walk].iter().fold(0.0f64, |a, &b| a.max(b));
        println!(
            "alpha {damping} 1/s: precompute {:.2} ms (+ {region_ms:.2} ms for the lattice); \
             layer step + mapping {layer_median:.3} ms median, {layer_p95:.3} ms p95, \
             {layer_worst:.3} ms worst \
             (skinning {skin_median:.3} / {skin_worst:.3} ms); min volume ratio {:.3}; \
             lag up to {:.2} mm in the walk, {:.2e} mm at the end of the hold",
            r.precompute_ms,
            r.min_volume_ratio,
            1e3 * walk_lag,
            1e3 * r.lag[r.lag.len() - 1]
        );
    }
    let plotted: Vec<(f64, &[f64], char)> = runs
        .iter()
        .zip(['*', 'o'])
        .map(|((damping, r), mark)| (*damping, r.lag.as_slice(), mark))
        .collect();
    plot(&plotted, 100, 14);
    Ok(())
}
