//! glTF animation and skins against the specification.
//!
//! - World matrices of the skin joints (or of every node) of RiggedSimple, RiggedFigure,
//!   CesiumMan and the asset-generator Animation_Node_00..05 and Animation_Skin_00..09
//!   files, at key times, between keys and after the end, against
//!   `tests/data/gltf_animation_reference.txt`: values computed from the accessor data by
//!   the specification's formulas (spec slerp, STEP, CUBICSPLINE Hermite), by a
//!   standard-library Python script (`tests/data/gltf_animation_reference.py`) that shares
//!   no code with the reader. Tolerance `1e-4 * max(1, |entry|)`: the reference is
//!   double precision, Sinew f32.
//! - Skins: missing inverse bind matrices are the identity, joints outside the scene
//!   are posed, the skinned mesh node's own transform is ignored (rest skinning matrices
//!   are the identity), the joints-only skeleton reproduces the node world transforms.
//! - Bad input: out-of-range joints, mismatched sampler lengths give clear errors.

use sinew_testsupport::testdata;

use std::collections::BTreeMap;

use sinew_geometry::Error;
use sinew_geometry::glam::{Mat4, Quat, Vec3};
use sinew_geometry::io::gltf_animation::{self, GltfAnimation};

type Key = (String, i64, String);

/// `(file, animation, time) -> [(node, world matrix)]`.
fn reference() -> BTreeMap<Key, Vec<(usize, [f32; 16])>> {
    let text = include_str!("data/gltf_animation_reference.txt");
    let mut out: BTreeMap<Key, Vec<(usize, [f32; 16])>> = BTreeMap::new();
    for line in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f.len(), 20, "bad reference line {line:?}");
        let mut m = [0.0f32; 16];
        for (k, v) in m.iter_mut().enumerate() {
            *v = f[4 + k].parse().unwrap();
        }
        out.entry((f[0].to_string(), f[1].parse().unwrap(), f[2].to_string()))
            .or_default()
            .push((f[3].parse().unwrap(), m));
    }
    out
}

fn load(name: &str) -> Option<GltfAnimation> {
    let path = testdata::file(&format!("assets/gltf/{name}"))?;
    Some(gltf_animation::read(&path).unwrap_or_else(|e| panic!("{name}: {e}")))
}

#[test]
fn world_transforms_follow_the_specification() {
    let reference = reference();
    let files: std::collections::BTreeSet<&str> =
        reference.keys().map(|(f, _, _)| f.as_str()).collect();
    assert_eq!(files.len(), 19, "files in the reference: {files:?}");
    let mut checked = 0;
    let mut worst = 0.0f32;
    let mut cache: BTreeMap<String, GltfAnimation> = BTreeMap::new();
    for ((file, anim, time), nodes) in &reference {
        if !cache.contains_key(file) {
            let Some(doc) = load(file) else { return };
            cache.insert(file.clone(), doc);
        }
        let doc = &cache[file];
        let t: f32 = time.parse().unwrap();
        let clip = usize::try_from(*anim).ok();
        let mut pose = doc.rest_pose();
        let mut world = vec![Mat4::IDENTITY; doc.nodes().joint_count()];
        doc.world(clip, t, &mut pose, &mut world).unwrap();
        for (node, expected) in nodes {
            let got = world[doc.joint_of_node(*node).unwrap()].to_cols_array();
            let scale = expected.iter().fold(1.0f32, |a, v| a.max(v.abs()));
            let err = got
                .iter()
                .zip(expected)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max)
                / scale;
            worst = worst.max(err);
            assert!(
                err <= 1e-4,
                "{file} animation {anim} t = {time} node {node}: relative error {err}\n got {got:?}\nwant {expected:?}"
            );
            checked += 1;
        }
    }
    println!("{checked} world matrices match the specification; largest relative error {worst:e}");
}

#[test]
fn interpolation_modes_of_the_asset_generator_files() {
    let Some(step) = load("asset-generator/Animation_Node/Animation_Node_03.gltf") else {
        return;
    };
    let track = step.clips[0]
        .joint(0)
        .unwrap()
        .translation
        .as_ref()
        .unwrap();
    assert_eq!(
        track.interpolation(),
        sinew_geometry::curve::Interpolation::Step
    );
    // STEP holds the previous key right up to the next one.
    for k in 0..track.key_count() - 1 {
        let (t0, t1) = (track.times()[k], track.times()[k + 1]);
        for u in [0.0, 0.25, 0.999] {
            assert_eq!(track.sample(t0 + u * (t1 - t0)), track.values()[k]);
        }
    }
    let Some(cubic) = load("asset-generator/Animation_Node/Animation_Node_05.gltf") else {
        return;
    };
    let rot = cubic.clips[0].joint(0).unwrap().rotation.as_ref().unwrap();
    assert_eq!(
        rot.interpolation(),
        sinew_geometry::curve::Interpolation::CubicHermite
    );
    // Midway through the first segment, the spec's Hermite formula, normalised.
    let (t0, t1) = (rot.times()[0], rot.times()[1]);
    let td = t1 - t0;
    let p = rot.values()[0] * 0.5
        + rot.out_tangents()[0] * (td * 0.125)
        + rot.values()[1] * 0.5
        + rot.in_tangents()[1] * (td * -0.125);
    let got = rot.sample(0.5 * (t0 + t1));
    assert!(got.abs_diff_eq(p.normalize(), 1e-6), "{got:?} vs {p:?}");
}

#[test]
fn skins_handle_the_specification_edge_cases() {
    // 04: no inverse bind matrices -> identity.
    let Some(no_ibm) = load("asset-generator/Animation_Skin/Animation_Skin_04.gltf") else {
        return;
    };
    let skin = &no_ibm.skins[0];
    assert!(!skin.has_inverse_bind_matrices);
    assert!(skin.inverse_bind.iter().all(|m| *m == Mat4::IDENTITY));

    // 02 is 00 with transforms on the skinned mesh node and its parent, which must be
    // ignored; 03 is 00 with the joints in no scene. All three give the same skinning
    // matrices W * IBM (an implementation that applied the mesh node's inverse world
    // transform, or skipped nodes outside the scene, would differ for 02 or 03).
    let rest_skin = |name: &str| -> Option<Vec<Mat4>> {
        let file = format!("asset-generator/Animation_Skin/Animation_Skin_{name}.gltf");
        let doc = load(&file)?;
        let mut pose = doc.rest_pose();
        let mut world = vec![Mat4::IDENTITY; doc.nodes().joint_count()];
        doc.world(None, 0.0, &mut pose, &mut world).unwrap();
        let mut skin = vec![Mat4::ZERO; doc.skins[0].joints.len()];
        doc.skinning_matrices(0, &world, &mut skin).unwrap();
        Some(skin)
    };
    let Some(base) = rest_skin("00") else { return };
    for name in ["02", "03"] {
        let other = rest_skin(name).unwrap();
        for (k, (a, b)) in base.iter().zip(&other).enumerate() {
            assert!(
                a.abs_diff_eq(*b, 1e-6),
                "Animation_Skin_{name} joint {k}: {b} vs {a}"
            );
        }
    }
    // The joint matrices are not trivially equal: joint 1's is not the identity.
    assert!(!base[1].abs_diff_eq(Mat4::IDENTITY, 1e-3));

    // The joints-only skeleton reproduces the node world matrices at rest, in skin order.
    let Some(figure) = load("RiggedFigure.glb") else {
        return;
    };
    let skin = &figure.skins[0];
    let s = figure.skin_skeleton(0).unwrap();
    assert_eq!(s.skeleton.joint_count(), skin.joints.len());
    let skin_world = s.skeleton.rest_world();
    let node_world = figure.nodes().rest_world();
    for (i, &k) in s.skin_joint.iter().enumerate() {
        let want = node_world[figure.joint_of_node(skin.joints[k]).unwrap()];
        assert!(skin_world[i].abs_diff_eq(want, 1e-5), "joint {i}");
        assert_eq!(s.skeleton.inverse_bind()[i], skin.inverse_bind[k]);
    }
    assert_eq!(s.skin_joint, (0..skin.joints.len()).collect::<Vec<_>>());
}

#[test]
fn morph_weight_channels_are_read() {
    let Some(doc) = load("AnimatedMorphCube.glb") else {
        return;
    };
    assert_eq!(doc.morph_weights().len(), 1);
    let slots = doc.morph_weights()[0];
    assert_eq!(slots.count, 2);
    let clip = &doc.clips[0];
    let w = clip.weight(slots.first).unwrap();
    assert!(w.key_count() > 1);
    let mut pose = doc.rest_pose();
    let mut world = vec![Mat4::IDENTITY; doc.nodes().joint_count()];
    let t = w.times()[1];
    doc.world(Some(0), t, &mut pose, &mut world).unwrap();
    assert_eq!(pose.weights[slots.first], w.values()[1]);
}

/// A one-node document with one animation channel, buffers embedded.
fn document(times: &[f32], output: &[f32], output_type: &str, extra: &str) -> String {
    let mut bytes = Vec::new();
    for v in times.iter().chain(output) {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    let b64 = base64(&bytes);
    let width = match output_type {
        "VEC4" => 4,
        "VEC3" => 3,
        _ => 1,
    };
    format!(
        concat!(
            "{{\"asset\":{{\"version\":\"2.0\"}},\"nodes\":[{{\"name\":\"a\"}},{{\"name\":\"b\"}}],",
            "\"buffers\":[{{\"byteLength\":{len},\"uri\":\"data:application/octet-stream;base64,{b64}\"}}],",
            "\"bufferViews\":[{{\"buffer\":0,\"byteLength\":{tl}}},{{\"buffer\":0,\"byteOffset\":{tl},\"byteLength\":{ol}}}],",
            "\"accessors\":[{{\"bufferView\":0,\"componentType\":5126,\"count\":{tc},\"type\":\"SCALAR\"}},",
            "{{\"bufferView\":1,\"componentType\":5126,\"count\":{oc},\"type\":\"{ot}\"}}],",
            "\"animations\":[{{\"samplers\":[{{\"input\":0,\"output\":1{extra}}}],",
            "\"channels\":[{{\"sampler\":0,\"target\":{{\"node\":1,\"path\":\"{path}\"}}}}]}}]}}"
        ),
        len = bytes.len(),
        b64 = b64,
        tl = 4 * times.len(),
        ol = 4 * output.len(),
        tc = times.len(),
        oc = output.len() / width,
        ot = output_type,
        extra = extra,
        path = if width == 4 {
            "rotation"
        } else {
            "translation"
        },
    )
}

fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in data.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for k in 0..4 {
            out.push(if k <= c.len() {
                A[(n >> (18 - 6 * k) & 63) as usize] as char
            } else {
                '='
            });
        }
    }
    out
}

fn gltf_error(text: &str) -> String {
    match gltf_animation::parse(text.as_bytes()) {
        Err(Error::Gltf(m)) => m,
        other => panic!("expected a glTF error, got {other:?}"),
    }
}

#[test]
fn quaternion_keys_take_the_short_arc() {
    // Keys q and -q (the same rotation): every sample must be q, not a full turn.
    let q = Quat::from_rotation_y(0.8);
    let mut out = Vec::new();
    for k in [q, -q, q] {
        out.extend_from_slice(&k.to_array());
    }
    let text = document(&[0.0, 1.0, 2.0], &out, "VEC4", "");
    let doc = gltf_animation::parse(text.as_bytes()).unwrap();
    let track = doc.clips[0].joint(1).unwrap().rotation.as_ref().unwrap();
    for t in [0.0, 0.25, 0.5, 1.0, 1.5, 2.0] {
        let r = track.sample(t);
        assert!(r.dot(q).abs() > 1.0 - 1e-6, "t = {t}: {r:?}");
    }
}

#[test]
fn bad_documents_give_clear_errors() {
    let t3 = [0.0, 1.0, 2.0];
    // Mismatched sampler lengths.
    let m = gltf_error(&document(&t3, &[0.0; 6], "VEC3", ""));
    assert!(
        m.contains("animation 0 channel 0 (node 1 translation)")
            && m.contains("3 key times but 2 output values")
            && m.contains("LINEAR needs 3"),
        "{m}"
    );
    let m = gltf_error(&document(
        &t3,
        &[0.0; 9],
        "VEC3",
        ",\"interpolation\":\"CUBICSPLINE\"",
    ));
    assert!(m.contains("CUBICSPLINE needs 9 (3 per key)"), "{m}");
    // Times that do not increase.
    let m = gltf_error(&document(&[0.0, 1.0, 1.0], &[0.0; 9], "VEC3", ""));
    assert!(m.contains("increase strictly"), "{m}");
    // A channel target outside the nodes.
    let text = document(&t3, &[0.0; 9], "VEC3", "").replace("\"node\":1", "\"node\":7");
    let m = gltf_error(&text);
    assert!(m.contains("targets node 7, but there are 2 nodes"), "{m}");
    // Skin joints outside the nodes.
    let text = document(&t3, &[0.0; 9], "VEC3", "").replace(
        "\"animations\"",
        "\"skins\":[{\"joints\":[0,5]}],\"animations\"",
    );
    let m = gltf_error(&text);
    assert!(
        m.contains("skin 0: joint 1 refers to node 5, but there are 2 nodes"),
        "{m}"
    );
    // A sampler output of the wrong type for rotations.
    let text = document(&t3, &[0.0; 9], "VEC3", "").replace("translation", "rotation");
    let m = gltf_error(&text);
    assert!(m.contains("expected type Vec4"), "{m}");
    // The valid document parses and plays.
    let ok = document(
        &t3,
        &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 3.0, 0.0, 0.0],
        "VEC3",
        "",
    );
    let doc = gltf_animation::parse(ok.as_bytes()).unwrap();
    let track = doc.clips[0].joint(1).unwrap().translation.as_ref().unwrap();
    assert!(
        track
            .sample(1.5)
            .abs_diff_eq(Vec3::new(2.0, 0.0, 0.0), 1e-6)
    );
}

#[test]
fn skins_listing_children_first_are_reordered() {
    // Node 0 is the parent of node 1; the skin lists node 1 first.
    let text = document(&[0.0, 1.0], &[0.0; 6], "VEC3", "")
        .replace(
            "\"nodes\":[{\"name\":\"a\"},{\"name\":\"b\"}]",
            "\"nodes\":[{\"name\":\"a\",\"children\":[1],\"translation\":[0,2,0]},{\"name\":\"b\",\"translation\":[1,0,0]}]",
        )
        .replace("\"animations\"", "\"skins\":[{\"joints\":[1,0]}],\"animations\"");
    let doc = gltf_animation::parse(text.as_bytes()).unwrap();
    let s = doc.skin_skeleton(0).unwrap();
    assert_eq!(s.skin_joint, vec![1, 0]);
    assert_eq!(s.skeleton.names(), &["a".to_string(), "b".to_string()]);
    assert_eq!(s.skeleton.parents(), &[None, Some(0)]);
    let world = s.skeleton.rest_world();
    assert!(
        world[1]
            .w_axis
            .truncate()
            .abs_diff_eq(Vec3::new(1.0, 2.0, 0.0), 1e-6)
    );
}
