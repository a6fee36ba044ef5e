//! Bad skins and morphs in glTF files: each gives an error naming the problem, or the
//! documented repair (weights normalized per vertex, with a warning), never NaN.
//!
//! The documents are built here: one triangle skinned to two joints (identity inverse
//! bind matrices), its buffer a base64 data URI.

use sinew::geometry::glam::Vec3;
use sinew::geometry::io::gltf_skin;
use sinew::solver::rig::{GltfCharacter, SkinningMethod};

fn base64(data: &[u8]) -> String {
    const DIGITS: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(DIGITS[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A triangle with `JOINTS_0` (unsigned bytes) and `WEIGHTS_0` (floats) given per
/// vertex, joint 1 (node 2) translated by +1 in y; `weight_count` elements of
/// WEIGHTS_0 are declared (3 for a well-formed file).
fn document(joints: [[u8; 4]; 3], weights: [[f32; 4]; 3], weight_count: usize) -> Vec<u8> {
    let mut bin = Vec::new();
    for p in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for j in joints {
        bin.extend_from_slice(&j);
    }
    for w in weights {
        for c in w {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let json = format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "scene": 0,
  "scenes": [{{"nodes": [0, 1]}}],
  "nodes": [
    {{"mesh": 0, "skin": 0}},
    {{"children": [2]}},
    {{"translation": [0.0, 1.0, 0.0]}}
  ],
  "skins": [{{"joints": [1, 2]}}],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2}}}}]}}],
  "buffers": [{{"byteLength": {len}, "uri": "data:application/octet-stream;base64,{data}"}}],
  "bufferViews": [
    {{"buffer": 0, "byteOffset": 0, "byteLength": 36}},
    {{"buffer": 0, "byteOffset": 36, "byteLength": 12}},
    {{"buffer": 0, "byteOffset": 48, "byteLength": 48}}
  ],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}},
    {{"bufferView": 1, "componentType": 5121, "count": 3, "type": "VEC4"}},
    {{"bufferView": 2, "componentType": 5126, "count": {weight_count}, "type": "VEC4"}}
  ]
}}"#,
        len = bin.len(),
        data = base64(&bin)
    );
    json.into_bytes()
}

fn posed(doc: &[u8]) -> Result<(Vec<Vec3>, Vec<String>), String> {
    let scene = gltf_skin::parse(doc).map_err(|e| e.to_string())?;
    let mut character = GltfCharacter::new(scene).map_err(|e| e.to_string())?;
    character
        .evaluate(None, 0.0, SkinningMethod::Linear)
        .map_err(|e| e.to_string())?;
    Ok((
        character.primitives()[0].positions.clone(),
        character.warnings().to_vec(),
    ))
}

const BOTH: [u8; 4] = [0, 1, 0, 0];

#[test]
fn well_formed_weights_blend_the_joints() {
    let (p, warnings) = posed(&document([BOTH; 3], [[0.75, 0.25, 0.0, 0.0]; 3], 3)).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    // Joint 1 moves by +1 in y with weight 1/4.
    assert!((p[1] - Vec3::new(1.0, 0.25, 0.0)).length() < 1e-6);
}

#[test]
fn weights_that_do_not_sum_to_one_are_normalized_with_a_warning() {
    let (p, warnings) = posed(&document([BOTH; 3], [[0.3, 0.1, 0.0, 0.0]; 3], 3)).unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].contains("normalized"));
    assert!(
        (p[1] - Vec3::new(1.0, 0.25, 0.0)).length() < 1e-6,
        "{:?}",
        p[1]
    );
}

#[test]
fn vertices_without_weight_follow_their_first_joint() {
    let (p, warnings) = posed(&document([[1, 0, 0, 0]; 3], [[0.0; 4]; 3], 3)).unwrap();
    assert!(
        warnings[0].contains("no positive skin weight"),
        "{warnings:?}"
    );
    assert!(p.iter().all(|v| v.is_finite()));
    assert!((p[0] - Vec3::new(0.0, 1.0, 0.0)).length() < 1e-6);
}

#[test]
fn bad_skins_are_errors() {
    let out_of_range = posed(&document([[0, 5, 0, 0]; 3], [[0.5, 0.5, 0.0, 0.0]; 3], 3));
    let e = out_of_range.unwrap_err();
    assert!(e.contains("joint 5") && e.contains("2 joints"), "{e}");
    let negative = posed(&document([BOTH; 3], [[1.5, -0.5, 0.0, 0.0]; 3], 3));
    assert!(negative.unwrap_err().contains("non-negative"));
    let nan = posed(&document([BOTH; 3], [[f32::NAN, 0.5, 0.0, 0.0]; 3], 3));
    assert!(nan.unwrap_err().contains("not finite"));
    let short = posed(&document([BOTH; 3], [[0.5, 0.5, 0.0, 0.0]; 3], 2));
    let e = short.unwrap_err();
    assert!(
        e.contains("WEIGHTS_0") && e.contains("POSITION has 3"),
        "{e}"
    );
}
