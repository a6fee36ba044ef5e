//! glTF skins whose `joints` list a child before its parent (the specification allows
//! any order). The test rewrites `$SINEW_TESTDATA/assets/gltf/CesiumMan.glb` with the
//! skin's joint list reversed (so every joint comes before its parent), its inverse bind
//! matrices and its `JOINTS_0` indices permuted to match, and checks that `sinew skin`
//! poses the rewritten file exactly as the original: the indices in `JOINTS_0` keep the
//! file's meaning whatever order forward kinematics uses inside.

use sinew_testsupport::testdata;

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use sinew::geometry::io;

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

/// A GLB's JSON document and binary chunk.
fn split_glb(bytes: &[u8]) -> (Value, Vec<u8>) {
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
    assert_eq!(&bytes[0..4], b"glTF");
    let json_len = u32_at(12);
    let json: Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    let bin_start = 20 + json_len;
    let bin_len = u32_at(bin_start);
    (json, bytes[bin_start + 8..bin_start + 8 + bin_len].to_vec())
}

fn join_glb(json: &Value, bin: &[u8]) -> Vec<u8> {
    let mut text = serde_json::to_vec(json).unwrap();
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// The byte offset of element `i` of accessor `a`, and the element's size.
fn element(json: &Value, a: usize, i: usize, component: usize, count: usize) -> usize {
    let accessor = &json["accessors"][a];
    let view = &json["bufferViews"][accessor["bufferView"].as_u64().unwrap() as usize];
    let stride = view["byteStride"]
        .as_u64()
        .map_or(component * count, |s| s as usize);
    view["byteOffset"].as_u64().unwrap_or(0) as usize
        + accessor["byteOffset"].as_u64().unwrap_or(0) as usize
        + i * stride
}

fn reverse_skin_joints(original: &Path, out: &Path) -> usize {
    let (mut json, mut bin) = split_glb(&std::fs::read(original).unwrap());
    let joints: Vec<Value> = json["skins"][0]["joints"].as_array().unwrap().clone();
    let m = joints.len();
    json["skins"][0]["joints"] = Value::Array(joints.into_iter().rev().collect());
    // Inverse bind matrices: new k = old m - 1 - k.
    let ibm = json["skins"][0]["inverseBindMatrices"].as_u64().unwrap() as usize;
    let old = bin.clone();
    for k in 0..m {
        let to = element(&json, ibm, k, 4, 16);
        let from = element(&json, ibm, m - 1 - k, 4, 16);
        bin[to..to + 64].copy_from_slice(&old[from..from + 64]);
    }
    // JOINTS_0 of every primitive: j -> m - 1 - j (each accessor once).
    let mut done = Vec::new();
    for mesh in json["meshes"].as_array().unwrap() {
        for primitive in mesh["primitives"].as_array().unwrap() {
            let Some(a) = primitive["attributes"]["JOINTS_0"].as_u64() else {
                continue;
            };
            let a = a as usize;
            if done.contains(&a) {
                continue;
            }
            done.push(a);
            let accessor = &json["accessors"][a];
            let size = match accessor["componentType"].as_u64().unwrap() {
                5121 => 1,
                5123 => 2,
                other => panic!("JOINTS_0 component type {other}"),
            };
            for i in 0..accessor["count"].as_u64().unwrap() as usize {
                let base = element(&json, a, i, size, 4);
                for c in 0..4 {
                    let o = base + c * size;
                    if size == 1 {
                        bin[o] = (m - 1 - bin[o] as usize) as u8;
                    } else {
                        let j = u16::from_le_bytes([bin[o], bin[o + 1]]) as usize;
                        bin[o..o + 2].copy_from_slice(&((m - 1 - j) as u16).to_le_bytes());
                    }
                }
            }
        }
    }
    std::fs::write(out, join_glb(&json, &bin)).unwrap();
    m
}

#[test]
fn a_skin_listing_children_first_poses_like_the_original() {
    let Some(original) = testdata::file("assets/gltf/CesiumMan.glb") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("sinew-skin-order-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let reversed = dir.join("CesiumMan-reversed.glb");
    let joints = reverse_skin_joints(&original, &reversed);
    assert_eq!(joints, 19);
    for method in ["lbs", "dqs"] {
        let mut meshes = Vec::new();
        for (name, file) in [("original", &original), ("reversed", &reversed)] {
            let out_path = dir.join(format!("{name}-{method}.obj"));
            let out = sinew()
                .arg("skin")
                .arg(file)
                .args(["--clip", "0", "--time", "1.1", "--method", method, "--out"])
                .arg(&out_path)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{name}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            meshes.push(io::obj::read(&out_path).unwrap());
        }
        let (a, b) = (&meshes[0], &meshes[1]);
        assert_eq!(a.vertex_count(), b.vertex_count());
        let worst = a
            .positions()
            .iter()
            .zip(b.positions())
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f64::max);
        // The same f32 arithmetic in another joint order: rounding only.
        assert!(worst < 1e-5, "{method}: {worst:e}");
    }
}
