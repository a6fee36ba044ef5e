//! `sinew bake SCENE.json --frames N --out OUT.glb [--every K] [--precision f32|f64]
//! [--stats S.json]`: a mass-spring or FEM scene simulated as `sinew simulate` runs it
//! (the same scene loading and stepping, [`crate::simulate::build`]) and baked to glTF
//! vertex animation ([`sinew::geometry::io::gltf_bake`]) as it runs.
//!
//! The baked mesh has the vertices of `simulate --out` in the same order (the particles,
//! or every node of a tet body) and its faces (the cloth's or mesh's triangles, the
//! body's boundary); a rope, which has no faces, is baked as a tube of 8 sides around
//! its particles (`sinew_geometry::generate::tube_positions`, radius 1% of its extent):
//! vertex `8 r + s` is side `s` of the ring around particle `r`. Key `k`, at `k * dt * K`
//! (`dt` the scene's frame time, `K` from `--every`, default 1), holds the state after
//! `k * K` frames; key 0 is the initial state. `--frames` need not be a multiple of `K`:
//! frames after the last whole `K` are simulated but not baked.
//!
//! A simulation that fails part way (an explicit blow-up, a non-finite state, a solver
//! error) leaves a valid file holding the keys of the frames done before the failure,
//! and the command fails with an error naming the frame that failed and the keys
//! written. The statistics (`--stats`) hold the frames done, as in `simulate`.
//!
//! With `--character CHARACTER.glb [--clip C]` the scene is a secondary-motion scene
//! instead (a cape on the character), baked by [`crate::bake_character`].

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use sinew::geometry::generate::{tube_positions, tube_triangles};
use sinew::geometry::glam::Vec3;
use sinew::geometry::io::gltf_bake::{BakeMesh, BakeOptions, VertexAnimationWriter};

use crate::Failure;
use crate::simulate::{Precision, build, frame_failure, progress, write_stats};

/// Arguments of `sinew bake`.
#[derive(Args)]
pub struct BakeArgs {
    /// The scene description (JSON), as `sinew simulate` takes it.
    pub scene: PathBuf,
    /// Number of frames to simulate (each frame advances `dt`).
    #[arg(long)]
    pub frames: usize,
    /// The baked animation: `.glb`, or `.gltf` with a `.bin` beside it.
    #[arg(long)]
    pub out: PathBuf,
    /// Bake every K-th frame (key interval `K * dt`).
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// f32: the real-time path where the scene has one; f64: the reference integrators.
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub precision: Precision,
    /// Write per-frame statistics as JSON, as `sinew simulate --stats`.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// No progress bar and no summary.
    #[arg(long)]
    pub quiet: bool,
    /// A glTF character to play, with the secondary motion SCENE describes (a cape)
    /// riding on it; see `bake_character`.
    #[arg(long)]
    pub character: Option<PathBuf>,
    /// The character's clip to play, by name or index (default the first).
    #[arg(long, requires = "character")]
    pub clip: Option<String>,
}

/// Sides of the tube a rope is baked as.
const TUBE_SIDES: usize = 8;
/// The tube's radius as a share of the rope's extent (its bounding-box diagonal at the
/// start).
const TUBE_RADIUS_SHARE: f32 = 0.01;

/// Runs `sinew bake`.
pub fn run(args: &BakeArgs) -> Result<(), Failure> {
    if args.frames == 0 {
        return Err("--frames must be at least 1".into());
    }
    if args.every == 0 {
        return Err("--every must be at least 1".into());
    }
    if let Some(character) = &args.character {
        if args.stats.is_some() {
            return Err("--stats is for simulation scenes, not for a character".into());
        }
        return crate::bake_character::run(&crate::bake_character::CharacterBake {
            scene: &args.scene,
            character,
            clip: args.clip.as_deref(),
            frames: args.frames,
            every: args.every,
            out: &args.out,
            quiet: args.quiet,
        });
    }
    let mut sim = build(&args.scene, args.precision)?;
    let n = sim.vertex_count();
    let mut particles = vec![Vec3::ZERO; n];
    sim.positions_f32(&mut particles);
    // A rope has no faces: it is drawn as a tube around its particles, in chain order.
    let tube = sim.faces().is_empty().then(|| {
        let (lo, hi) = particles
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            });
        TUBE_RADIUS_SHARE * (hi - lo).length().max(f32::MIN_POSITIVE)
    });
    let mut frame = Vec::with_capacity(n * TUBE_SIDES);
    let faces = match tube {
        Some(radius) => {
            tube_positions(&particles, radius, TUBE_SIDES, &mut frame);
            tube_triangles(n, TUBE_SIDES)
        }
        None => {
            frame.extend_from_slice(&particles);
            sim.faces().to_vec()
        }
    };
    let mesh = BakeMesh::new(frame.clone(), faces);
    let name = args
        .scene
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("bake")
        .to_string();
    let options = BakeOptions {
        mesh_name: name.clone(),
        animation_name: name,
        expected_frames: args.frames / args.every,
    };
    let interval = sim.dt() * args.every as f64;
    let mut writer = VertexAnimationWriter::begin(&args.out, mesh, interval, options)?;

    let bar = progress(args.frames, args.quiet);
    let mut stats = Vec::with_capacity(args.frames);
    let mut failure = None;
    let (mut simulating, mut writing) = (0.0, 0.0);
    for k in 1..=args.frames {
        let start = Instant::now();
        let stepped = sim.step();
        simulating += start.elapsed().as_secs_f64();
        match stepped {
            Ok(s) => stats.push(s),
            Err(e) => {
                failure = Some(frame_failure(k, args.frames, &e));
                break;
            }
        }
        if k % args.every == 0 {
            let start = Instant::now();
            sim.positions_f32(&mut particles);
            match tube {
                Some(radius) => tube_positions(&particles, radius, TUBE_SIDES, &mut frame),
                None => frame.copy_from_slice(&particles),
            }
            let pushed = writer.push_frame(&frame);
            writing += start.elapsed().as_secs_f64();
            if let Err(e) = pushed {
                failure = Some(frame_failure(k, args.frames, &e.into()));
                break;
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let done = stats.len();
    let start = Instant::now();
    let report = writer.finish()?;
    writing += start.elapsed().as_secs_f64();
    if let Some(path) = &args.stats {
        write_stats(path, sim.as_ref(), stats)?;
    }
    if let Some(e) = failure {
        return Err(format!(
            "{e}; {} holds the {} keys baked before it (frames 0 to {})",
            report.path.display(),
            report.keys,
            (report.keys - 1) * args.every
        )
        .into());
    }
    if !args.quiet {
        eprintln!(
            "baked {} keys of {} vertices ({done} frames of {}, every {}) to {} ({} bytes); simulation {simulating:.3} s, writing {writing:.3} s",
            report.keys,
            report.vertices,
            sim.describe(),
            args.every,
            report.path.display(),
            report.bytes
        );
    }
    Ok(())
}
