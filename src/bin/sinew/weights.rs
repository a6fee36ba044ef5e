//! `sinew weights MESH --skeleton S.tgf --method bbw|bone-heat|distance [--influences K]
//! [--partition-unity | --normalize] [--tolerance D] --out W.dmat`: automatic skin weights as a libigl
//! DMAT, one row per mesh vertex and one column per bone in the TGF's bone order, then
//! one per point handle: a joint that belongs to no bone (libigl's reading of a TGF), in
//! joint order.
//!
//! - `bbw`: bounded biharmonic weights (`sinew_solver::rig::bounded_biharmonic_weights`)
//!   on a tet mesh (MEDIT `.mesh`, TetGen `.node`/`.ele`, Gmsh `.msh`) or a triangle mesh
//!   (OBJ, OFF, ...). The mesh needs vertices on every bone (within `--tolerance`, by
//!   default 1e-6 of the bounding box diagonal): a bone with none is an error naming it.
//!   As solved, rows sum to 1 only approximately; `--partition-unity` makes the sum a
//!   constraint of one QP over all the bones (`PartitionOfUnity::Constrained`), and
//!   `--normalize` divides the rows by their sums afterwards (libigl's tutorial).
//! - `bone-heat`: Baran and Popovic's heat weights (a triangle mesh only).
//! - `distance`: inverse squared distance to the bone segments (any mesh).
//!
//! `--influences K` keeps the K largest weights per vertex, renormalized (default: all).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, ValueEnum};
use sinew::geometry::glam::DVec3;
use sinew::geometry::io::{self, Mesh, dmat::DenseMatrix};
use sinew::solver::rig::{
    self, BbwDomain, BbwHandle, BbwOptions, BoneHeatOptions, BoneSegment, InverseDistanceOptions,
    PartitionOfUnity, SkinWeights,
};

use crate::Failure;

/// Which automatic weights `sinew weights` computes.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum WeightMethod {
    /// Bounded biharmonic weights (Jacobson et al. 2011).
    Bbw,
    /// Bone heat (Baran and Popovic 2007), triangle meshes.
    BoneHeat,
    /// Inverse squared distance to the bones.
    Distance,
}

/// Arguments of `sinew weights`.
#[derive(Args)]
pub struct WeightsArgs {
    /// The mesh: a tet mesh (.mesh, .node/.ele, .msh) or a triangle mesh (.obj, .off, ...).
    mesh: PathBuf,
    /// The skeleton (TGF): one weight column per bone, in file order.
    #[arg(long)]
    skeleton: PathBuf,
    /// Which weights.
    #[arg(long, value_enum)]
    method: WeightMethod,
    /// Keep the K largest weights per vertex, renormalized to sum to 1 (default: all).
    #[arg(long)]
    influences: Option<usize>,
    /// BBW: rows sum to 1 as a constraint of one QP over all the bones (the other
    /// methods always sum to 1).
    #[arg(long, conflicts_with = "normalize")]
    partition_unity: bool,
    /// BBW: divide each row by its sum afterwards (faster than --partition-unity).
    #[arg(long)]
    normalize: bool,
    /// BBW: distance under which a vertex is on a bone (default 1e-6 of the bounding box
    /// diagonal).
    #[arg(long)]
    tolerance: Option<f64>,
    /// Output DMAT file.
    #[arg(long)]
    out: PathBuf,
}

fn dense_of(weights: &SkinWeights) -> Vec<f64> {
    let (n, m) = (weights.vertex_count(), weights.bone_count());
    let mut data = vec![0.0; n * m];
    for v in 0..n {
        if let Some((bones, ws)) = weights.vertex(v) {
            for (&b, &w) in bones.iter().zip(ws) {
                data[v * m + b as usize] = w;
            }
        }
    }
    data
}

/// Runs `sinew weights`.
pub fn run(args: &WeightsArgs) -> Result<(), Failure> {
    let mesh = io::read_mesh(&args.mesh)?;
    let tgf = io::tgf::read(&args.skeleton)?;
    let skeleton = args.skeleton.display();
    if tgf.bones.is_empty() {
        return Err(format!("{skeleton}: the skeleton has no bones").into());
    }
    if args.influences == Some(0) {
        return Err("--influences must be at least 1".into());
    }
    // Bones, then the joints of no bone as points (zero-length segments).
    let mut bones: Vec<BoneSegment> = tgf
        .bones
        .iter()
        .map(|&[a, b]| BoneSegment {
            head: tgf.joints[a],
            tail: tgf.joints[b],
        })
        .collect();
    let points: Vec<usize> = (0..tgf.joints.len())
        .filter(|j| !tgf.bones.iter().any(|b| b.contains(j)))
        .collect();
    bones.extend(points.iter().map(|&j| BoneSegment {
        head: tgf.joints[j],
        tail: tgf.joints[j],
    }));
    let m = bones.len();
    let positions: &[DVec3] = match &mesh {
        Mesh::Tri(t) => t.positions(),
        Mesh::Tet(t) => t.positions(),
    };
    let n = positions.len();
    let all = args.influences.unwrap_or(m);
    let started = Instant::now();
    let data = match args.method {
        WeightMethod::Bbw => {
            let handles: Vec<BbwHandle> = bones
                .iter()
                .enumerate()
                .map(|(b, &s)| {
                    if b < tgf.bones.len() {
                        BbwHandle::Bone(s)
                    } else {
                        BbwHandle::Point(s.head)
                    }
                })
                .collect();
            let diagonal =
                sinew::geometry::mesh::Aabb::from_points(positions).map_or(0.0, |b| b.diagonal());
            let tolerance = args.tolerance.unwrap_or(1e-6 * diagonal);
            if !(tolerance.is_finite() && tolerance > 0.0) {
                return Err(format!("--tolerance must be positive, got {tolerance}").into());
            }
            // Name the first bone without a vertex on it, as the TGF numbers it.
            for (b, bone) in bones.iter().enumerate() {
                let nearest = positions
                    .iter()
                    .map(|&p| bone.distance(p))
                    .fold(f64::INFINITY, f64::min);
                if nearest > tolerance && b >= tgf.bones.len() {
                    return Err(format!(
                        "{skeleton}: point handle joint {} has no mesh vertex within \
                         {tolerance:e} of it (the nearest is {nearest:e} away)",
                        points[b - tgf.bones.len()] + 1
                    )
                    .into());
                }
                if nearest > tolerance {
                    let [tail, tip] = tgf.bones[b];
                    return Err(format!(
                        "{skeleton}: bone {} (joint {} to joint {}) has no mesh vertex within \
                         {tolerance:e} of it (the nearest is {nearest:e} away); bounded \
                         biharmonic weights need mesh vertices along every bone (a tet mesh \
                         of the volume sampled along the skeleton); is the skeleton inside \
                         the mesh? (--tolerance widens the test; bone-heat needs none)",
                        b + 1,
                        tail + 1,
                        tip + 1
                    )
                    .into());
                }
            }
            let options = BbwOptions {
                tolerance: Some(tolerance),
                partition_of_unity: if args.partition_unity {
                    PartitionOfUnity::Constrained
                } else if args.normalize {
                    PartitionOfUnity::Normalize
                } else {
                    PartitionOfUnity::AsSolved
                },
                influences: args.influences,
                ..Default::default()
            };
            let domain = match &mesh {
                Mesh::Tri(t) => BbwDomain::Triangles(t),
                Mesh::Tet(t) => BbwDomain::Tetrahedra(t),
            };
            let (w, report) = rig::bounded_biharmonic_weights(domain, &handles, &options)?;
            eprintln!(
                "bbw: {} boundary vertices, {} active-set steps in all (at most {} for a bone), \
                 {} coupled steps for the partition of unity, rows as solved sum to 1 within \
                 {:.2e}",
                report.boundary_vertices,
                report.iterations.iter().sum::<usize>(),
                report.iterations.iter().max().unwrap_or(&0),
                report.partition_iterations,
                report.partition_error
            );
            w.data
        }
        WeightMethod::BoneHeat => {
            let Mesh::Tri(tri) = &mesh else {
                return Err(format!(
                    "{}: bone-heat needs a triangle mesh (a surface); this is a tet mesh: \
                     use --method bbw",
                    args.mesh.display()
                )
                .into());
            };
            let options = BoneHeatOptions {
                influences: all,
                ..Default::default()
            };
            let (w, report) = rig::bone_heat_weights(tri, &bones, &options)?;
            if report.unheated > 0 {
                eprintln!(
                    "warning: bone heat: {} vertices see no bone (weights diffused from neighbours)",
                    report.unheated
                );
            }
            dense_of(&w)
        }
        WeightMethod::Distance => {
            let options = InverseDistanceOptions {
                influences: all,
                ..Default::default()
            };
            dense_of(&rig::inverse_distance_weights(positions, &bones, &options)?)
        }
    };
    let seconds = started.elapsed().as_secs_f64();
    write(&args.out, n, m, data)?;
    eprintln!(
        "wrote {} ({n} vertices x {m} handles, {:?} weights in {seconds:.3} s)",
        args.out.display(),
        args.method
    );
    Ok(())
}

fn write(path: &Path, n: usize, m: usize, data: Vec<f64>) -> Result<(), Failure> {
    let matrix = DenseMatrix::new(n, m, data)?;
    io::dmat::write_file(path, &matrix)?;
    Ok(())
}
