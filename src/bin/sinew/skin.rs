//! `sinew skin`, in two forms.
//!
//! - `sinew skin FILE.glb|.gltf [--clip NAME|INDEX] [--time T | --rest] [--method lbs|dqs]
//!   --out OUT.obj`: poses a glTF character (morphs, then skinning; see
//!   `sinew_solver::rig::GltfCharacter`) and writes every mesh primitive of the scene in
//!   world space: nodes in document order, then primitives in order, vertex order kept
//!   inside each primitive, as OBJ `v` lines, then the faces (offset accordingly).
//!   Without `--clip` the first clip plays; `--rest` is the pose as loaded (node
//!   transforms from the file, default morph weights); without `--time` or `--rest`,
//!   `t = 0`. With `--bake OUT.glb [--fps F]` instead of `--out`, the whole clip is
//!   baked to glTF vertex animation: one mesh holding every primitive's vertices in the
//!   order above, in world space, one key every `1/F` s (default 30 keys/s) from 0 to
//!   the clip's end (the last key at or just past it), each posed as `--time` poses it.
//! - `sinew skin MESH --skeleton S.tgf --weights W.dmat --pose P.txt [--method lbs|dqs]
//!   --out OUT.obj`: libigl-style skinning of any mesh the readers take (a tet mesh's
//!   vertices are all skinned; its boundary triangles are written as faces).
//!
//! The pose file has one relative bone rotation per line as `x y z w` (lines starting
//! with `#` are comments), in the TGF's bone order, as are the weight columns; bones may
//! be listed before their parents. Forward kinematics follows libigl's convention (see
//! `sinew_solver::rig::tgf_forward_kinematics`). Weights are skinned as given, small
//! negatives and row sums other than 1 included, as libigl does; a warning names the
//! worst vertex (see `sinew_solver::rig::SkinWeights`), and `--normalize-weights`
//! divides each row by its sum first. The output lists the skinned vertices in input
//! order, then the faces.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use sinew::geometry::glam::{DQuat, DVec3, Vec3};
use sinew::geometry::io::gltf_bake::{BakeMesh, BakeOptions, VertexAnimationWriter};
use sinew::geometry::{TriMesh, io};
use sinew::solver::gpu::GpuContext;
use sinew::solver::gpu::character::CharacterSkinnerGpu;
use sinew::solver::rig::{self, GltfCharacter, SkinWeights, SkinningMethod, WeightNormalization};

use crate::Failure;

/// Arguments of `sinew skin`.
#[derive(Args)]
pub struct SkinArgs {
    /// A glTF character (.gltf, .glb), or a mesh to skin with --skeleton, --weights and
    /// --pose (OBJ, OFF, Medit, Gmsh, TetGen).
    mesh: PathBuf,
    /// TGF skeleton (joints and `tail tip` bones); libigl form only.
    #[arg(long, requires_all = ["weights", "pose"])]
    skeleton: Option<PathBuf>,
    /// DMAT weights, one row per vertex and one column per bone; libigl form only.
    #[arg(long, requires_all = ["skeleton", "pose"])]
    weights: Option<PathBuf>,
    /// Relative bone rotations, one `x y z w` line per bone; libigl form only.
    #[arg(long, requires_all = ["skeleton", "weights"])]
    pose: Option<PathBuf>,
    /// libigl form: divide each vertex's weights by their sum (default: as given).
    #[arg(long, requires = "weights")]
    normalize_weights: bool,
    /// glTF: the animation to play, by name or index (default: the first).
    #[arg(long, conflicts_with = "rest")]
    clip: Option<String>,
    /// glTF: the time in seconds (default 0).
    #[arg(long, conflicts_with = "rest")]
    time: Option<f32>,
    /// glTF: the pose as loaded (node transforms from the file, default morph weights).
    #[arg(long)]
    rest: bool,
    /// glTF: skin on the GPU (compute shaders) instead of the CPU.
    #[arg(long)]
    gpu: bool,
    /// Skinning method.
    #[arg(long, value_enum, default_value_t = Method::Lbs)]
    method: Method,
    /// Output OBJ.
    #[arg(long, required_unless_present = "bake")]
    out: Option<PathBuf>,
    /// glTF: bake the whole clip to glTF vertex animation (`.glb` or `.gltf`) instead of
    /// posing one time.
    #[arg(long, conflicts_with_all = ["out", "time", "rest"])]
    bake: Option<PathBuf>,
    /// glTF with --bake: keys per second.
    #[arg(long, default_value_t = 30.0, requires = "bake")]
    fps: f64,
}

#[derive(Clone, Copy, ValueEnum)]
enum Method {
    Lbs,
    Dqs,
}

/// Reads one unit quaternion per non-comment line (`x y z w`); the file must have
/// `bones` lines. Used by `skin` and `convert`.
pub(crate) fn read_pose(path: &Path, bones: usize) -> Result<Vec<DQuat>, Failure> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read pose file {}: {e}", path.display()))?;
    let mut rotations = Vec::new();
    for (number, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let values: Result<Vec<f64>, _> = line.split_whitespace().map(str::parse).collect();
        match values {
            Ok(q) if q.len() == 4 && q.iter().all(|v| v.is_finite()) => {
                let q = DQuat::from_xyzw(q[0], q[1], q[2], q[3]);
                if (q.length() - 1.0).abs() > 1e-6 {
                    return Err(format!(
                        "{}:{}: the rotation {line:?} is not a unit quaternion",
                        path.display(),
                        number + 1
                    )
                    .into());
                }
                rotations.push(q);
            }
            _ => {
                return Err(format!(
                    "{}:{}: expected four finite numbers `x y z w`, found {line:?}",
                    path.display(),
                    number + 1
                )
                .into());
            }
        }
    }
    if rotations.len() != bones {
        return Err(format!(
            "{}: {} rotations, but the skeleton has {bones} bones (one line per bone)",
            path.display(),
            rotations.len()
        )
        .into());
    }
    Ok(rotations)
}

fn is_gltf(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
}

/// Runs `sinew skin`.
pub fn run(args: &SkinArgs) -> Result<(), Failure> {
    match (&args.skeleton, &args.weights, &args.pose) {
        (Some(skeleton), Some(weights), Some(pose)) => {
            if args.clip.is_some()
                || args.time.is_some()
                || args.rest
                || args.gpu
                || args.bake.is_some()
            {
                return Err(
                    "--clip, --time, --rest, --gpu and --bake apply to glTF input, not to --skeleton/--weights/--pose"
                        .into(),
                );
            }
            run_libigl(args, skeleton, weights, pose)
        }
        _ if is_gltf(&args.mesh) => run_gltf(args),
        _ => Err(format!(
            "{} is not a glTF file: give --skeleton S.tgf --weights W.dmat --pose P.txt to skin it",
            args.mesh.display()
        )
        .into()),
    }
}

/// The glTF form (see the module documentation).
fn run_gltf(args: &SkinArgs) -> Result<(), Failure> {
    let scene = io::gltf_skin::read(&args.mesh)?;
    let clip = match (&args.clip, args.rest) {
        (_, true) => None,
        (Some(name), false) => Some(scene.animation.find_clip(name).ok_or_else(|| {
            let names: Vec<String> = scene
                .animation
                .clips
                .iter()
                .enumerate()
                .map(|(i, c)| format!("{i}: {:?}", c.name))
                .collect();
            format!(
                "--clip {name}: no such animation (the file has {})",
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            )
        })?),
        (None, false) => (!scene.animation.clips.is_empty()).then_some(0),
    };
    let method = match args.method {
        Method::Lbs => SkinningMethod::Linear,
        Method::Dqs => SkinningMethod::DualQuaternion,
    };
    let mut character = GltfCharacter::new(scene)?;
    for warning in character.warnings() {
        eprintln!("warning: {warning}");
    }
    if let Some(bake) = &args.bake {
        return bake_clip(args, character, clip, method, bake);
    }
    let out = args
        .out
        .as_deref()
        .ok_or("give --out OUT.obj or --bake OUT.glb")?;
    let time = args.time.unwrap_or(0.0);
    if args.gpu {
        crate::skin_gpu::evaluate(&mut character, clip, time, method)?;
    } else {
        character.evaluate(clip, time, method)?;
    }
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for p in character.primitives() {
        let offset = u32::try_from(positions.len())?;
        positions.extend(p.positions.iter().map(|v| v.as_dvec3()));
        triangles.extend(p.triangles.iter().map(|t| t.map(|i| i + offset)));
    }
    let posed = TriMesh::new(positions, triangles)?;
    io::obj::write_file(out, &posed)?;
    eprintln!(
        "wrote {} ({} primitives, {} vertices, {})",
        out.display(),
        character.primitives().len(),
        posed.vertex_count(),
        match clip {
            Some(c) => format!("clip {c} at t = {time} s"),
            None => "rest pose".to_string(),
        }
    );
    Ok(())
}

/// The libigl form (see the module documentation).
fn run_libigl(
    args: &SkinArgs,
    skeleton: &Path,
    weights: &Path,
    pose: &Path,
) -> Result<(), Failure> {
    let mesh = io::read_tri_mesh(&args.mesh)?;
    let skeleton = io::tgf::read(skeleton)?;
    let weights_path = weights;
    let w = io::dmat::read(weights)?;
    if w.rows() != mesh.vertex_count() || w.cols() != skeleton.bones.len() {
        return Err(format!(
            "weights are {} x {}, but the mesh has {} vertices and the skeleton {} bones",
            w.rows(),
            w.cols(),
            mesh.vertex_count(),
            skeleton.bones.len()
        )
        .into());
    }
    let normalization = if args.normalize_weights {
        WeightNormalization::DivideBySum
    } else {
        WeightNormalization::AsGiven
    };
    let (weights, report) =
        SkinWeights::from_dense_with(w.rows(), w.cols(), w.data(), normalization)?;
    for warning in report.warnings() {
        eprintln!("warning: {}: {warning}", weights_path.display());
    }
    let relative = read_pose(pose, skeleton.bones.len())?;
    let bones = rig::tgf_forward_kinematics(
        &skeleton.joints,
        &skeleton.bones,
        &skeleton.bone_parents(),
        &relative,
    )?;
    let mut out = vec![DVec3::ZERO; mesh.vertex_count()];
    match args.method {
        Method::Lbs => rig::linear_blend(mesh.positions(), &weights, &bones, &mut out)?,
        Method::Dqs => rig::dual_quaternion(mesh.positions(), &weights, &bones, &mut out)?,
    }
    let skinned = TriMesh::new(out, mesh.triangles().to_vec())?;
    let out_path = args.out.as_deref().ok_or("give --out OUT.obj")?;
    io::obj::write_file(out_path, &skinned)?;
    eprintln!(
        "wrote {} ({} vertices, {} bones)",
        out_path.display(),
        skinned.vertex_count(),
        bones.len()
    );
    Ok(())
}

/// All posed primitives as one vertex list (in `--out` order) and their triangles.
fn gather(
    character: &GltfCharacter,
    positions: &mut [Vec3],
    triangles: Option<&mut Vec<[u32; 3]>>,
) {
    let mut at = 0;
    let mut tris = triangles;
    for p in character.primitives() {
        let offset = at as u32;
        positions[at..at + p.positions.len()].copy_from_slice(&p.positions);
        at += p.positions.len();
        if let Some(t) = tris.as_mut() {
            t.extend(p.triangles.iter().map(|t| t.map(|i| i + offset)));
        }
    }
}

/// `--bake`: the clip from time 0 to its last key at `--fps` keys per second (the last
/// key at or just past the end, where the clip holds its last pose), each key posed as
/// `--time` poses it, through the streaming glTF vertex-animation writer.
fn bake_clip(
    args: &SkinArgs,
    mut character: GltfCharacter,
    clip: Option<usize>,
    method: SkinningMethod,
    out: &Path,
) -> Result<(), Failure> {
    let clip =
        clip.ok_or_else(|| format!("{}: the file has no animation to bake", args.mesh.display()))?;
    if !(args.fps.is_finite() && args.fps > 0.0) {
        return Err(format!("--fps must be positive, got {}", args.fps).into());
    }
    // From t = 0 (glTF time) to the clip's last key.
    let duration = f64::from(
        character.scene().animation.clips[clip]
            .time_range()
            .map_or(0.0, |(_, end)| end.max(0.0)),
    );
    let keys = (duration * args.fps - 1e-6).ceil().max(0.0) as usize + 1;
    let interval = 1.0 / args.fps;
    let time = |k: usize| (k as f64 * interval) as f32;
    let mut gpu = if args.gpu {
        let ctx = GpuContext::headless()?;
        let skinner = CharacterSkinnerGpu::new(&ctx, method)?;
        eprintln!("skinning on the GPU: {}", ctx.adapter_info.name);
        Some((ctx, skinner))
    } else {
        None
    };
    let mut pose = |character: &mut GltfCharacter, t: f32| -> Result<(), Failure> {
        match gpu.as_mut() {
            Some((ctx, skinner)) => skinner.evaluate(ctx, character, Some(clip), t)?,
            None => character.evaluate(Some(clip), t, method)?,
        }
        Ok(())
    };
    pose(&mut character, time(0))?;
    let n: usize = character
        .primitives()
        .iter()
        .map(|p| p.positions.len())
        .sum();
    let mut frame = vec![Vec3::ZERO; n];
    let mut triangles = Vec::new();
    gather(&character, &mut frame, Some(&mut triangles));
    let name = args
        .mesh
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("skin")
        .to_string();
    let clip_name = character.scene().animation.clips[clip].name.clone();
    let options = BakeOptions {
        mesh_name: name,
        animation_name: clip_name,
        expected_frames: keys - 1,
    };
    let mut writer = VertexAnimationWriter::begin(
        out,
        BakeMesh::new(frame.clone(), triangles),
        interval,
        options,
    )?;
    for k in 1..keys {
        pose(&mut character, time(k))?;
        gather(&character, &mut frame, None);
        writer.push_frame(&frame)?;
    }
    let report = writer.finish()?;
    eprintln!(
        "baked {} keys of {} vertices (clip {clip}, {duration} s at {} keys/s) to {} ({} bytes)",
        report.keys,
        report.vertices,
        args.fps,
        report.path.display(),
        report.bytes
    );
    Ok(())
}
