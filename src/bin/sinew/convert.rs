//! `sinew convert IN --out OUT.glb|OUT.gltf`: writes any input Sinew reads as glTF
//! (`sinew_geometry::io::gltf_write`; the output's extension picks GLB or `.gltf` with a
//! `.bin` beside it).
//!
//! - glTF (`.gltf`, `.glb`): re-exported through the readers and the writer; meshes,
//!   skins, morph targets and every clip are kept.
//! - Static meshes (OBJ, OFF, PLY, STL) and tet meshes (Medit `.mesh`, Gmsh `.msh`,
//!   TetGen `.node`/`.ele`, written as their boundary): `GltfDocument::from_mesh`.
//! - BVH: `GltfDocument::from_bvh`; `--mesh bones` adds the skinned bone mesh.
//! - A libigl rig (`MESH --skeleton S.tgf --weights W.dmat|bone-heat [--pose P.txt ...]
//!   [--fps F]`): `sinew_solver::rig::tgf_rig_document`. Weights come from the DMAT
//!   (rows as given; the writer normalizes them, with a warning) or, with
//!   `--weights bone-heat [--influences K]`, from `sinew_solver::rig::bone_heat_weights`.
//!   The clip `poses` (written when any `--pose` is given) has the rest pose at `t = 0`
//!   and pose file `k` (1-based) at `t = k / fps`.
//!
//! The documents are built in the libraries; this module reads the files, reports
//! warnings and writes the result.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use sinew::geometry::io::gltf_write::{BvhExportOptions, GltfDocument};
use sinew::geometry::io::{self, bvh};
use sinew::geometry::{TriMesh, io::tgf::Tgf};
use sinew::solver::rig::{self, BoneHeatOptions, SkinWeights, TgfRigOptions, WeightNormalization};

use crate::Failure;

/// Arguments of `sinew convert`.
#[derive(Args)]
pub struct ConvertArgs {
    /// Input: glTF/GLB, a mesh (OBJ, OFF, PLY, STL, Medit, Gmsh, TetGen) or a BVH.
    input: PathBuf,
    /// Output .glb (binary) or .gltf (JSON with a .bin beside it).
    #[arg(long)]
    out: PathBuf,
    /// BVH: also write a bone mesh skinned to the joints.
    #[arg(long, value_enum)]
    mesh: Option<MeshKind>,
    /// Rig: the TGF skeleton (joints and `tail tip` bones).
    #[arg(long, requires = "weights")]
    skeleton: Option<PathBuf>,
    /// Rig: a DMAT (one row per vertex, one column per bone) or `bone-heat`.
    #[arg(long, requires = "skeleton")]
    weights: Option<String>,
    /// Rig, bone-heat: influences kept per vertex.
    #[arg(long, default_value_t = 4)]
    influences: usize,
    /// Rig: pose files (one relative bone rotation `x y z w` per line), the keys of
    /// the clip after the rest pose.
    #[arg(long, num_args = 1.., requires = "skeleton")]
    pose: Vec<PathBuf>,
    /// Rig: keys per second of the pose clip.
    #[arg(long, default_value_t = 30.0)]
    fps: f32,
}

#[derive(Clone, Copy, ValueEnum)]
enum MeshKind {
    /// An octahedron per bone.
    Bones,
}

fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// Runs `sinew convert`.
pub fn run(args: &ConvertArgs) -> Result<(), Failure> {
    let out_ext = extension(&args.out);
    if out_ext != "glb" && out_ext != "gltf" {
        return Err(format!(
            "{}: unknown output extension '{out_ext}' (expected glb or gltf)",
            args.out.display()
        )
        .into());
    }
    let in_ext = extension(&args.input);
    if args.mesh.is_some() && in_ext != "bvh" {
        return Err("--mesh bones applies to BVH input".into());
    }
    let doc = match (&args.skeleton, &args.weights) {
        (Some(skeleton), Some(weights)) => rig_document(args, skeleton, weights)?,
        _ => {
            if !args.pose.is_empty() {
                return Err("--pose needs --skeleton and --weights".into());
            }
            match in_ext.as_str() {
                "gltf" | "glb" => {
                    let scene = io::gltf_skin::read(&args.input)?;
                    for w in &scene.warnings {
                        eprintln!("warning: {}: {w}", args.input.display());
                    }
                    GltfDocument::from_scene(&scene)?
                }
                "bvh" => bvh_document(&args.input, args.mesh.is_some())?,
                _ => mesh_document(&args.input)?,
            }
        }
    };
    let warnings = doc.write_file(&args.out)?;
    for w in &warnings {
        eprintln!("warning: {}: {w}", args.out.display());
    }
    eprintln!(
        "wrote {} ({} nodes, {} meshes, {} skins, {} animations)",
        args.out.display(),
        doc.nodes.len(),
        doc.meshes.len(),
        doc.skins.len(),
        doc.animations.len()
    );
    Ok(())
}

/// A static mesh, or a tet mesh's compacted boundary.
fn mesh_document(path: &Path) -> Result<GltfDocument, Failure> {
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mesh = io::read_mesh(path)?;
    GltfDocument::from_mesh(&mesh, &name).map_err(|e| format!("{}: {e}", path.display()).into())
}

/// A BVH's skeleton and motion, with the bone mesh when asked.
fn bvh_document(path: &Path, bones: bool) -> Result<GltfDocument, Failure> {
    let motion = bvh::read(path, &bvh::BvhReadOptions::default())?;
    for w in &motion.warnings {
        eprintln!("warning: {}: {w}", path.display());
    }
    let options = BvhExportOptions { bone_mesh: bones };
    GltfDocument::from_bvh(&motion, &options).map_err(|e| format!("{}: {e}", path.display()).into())
}

/// The rig's skin weights: a DMAT or bone heat.
fn rig_weights(
    mesh: &TriMesh,
    tgf: &Tgf,
    weights: &str,
    influences: usize,
) -> Result<SkinWeights, Failure> {
    let bones = tgf.bones.len();
    if weights == "bone-heat" {
        let segments = rig::tgf_bone_segments(tgf)?;
        let options = BoneHeatOptions {
            influences,
            ..Default::default()
        };
        let (w, report) = rig::bone_heat_weights(mesh, &segments, &options)?;
        if report.unheated > 0 {
            eprintln!(
                "warning: bone heat: {} vertices see no bone (weights diffused from neighbours)",
                report.unheated
            );
        }
        return Ok(w);
    }
    let path = Path::new(weights);
    let w = io::dmat::read(path)?;
    if w.rows() != mesh.vertex_count() || w.cols() != bones {
        return Err(format!(
            "{}: the weights are {} x {}, but the mesh has {} vertices and the skeleton {bones} bones",
            path.display(),
            w.rows(),
            w.cols(),
            mesh.vertex_count(),
        )
        .into());
    }
    let (w, report) =
        SkinWeights::from_dense_with(w.rows(), w.cols(), w.data(), WeightNormalization::AsGiven)?;
    for warning in report.warnings() {
        eprintln!("warning: {}: {warning}", path.display());
    }
    Ok(w)
}

/// A libigl rig as a skinned glTF (see the module documentation).
fn rig_document(
    args: &ConvertArgs,
    skeleton: &Path,
    weights: &str,
) -> Result<GltfDocument, Failure> {
    let mesh = io::read_tri_mesh(&args.input)?;
    let tgf = io::tgf::read(skeleton)?;
    let m = tgf.bones.len();
    if m == 0 {
        return Err(format!("{}: the skeleton has no bones", skeleton.display()).into());
    }
    rig::bone_order(&tgf.bone_parents()).map_err(|e| format!("{}: {e}", skeleton.display()))?;
    if !(args.fps.is_finite() && args.fps > 0.0) {
        return Err(format!("--fps must be positive, got {}", args.fps).into());
    }
    let poses = args
        .pose
        .iter()
        .map(|p| crate::skin::read_pose(p, m))
        .collect::<Result<Vec<_>, _>>()?;
    let w = rig_weights(&mesh, &tgf, weights, args.influences)?;
    let options = TgfRigOptions { fps: args.fps };
    let (doc, report) = rig::tgf_rig_document(&mesh, &tgf, &w, &poses, &options)?;
    for warning in report.warnings() {
        eprintln!("warning: {warning}");
    }
    Ok(doc)
}
