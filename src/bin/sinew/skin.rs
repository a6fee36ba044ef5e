//! `sinew skin MESH --skeleton S.tgf --weights W.dmat --pose P.txt [--method lbs|dqs]
//! --out OUT.obj`: libigl-style skinning of any mesh the readers take (a tet mesh's
//! vertices are all skinned; its boundary triangles are written as faces).
//!
//! The pose file has one relative bone rotation per line as `x y z w` (lines starting
//! with `#` are comments); forward kinematics follows libigl's convention (see
//! `sinew_solver::rig::tgf_forward_kinematics`). The output lists the skinned vertices in
//! input order, then the faces.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use sinew::geometry::glam::{DQuat, DVec3};
use sinew::geometry::{TriMesh, io};
use sinew::solver::rig::{self, SkinWeights};

use crate::Failure;

/// Arguments of `sinew skin`.
#[derive(Args)]
pub struct SkinArgs {
    /// The mesh whose vertices are skinned (OBJ, OFF, glTF/GLB, Medit, Gmsh, TetGen).
    mesh: PathBuf,
    /// TGF skeleton (joints and `tail tip` bones).
    #[arg(long)]
    skeleton: PathBuf,
    /// DMAT weights, one row per vertex and one column per bone.
    #[arg(long)]
    weights: PathBuf,
    /// Relative bone rotations, one `x y z w` line per bone.
    #[arg(long)]
    pose: PathBuf,
    /// Skinning method.
    #[arg(long, value_enum, default_value_t = Method::Lbs)]
    method: Method,
    /// Output OBJ.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Clone, Copy, ValueEnum)]
enum Method {
    Lbs,
    Dqs,
}

/// Reads one unit quaternion per non-comment line.
fn read_pose(path: &Path) -> Result<Vec<DQuat>, Failure> {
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
                rotations.push(DQuat::from_xyzw(q[0], q[1], q[2], q[3]));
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
    Ok(rotations)
}

/// Runs `sinew skin`.
pub fn run(args: &SkinArgs) -> Result<(), Failure> {
    let mesh = io::read_tri_mesh(&args.mesh)?;
    let skeleton = io::tgf::read(&args.skeleton)?;
    let w = io::dmat::read(&args.weights)?;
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
    let weights = SkinWeights::from_dense(w.rows(), w.cols(), w.data())?;
    let relative = read_pose(&args.pose)?;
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
    io::obj::write_file(&args.out, &skinned)?;
    eprintln!(
        "wrote {} ({} vertices, {} bones)",
        args.out.display(),
        skinned.vertex_count(),
        bones.len()
    );
    Ok(())
}
