//! The glTF writer against Sinew's own readers.
//!
//! - Round trip: every sample model of `$SINEW_TESTDATA/assets/gltf` is read
//!   ([`gltf_skin::read`]), written as GLB and as `.gltf` + `.bin`, and read back; meshes
//!   (positions, normals, texture coordinates, triangles), skins (joints, inverse bind
//!   matrices, influences), morph targets and default weights, the node hierarchy and
//!   every clip (each track sampled at its keys, between keys and outside them) must
//!   agree to `1e-6 * max(1, |value|)`. Both files are also read with the mesh reader.
//!   Every joint of a skinned mesh in the written scene lies in a tree the scene lists,
//!   also where the input's joints were outside it (`Animation_Skin_03`).
//! - Determinism: writing twice gives the same bytes.
//! - A document built here (a two-bone arm, each bone in four segments: eight joints,
//!   eight influences per vertex, a morph target, STEP, LINEAR and CUBICSPLINE channels)
//!   reads back as written; weights that do not sum to 1 are normalized with a warning.
//! - A scene that lists the skinned mesh but not its joints gets the joints' trees
//!   added, through skinned meshes inside the added trees too.
//! - Bad documents give [`Error::Gltf`] naming the culprit; unwritable paths
//!   [`Error::Io`] naming the path.
//!
//! With `SINEW_GLTF_OUT` set, the files are written there (to be checked by an external
//! validator), else to a temporary folder.

use sinew_testsupport::testdata;

use std::path::{Path, PathBuf};

use sinew_geometry::Error;
use sinew_geometry::Transform;
use sinew_geometry::curve::{Interpolation, Track};
use sinew_geometry::glam::{Mat4, Quat, Vec2, Vec3};
use sinew_geometry::io::gltf::{self as gltf_mesh, GltfReadOptions};
use sinew_geometry::io::gltf_animation::{GltfAnimation, Skin};
use sinew_geometry::io::gltf_skin::{self, GltfScene, MorphTarget, Primitive, RawInfluences};
use sinew_geometry::io::gltf_write::{
    ChannelPath, DocumentAnimation, DocumentChannel, DocumentMesh, DocumentNode, GltfDocument,
    KeyInterpolation, KeySampler,
};

const TOL: f32 = 1e-6;

/// The folder the tests write to.
fn out_dir(sub: &str) -> PathBuf {
    let base = match std::env::var_os("SINEW_GLTF_OUT") {
        Some(dir) => PathBuf::from(dir),
        None => std::env::temp_dir().join(format!("sinew-gltf-write-{}", std::process::id())),
    };
    let dir = base.join(sub);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= TOL * a.abs().max(b.abs()).max(1.0)
}

fn check_floats(what: &str, a: &[f32], b: &[f32]) {
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(close(*x, *y), "{what}: element {k}: {x} vs {y}");
    }
}

fn flat3(v: &[Vec3]) -> Vec<f32> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

fn flat2(v: &[Vec2]) -> Vec<f32> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

fn check_opt3(what: &str, a: &Option<Vec<Vec3>>, b: &Option<Vec<Vec3>>) {
    match (a, b) {
        (None, None) => {}
        (Some(a), Some(b)) => check_floats(what, &flat3(a), &flat3(b)),
        _ => panic!("{what}: present in one file only"),
    }
}

/// Influences agree slot by slot (joints where the weight is not zero); extra slots of
/// `b` (padding) have weight 0.
fn check_influences(what: &str, a: &RawInfluences, b: &RawInfluences, vertices: usize) {
    assert!(
        b.slots >= a.slots,
        "{what}: slots {} -> {}",
        a.slots,
        b.slots
    );
    for v in 0..vertices {
        for s in 0..b.slots {
            let wb = b.weights[v * b.slots + s];
            let jb = b.joints[v * b.slots + s];
            if s >= a.slots {
                assert_eq!(wb, 0.0, "{what}: vertex {v} padding slot {s}");
                continue;
            }
            let wa = a.weights[v * a.slots + s];
            let ja = a.joints[v * a.slots + s];
            assert!(
                close(wa, wb),
                "{what}: vertex {v} slot {s}: weight {wa} vs {wb}"
            );
            if wa != 0.0 {
                assert_eq!(ja, jb, "{what}: vertex {v} slot {s}: joint");
            }
        }
    }
}

fn check_primitive(what: &str, a: &Primitive, b: &Primitive) {
    check_floats(
        &format!("{what} positions"),
        &flat3(&a.positions),
        &flat3(&b.positions),
    );
    check_opt3(&format!("{what} normals"), &a.normals, &b.normals);
    assert_eq!(
        a.texcoords.len(),
        b.texcoords.len(),
        "{what}: texcoord sets"
    );
    for (n, (ta, tb)) in a.texcoords.iter().zip(&b.texcoords).enumerate() {
        check_floats(&format!("{what} TEXCOORD_{n}"), &flat2(ta), &flat2(tb));
    }
    assert_eq!(a.triangles, b.triangles, "{what}: triangles");
    match (&a.influences, &b.influences) {
        (None, None) => {}
        (Some(ia), Some(ib)) => check_influences(what, ia, ib, a.positions.len()),
        _ => panic!("{what}: influences in one file only"),
    }
    assert_eq!(a.targets.len(), b.targets.len(), "{what}: morph targets");
    for (k, (ta, tb)) in a.targets.iter().zip(&b.targets).enumerate() {
        check_opt3(
            &format!("{what} target {k} POSITION"),
            &ta.positions,
            &tb.positions,
        );
        check_opt3(
            &format!("{what} target {k} NORMAL"),
            &ta.normals,
            &tb.normals,
        );
    }
}

/// Times to sample a track at: before, at and between its keys, and after.
fn sample_times(times: &[f32]) -> Vec<f32> {
    let (t0, t1) = (times[0], times[times.len() - 1]);
    let mut out = vec![t0 - 0.5, t1 + 0.5];
    for w in times.windows(2) {
        for k in 0..=8 {
            out.push(w[0] + (w[1] - w[0]) * k as f32 / 8.0);
        }
    }
    for k in 0..=64 {
        out.push(t0 + (t1 - t0) * k as f32 / 64.0);
    }
    out.extend_from_slice(times);
    out
}

fn check_track<T: sinew_geometry::curve::Animatable + std::fmt::Debug>(
    what: &str,
    a: &Option<Track<T>>,
    b: &Option<Track<T>>,
    flat: impl Fn(T) -> Vec<f32>,
) {
    match (a, b) {
        (None, None) => {}
        (Some(a), Some(b)) => {
            check_floats(&format!("{what} times"), a.times(), b.times());
            assert_eq!(
                a.interpolation(),
                b.interpolation(),
                "{what}: interpolation"
            );
            for t in sample_times(a.times()) {
                check_floats(
                    &format!("{what} at {t}"),
                    &flat(a.sample(t)),
                    &flat(b.sample(t)),
                );
            }
        }
        _ => panic!("{what}: track in one file only"),
    }
}

fn check_animation(file: &str, a: &GltfAnimation, b: &GltfAnimation) {
    assert_eq!(a.nodes().names(), b.nodes().names(), "{file}: node names");
    assert_eq!(
        a.nodes().parents(),
        b.nodes().parents(),
        "{file}: hierarchy"
    );
    for (j, (ra, rb)) in a
        .nodes()
        .rest_local()
        .iter()
        .zip(b.nodes().rest_local())
        .enumerate()
    {
        let fa: Vec<f32> = [ra.translation.to_array(), ra.scale.to_array()]
            .concat()
            .into_iter()
            .chain(ra.rotation.to_array())
            .collect();
        let fb: Vec<f32> = [rb.translation.to_array(), rb.scale.to_array()]
            .concat()
            .into_iter()
            .chain(rb.rotation.to_array())
            .collect();
        check_floats(&format!("{file}: joint {j} rest TRS"), &fa, &fb);
    }
    for j in 0..a.nodes().joint_count() {
        assert_eq!(a.node_of_joint(j), b.node_of_joint(j), "{file}: node order");
    }
    assert_eq!(a.morph_weights(), b.morph_weights(), "{file}: morph slots");
    check_floats(
        &format!("{file}: default morph weights"),
        &a.rest_pose().weights,
        &b.rest_pose().weights,
    );
    assert_eq!(a.skins.len(), b.skins.len(), "{file}: skins");
    for (s, (sa, sb)) in a.skins.iter().zip(&b.skins).enumerate() {
        assert_eq!(sa.joints, sb.joints, "{file}: skin {s} joints");
        assert_eq!(
            sa.skeleton_root, sb.skeleton_root,
            "{file}: skin {s} skeleton"
        );
        assert_eq!(sa.root, sb.root, "{file}: skin {s} root");
        assert_eq!(sa.name, sb.name, "{file}: skin {s} name");
        let fa: Vec<f32> = sa
            .inverse_bind
            .iter()
            .flat_map(|m| m.to_cols_array())
            .collect();
        let fb: Vec<f32> = sb
            .inverse_bind
            .iter()
            .flat_map(|m| m.to_cols_array())
            .collect();
        check_floats(&format!("{file}: skin {s} inverse bind matrices"), &fa, &fb);
    }
    assert_eq!(a.clips.len(), b.clips.len(), "{file}: clips");
    for (c, (ca, cb)) in a.clips.iter().zip(&b.clips).enumerate() {
        assert_eq!(ca.name, cb.name, "{file}: clip {c} name");
        assert_eq!(ca.joint_count(), cb.joint_count());
        assert_eq!(ca.weight_count(), cb.weight_count());
        for j in 0..ca.joint_count() {
            let (ta, tb) = (ca.joint(j), cb.joint(j));
            let what = format!("{file}: clip {c} joint {j}");
            match (ta, tb) {
                (Some(ta), Some(tb)) => {
                    check_track(
                        &format!("{what} translation"),
                        &ta.translation,
                        &tb.translation,
                        |v: Vec3| v.to_array().to_vec(),
                    );
                    check_track(
                        &format!("{what} rotation"),
                        &ta.rotation,
                        &tb.rotation,
                        |v: Quat| v.to_array().to_vec(),
                    );
                    check_track(&format!("{what} scale"), &ta.scale, &tb.scale, |v: Vec3| {
                        v.to_array().to_vec()
                    });
                }
                (None, None) => {}
                (Some(t), None) | (None, Some(t)) => assert!(
                    t.translation.is_none() && t.rotation.is_none() && t.scale.is_none(),
                    "{what}: tracks in one file only"
                ),
            }
        }
        for w in 0..ca.weight_count() {
            check_track(
                &format!("{file}: clip {c} weight {w}"),
                &ca.weight(w).cloned(),
                &cb.weight(w).cloned(),
                |v: f32| vec![v],
            );
        }
        // The whole pose, world matrices included, at times across the clip.
        let times = a.key_times(c);
        let mut pa = a.rest_pose();
        let mut pb = b.rest_pose();
        let mut wa = vec![Mat4::IDENTITY; a.nodes().joint_count()];
        let mut wb = wa.clone();
        for t in sample_times(&times) {
            a.world(Some(c), t, &mut pa, &mut wa).unwrap();
            b.world(Some(c), t, &mut pb, &mut wb).unwrap();
            let fa: Vec<f32> = wa.iter().flat_map(|m| m.to_cols_array()).collect();
            let fb: Vec<f32> = wb.iter().flat_map(|m| m.to_cols_array()).collect();
            check_floats(&format!("{file}: clip {c} world at {t}"), &fa, &fb);
            check_floats(
                &format!("{file}: clip {c} weights at {t}"),
                &pa.weights,
                &pb.weights,
            );
        }
    }
}

fn check_scene(file: &str, a: &GltfScene, b: &GltfScene) {
    assert_eq!(
        a.instances.len(),
        b.instances.len(),
        "{file}: mesh instances"
    );
    for (ia, ib) in a.instances.iter().zip(&b.instances) {
        assert_eq!(ia.node, ib.node, "{file}: instance node");
        assert_eq!(ia.skin, ib.skin, "{file}: instance skin");
        assert_eq!(
            ia.primitives.len(),
            ib.primitives.len(),
            "{file}: primitives"
        );
        for (p, (pa, pb)) in ia.primitives.iter().zip(&ib.primitives).enumerate() {
            check_primitive(&format!("{file}: node {} primitive {p}", ia.node), pa, pb);
        }
    }
    check_animation(file, &a.animation, &b.animation);
}

/// The root node of `node`'s tree, through the skeleton of every node.
fn root_node(anim: &GltfAnimation, node: usize) -> usize {
    let mut j = anim.joint_of_node(node).unwrap();
    while let Some(p) = anim.nodes().parent(j) {
        j = p;
    }
    anim.node_of_joint(j).unwrap()
}

/// Every joint of every skinned mesh in the scene lies in a tree the scene lists (the
/// validator's `NODE_SKIN_NO_SCENE`; asset generator `Animation_Skin_03` breaks it).
fn check_joints_in_scene(file: &str, scene: &GltfScene) {
    for inst in &scene.instances {
        let Some(s) = inst.skin else { continue };
        for &j in &scene.animation.skins[s].joints {
            let r = root_node(&scene.animation, j);
            assert!(
                scene.scene_roots.contains(&r),
                "{file}: joint node {j} of skin {s} (drawn by node {}) is under root {r}, which the scene {:?} does not list",
                inst.node,
                scene.scene_roots
            );
        }
    }
}

/// Every sample model of the round trip, relative to `$SINEW_TESTDATA`.
fn sample_models() -> Option<Vec<String>> {
    let root = testdata::root()?;
    let mut files: Vec<String> = [
        "AnimatedMorphCube.glb",
        "AnimatedTriangle.gltf",
        "BoxAnimated.glb",
        "CesiumMan.glb",
        "RiggedFigure.glb",
        "RiggedSimple.glb",
        "RiggedSimple_separate/RiggedSimple.gltf",
        "SimpleMorph.gltf",
        "SimpleSkin.gltf",
    ]
    .iter()
    .map(|f| format!("assets/gltf/{f}"))
    .collect();
    for dir in ["Animation_Node", "Animation_Skin"] {
        let rel = format!("assets/gltf/asset-generator/{dir}");
        let mut names: Vec<String> = std::fs::read_dir(root.join(&rel))
            .unwrap_or_else(|e| panic!("{rel}: {e}"))
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".gltf"))
            .collect();
        names.sort();
        assert!(!names.is_empty(), "{rel} has no .gltf files");
        files.extend(names.into_iter().map(|n| format!("{rel}/{n}")));
    }
    Some(files)
}

fn stem(rel: &str) -> String {
    Path::new(rel)
        .file_stem()
        .unwrap()
        .to_string_lossy()
        .into_owned()
}

#[test]
fn round_trip_of_every_sample_model() {
    let Some(files) = sample_models() else {
        return;
    };
    let dir = out_dir("round_trip");
    let mut names = std::collections::BTreeSet::new();
    for rel in &files {
        let path = testdata::file(rel).unwrap();
        let original = gltf_skin::read(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
        let doc = GltfDocument::read(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
        // RiggedSimple.glb and RiggedSimple_separate/RiggedSimple.gltf share a stem.
        let mut name = stem(rel);
        if !names.insert(name.clone()) {
            name = rel
                .trim_start_matches("assets/gltf/")
                .trim_end_matches(".gltf")
                .trim_end_matches(".glb")
                .replace('/', "_");
            assert!(names.insert(name.clone()), "{rel}: {name} twice");
        }
        let glb = dir.join(format!("{name}.glb"));
        let gltf = dir.join(format!("{name}.gltf"));
        let w1 = doc
            .write_glb_file(&glb)
            .unwrap_or_else(|e| panic!("{rel}: {e}"));
        let w2 = doc
            .write_gltf_file(&gltf)
            .unwrap_or_else(|e| panic!("{rel}: {e}"));
        // The reader normalized the weights already: nothing is left to warn about.
        assert!(w1.is_empty() && w2.is_empty(), "{rel}: {w1:?} {w2:?}");
        for written in [&glb, &gltf] {
            let back = gltf_skin::read(written)
                .unwrap_or_else(|e| panic!("{rel} -> {}: {e}", written.display()));
            check_scene(rel, &original, &back);
            check_joints_in_scene(rel, &back);
            assert!(
                back.warnings.is_empty(),
                "{rel} -> {}: {:?}",
                written.display(),
                back.warnings
            );
            // The mesh reader too (node transforms applied).
            let opts = GltfReadOptions::default();
            {
                let a = gltf_mesh::read(&path, &opts).unwrap_or_else(|e| panic!("{rel}: {e}"));
                let b = gltf_mesh::read(written, &opts).unwrap();
                assert_eq!(a.triangles(), b.triangles(), "{rel}: mesh reader triangles");
                for (k, (p, q)) in a.positions().iter().zip(b.positions()).enumerate() {
                    assert!(
                        (*p - *q).abs().max_element() <= 1e-6 * p.abs().max_element().max(1.0),
                        "{rel}: mesh reader vertex {k}: {p} vs {q}"
                    );
                }
            }
        }
        let (bytes, _) = doc.to_glb().unwrap();
        assert_eq!(
            bytes,
            std::fs::read(&glb).unwrap(),
            "{rel}: GLB not deterministic"
        );
        eprintln!(
            "{rel}: {} meshes, {} skins, {} animations, {} bytes: equal",
            doc.meshes.len(),
            doc.skins.len(),
            doc.animations.len(),
            bytes.len()
        );
    }
}

/// RiggedFigure's and CesiumMan's weights do not sum to 1 in the files (the Khronos
/// validator reports it); the reader normalizes them, and so the written files sum to 1.
#[test]
fn weights_of_files_that_do_not_sum_to_one_are_written_normalized() {
    for rel in ["assets/gltf/RiggedFigure.glb", "assets/gltf/CesiumMan.glb"] {
        let Some(path) = testdata::file(rel) else {
            return;
        };
        let original = gltf_skin::read(&path).unwrap();
        assert!(
            original.warnings.iter().any(|w| w.contains("sum")),
            "{rel}: the weights were expected not to sum to 1: {:?}",
            original.warnings
        );
        let doc = GltfDocument::from_scene(&original).unwrap();
        let (bytes, warnings) = doc.to_glb().unwrap();
        assert!(warnings.is_empty(), "{rel}: {warnings:?}");
        let back = gltf_skin::parse(&bytes).unwrap();
        assert!(back.warnings.is_empty(), "{rel}: {:?}", back.warnings);
        for inst in &back.instances {
            for p in &inst.primitives {
                let inf = p.influences.as_ref().unwrap();
                for v in 0..p.positions.len() {
                    let sum: f32 = inf.weights[v * inf.slots..(v + 1) * inf.slots].iter().sum();
                    assert!((sum - 1.0).abs() < 1e-6, "{rel}: vertex {v}: {sum}");
                }
            }
        }
    }
}

#[test]
fn writing_twice_gives_the_same_bytes() {
    let (doc, _) = arm();
    let (a, _) = doc.to_glb().unwrap();
    let (b, _) = doc.clone().to_glb().unwrap();
    assert_eq!(a, b);
    let (ja, ba, _) = doc.to_gltf("arm.bin").unwrap();
    let (jb, bb, _) = doc.to_gltf("arm.bin").unwrap();
    assert_eq!((ja, ba), (jb, bb));
    let Some(files) = sample_models() else {
        return;
    };
    for rel in files {
        let doc = GltfDocument::read(&testdata::file(&rel).unwrap()).unwrap();
        assert_eq!(doc.to_glb().unwrap().0, doc.to_glb().unwrap().0, "{rel}");
    }
}

const JOINTS: usize = 8;

/// The tracks of the arm's clip, for the expected values.
struct ArmTracks {
    root_translation: Track<Vec3>,
    elbow_rotation: Track<Quat>,
    wrist_rotation: Track<Quat>,
    segment_scale: Track<Vec3>,
    morph: Track<f32>,
}

/// A two-bone arm: the upper and lower bone in four segments each (eight joints in a
/// chain, nodes 1..=8), node 0 the skinned mesh; a strip of quads along the arm, every
/// vertex bound to all eight joints (JOINTS_0 / WEIGHTS_0 and JOINTS_1 / WEIGHTS_1), one
/// morph target; one clip with STEP, LINEAR and CUBICSPLINE channels.
fn arm() -> (GltfDocument, ArmTracks) {
    let rows = 9;
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut uv = Vec::new();
    for r in 0..rows {
        let y = r as f32 * 0.25;
        for x in [-0.1f32, 0.1] {
            positions.push(Vec3::new(x, y, 0.0));
            normals.push(Vec3::Z);
            uv.push(Vec2::new((x + 0.1) * 5.0, r as f32 / (rows - 1) as f32));
        }
    }
    let mut triangles = Vec::new();
    for r in 0..rows as u32 - 1 {
        let (a, b, c, d) = (2 * r, 2 * r + 1, 2 * r + 2, 2 * r + 3);
        triangles.push([a, b, d]);
        triangles.push([a, d, c]);
    }
    // Weights that sum to exactly 1 in binary: 1/2, 1/4, ..., 1/128, 1/128, rotated.
    let base = [
        0.5f32, 0.25, 0.125, 0.0625, 0.03125, 0.015625, 0.0078125, 0.0078125,
    ];
    let nv = positions.len();
    let mut joints = Vec::new();
    let mut weights = Vec::new();
    for v in 0..nv {
        let home = (v / 2).min(JOINTS - 1);
        for (s, &w) in base.iter().enumerate() {
            joints.push(((home + s) % JOINTS) as u32);
            weights.push(w);
        }
    }
    let target = MorphTarget {
        positions: Some(
            positions
                .iter()
                .map(|p| Vec3::new(p.x * 0.5, 0.0, 0.05 * p.y))
                .collect(),
        ),
        normals: Some(vec![Vec3::new(0.0, 0.1, 0.0); nv]),
    };
    let primitive = Primitive {
        index: 0,
        positions: positions.clone(),
        normals: Some(normals),
        texcoords: vec![uv],
        triangles,
        influences: Some(RawInfluences {
            slots: JOINTS,
            joints,
            weights,
        }),
        targets: vec![target],
    };
    let mut nodes = vec![DocumentNode::new("arm_mesh", Transform::IDENTITY).with_mesh(0, Some(0))];
    for j in 0..JOINTS {
        let name = if j < 4 {
            format!("upper_{j}")
        } else {
            format!("lower_{}", j - 4)
        };
        let t = Transform::new(
            Vec3::new(0.0, if j == 0 { 0.0 } else { 0.25 }, 0.0),
            Quat::from_rotation_z(0.05 * j as f32),
            Vec3::ONE,
        );
        let mut node = DocumentNode::new(name, t);
        if j + 1 < JOINTS {
            node.children = vec![j + 2];
        }
        nodes.push(node);
    }
    // Inverse bind matrices: inverse of each joint's rest world matrix.
    let mut world = Mat4::IDENTITY;
    let mut inverse_bind = Vec::new();
    for j in 0..JOINTS {
        world *= nodes[j + 1].transform.to_mat4();
        inverse_bind.push(world.inverse());
    }
    let skin = Skin {
        name: "arm_skin".into(),
        joints: (1..=JOINTS).collect(),
        inverse_bind,
        skeleton_root: Some(1),
        root: Some(1),
        has_inverse_bind_matrices: true,
    };
    let tracks = ArmTracks {
        root_translation: Track::new(
            vec![0.0, 0.5, 1.25],
            vec![
                Vec3::ZERO,
                Vec3::new(0.0, 0.1, 0.0),
                Vec3::new(0.2, 0.0, 0.0),
            ],
            Interpolation::Step,
        )
        .unwrap(),
        elbow_rotation: Track::new(
            vec![0.0, 1.0, 2.0],
            vec![
                Quat::IDENTITY,
                Quat::from_rotation_z(1.2),
                Quat::from_rotation_x(-0.4),
            ],
            Interpolation::Linear,
        )
        .unwrap(),
        wrist_rotation: Track::hermite(
            vec![0.0, 0.75, 2.0],
            vec![
                Quat::IDENTITY,
                Quat::from_rotation_y(0.6),
                Quat::from_rotation_x(0.3),
            ],
            vec![
                Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
                Quat::from_xyzw(0.0, 0.2, 0.0, -0.05),
                Quat::from_xyzw(0.1, 0.0, 0.0, 0.0),
            ],
            vec![
                Quat::from_xyzw(0.0, 0.3, 0.0, 0.0),
                Quat::from_xyzw(0.0, 0.1, 0.0, 0.0),
                Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
            ],
        )
        .unwrap(),
        segment_scale: Track::hermite(
            vec![0.0, 1.0, 2.0],
            vec![Vec3::ONE, Vec3::new(1.0, 1.3, 1.0), Vec3::ONE],
            vec![
                Vec3::ZERO,
                Vec3::new(0.0, 0.5, 0.0),
                Vec3::new(0.0, -1.0, 0.0),
            ],
            vec![
                Vec3::new(0.0, 1.0, 0.0),
                Vec3::new(0.0, -0.5, 0.0),
                Vec3::ZERO,
            ],
        )
        .unwrap(),
        morph: Track::hermite(
            vec![0.0, 1.0, 2.0],
            vec![0.0, 1.0, 0.25],
            vec![0.0, 0.5, -0.5],
            vec![2.0, -1.0, 0.0],
        )
        .unwrap(),
    };
    let channels = vec![
        DocumentChannel {
            node: 1,
            path: ChannelPath::Translation,
            sampler: KeySampler::from_track(&tracks.root_translation).unwrap(),
        },
        DocumentChannel {
            node: 3,
            path: ChannelPath::Scale,
            sampler: KeySampler::from_track(&tracks.segment_scale).unwrap(),
        },
        DocumentChannel {
            node: 5,
            path: ChannelPath::Rotation,
            sampler: KeySampler::from_track(&tracks.elbow_rotation).unwrap(),
        },
        DocumentChannel {
            node: 8,
            path: ChannelPath::Rotation,
            sampler: KeySampler::from_track(&tracks.wrist_rotation).unwrap(),
        },
        DocumentChannel {
            node: 0,
            path: ChannelPath::Weights,
            sampler: KeySampler::from_weight_tracks(&[&tracks.morph]).unwrap(),
        },
    ];
    let doc = GltfDocument {
        nodes,
        meshes: vec![DocumentMesh {
            name: "arm".into(),
            primitives: vec![primitive],
            weights: vec![0.25],
        }],
        skins: vec![skin],
        animations: vec![DocumentAnimation {
            name: "wave".into(),
            channels,
        }],
        scene_roots: Vec::new(),
    };
    (doc, tracks)
}

fn check_sampler(what: &str, a: &KeySampler, b: &KeySampler) {
    assert_eq!(a.interpolation, b.interpolation, "{what}");
    check_floats(&format!("{what} times"), &a.times, &b.times);
    check_floats(&format!("{what} values"), &a.values, &b.values);
}

#[test]
fn a_document_built_in_code_reads_back_as_written() {
    let (doc, tracks) = arm();
    let dir = out_dir("built");
    let glb = dir.join("arm.glb");
    let gltf = dir.join("arm.gltf");
    assert!(doc.write_glb_file(&glb).unwrap().is_empty());
    assert!(doc.write_gltf_file(&gltf).unwrap().is_empty());
    let json = std::fs::read_to_string(&gltf).unwrap();
    for needle in [
        "JOINTS_1",
        "WEIGHTS_1",
        "\"CUBICSPLINE\"",
        "\"STEP\"",
        "\"version\":\"2.0\"",
    ] {
        assert!(json.contains(needle), "{needle} missing from {json}");
    }
    assert!(json.contains("\"uri\":\"arm.bin\""));
    for file in [&glb, &gltf] {
        let scene = gltf_skin::read(file).unwrap();
        assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
        // Mesh and influences exactly as built.
        assert_eq!(scene.instances.len(), 1);
        let inst = &scene.instances[0];
        assert_eq!((inst.node, inst.skin), (0, Some(0)));
        check_primitive("arm", &doc.meshes[0].primitives[0], &inst.primitives[0]);
        assert_eq!(inst.primitives[0].influences.as_ref().unwrap().slots, 8);
        // The document read back equals the one written.
        let back = GltfDocument::from_scene(&scene).unwrap();
        assert_eq!(back.nodes.len(), doc.nodes.len());
        for (i, (a, b)) in doc.nodes.iter().zip(&back.nodes).enumerate() {
            assert_eq!(a.name, b.name, "node {i}");
            assert_eq!(a.children, b.children, "node {i}");
            assert_eq!((a.mesh, a.skin), (b.mesh, b.skin), "node {i}");
            let fa = [
                a.transform.translation.to_array(),
                a.transform.scale.to_array(),
            ]
            .concat();
            let fb = [
                b.transform.translation.to_array(),
                b.transform.scale.to_array(),
            ]
            .concat();
            check_floats(&format!("node {i} T S"), &fa, &fb);
            check_floats(
                &format!("node {i} R"),
                &a.transform.rotation.to_array(),
                &b.transform.rotation.to_array(),
            );
        }
        check_floats(
            "mesh weights",
            &doc.meshes[0].weights,
            &back.meshes[0].weights,
        );
        let (sa, sb) = (&doc.skins[0], &back.skins[0]);
        assert_eq!(
            (&sa.name, &sa.joints, sa.skeleton_root, sa.root),
            (&sb.name, &sb.joints, sb.skeleton_root, sb.root)
        );
        for (k, (a, b)) in sa.inverse_bind.iter().zip(&sb.inverse_bind).enumerate() {
            check_floats(&format!("IBM {k}"), &a.to_cols_array(), &b.to_cols_array());
        }
        assert_eq!(back.animations.len(), 1);
        assert_eq!(back.animations[0].name, "wave");
        let (ca, cb) = (&doc.animations[0].channels, &back.animations[0].channels);
        assert_eq!(ca.len(), cb.len());
        for (a, b) in ca.iter().zip(cb) {
            assert_eq!((a.node, a.path), (b.node, b.path));
            check_sampler(
                &format!("node {} {:?}", a.node, a.path),
                &a.sampler,
                &b.sampler,
            );
        }
        // Sampled clip against the tracks it was built from.
        let anim = &scene.animation;
        let clip = &anim.clips[0];
        let j = |node| anim.joint_of_node(node).unwrap();
        let t = clip.joint(j(1)).unwrap().translation.as_ref().unwrap();
        let r5 = clip.joint(j(5)).unwrap().rotation.as_ref().unwrap();
        let r8 = clip.joint(j(8)).unwrap().rotation.as_ref().unwrap();
        let s3 = clip.joint(j(3)).unwrap().scale.as_ref().unwrap();
        let w = clip.weight(0).unwrap();
        assert_eq!(t.interpolation(), Interpolation::Step);
        assert_eq!(r5.interpolation(), Interpolation::Linear);
        assert_eq!(r8.interpolation(), Interpolation::CubicHermite);
        for k in 0..=100 {
            let time = -0.2 + 2.4 * k as f32 / 100.0;
            let f = |v: Vec3| v.to_array();
            let q = |v: Quat| v.to_array();
            check_floats(
                "translation",
                &f(t.sample(time)),
                &f(tracks.root_translation.sample(time)),
            );
            check_floats(
                "elbow",
                &q(r5.sample(time)),
                &q(tracks.elbow_rotation.sample(time)),
            );
            check_floats(
                "wrist",
                &q(r8.sample(time)),
                &q(tracks.wrist_rotation.sample(time)),
            );
            check_floats(
                "scale",
                &f(s3.sample(time)),
                &f(tracks.segment_scale.sample(time)),
            );
            check_floats("morph", &[w.sample(time)], &[tracks.morph.sample(time)]);
        }
        check_floats("rest weights", &anim.rest_pose().weights, &[0.25]);
    }
}

#[test]
fn weights_that_do_not_sum_to_one_are_normalized_with_a_warning() {
    let (mut doc, _) = arm();
    let inf = doc.meshes[0].primitives[0].influences.as_mut().unwrap();
    for w in &mut inf.weights[8 * 5..8 * 6] {
        *w *= 3.0;
    }
    inf.weights[8 * 2] += 0.01;
    // Six slots: written as two sets, the second padded with joint 0 weight 0.
    let mut six = doc.clone();
    let inf6 = six.meshes[0].primitives[0].influences.as_mut().unwrap();
    let nv = inf6.weights.len() / 8;
    let mut joints = Vec::new();
    let mut weights = Vec::new();
    for v in 0..nv {
        joints.extend_from_slice(&inf6.joints[8 * v..8 * v + 6]);
        weights.extend_from_slice(&inf6.weights[8 * v..8 * v + 6]);
    }
    *inf6 = RawInfluences {
        slots: 6,
        joints,
        weights,
    };
    // Eight slots: vertices 2 and 5 are off; six slots: every vertex (1/64 is missing).
    let dir = out_dir("normalized");
    for (doc, off) in [(doc, 2), (six, nv)] {
        let (bytes, warnings) = doc.to_glb().unwrap();
        std::fs::write(dir.join(format!("arm_{off}.glb")), &bytes).unwrap();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(
            warnings[0].contains("mesh 0 primitive 0") && warnings[0].contains("vertex 5"),
            "{}",
            warnings[0]
        );
        assert!(
            warnings[0].contains(&format!("{off} vertices")),
            "{}",
            warnings[0]
        );
        let back = gltf_skin::parse(&bytes).unwrap();
        assert!(back.warnings.is_empty(), "{:?}", back.warnings);
        let inf = back.instances[0].primitives[0].influences.clone().unwrap();
        assert_eq!(inf.slots, 8);
        let src = doc.meshes[0].primitives[0].influences.as_ref().unwrap();
        for v in 0..nv {
            let ws = &src.weights[v * src.slots..(v + 1) * src.slots];
            let sum: f32 = ws.iter().sum();
            for s in 0..8 {
                let expected = ws.get(s).map_or(0.0, |w| w / sum);
                assert!(
                    close(inf.weights[v * 8 + s], expected),
                    "vertex {v} slot {s}"
                );
                if expected == 0.0 {
                    assert_eq!(inf.joints[v * 8 + s], 0, "vertex {v} slot {s}");
                }
            }
        }
    }
}

fn gltf_error(doc: &GltfDocument) -> String {
    match doc.to_glb() {
        Err(Error::Gltf(m)) => m,
        other => panic!("expected a glTF error, got {other:?}"),
    }
}

#[test]
fn bad_documents_give_errors_naming_the_culprit() {
    let (doc, _) = arm();

    let mut d = doc.clone();
    d.meshes[0].primitives[0]
        .influences
        .as_mut()
        .unwrap()
        .joints[8 * 3 + 2] = 9;
    let m = gltf_error(&d);
    assert!(
        m.contains("vertex 3") && m.contains("joint 9") && m.contains("8 joints"),
        "{m}"
    );

    let mut d = doc.clone();
    d.animations[0].channels[2].sampler.times[2] = 1.0;
    let m = gltf_error(&d);
    assert!(
        m.contains("animation 0 channel 2") && m.contains("key 1"),
        "{m}"
    );

    let mut d = doc.clone();
    d.animations[0].channels[0].sampler.times[0] = f32::NAN;
    let m = gltf_error(&d);
    assert!(
        m.contains("channel 0") && m.contains("non-finite time"),
        "{m}"
    );

    let mut d = doc.clone();
    d.animations[0].channels[3].sampler.values[7] = f32::NAN;
    let m = gltf_error(&d);
    assert!(m.contains("channel 3") && m.contains("not finite"), "{m}");

    let mut d = doc.clone();
    d.animations[0].channels[1].sampler.values.pop();
    let m = gltf_error(&d);
    assert!(m.contains("channel 1") && m.contains("27"), "{m}");

    let mut d = doc.clone();
    d.meshes[0].primitives[0].positions[4].y = f32::NAN;
    let m = gltf_error(&d);
    assert!(
        m.contains("mesh 0 primitive 0") && m.contains("vertex 4"),
        "{m}"
    );

    let mut d = doc.clone();
    d.meshes[0].primitives[0].triangles[3][1] = 99;
    let m = gltf_error(&d);
    assert!(m.contains("triangle 3") && m.contains("vertex 99"), "{m}");

    let mut d = doc.clone();
    d.nodes[2].children.push(40);
    let m = gltf_error(&d);
    assert!(m.contains("node 2 has child 40"), "{m}");

    let mut d = doc.clone();
    d.nodes[8].children.push(1);
    let m = gltf_error(&d);
    assert!(m.contains("cycle"), "{m}");

    let mut d = doc.clone();
    d.skins[0].joints[3] = 12;
    let m = gltf_error(&d);
    assert!(
        m.contains("skin 0") && m.contains("joint 3") && m.contains("node 12"),
        "{m}"
    );

    let mut d = doc.clone();
    d.animations[0].channels[4].node = 2;
    let m = gltf_error(&d);
    assert!(
        m.contains("node 2 weights") && m.contains("morph targets"),
        "{m}"
    );

    let mut d = doc.clone();
    let dup = d.animations[0].channels[2].clone();
    d.animations[0].channels.push(dup);
    let m = gltf_error(&d);
    assert!(
        m.contains("channel 5") && m.contains("second channel"),
        "{m}"
    );

    let mut d = doc.clone();
    d.meshes[0].primitives[0]
        .influences
        .as_mut()
        .unwrap()
        .weights[1] = -0.5;
    let m = gltf_error(&d);
    assert!(m.contains("vertex 0 slot 1"), "{m}");

    let mut d = doc.clone();
    d.nodes[0].mesh = Some(3);
    let m = gltf_error(&d);
    assert!(m.contains("node 0 uses mesh 3"), "{m}");

    assert!(gltf_error(&GltfDocument::default()).contains("no nodes"));
}

#[test]
fn unwritable_paths_give_io_errors_naming_the_path() {
    let (doc, _) = arm();
    let dir = out_dir("unwritable").join("missing-folder");
    for path in [dir.join("a.glb"), dir.join("a.gltf")] {
        let result = if path.extension().unwrap() == "glb" {
            doc.write_glb_file(&path)
        } else {
            doc.write_gltf_file(&path)
        };
        match result {
            Err(Error::Io { path: p, .. }) => assert_eq!(p, path),
            other => panic!("expected an I/O error, got {other:?}"),
        }
    }
}

#[test]
fn key_samplers_from_tracks() {
    let t = Track::new(vec![0.0, 1.0], vec![1.0f32, 2.0], Interpolation::CatmullRom).unwrap();
    let s = KeySampler::from_track(&t).unwrap();
    assert_eq!(s.interpolation, KeyInterpolation::CubicSpline);
    assert_eq!(s.values.len(), 6);
    let a = Track::new(vec![0.0, 1.0], vec![0.0f32, 1.0], Interpolation::Linear).unwrap();
    let b = Track::new(vec![0.0, 1.0], vec![5.0f32, 6.0], Interpolation::Linear).unwrap();
    let s = KeySampler::from_weight_tracks(&[&a, &b]).unwrap();
    assert_eq!(s.values, vec![0.0, 5.0, 1.0, 6.0]);
    let c = Track::new(vec![0.0, 2.0], vec![0.0f32, 1.0], Interpolation::Linear).unwrap();
    assert!(matches!(
        KeySampler::from_weight_tracks(&[&a, &c]),
        Err(Error::Gltf(_))
    ));
}

#[test]
fn buffer_file_names_are_percent_encoded() {
    let (doc, _) = arm();
    let dir = out_dir("names");
    let path = dir.join("my arm #1.gltf");
    doc.write_gltf_file(&path).unwrap();
    assert!(dir.join("my arm #1.bin").exists());
    let json = std::fs::read_to_string(&path).unwrap();
    assert!(json.contains("\"uri\":\"my%20arm%20%231.bin\""), "{json}");
    let back = gltf_skin::read(&path).unwrap();
    check_primitive(
        "arm",
        &doc.meshes[0].primitives[0],
        &back.instances[0].primitives[0],
    );
}

#[test]
fn write_file_chooses_the_container_from_the_extension() {
    let (doc, _) = arm();
    let dir = out_dir("by_extension");
    doc.write_file(&dir.join("a.glb")).unwrap();
    assert_eq!(&std::fs::read(dir.join("a.glb")).unwrap()[..4], b"glTF");
    doc.write_file(&dir.join("b.gltf")).unwrap();
    assert!(dir.join("b.bin").exists());
    let a = gltf_skin::read(&dir.join("a.glb")).unwrap();
    let b = gltf_skin::read(&dir.join("b.gltf")).unwrap();
    check_scene("by extension", &a, &b);
    assert!(matches!(
        doc.write_file(&dir.join("c.obj")),
        Err(Error::UnsupportedFormat(m)) if m.contains("c.obj")
    ));
}

#[test]
fn repeated_joints_are_merged_and_bad_normals_warned_about() {
    let (mut doc, _) = arm();
    let prim = &mut doc.meshes[0].primitives[0];
    let inf = prim.influences.as_mut().unwrap();
    // Vertex 3: slot 4 repeats the joint of slot 1.
    inf.joints[8 * 3 + 4] = inf.joints[8 * 3 + 1];
    prim.normals.as_mut().unwrap()[6] = Vec3::new(0.0, 0.0, 2.0);
    let (bytes, warnings) = doc.to_glb().unwrap();
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(warnings[0].contains("vertex 6"), "{}", warnings[0]);
    assert!(
        warnings[1].contains("1 slots") && warnings[1].contains("vertex is 3"),
        "{}",
        warnings[1]
    );
    let back = gltf_skin::parse(&bytes).unwrap();
    let got = back.instances[0].primitives[0].influences.clone().unwrap();
    let src = doc.meshes[0].primitives[0].influences.as_ref().unwrap();
    let row = 8 * 3;
    assert!(close(
        got.weights[row + 1],
        src.weights[row + 1] + src.weights[row + 4]
    ));
    assert_eq!((got.joints[row + 4], got.weights[row + 4]), (0, 0.0));
    // The long normal is written as a unit vector, the others as given.
    let normals = back.instances[0].primitives[0].normals.clone().unwrap();
    assert_eq!(normals[6], Vec3::Z);
    assert_eq!(normals[5], Vec3::Z);
}

/// Zero normals are invalid glTF: each becomes the area-weighted normal of the triangles
/// around its vertex, or +Y for a vertex that no triangle with area uses.
#[test]
fn zero_normals_are_replaced_with_a_warning() {
    // Two triangles in the plane z = 0 (counter-clockwise seen from +z), one of them
    // tilted out of it at vertex 3; vertex 4 is used by no triangle.
    let positions = vec![
        Vec3::ZERO,
        Vec3::X,
        Vec3::Y,
        Vec3::new(1.0, 1.0, 1.0),
        Vec3::new(5.0, 5.0, 5.0),
    ];
    let triangles = vec![[0, 1, 2], [1, 3, 2]];
    let mut mesh = DocumentMesh::new("zero", positions.clone(), triangles.clone());
    let given = vec![
        Vec3::ZERO,
        Vec3::new(0.0, 0.0, 0.5),
        Vec3::Z,
        Vec3::ZERO,
        Vec3::ZERO,
    ];
    mesh.primitives[0].normals = Some(given.clone());
    let doc = GltfDocument {
        nodes: vec![DocumentNode::new("zero", Transform::IDENTITY).with_mesh(0, None)],
        meshes: vec![mesh],
        ..Default::default()
    };
    let (bytes, warnings) = doc.to_glb().unwrap();
    std::fs::write(out_dir("normals").join("zero_normals.glb"), &bytes).unwrap();
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(
        warnings[0].contains("1 normals") && warnings[0].contains("vertex 1"),
        "{}",
        warnings[0]
    );
    assert!(
        warnings[1].contains("3 normals were zero") && warnings[1].contains("vertex 0"),
        "{}",
        warnings[1]
    );
    let back = gltf_skin::parse(&bytes).unwrap();
    let got = back.instances[0].primitives[0].normals.clone().unwrap();
    // Vertex 0: only the first triangle, facing +z.
    check_floats("vertex 0", &got[0].to_array(), &[0.0, 0.0, 1.0]);
    check_floats("vertex 1", &got[1].to_array(), &[0.0, 0.0, 1.0]);
    assert_eq!(got[2], given[2]);
    // Vertex 3: only the second triangle, (3 - 1) x (2 - 1) = (0,1,1) x (-1,1,0) = (-1,-1,1).
    let s = 1.0 / 3.0f32.sqrt();
    check_floats("vertex 3", &got[3].to_array(), &[-s, -s, s]);
    assert_eq!(got[4], Vec3::Y);
    for n in &got {
        assert!((n.length() - 1.0).abs() < 1e-6, "{n}");
    }
}

/// A document whose scene lists only the skinned mesh node, with the joints in another
/// tree (asset generator `Animation_Skin_03`), is written with the joints' tree in the
/// scene, after the roots it listed; and a skinned mesh inside an added tree brings its
/// own joints' tree.
#[test]
fn joints_outside_the_scene_are_added_to_it() {
    let (mut doc, _) = arm();
    doc.scene_roots = vec![0];
    let back = gltf_skin::parse(&doc.to_glb().unwrap().0).unwrap();
    assert_eq!(back.scene_roots, vec![0, 1]);
    check_joints_in_scene("arm", &back);
    // Node 9: a second copy of the mesh, a child of joint 8, skinned by skin 1 whose
    // joint is node 10, a tree of its own.
    let mut mesh = doc.meshes[0].clone();
    let inf = mesh.primitives[0].influences.as_mut().unwrap();
    for (k, (j, w)) in inf.joints.iter_mut().zip(&mut inf.weights).enumerate() {
        *j = 0;
        *w = if k % inf.slots == 0 { 1.0 } else { 0.0 };
    }
    doc.meshes.push(mesh);
    doc.nodes
        .push(DocumentNode::new("copy", Transform::IDENTITY).with_mesh(1, Some(1)));
    doc.nodes[8].children.push(9);
    doc.nodes
        .push(DocumentNode::new("other_root", Transform::IDENTITY));
    doc.skins.push(Skin {
        name: "other".into(),
        joints: vec![10],
        inverse_bind: vec![Mat4::IDENTITY],
        skeleton_root: None,
        root: None,
        has_inverse_bind_matrices: false,
    });
    let (bytes, warnings) = doc.to_glb().unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    let back = gltf_skin::parse(&bytes).unwrap();
    assert_eq!(back.scene_roots, vec![0, 1, 10]);
    assert_eq!(back.instances.len(), 2);
    check_joints_in_scene("arm with a copy", &back);
}
