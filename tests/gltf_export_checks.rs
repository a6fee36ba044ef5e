//! Every kind of glTF file Sinew exports, written into one folder for the checks that run
//! outside Rust: the Khronos validator (`tools/gltf-validate/validate.mjs`) and playback
//! in three.js (`tools/gltf-reference/playback.mjs`).
//!
//! - `convert/`: `sinew convert` of a BVH (01_01 with `--mesh bones`, and without), the
//!   libigl arm rig (mesh, TGF, DMAT and two pose files), the same mesh with
//!   `--weights bone-heat`, static meshes (OBJ, OFF, PLY, STL) and tet meshes (Medit,
//!   TetGen), and a glTF re-export, as GLB and as `.gltf` + `.bin`.
//! - `playback/`: the playback cases, each `NAME.glb` and `NAME.expected.json`: Sinew's
//!   own world-space vertex positions of every mesh primitive at several times of the
//!   first clip (its keys and between them), evaluated from the in-memory document with
//!   the solver's skinning and blendshapes ([`DocumentPlayer`]), not by reading the
//!   written file back. The cases are built by the same library functions as
//!   `sinew convert` uses; one case is one line of [`playback_cases_are_written`]. The
//!   cases: BVH 01_01 with its bone mesh, the libigl arm rig, the arm with bone-heat
//!   weights, example 19's character, CesiumMan re-exported, and a vertex animation with
//!   one morph target per frame and a LINEAR weights channel (the form of Sinew's
//!   bakes). Files made without a document in memory take [`write_expected`].
//!
//! `crates/geometry/tests/gltf_write.rs` writes its round-trip files beside them. With
//! `SINEW_GLTF_OUT` set the files go there (CI sets it and then runs both scripts on the
//! folder), else into a temporary folder.
//!
//! The expected values are checked here too, where an independent evaluation exists:
//! the CesiumMan re-export against [`GltfCharacter`] on the file as read (within 1e-5 of
//! the bounding-box diagonal, the tolerance three.js is held to).

use sinew_testsupport::testdata;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use sinew::geometry::clip::{Clip, Pose};
use sinew::geometry::curve::{Interpolation, Track};
use sinew::geometry::glam::{Mat4, Quat, Vec3};
use sinew::geometry::io::gltf_write::{
    BvhExportOptions, ChannelPath, GltfDocument, KeyInterpolation, KeySampler,
};
use sinew::geometry::io::{self, bvh, gltf_skin};
use sinew::geometry::{Skeleton, Transform, generate};
use sinew::solver::rig::{
    self, Blendshapes, BoneHeatOptions, BonePalette, GltfCharacter, Influences, SkinWeights,
    SkinningMethod, TgfRigOptions, linear_blend_skin,
};

#[allow(dead_code)]
#[path = "../examples/19_export_gltf.rs"]
mod example_19;

/// Playback tolerance, relative to the bounding-box diagonal of a frame.
const RELATIVE_TOLERANCE: f32 = 1e-5;

/// The folder every file goes to (see the module documentation).
fn out_dir(sub: &str) -> PathBuf {
    let base = match std::env::var_os("SINEW_GLTF_OUT") {
        Some(dir) => PathBuf::from(dir),
        None => std::env::temp_dir().join(format!("sinew-gltf-export-{}", std::process::id())),
    };
    let dir = base.join(sub);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// One posed primitive: the node drawing it, its index in the mesh, world positions.
struct Posed {
    node: usize,
    primitive: usize,
    positions: Vec<Vec3>,
}

/// Sinew's evaluation of a [`GltfDocument`] in memory: the nodes as a [`Skeleton`]
/// (depth-first from the roots), each animation as a [`Clip`] of [`Track`]s made from
/// its samplers (glTF 2.0 section 3.11 and Appendix C, as [`Track`] implements them),
/// then per primitive the morph targets ([`Blendshapes`], `V = V_0 + sum_k w_k D_k`) and
/// linear blend skinning with `M_j = W(joint j) * IBM_j` ([`linear_blend_skin`]), or the
/// node's world matrix for a primitive without a skin.
struct DocumentPlayer<'a> {
    doc: &'a GltfDocument,
    skeleton: Skeleton,
    joint_of_node: Vec<usize>,
    first_slot: Vec<Option<usize>>,
    clips: Vec<Clip>,
    rest: Pose,
}

fn track<T: sinew::geometry::curve::Animatable>(s: &KeySampler, values: Vec<T>) -> Track<T> {
    match s.interpolation {
        KeyInterpolation::Linear => Track::new(s.times.clone(), values, Interpolation::Linear),
        KeyInterpolation::Step => Track::new(s.times.clone(), values, Interpolation::Step),
        KeyInterpolation::CubicSpline => Track::cubic_spline(s.times.clone(), &values),
    }
    .unwrap()
}

impl<'a> DocumentPlayer<'a> {
    fn new(doc: &'a GltfDocument) -> Self {
        let n = doc.nodes.len();
        let mut parent = vec![None; n];
        for (i, node) in doc.nodes.iter().enumerate() {
            for &c in &node.children {
                parent[c] = Some(i);
            }
        }
        let mut order = Vec::with_capacity(n);
        let mut stack: Vec<usize> = (0..n).rev().filter(|&i| parent[i].is_none()).collect();
        while let Some(i) = stack.pop() {
            order.push(i);
            stack.extend(doc.nodes[i].children.iter().rev());
        }
        assert_eq!(order.len(), n, "the nodes are not a forest");
        let mut joint_of_node = vec![0; n];
        for (j, &i) in order.iter().enumerate() {
            joint_of_node[i] = j;
        }
        let skeleton = Skeleton::new(
            order.iter().map(|&i| doc.nodes[i].name.clone()).collect(),
            order
                .iter()
                .map(|&i| parent[i].map(|p| joint_of_node[p]))
                .collect(),
            order.iter().map(|&i| doc.nodes[i].transform).collect(),
        )
        .unwrap();
        let mut first_slot = vec![None; n];
        let mut weights = Vec::new();
        for (i, node) in doc.nodes.iter().enumerate() {
            let Some(m) = node.mesh else { continue };
            let mesh = &doc.meshes[m];
            let count = mesh.primitives[0].targets.len();
            if count == 0 {
                continue;
            }
            first_slot[i] = Some(weights.len());
            let defaults = node.weights.as_ref().unwrap_or(&mesh.weights);
            weights.extend((0..count).map(|k| defaults.get(k).copied().unwrap_or(0.0)));
        }
        let mut clips = Vec::new();
        for anim in &doc.animations {
            let mut clip = Clip::new(anim.name.clone(), n, weights.len());
            for ch in &anim.channels {
                let s = &ch.sampler;
                let joint = joint_of_node[ch.node];
                match ch.path {
                    ChannelPath::Translation | ChannelPath::Scale => {
                        let v = s
                            .values
                            .chunks_exact(3)
                            .map(|c| Vec3::new(c[0], c[1], c[2]))
                            .collect();
                        let t = Some(track(s, v));
                        let tracks = clip.joint_mut(joint).unwrap();
                        if ch.path == ChannelPath::Translation {
                            tracks.translation = t;
                        } else {
                            tracks.scale = t;
                        }
                    }
                    ChannelPath::Rotation => {
                        let v = s
                            .values
                            .chunks_exact(4)
                            .map(|c| Quat::from_xyzw(c[0], c[1], c[2], c[3]))
                            .collect();
                        clip.joint_mut(joint).unwrap().rotation = Some(track(s, v));
                    }
                    ChannelPath::Weights => {
                        let first = first_slot[ch.node].unwrap();
                        let m = doc.meshes[doc.nodes[ch.node].mesh.unwrap()].primitives[0]
                            .targets
                            .len();
                        for k in 0..m {
                            let v = s.values.iter().skip(k).step_by(m).copied().collect();
                            clip.set_weight(first + k, track(s, v)).unwrap();
                        }
                    }
                }
            }
            clips.push(clip);
        }
        let rest = Pose {
            local: skeleton.rest_local().to_vec(),
            weights,
        };
        DocumentPlayer {
            doc,
            skeleton,
            joint_of_node,
            first_slot,
            clips,
            rest,
        }
    }

    /// Every primitive of every mesh node, posed by clip `clip` at time `t`.
    fn evaluate(&self, clip: Option<usize>, t: f32) -> Vec<Posed> {
        let mut pose = self.rest.clone();
        if let Some(c) = clip {
            self.clips[c].sample(t, &mut pose).unwrap();
        }
        let mut world = vec![Mat4::IDENTITY; self.doc.nodes.len()];
        self.skeleton
            .forward_kinematics(&pose.local, &mut world)
            .unwrap();
        let mut out = Vec::new();
        for (i, node) in self.doc.nodes.iter().enumerate() {
            let Some(m) = node.mesh else { continue };
            for (p, prim) in self.doc.meshes[m].primitives.iter().enumerate() {
                let nv = prim.positions.len();
                let mut morphed = prim.positions.clone();
                if !prim.targets.is_empty() {
                    let mut shapes = Blendshapes::new(nv);
                    for target in &prim.targets {
                        shapes.add_dense(target.positions.as_deref(), None).unwrap();
                    }
                    let first = self.first_slot[i].unwrap();
                    let w = &pose.weights[first..first + prim.targets.len()];
                    shapes.apply(&prim.positions, w, &mut morphed).unwrap();
                }
                let positions = match node.skin {
                    Some(s) => {
                        let skin = &self.doc.skins[s];
                        let matrices: Vec<Mat4> = skin
                            .joints
                            .iter()
                            .zip(&skin.inverse_bind)
                            .map(|(&j, ibm)| world[self.joint_of_node[j]] * *ibm)
                            .collect();
                        let raw = prim.influences.as_ref().unwrap();
                        let (influences, _) = Influences::from_raw(raw, skin.joints.len()).unwrap();
                        let mut palette = BonePalette::linear_only(matrices.len());
                        palette.set_matrices(&matrices).unwrap();
                        let mut skinned = vec![Vec3::ZERO; nv];
                        linear_blend_skin(&morphed, &influences, &palette, &mut skinned).unwrap();
                        skinned
                    }
                    None => {
                        let w = world[self.joint_of_node[i]];
                        morphed.iter().map(|v| w.transform_point3(*v)).collect()
                    }
                };
                out.push(Posed {
                    node: i,
                    primitive: p,
                    positions,
                });
            }
        }
        out
    }
}

/// Times to check: some key times of the clip (the first two, a third, a half, the
/// last) and, after each, the midpoint to the next key and a point at 30% of the way.
fn check_times(doc: &GltfDocument, clip: usize) -> Vec<f32> {
    let mut keys: Vec<f32> = doc.animations[clip]
        .channels
        .iter()
        .flat_map(|c| c.sampler.times.iter().copied())
        .collect();
    keys.sort_by(f32::total_cmp);
    keys.dedup();
    let n = keys.len();
    let mut picks = vec![0, 1.min(n - 1), n / 3, n / 2, n - 1];
    picks.sort_unstable();
    picks.dedup();
    let mut times = Vec::new();
    for &k in &picks {
        times.push(keys[k]);
        if k + 1 < n {
            let (a, b) = (keys[k], keys[k + 1]);
            times.push(a + 0.5 * (b - a));
            times.push(a + 0.3 * (b - a));
        }
    }
    times.sort_by(f32::total_cmp);
    times.dedup();
    times
}

fn diagonal(points: &[Vec3]) -> f32 {
    let (lo, hi) = points.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    (hi - lo).length()
}

/// Writes `NAME.glb` and `NAME.expected.json` (see [`write_expected`]) with the
/// document's own evaluation ([`DocumentPlayer`]) at [`check_times`] of its first clip,
/// or of its node transforms when it has no clip.
fn write_playback_case(dir: &Path, name: &str, doc: &GltfDocument) {
    let file = format!("{name}.glb");
    let warnings = doc.write_glb_file(&dir.join(&file)).unwrap();
    assert!(warnings.is_empty(), "{name}: {warnings:?}");
    let player = DocumentPlayer::new(doc);
    let (clip, times) = if doc.animations.is_empty() {
        (None, vec![0.0])
    } else {
        (Some(0), check_times(doc, 0))
    };
    write_expected(dir, name, &file, clip, &times, |t| player.evaluate(clip, t));
}

/// Writes `NAME.expected.json`, the format `playback.mjs` reads: the file it describes
/// (`file`, relative to `dir`), the clip (an animation index, or `null` for the node
/// transforms), the times, and per time every mesh primitive's world positions from
/// `pose(t)`, flat. For files written without a [`GltfDocument`] in memory (a streamed
/// bake), `pose` gives the positions the file was made from.
fn write_expected(
    dir: &Path,
    name: &str,
    file: &str,
    clip: Option<usize>,
    times: &[f32],
    pose: impl Fn(f32) -> Vec<Posed>,
) {
    let mut json = String::new();
    write!(
        json,
        "{{\"file\":\"{file}\",\"generator\":\"tests/gltf_export_checks.rs\",\"clip\":{},\"times\":[{}],\"frames\":[",
        clip.map_or("null".to_string(), |c| c.to_string()),
        times
            .iter()
            .map(|t| format!("{}", f64::from(*t)))
            .collect::<Vec<_>>()
            .join(",")
    )
    .unwrap();
    let mut vertices = 0;
    for (k, &t) in times.iter().enumerate() {
        let posed = pose(t);
        assert!(!posed.is_empty(), "{name}: nothing to compare");
        json.push_str(if k == 0 { "[" } else { ",[" });
        for (p, prim) in posed.iter().enumerate() {
            assert!(
                prim.positions.iter().all(|v| v.is_finite()),
                "{name} at {t}: a position is not finite"
            );
            vertices += prim.positions.len();
            write!(
                json,
                "{}{{\"node\":{},\"primitive\":{},\"positions\":[",
                if p == 0 { "" } else { "," },
                prim.node,
                prim.primitive
            )
            .unwrap();
            for (v, x) in prim.positions.iter().enumerate() {
                write!(
                    json,
                    "{}{},{},{}",
                    if v == 0 { "" } else { "," },
                    x.x,
                    x.y,
                    x.z
                )
                .unwrap();
            }
            json.push_str("]}");
        }
        json.push(']');
    }
    json.push_str("]}\n");
    std::fs::write(dir.join(format!("{name}.expected.json")), json).unwrap();
    eprintln!(
        "{name}: {file}, {} times of clip {clip:?}, {vertices} vertex positions",
        times.len()
    );
}

/// A vertex animation in the form of Sinew's bakes: a grid with one morph target per
/// frame (a travelling wave, frame `k`'s displacement `0.1 sin(2 pi (x - k / 4))` along
/// z), driven by one LINEAR weights channel whose key `k` is the unit vector `e_k`.
fn morph_per_frame_case() -> GltfDocument {
    use sinew::geometry::io::gltf_skin::MorphTarget;
    use sinew::geometry::io::gltf_write::{
        DocumentAnimation, DocumentChannel, DocumentMesh, DocumentNode,
    };
    let grid = generate::grid(8, 4, 2.0, 1.0).unwrap();
    let frames = 6;
    let positions: Vec<Vec3> = grid.positions().iter().map(|p| p.as_vec3()).collect();
    let mut mesh = DocumentMesh::new("baked", positions.clone(), grid.triangles().to_vec());
    for k in 0..frames {
        let phase = k as f32 / 4.0;
        let d = positions
            .iter()
            .map(|p| {
                Vec3::new(
                    0.0,
                    0.0,
                    0.1 * (std::f32::consts::TAU * (p.x - phase)).sin(),
                )
            })
            .collect();
        mesh.primitives[0].targets.push(MorphTarget {
            positions: Some(d),
            normals: None,
        });
    }
    mesh.weights = vec![0.0; frames];
    let times: Vec<f32> = (0..frames).map(|k| k as f32 / 24.0).collect();
    let mut values = vec![0.0; frames * frames];
    for k in 0..frames {
        values[k * frames + k] = 1.0;
    }
    GltfDocument {
        nodes: vec![DocumentNode::new("baked", Transform::IDENTITY).with_mesh(0, None)],
        meshes: vec![mesh],
        animations: vec![DocumentAnimation {
            name: "bake".into(),
            channels: vec![DocumentChannel {
                node: 0,
                path: ChannelPath::Weights,
                sampler: KeySampler {
                    interpolation: KeyInterpolation::Linear,
                    times,
                    values,
                },
            }],
        }],
        ..Default::default()
    }
}

fn read_pose(path: &Path) -> Vec<sinew::geometry::glam::DQuat> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            sinew::geometry::glam::DQuat::from_xyzw(v[0], v[1], v[2], v[3])
        })
        .collect()
}

/// The second pose of the arm (rotations about the bones' tails).
fn second_pose() -> Vec<sinew::geometry::glam::DQuat> {
    use sinew::geometry::glam::DQuat;
    vec![
        DQuat::from_rotation_x(0.4),
        DQuat::from_rotation_y(0.6),
        DQuat::from_rotation_z(-0.6),
        DQuat::from_rotation_x(0.4),
    ]
}

/// BVH 01_01 with its bone mesh (`sinew convert 01_01.bvh --mesh bones`).
fn bvh_case() -> Option<GltfDocument> {
    let file = testdata::file("assets/bvh/01_01.bvh")?;
    let motion = bvh::read(&file, &bvh::BvhReadOptions::default()).unwrap();
    Some(GltfDocument::from_bvh(&motion, &BvhExportOptions { bone_mesh: true }).unwrap())
}

/// The libigl arm: DMAT weights, the reference pose and a second one, 4 poses a second.
fn rig_case() -> Option<GltfDocument> {
    let mesh = io::obj::read(&testdata::file("assets/skin/arm.obj")?).unwrap();
    let tgf = io::tgf::read(&testdata::file("assets/skin/arm.tgf")?).unwrap();
    let dmat = io::dmat::read(&testdata::file("assets/skin/arm-weights.dmat")?).unwrap();
    let pose = read_pose(&testdata::file(
        "reference/arm_pose_local_rotations_xyzw.txt",
    )?);
    let weights = SkinWeights::from_dense(dmat.rows(), dmat.cols(), dmat.data()).unwrap();
    let options = TgfRigOptions { fps: 4.0 };
    let poses = [pose, second_pose()];
    Some(
        rig::tgf_rig_document(&mesh, &tgf, &weights, &poses, &options)
            .unwrap()
            .0,
    )
}

/// The arm mesh rigged automatically (bone heat, 3 influences), posed by the second pose.
fn bone_heat_case() -> Option<GltfDocument> {
    let mesh = io::obj::read(&testdata::file("assets/skin/arm.obj")?).unwrap();
    let tgf = io::tgf::read(&testdata::file("assets/skin/arm.tgf")?).unwrap();
    let segments = rig::tgf_bone_segments(&tgf).unwrap();
    let options = BoneHeatOptions {
        influences: 3,
        ..Default::default()
    };
    let (weights, _) = rig::bone_heat_weights(&mesh, &segments, &options).unwrap();
    let poses = [second_pose()];
    Some(
        rig::tgf_rig_document(&mesh, &tgf, &weights, &poses, &TgfRigOptions { fps: 2.0 })
            .unwrap()
            .0,
    )
}

/// A sample model read and written again.
fn reexport_case(rel: &str) -> Option<GltfDocument> {
    let file = testdata::file(rel)?;
    Some(GltfDocument::read(&file).unwrap())
}

/// Example 19 has what its documentation says: a skin, a morph target, and channels
/// of every interpolation and of morph weights.
#[test]
fn example_19_uses_every_interpolation() {
    let doc = example_19::character().unwrap();
    assert_eq!(doc.skins.len(), 1);
    assert!(doc.skins[0].joints.len() >= 3);
    assert_eq!(doc.meshes[0].primitives[0].targets.len(), 1);
    let channels = &doc.animations[0].channels;
    for i in [
        KeyInterpolation::Linear,
        KeyInterpolation::Step,
        KeyInterpolation::CubicSpline,
    ] {
        assert!(
            channels.iter().any(|c| c.sampler.interpolation == i),
            "{i:?}"
        );
    }
    for p in [
        ChannelPath::Translation,
        ChannelPath::Rotation,
        ChannelPath::Scale,
        ChannelPath::Weights,
    ] {
        assert!(channels.iter().any(|c| c.path == p), "{p:?}");
    }
}

#[test]
fn playback_cases_are_written() {
    let dir = out_dir("playback");
    // One line per case: its name and the document Sinew writes.
    let cases: Vec<(&str, Option<GltfDocument>)> = vec![
        ("bvh_01_01_bones", bvh_case()),
        ("libigl_arm_rig", rig_case()),
        ("bone_heat_arm", bone_heat_case()),
        (
            "example_19_character",
            Some(example_19::character().unwrap()),
        ),
        (
            "CesiumMan_reexport",
            reexport_case("assets/gltf/CesiumMan.glb"),
        ),
        ("morph_per_frame", Some(morph_per_frame_case())),
    ];
    let mut written = 0;
    for (name, doc) in &cases {
        match doc {
            Some(doc) => {
                write_playback_case(&dir, name, doc);
                written += 1;
            }
            None => eprintln!("{name}: skipped (SINEW_TESTDATA is not set)"),
        }
    }
    assert!(written >= 1);
}

/// The in-memory evaluation of a re-exported document equals [`GltfCharacter`] on the
/// scene it came from, at every time the playback checks.
#[test]
fn document_player_agrees_with_gltf_character() {
    let Some(file) = testdata::file("assets/gltf/CesiumMan.glb") else {
        return;
    };
    let scene = gltf_skin::read(&file).unwrap();
    let doc = GltfDocument::from_scene(&scene).unwrap();
    let player = DocumentPlayer::new(&doc);
    let mut character = GltfCharacter::new(scene).unwrap();
    let mut worst_ratio = 0.0f32;
    for t in check_times(&doc, 0) {
        character
            .evaluate(Some(0), t, SkinningMethod::Linear)
            .unwrap();
        let ours = player.evaluate(Some(0), t);
        let theirs = character.primitives();
        assert_eq!(ours.len(), theirs.len());
        for (a, b) in ours.iter().zip(theirs) {
            assert_eq!((a.node, a.primitive), (b.node, b.primitive));
            let d = diagonal(&b.positions);
            let worst = a
                .positions
                .iter()
                .zip(&b.positions)
                .map(|(x, y)| (*x - *y).length())
                .fold(0.0f32, f32::max);
            assert!(
                worst <= RELATIVE_TOLERANCE * d,
                "t = {t}: {worst} (diagonal {d})"
            );
            worst_ratio = worst_ratio.max(worst / d);
        }
    }
    eprintln!(
        "CesiumMan: document player vs GltfCharacter, worst {worst_ratio:.2e} of the diagonal"
    );
}

fn convert(args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .arg("convert")
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "sinew convert {args:?}: {stderr}");
    stderr
}

fn os<P: AsRef<std::ffi::OsStr> + ?Sized>(p: &P) -> &std::ffi::OsStr {
    p.as_ref()
}

/// Reads a written file back: the number of mesh instances, skins and clips.
fn counts(path: &Path) -> (usize, usize, usize) {
    let scene = gltf_skin::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (
        scene.instances.len(),
        scene.animation.skins.len(),
        scene.animation.clips.len(),
    )
}

#[test]
fn convert_outputs_are_written() {
    let dir = out_dir("convert");
    // Static meshes written here in every format Sinew reads.
    let sphere = generate::icosphere(1.0, 2).unwrap();
    let torus = generate::torus(1.0, 0.3, 24, 12).unwrap();
    let obj = dir.join("icosphere.obj");
    io::obj::write_file(&obj, &sphere).unwrap();
    let ply = dir.join("torus.ply");
    io::ply::write_file(&ply, &torus, io::ply::PlyEncoding::BinaryLittleEndian).unwrap();
    let stl = dir.join("torus.stl");
    io::stl::write_file(&stl, &torus, io::stl::StlEncoding::Binary).unwrap();
    let mut statics = vec![(obj, "glb"), (ply, "gltf"), (stl, "glb")];
    for (rel, ext) in [
        ("assets/mesh/bunny.off", "glb"),
        ("assets/tet/octopus-low.mesh", "gltf"),
        ("assets/tet/armadillo_4k.node", "glb"),
    ] {
        let Some(f) = testdata::file(rel) else {
            continue;
        };
        statics.push((f, ext));
    }
    for (input, ext) in &statics {
        let stem = input
            .file_name()
            .unwrap()
            .to_string_lossy()
            .replace('.', "_");
        let out = dir.join(format!("{stem}.{ext}"));
        convert(&[os(input), os("--out"), os(&out)]);
        assert_eq!(counts(&out), (1, 0, 0), "{}", out.display());
    }
    let Some(bvh) = testdata::file("assets/bvh/01_01.bvh") else {
        return;
    };
    let out = dir.join("01_01_bones.glb");
    convert(&[os(&bvh), os("--mesh"), os("bones"), os("--out"), os(&out)]);
    assert_eq!(counts(&out), (1, 1, 1));
    let out = dir.join("01_01.gltf");
    convert(&[os(&bvh), os("--out"), os(&out)]);
    // Joints and their clip, no mesh.
    let anim = io::gltf_animation::read(&out).unwrap();
    assert_eq!((anim.skins.len(), anim.clips.len()), (0, 1));

    let (Some(mesh), Some(tgf), Some(weights), Some(pose)) = (
        testdata::file("assets/skin/arm.obj"),
        testdata::file("assets/skin/arm.tgf"),
        testdata::file("assets/skin/arm-weights.dmat"),
        testdata::file("reference/arm_pose_local_rotations_xyzw.txt"),
    ) else {
        return;
    };
    let second = dir.join("arm_second_pose.txt");
    let text: String = second_pose()
        .iter()
        .map(|q| format!("{} {} {} {}\n", q.x, q.y, q.z, q.w))
        .collect();
    std::fs::write(&second, text).unwrap();
    let out = dir.join("arm_rig.glb");
    convert(&[
        os(&mesh),
        os("--skeleton"),
        os(&tgf),
        os("--weights"),
        os(&weights),
        os("--pose"),
        os(&pose),
        os("--pose"),
        os(&second),
        os("--out"),
        os(&out),
    ]);
    assert_eq!(counts(&out), (1, 1, 1));
    let out = dir.join("arm_bone_heat.gltf");
    convert(&[
        os(&mesh),
        os("--skeleton"),
        os(&tgf),
        os("--weights"),
        os("bone-heat"),
        os("--out"),
        os(&out),
    ]);
    assert_eq!(counts(&out), (1, 1, 0));
    let Some(cesium) = testdata::file("assets/gltf/CesiumMan.glb") else {
        return;
    };
    let out = dir.join("CesiumMan_convert.gltf");
    convert(&[os(&cesium), os("--out"), os(&out)]);
    assert_eq!(counts(&out), (1, 1, 1));
}
