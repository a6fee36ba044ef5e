//! `sinew convert IN --out OUT.glb|OUT.gltf`: writes any input Sinew reads as glTF
//! (`sinew_geometry::io::gltf_write`; the output's extension picks GLB or `.gltf` with a
//! `.bin` beside it).
//!
//! - glTF (`.gltf`, `.glb`): re-exported through the readers and the writer; meshes,
//!   skins, morph targets and every clip are kept.
//! - Static meshes (OBJ, OFF, PLY, STL): one node drawing one mesh, with area-weighted
//!   vertex normals (the sum of the unnormalized face normals around each vertex).
//! - Tet meshes (Medit `.mesh`, Gmsh `.msh`, TetGen `.node`/`.ele`): the boundary
//!   surface, its vertices compacted to those the boundary uses (in their original
//!   order), with normals as above.
//! - BVH: one node per joint (in HIERARCHY order, end sites excluded), its rest TRS the
//!   BVH offset (the file's units and axes, as the BVH reader gives them), and one clip,
//!   `motion`: keys at `k * frame_time`, LINEAR, a rotation channel for every joint and a
//!   translation channel for every joint with position channels. `--mesh bones` adds a
//!   bone mesh: an octahedron from each joint to each child joint (and end site), skinned
//!   rigidly to the parent joint (weight 1).
//! - A libigl rig (`MESH --skeleton S.tgf --weights W.dmat|bone-heat [--pose P.txt ...]
//!   [--fps F]`): joint node `b` for TGF bone `b`, placed at the bone's tail joint,
//!   parented like `Tgf::bone_parents`, rest rotation identity, inverse bind the inverse
//!   of its rest world matrix; one more node draws the mesh, skinned by all joint nodes.
//!   Rotating node `b` by a pose line's relative rotation then moves the mesh exactly as
//!   libigl's forward kinematics (`sinew skin MESH --skeleton ...`) does. Weights come
//!   from the DMAT (negative entries are dropped with a warning; rows are normalized by
//!   the writer, which warns) or, with `--weights bone-heat [--influences K]`, from
//!   `sinew_solver::rig::bone_heat_weights`. The clip `poses` (written when any `--pose`
//!   is given) has the rest pose at `t = 0` and pose file `k` (1-based) at `t = k / fps`
//!   (default fps 30), LINEAR rotation channels on every joint node.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use sinew::geometry::glam::{DQuat, DVec3, Mat4, Quat, Vec3};
use sinew::geometry::io::gltf_animation::Skin;
use sinew::geometry::io::gltf_skin::{Primitive, RawInfluences};
use sinew::geometry::io::gltf_write::{
    ChannelPath, DocumentAnimation, DocumentChannel, DocumentMesh, DocumentNode, GltfDocument,
    KeyInterpolation, KeySampler,
};
use sinew::geometry::io::{self, Mesh, bvh};
use sinew::geometry::transform::Transform;
use sinew::geometry::{TriMesh, io::tgf::Tgf};
use sinew::solver::rig::{self, BoneHeatOptions, BoneSegment, SkinWeights, WeightNormalization};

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

/// Area-weighted unit vertex normals (zero where no face has area).
fn area_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut n = vec![DVec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let face = (b - a).cross(c - a);
        for &i in t {
            n[i as usize] += face;
        }
    }
    n.iter().map(|v| v.normalize_or_zero().as_vec3()).collect()
}

fn primitive(positions: &[DVec3], triangles: Vec<[u32; 3]>) -> Primitive {
    Primitive {
        index: 0,
        normals: Some(area_normals(positions, &triangles)),
        positions: positions.iter().map(|p| p.as_vec3()).collect(),
        texcoords: Vec::new(),
        triangles,
        influences: None,
        targets: Vec::new(),
    }
}

/// A static mesh, or a tet mesh's compacted boundary (see the module documentation).
fn mesh_document(path: &Path) -> Result<GltfDocument, Failure> {
    let (positions, triangles) = match io::read_mesh(path)? {
        Mesh::Tri(m) => (m.positions().to_vec(), m.triangles().to_vec()),
        Mesh::Tet(t) => {
            let boundary = t.boundary_mesh();
            let mut map = vec![u32::MAX; boundary.positions().len()];
            for tri in boundary.triangles() {
                for &i in tri {
                    map[i as usize] = 0;
                }
            }
            let mut positions = Vec::new();
            for (i, m) in map.iter_mut().enumerate() {
                if *m == 0 {
                    *m = u32::try_from(positions.len())?;
                    positions.push(boundary.positions()[i]);
                }
            }
            let triangles = boundary
                .triangles()
                .iter()
                .map(|t| t.map(|i| map[i as usize]))
                .collect();
            (positions, triangles)
        }
    };
    if triangles.is_empty() {
        return Err(format!("{}: the mesh has no triangles", path.display()).into());
    }
    let mesh = DocumentMesh {
        name: String::new(),
        primitives: vec![primitive(&positions, triangles)],
        weights: Vec::new(),
    };
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(GltfDocument {
        nodes: vec![DocumentNode::new(name, Transform::IDENTITY).with_mesh(0, None)],
        meshes: vec![mesh],
        ..Default::default()
    })
}

/// An octahedron from `a` to `b` (width a fifth of the length), every vertex on `joint`.
fn push_octahedron(
    a: DVec3,
    b: DVec3,
    joint: u32,
    positions: &mut Vec<DVec3>,
    triangles: &mut Vec<[u32; 3]>,
    joints: &mut Vec<u32>,
) -> Result<(), Failure> {
    let axis = b - a;
    let length = axis.length();
    if length <= 0.0 || !length.is_finite() {
        return Ok(());
    }
    let d = axis / length;
    let (u, v) = d.any_orthonormal_pair();
    let r = 0.1 * length;
    let mid = a + 0.2 * axis;
    let first = u32::try_from(positions.len())?;
    positions.extend([a, b, mid + r * u, mid + r * v, mid - r * u, mid - r * v]);
    joints.extend([joint; 6]);
    for k in 0..4u32 {
        let (p, q) = (first + 2 + k, first + 2 + (k + 1) % 4);
        triangles.push([first, q, p]);
        triangles.push([first + 1, p, q]);
    }
    Ok(())
}

/// Rigid influences: one joint per vertex with weight 1, padded to 4 slots.
fn rigid_influences(joints: &[u32]) -> RawInfluences {
    let mut inf = RawInfluences {
        slots: 4,
        joints: Vec::with_capacity(joints.len() * 4),
        weights: Vec::with_capacity(joints.len() * 4),
    };
    for &j in joints {
        inf.joints.extend([j, 0, 0, 0]);
        inf.weights.extend([1.0, 0.0, 0.0, 0.0]);
    }
    inf
}

/// A BVH's skeleton and motion (see the module documentation).
fn bvh_document(path: &Path, bones: bool) -> Result<GltfDocument, Failure> {
    let motion = bvh::read(path, &bvh::BvhReadOptions::default())?;
    for w in &motion.warnings {
        eprintln!("warning: {}: {w}", path.display());
    }
    let skeleton = motion.skeleton()?;
    let n = skeleton.joint_count();
    let mut nodes: Vec<DocumentNode> = (0..n)
        .map(|j| {
            DocumentNode::new(skeleton.names()[j].clone(), skeleton.rest_local()[j])
                .with_children(skeleton.children(j).to_vec())
        })
        .collect();
    let mut doc = GltfDocument::default();
    if motion.frame_count() > 0 {
        let times: Vec<f32> = (0..motion.frame_count())
            .map(|k| (k as f64 * motion.frame_time()) as f32)
            .collect();
        if times.windows(2).any(|w| w[0] >= w[1]) {
            return Err(format!(
                "{}: the frame time {} does not give increasing key times",
                path.display(),
                motion.frame_time()
            )
            .into());
        }
        let mut translations = vec![Vec::new(); n];
        let mut rotations = vec![Vec::new(); n];
        let mut local = skeleton.rest_local().to_vec();
        for f in 0..motion.frame_count() {
            motion.local_pose(f, &mut local)?;
            for (j, t) in local.iter().enumerate() {
                translations[j].extend_from_slice(&t.translation.to_array());
                rotations[j].extend_from_slice(&t.rotation.normalize().to_array());
            }
        }
        let mut channels = Vec::new();
        for (j, joint) in motion.joints().iter().enumerate() {
            if joint.channels.iter().any(|c| !c.is_rotation()) {
                channels.push(DocumentChannel {
                    node: j,
                    path: ChannelPath::Translation,
                    sampler: KeySampler {
                        interpolation: KeyInterpolation::Linear,
                        times: times.clone(),
                        values: std::mem::take(&mut translations[j]),
                    },
                });
            }
            channels.push(DocumentChannel {
                node: j,
                path: ChannelPath::Rotation,
                sampler: KeySampler {
                    interpolation: KeyInterpolation::Linear,
                    times: times.clone(),
                    values: std::mem::take(&mut rotations[j]),
                },
            });
        }
        doc.animations.push(DocumentAnimation {
            name: "motion".into(),
            channels,
        });
    }
    if bones {
        let world = skeleton.rest_world();
        let at = |j: usize| world[j].w_axis.truncate().as_dvec3();
        let (mut positions, mut triangles, mut joints) = (Vec::new(), Vec::new(), Vec::new());
        for (j, joint) in motion.joints().iter().enumerate() {
            if let Some(p) = joint.parent {
                push_octahedron(
                    at(p),
                    at(j),
                    u32::try_from(p)?,
                    &mut positions,
                    &mut triangles,
                    &mut joints,
                )?;
            }
        }
        for e in motion.end_sites() {
            let tip = world[e.parent]
                .transform_point3(e.offset.as_vec3())
                .as_dvec3();
            push_octahedron(
                at(e.parent),
                tip,
                u32::try_from(e.parent)?,
                &mut positions,
                &mut triangles,
                &mut joints,
            )?;
        }
        if triangles.is_empty() {
            return Err(format!("{}: no bone has a length to draw", path.display()).into());
        }
        let mut prim = primitive(&positions, triangles);
        prim.influences = Some(rigid_influences(&joints));
        doc.meshes.push(DocumentMesh {
            name: "bones".into(),
            primitives: vec![prim],
            weights: Vec::new(),
        });
        nodes.push(DocumentNode::new("bones", Transform::IDENTITY).with_mesh(0, Some(0)));
        doc.skins.push(Skin {
            name: "skeleton".into(),
            joints: (0..n).collect(),
            inverse_bind: skeleton.inverse_bind().to_vec(),
            skeleton_root: None,
            root: None,
            has_inverse_bind_matrices: true,
        });
    }
    doc.nodes = nodes;
    Ok(doc)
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
        let segments: Vec<BoneSegment> = tgf
            .bones
            .iter()
            .map(|&[a, b]| BoneSegment {
                head: tgf.joints[a],
                tail: tgf.joints[b],
            })
            .collect();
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

/// glTF influences of skin weights: the positive weights of each vertex (negative ones
/// dropped, with a warning), slots rounded up to a multiple of 4.
fn influences_of(weights: &SkinWeights) -> RawInfluences {
    let n = weights.vertex_count();
    let mut per: Vec<Vec<(u32, f32)>> = Vec::with_capacity(n);
    let mut dropped = 0usize;
    for v in 0..n {
        let (bones, ws) = weights.vertex(v).unwrap_or_default();
        let mut list = Vec::with_capacity(bones.len());
        for (&b, &w) in bones.iter().zip(ws) {
            if w > 0.0 {
                list.push((b, w as f32));
            } else if w < 0.0 {
                dropped += 1;
            }
        }
        per.push(list);
    }
    if dropped > 0 {
        eprintln!(
            "warning: {dropped} negative weights were dropped (glTF weights are not negative)"
        );
    }
    let slots = per
        .iter()
        .map(Vec::len)
        .max()
        .unwrap_or(0)
        .max(1)
        .div_ceil(4)
        * 4;
    let mut inf = RawInfluences {
        slots,
        joints: vec![0; n * slots],
        weights: vec![0.0; n * slots],
    };
    for (v, list) in per.iter().enumerate() {
        for (s, &(b, w)) in list.iter().enumerate() {
            inf.joints[v * slots + s] = b;
            inf.weights[v * slots + s] = w;
        }
    }
    inf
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
    let parents = tgf.bone_parents();
    rig::bone_order(&parents).map_err(|e| format!("{}: {e}", skeleton.display()))?;
    if !(args.fps.is_finite() && args.fps > 0.0) {
        return Err(format!("--fps must be positive, got {}", args.fps).into());
    }
    let poses: Vec<Vec<DQuat>> = args
        .pose
        .iter()
        .map(|p| crate::skin::read_pose(p, m))
        .collect::<Result<_, _>>()?;
    let w = rig_weights(&mesh, &tgf, weights, args.influences)?;
    let head = |b: usize| tgf.joints[tgf.bones[b][0]];
    let mut nodes: Vec<DocumentNode> = (0..m)
        .map(|b| {
            let offset = match parents[b] {
                Some(p) => head(b) - head(p),
                None => head(b),
            };
            DocumentNode::new(
                format!("bone {b}"),
                Transform::from_translation(offset.as_vec3()),
            )
        })
        .collect();
    for (b, p) in parents.iter().enumerate() {
        if let Some(p) = *p {
            nodes[p].children.push(b);
        }
    }
    let mut prim = primitive(mesh.positions(), mesh.triangles().to_vec());
    prim.influences = Some(influences_of(&w));
    nodes.push(DocumentNode::new("mesh", Transform::IDENTITY).with_mesh(0, Some(0)));
    let skin = Skin {
        name: "rig".into(),
        joints: (0..m).collect(),
        inverse_bind: (0..m)
            .map(|b| Mat4::from_translation(-head(b).as_vec3()))
            .collect(),
        skeleton_root: None,
        root: None,
        has_inverse_bind_matrices: true,
    };
    let mut animations = Vec::new();
    if !poses.is_empty() {
        let times: Vec<f32> = (0..=poses.len()).map(|k| k as f32 / args.fps).collect();
        let channels = (0..m)
            .map(|b| {
                let mut values = Quat::IDENTITY.to_array().to_vec();
                for p in &poses {
                    values.extend_from_slice(&p[b].normalize().as_quat().to_array());
                }
                DocumentChannel {
                    node: b,
                    path: ChannelPath::Rotation,
                    sampler: KeySampler {
                        interpolation: KeyInterpolation::Linear,
                        times: times.clone(),
                        values,
                    },
                }
            })
            .collect();
        animations.push(DocumentAnimation {
            name: "poses".into(),
            channels,
        });
    }
    Ok(GltfDocument {
        nodes,
        meshes: vec![DocumentMesh {
            name: "mesh".into(),
            primitives: vec![prim],
            weights: Vec::new(),
        }],
        skins: vec![skin],
        animations,
        scene_roots: Vec::new(),
    })
}
