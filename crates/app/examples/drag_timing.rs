//! Times what one frame of dragging a handle costs in the app's "Laplacian & ARAP editing"
//! scene: the 141 x 141 sheet (19,881 vertices), patch 0 dragged along a circle, for
//! Laplacian editing (the prefactored affine drag) and for ARAP (local/global iterations
//! on the prefactored system). The time covers the solve and the scene's mesh update
//! (positions, normals, colour field), i.e. all the scene does for the frame; drawing is
//! the GPU's.
//!
//! `cargo run --release -p sinew-app --example drag_timing`

use std::time::Instant;

use glam::DVec3;
use sinew_app::scenes::Scene;
use sinew_app::scenes::laplacian_arap::{EditMethod, LaplacianArapScene};

/// Drag frames timed per method.
const FRAMES: usize = 120;

fn main() {
    for method in [EditMethod::Laplacian, EditMethod::Arap] {
        let mut scene = LaplacianArapScene::new();
        scene.set_method(method);
        let vertices = scene.positions().len();
        let start: DVec3 = {
            let mut handles = Vec::new();
            scene.handles(&mut handles);
            handles[0].as_dvec3()
        };
        let mut times = Vec::with_capacity(FRAMES);
        for frame in 0..FRAMES {
            let angle = std::f64::consts::TAU * frame as f64 / FRAMES as f64;
            let target = start + DVec3::new(0.3 * angle.cos() - 0.3, 0.3 * angle.sin(), 0.25);
            let started = Instant::now();
            scene.move_patch(0, target);
            times.push(started.elapsed().as_secs_f64() * 1e3);
        }
        scene.end_drag();
        // The first frame starts the drag (Laplacian: the affine-drag precomputation).
        let first = times[0];
        let mut rest = times[1..].to_vec();
        rest.sort_by(f64::total_cmp);
        let median = rest[rest.len() / 2];
        let worst = rest[rest.len() - 1];
        println!(
            "{method:?}: {vertices} vertices: first drag frame {first:.2} ms, then {} frames: \
             median {median:.2} ms, slowest {worst:.2} ms ({:.0} updates/s at the median)",
            rest.len(),
            1e3 / median
        );
    }
}
