//! glTF as real exporters write it (glTF 2.0 and KHR_mesh_quantization).
//!
//! Every input is built here: small documents assembled from typed arrays, or a sample
//! model of `$SINEW_TESTDATA/assets/gltf` rewritten in memory (its accessors replaced by
//! sparse, quantized, split or retyped ones). Each rewritten model is compared with the
//! same model read from its unmodified original (to the quantization step), each small
//! document with its closed form. Skinned results are computed here by the specification's
//! formulas (linear blend of `W(joint) * IBM` over the reader's influences; morphs
//! `V + sum w_k D_k`), from what the readers return.

use sinew_testsupport::testdata;

use ::gltf::json::Value;
use sinew_geometry::Error;
use sinew_geometry::glam::{Mat4, Vec2, Vec3};
use sinew_geometry::io::gltf::{self as gltf_mesh, GltfReadOptions};
use sinew_geometry::io::gltf_animation;
use sinew_geometry::io::gltf_skin::{self, GltfScene, Primitive};

/// Parses a JSON fragment.
fn v(text: &str) -> Value {
    ::gltf::json::deserialize::from_str(text).unwrap()
}

fn f32s(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn u16s(values: &[u16]) -> Vec<u8> {
    values.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn i16s(values: &[i16]) -> Vec<u8> {
    values.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn u32s(values: &[u32]) -> Vec<u8> {
    values.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn i8s(values: &[i8]) -> Vec<u8> {
    values.iter().map(|&x| x as u8).collect()
}

const I8: u32 = 5120;
const U8: u32 = 5121;
const I16: u32 = 5122;
const U16: u32 = 5123;
const U32: u32 = 5125;
const F32: u32 = 5126;

/// A GLB in pieces: the JSON document and the binary chunk (buffer 0).
struct Glb {
    json: Value,
    bin: Vec<u8>,
}

impl Glb {
    /// An empty document with one (empty) buffer.
    fn new() -> Glb {
        Glb {
            json: v(
                r#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":0}],"bufferViews":[],"accessors":[]}"#,
            ),
            bin: Vec::new(),
        }
    }

    /// A sample GLB of the shared data, or `None` (skipped) without it.
    fn load(name: &str) -> Option<Glb> {
        let path = testdata::file(&format!("assets/gltf/{name}"))?;
        let bytes = std::fs::read(path).unwrap();
        let at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
        let json_len = at(12);
        let json = ::gltf::json::deserialize::from_slice(&bytes[20..20 + json_len]).unwrap();
        let bin_at = 20 + json_len;
        let bin = bytes[bin_at + 8..bin_at + 8 + at(bin_at)].to_vec();
        Some(Glb { json, bin })
    }

    /// The GLB container.
    fn bytes(&mut self) -> Vec<u8> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.json["buffers"][0]["byteLength"] = Value::from(self.bin.len());
        let mut text = ::gltf::json::serialize::to_vec(&self.json).unwrap();
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let total = 12 + 8 + text.len() + 8 + self.bin.len();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(text.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&text);
        out.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&self.bin);
        out
    }

    fn push(&mut self, key: &str, value: Value) -> usize {
        if self.json.get(key).is_none() {
            self.json[key] = v("[]");
        }
        let list = self.json[key].as_array_mut().unwrap();
        list.push(value);
        list.len() - 1
    }

    /// A buffer view over `data`, appended to the binary chunk (4-byte aligned).
    fn view(&mut self, data: &[u8]) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(data);
        self.push(
            "bufferViews",
            v(&format!(
                r#"{{"buffer":0,"byteOffset":{offset},"byteLength":{}}}"#,
                data.len()
            )),
        )
    }

    /// An accessor over `data`; `extra` is more JSON members (`"min":[..],"max":[..]`).
    fn accessor(
        &mut self,
        data: &[u8],
        component: u32,
        ty: &str,
        count: usize,
        normalized: bool,
        extra: &str,
    ) -> usize {
        let view = self.view(data);
        let extra = if extra.is_empty() {
            String::new()
        } else {
            format!(",{extra}")
        };
        self.push(
            "accessors",
            v(&format!(
                r#"{{"bufferView":{view},"componentType":{component},"type":"{ty}","count":{count},"normalized":{normalized}{extra}}}"#
            )),
        )
    }

    /// An accessor of vertex attribute elements of `elem` bytes each, padded to a
    /// multiple of 4 bytes with a `byteStride` (glTF 2.0 section 3.6.2.4).
    fn strided(
        &mut self,
        data: &[u8],
        elem: usize,
        component: u32,
        ty: &str,
        normalized: bool,
        extra: &str,
    ) -> usize {
        let stride = elem.div_ceil(4) * 4;
        let mut padded = Vec::with_capacity(data.len() / elem * stride);
        for e in data.chunks(elem) {
            padded.extend_from_slice(e);
            padded.resize(padded.len() + stride - elem, 0);
        }
        let a = self.accessor(&padded, component, ty, data.len() / elem, normalized, extra);
        let view = self.json["accessors"][a]["bufferView"].as_u64().unwrap() as usize;
        self.json["bufferViews"][view]["byteStride"] = Value::from(stride);
        a
    }

    /// A sparse accessor of float values: `base` (a view, or zeros when `None`) with
    /// elements `indices` (stored as `index_type`) replaced by `values`.
    #[allow(clippy::too_many_arguments)]
    fn sparse(
        &mut self,
        base: Option<&[f32]>,
        ty: &str,
        count: usize,
        indices: &[u32],
        index_type: u32,
        values: &[f32],
        extra: &str,
    ) -> usize {
        let index_bytes: Vec<u8> = match index_type {
            U8 => indices.iter().map(|&i| i as u8).collect(),
            U16 => u16s(&indices.iter().map(|&i| i as u16).collect::<Vec<_>>()),
            _ => u32s(indices),
        };
        let iview = self.view(&index_bytes);
        let vview = self.view(&f32s(values));
        let base = match base {
            Some(b) => format!(r#""bufferView":{},"#, self.view(&f32s(b))),
            None => String::new(),
        };
        let extra = if extra.is_empty() {
            String::new()
        } else {
            format!(",{extra}")
        };
        self.push(
            "accessors",
            v(&format!(
                r#"{{{base}"componentType":5126,"type":"{ty}","count":{count},"sparse":{{"count":{},"indices":{{"bufferView":{iview},"componentType":{index_type}}},"values":{{"bufferView":{vview}}}}}{extra}}}"#,
                indices.len()
            )),
        )
    }

    /// The values of a float accessor, read here (not by the reader under test).
    fn floats(&self, accessor: usize) -> Vec<f32> {
        let a = &self.json["accessors"][accessor];
        assert_eq!(a["componentType"].as_u64(), Some(5126));
        assert!(a.get("sparse").is_none());
        let n = match a["type"].as_str().unwrap() {
            "SCALAR" => 1,
            "VEC2" => 2,
            "VEC3" => 3,
            "VEC4" => 4,
            "MAT4" => 16,
            t => panic!("type {t}"),
        };
        let view = &self.json["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
        let start = (view["byteOffset"].as_u64().unwrap_or(0)
            + a["byteOffset"].as_u64().unwrap_or(0)) as usize;
        let stride = view["byteStride"].as_u64().unwrap_or(4 * n as u64) as usize;
        let mut out = Vec::new();
        for i in 0..a["count"].as_u64().unwrap() as usize {
            for k in 0..n {
                let o = start + i * stride + 4 * k;
                out.push(f32::from_le_bytes(self.bin[o..o + 4].try_into().unwrap()));
            }
        }
        out
    }

    /// The accessor of attribute `name` of mesh 0, primitive 0.
    fn attribute(&self, name: &str) -> usize {
        self.json["meshes"][0]["primitives"][0]["attributes"][name]
            .as_u64()
            .unwrap() as usize
    }

    fn set_attribute(&mut self, name: &str, accessor: usize) {
        self.json["meshes"][0]["primitives"][0]["attributes"][name] = Value::from(accessor);
    }
}

/// World-space positions of every primitive of the scene (in order), by the
/// specification's formulas: morphs, then skinning (`sum_k w_k W(j_k) IBM_k p`) or the
/// node's world matrix.
fn posed(scene: &GltfScene, clip: Option<usize>, t: f32) -> Vec<Vec3> {
    let anim = &scene.animation;
    let mut pose = anim.rest_pose();
    let mut world = vec![Mat4::IDENTITY; anim.nodes().joint_count()];
    anim.world(clip, t, &mut pose, &mut world).unwrap();
    let mut out = Vec::new();
    for inst in &scene.instances {
        let slots = anim
            .morph_weights()
            .iter()
            .find(|m| m.node == inst.node)
            .copied();
        let matrices = inst.skin.map(|s| {
            let mut m = vec![Mat4::IDENTITY; anim.skins[s].joints.len()];
            anim.skinning_matrices(s, &world, &mut m).unwrap();
            m
        });
        let node_world = world[anim.joint_of_node(inst.node).unwrap()];
        for prim in &inst.primitives {
            for (i, &rest) in prim.positions.iter().enumerate() {
                let mut p = rest;
                if let Some(slots) = slots {
                    for (k, target) in prim.targets.iter().enumerate() {
                        if let Some(d) = &target.positions {
                            p += pose.weights[slots.first + k] * d[i];
                        }
                    }
                }
                out.push(match (&matrices, &prim.influences) {
                    (Some(m), Some(inf)) => (0..inf.slots)
                        .map(|k| {
                            let s = inf.slots * i + k;
                            inf.weights[s] * m[inf.joints[s] as usize].transform_point3(p)
                        })
                        .sum(),
                    _ => node_world.transform_point3(p),
                });
            }
        }
    }
    out
}

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| x.distance(*y))
        .fold(0.0, f32::max)
}

fn first(scene: &GltfScene) -> &Primitive {
    &scene.instances[0].primitives[0]
}

fn read(bytes: &[u8]) -> GltfScene {
    gltf_skin::parse(bytes).unwrap_or_else(|e| panic!("{e}"))
}

/// The weights warnings of a scene (one per primitive whose sums were off).
fn weight_warnings(scene: &GltfScene) -> Vec<&String> {
    scene
        .warnings
        .iter()
        .filter(|w| w.contains("skin weights"))
        .collect()
}

#[test]
fn sparse_positions_morph_deltas_and_animation_outputs() {
    let Some(original) = Glb::load("AnimatedMorphCube.glb") else {
        return;
    };
    let mut g = Glb::load("AnimatedMorphCube.glb").unwrap();
    // POSITION: a base view with six vertices wrong, put right by the sparse values
    // (unsigned byte indices).
    let pos_acc = g.attribute("POSITION");
    let positions = original.floats(pos_acc);
    let mut base = positions.clone();
    base[..18].fill(9.0);
    let fixed: Vec<u32> = (0..6).collect();
    let minmax = format!(
        r#""min":{},"max":{}"#,
        g.json["accessors"][pos_acc]["min"], g.json["accessors"][pos_acc]["max"]
    );
    let a = g.sparse(
        Some(&base),
        "VEC3",
        24,
        &fixed,
        U8,
        &positions[..18],
        &minmax,
    );
    g.set_attribute("POSITION", a);
    // Morph POSITION deltas as exporters write them: no buffer view (zeros), the
    // displaced vertices in the sparse part (unsigned short indices).
    for t in 0..2 {
        let acc = g.json["meshes"][0]["primitives"][0]["targets"][t]["POSITION"]
            .as_u64()
            .unwrap() as usize;
        let deltas = original.floats(acc);
        let moved: Vec<u32> = (0..24u32)
            .filter(|&i| deltas[3 * i as usize..3 * i as usize + 3] != [0.0; 3])
            .collect();
        assert!(!moved.is_empty() && moved.len() < 24);
        let values: Vec<f32> = moved
            .iter()
            .flat_map(|&i| deltas[3 * i as usize..3 * i as usize + 3].to_vec())
            .collect();
        let a = g.sparse(None, "VEC3", 24, &moved, U16, &values, "");
        g.json["meshes"][0]["primitives"][0]["targets"][t]["POSITION"] = Value::from(a);
    }
    // The weights animation output: zeros plus its non-zero keys (unsigned int indices).
    let out_acc = g.json["animations"][0]["samplers"][0]["output"]
        .as_u64()
        .unwrap() as usize;
    let weights = original.floats(out_acc);
    let keyed: Vec<u32> = (0..weights.len() as u32)
        .filter(|&i| weights[i as usize] != 0.0)
        .collect();
    assert!(keyed.len() < weights.len());
    let values: Vec<f32> = keyed.iter().map(|&i| weights[i as usize]).collect();
    let a = g.sparse(None, "SCALAR", weights.len(), &keyed, U32, &values, "");
    g.json["animations"][0]["samplers"][0]["output"] = Value::from(a);

    let want = read(&original_bytes(&original));
    let got = read(&g.bytes());
    assert_eq!(first(&got).positions, first(&want).positions);
    assert_eq!(first(&got).targets, first(&want).targets);
    assert_eq!(got.animation.clips, want.animation.clips);
    for t in [0.0, 0.7, 1.3, 2.9, 4.2] {
        assert_eq!(posed(&got, Some(0), t), posed(&want, Some(0), t), "t = {t}");
    }
    let mesh = gltf_mesh::parse(&g.bytes(), &GltfReadOptions::default()).unwrap();
    let mesh_want =
        gltf_mesh::parse(&original_bytes(&original), &GltfReadOptions::default()).unwrap();
    assert_eq!(mesh.positions(), mesh_want.positions());
}

fn original_bytes(g: &Glb) -> Vec<u8> {
    Glb {
        json: g.json.clone(),
        bin: g.bin.clone(),
    }
    .bytes()
}

/// CesiumMan with POSITION as normalized unsigned shorts, NORMAL as normalized bytes and
/// TEXCOORD_0 as normalized unsigned shorts (KHR_mesh_quantization, required). The mesh
/// is skinned, so the dequantization `D` (translate to the minimum, scale by the extent)
/// goes into the inverse bind matrices: `IBM_k D q = IBM_k p`.
#[test]
fn quantized_skinned_mesh_poses_as_the_original() {
    let Some(mut g) = Glb::load("CesiumMan.glb") else {
        return;
    };
    let want = read(&original_bytes(&g));
    let prim = first(&want);
    let (lo, hi) = prim.positions.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let extent = hi - lo;
    let q: Vec<u16> = prim
        .positions
        .iter()
        .flat_map(|p| ((*p - lo) / extent * 65535.0).round().to_array())
        .map(|c| c as u16)
        .collect();
    let a = g.strided(
        &u16s(&q),
        6,
        U16,
        "VEC3",
        true,
        r#""min":[0,0,0],"max":[1,1,1]"#,
    );
    g.set_attribute("POSITION", a);
    let normals: Vec<i8> = prim
        .normals
        .as_ref()
        .unwrap()
        .iter()
        .flat_map(|n| (*n * 127.0).round().to_array())
        .map(|c| c as i8)
        .collect();
    let a = g.strided(&i8s(&normals), 3, I8, "VEC3", true, "");
    g.set_attribute("NORMAL", a);
    let uv: Vec<u16> = prim.texcoords[0]
        .iter()
        .flat_map(|t| (*t * 65535.0).round().to_array())
        .map(|c| c as u16)
        .collect();
    let a = g.accessor(&u16s(&uv), U16, "VEC2", uv.len() / 2, true, "");
    g.set_attribute("TEXCOORD_0", a);
    let d = Mat4::from_translation(lo) * Mat4::from_scale(extent);
    let ibm: Vec<f32> = want.animation.skins[0]
        .inverse_bind
        .iter()
        .flat_map(|m| (*m * d).to_cols_array())
        .collect();
    let a = g.accessor(&f32s(&ibm), F32, "MAT4", ibm.len() / 16, false, "");
    g.json["skins"][0]["inverseBindMatrices"] = Value::from(a);
    g.json["extensionsUsed"] = v(r#"["KHR_mesh_quantization"]"#);
    g.json["extensionsRequired"] = v(r#"["KHR_mesh_quantization"]"#);

    let got = read(&g.bytes());
    assert!(
        got.warnings.iter().all(|w| !w.contains("extension")),
        "{:?}",
        got.warnings
    );
    let step = extent.max_element() / 65535.0;
    for t in [None, Some(0.5), Some(1.25)] {
        let worst = max_distance(
            &posed(&got, t.map(|_| 0), t.unwrap_or(0.0)),
            &posed(&want, t.map(|_| 0), t.unwrap_or(0.0)),
        );
        assert!(worst < 4.0 * step, "t = {t:?}: {worst} (step {step})");
    }
    let worst_normal = first(&got)
        .normals
        .as_ref()
        .unwrap()
        .iter()
        .zip(prim.normals.as_ref().unwrap())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(
        worst_normal <= 0.5 / 127.0 * 3f32.sqrt() + 1e-6,
        "{worst_normal}"
    );
    let worst_uv = first(&got).texcoords[0]
        .iter()
        .zip(&prim.texcoords[0])
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, f32::max);
    assert!(worst_uv <= 0.5 / 65535.0 + 1e-7, "{worst_uv}");
}

/// AnimatedMorphCube with POSITION and the morph POSITION deltas as plain (not
/// normalized) shorts in one unit `s`, NORMAL as normalized shorts, and the node's scale
/// multiplied by `s` to dequantize.
#[test]
fn quantized_morphed_mesh_matches_the_original() {
    let Some(mut g) = Glb::load("AnimatedMorphCube.glb") else {
        return;
    };
    let want = read(&original_bytes(&g));
    let prim = first(&want).clone();
    let deltas: Vec<Vec3> = prim
        .targets
        .iter()
        .flat_map(|t| t.positions.clone().unwrap())
        .collect();
    let largest = prim
        .positions
        .iter()
        .chain(&deltas)
        .map(|p| p.abs().max_element())
        .fold(0.0, f32::max);
    let s = largest / 32000.0;
    let quantize = |p: &[Vec3]| -> Vec<i16> {
        p.iter()
            .flat_map(|p| (*p / s).round().to_array())
            .map(|c| c as i16)
            .collect()
    };
    let q = quantize(&prim.positions);
    let (lo, hi) = q
        .chunks(3)
        .fold(([i16::MAX; 3], [i16::MIN; 3]), |(lo, hi), c| {
            (
                [lo[0].min(c[0]), lo[1].min(c[1]), lo[2].min(c[2])],
                [hi[0].max(c[0]), hi[1].max(c[1]), hi[2].max(c[2])],
            )
        });
    let minmax = format!(r#""min":{lo:?},"max":{hi:?}"#);
    let a = g.strided(&i16s(&q), 6, I16, "VEC3", false, &minmax);
    g.set_attribute("POSITION", a);
    let n: Vec<i16> = prim
        .normals
        .as_ref()
        .unwrap()
        .iter()
        .flat_map(|n| (*n * 32767.0).round().to_array())
        .map(|c| c as i16)
        .collect();
    let a = g.strided(&i16s(&n), 6, I16, "VEC3", true, "");
    g.set_attribute("NORMAL", a);
    for (t, target) in prim.targets.iter().enumerate() {
        let dq = quantize(target.positions.as_ref().unwrap());
        let a = g.strided(&i16s(&dq), 6, I16, "VEC3", false, "");
        g.json["meshes"][0]["primitives"][0]["targets"][t]["POSITION"] = Value::from(a);
    }
    g.json["nodes"][0]["scale"] = v(&format!("[{0},{0},{0}]", 100.0 * s));
    g.json["extensionsUsed"] = v(r#"["KHR_mesh_quantization"]"#);
    g.json["extensionsRequired"] = v(r#"["KHR_mesh_quantization"]"#);
    let bytes = g.bytes();

    let got = read(&bytes);
    let tolerance = 100.0 * s * 3.0;
    for t in [None, Some(0.8), Some(2.5)] {
        let worst = max_distance(
            &posed(&got, t.map(|_| 0), t.unwrap_or(0.0)),
            &posed(&want, t.map(|_| 0), t.unwrap_or(0.0)),
        );
        assert!(worst < tolerance, "t = {t:?}: {worst} (step {})", 100.0 * s);
    }
    let normal_error = first(&got)
        .normals
        .as_ref()
        .unwrap()
        .iter()
        .zip(prim.normals.as_ref().unwrap())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(normal_error < 1e-4, "{normal_error}");
    // The mesh reader applies the node transform, which dequantizes.
    let mesh = gltf_mesh::parse(&bytes, &GltfReadOptions::default()).unwrap();
    let mesh_want = gltf_mesh::parse(
        &original_bytes(&Glb::load("AnimatedMorphCube.glb").unwrap()),
        &GltfReadOptions::default(),
    )
    .unwrap();
    let worst = mesh
        .positions()
        .iter()
        .zip(mesh_want.positions())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(worst < f64::from(tolerance), "{worst}");
    // Before: the document validation refused KHR_mesh_quantization in
    // extensionsRequired. The animation reader accepts it too.
    gltf_animation::parse(&bytes).unwrap();
}

/// A triangle drawn by two nodes with two skins (one joint each, translated by +1 in x
/// and +2 in y), and three scenes: node 0 alone, node 1 alone (the default), both.
fn two_skins_three_scenes() -> Vec<u8> {
    let mut g = Glb::new();
    let p = g.accessor(
        &f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0.]),
        F32,
        "VEC3",
        3,
        false,
        r#""min":[0,0,0],"max":[1,1,0]"#,
    );
    let j = g.accessor(&[0u8; 12], U8, "VEC4", 3, false, "");
    let w = g.accessor(
        &f32s(&[1., 0., 0., 0.].repeat(3)),
        F32,
        "VEC4",
        3,
        false,
        "",
    );
    g.json["meshes"] = v(&format!(
        r#"[{{"primitives":[{{"attributes":{{"POSITION":{p},"JOINTS_0":{j},"WEIGHTS_0":{w}}}}}]}}]"#
    ));
    g.json["nodes"] = v(r#"[{"mesh":0,"skin":0},{"mesh":0,"skin":1},
        {"translation":[1,0,0]},{"translation":[0,2,0]}]"#);
    g.json["skins"] = v(r#"[{"joints":[2]},{"joints":[3]}]"#);
    g.json["scenes"] = v(r#"[{"nodes":[0,2,3]},{"nodes":[1,2,3]},{"nodes":[0,1,2,3]}]"#);
    g.json["scene"] = Value::from(1);
    g.bytes()
}

#[test]
fn several_skins_and_scenes() {
    let bytes = two_skins_three_scenes();
    let triangle = [Vec3::ZERO, Vec3::X, Vec3::Y];
    let moved = |d: Vec3| triangle.map(|p| p + d).to_vec();
    // The default scene is scene 1: node 1, skin 1.
    let s = read(&bytes);
    assert_eq!(s.scene, Some(1));
    assert_eq!(s.animation.skins.len(), 2);
    assert_eq!(s.instances.len(), 1);
    assert_eq!((s.instances[0].node, s.instances[0].skin), (1, Some(1)));
    assert_eq!(posed(&s, None, 0.0), moved(Vec3::new(0.0, 2.0, 0.0)));
    let s0 = gltf_skin::parse_scene(&bytes, Some(0)).unwrap();
    assert_eq!(s0.scene, Some(0));
    assert_eq!(posed(&s0, None, 0.0), moved(Vec3::X));
    // Both skins in one scene, each instance with its own.
    let s2 = gltf_skin::parse_scene(&bytes, Some(2)).unwrap();
    let skins: Vec<_> = s2.instances.iter().map(|i| i.skin).collect();
    assert_eq!(skins, [Some(0), Some(1)]);
    let both = [moved(Vec3::X), moved(Vec3::new(0.0, 2.0, 0.0))].concat();
    assert_eq!(posed(&s2, None, 0.0), both);
    let e = gltf_skin::parse_scene(&bytes, Some(3)).unwrap_err();
    assert!(
        e.to_string().contains("scene 3") && e.to_string().contains("3 scenes"),
        "{e}"
    );
    // The mesh reader picks scenes the same way (skinned meshes at their bind pose).
    let options = GltfReadOptions::default();
    assert_eq!(
        gltf_mesh::parse(&bytes, &options).unwrap().vertex_count(),
        3
    );
    let all = gltf_mesh::parse_scene(&bytes, &options, Some(2)).unwrap();
    assert_eq!((all.scene, all.mesh.vertex_count()), (Some(2), 6));
    assert!(gltf_mesh::parse_scene(&bytes, &options, Some(7)).is_err());
}

#[test]
fn skin_without_skeleton_has_the_common_root_of_its_joints() {
    if let Some(mut g) = Glb::load("CesiumMan.glb") {
        let want = read(&original_bytes(&g));
        g.json["skins"][0]
            .as_object_mut()
            .unwrap()
            .remove("skeleton");
        let got = read(&g.bytes());
        let (a, b) = (&got.animation.skins[0], &want.animation.skins[0]);
        assert_eq!((a.skeleton_root, b.skeleton_root), (None, Some(2)));
        // Node 2 (the hips) is the closest common root of the 19 joints, as `skeleton`
        // says in the original.
        assert_eq!((a.root, b.root), (Some(2), Some(2)));
        assert_eq!(posed(&got, Some(0), 1.0), posed(&want, Some(0), 1.0));
        assert!(
            got.warnings.iter().all(|w| !w.contains("skeleton")),
            "{:?}",
            got.warnings
        );
    }
    // Joints in two trees have no common root; a `skeleton` that is not an ancestor of
    // the joints is kept, with a warning.
    let mut g = Glb::new();
    g.json["nodes"] = v(r#"[{"children":[1,2]},{"children":[3]},{},{}]"#);
    g.json["scenes"] = v(r#"[{"nodes":[0]}]"#);
    g.json["skins"] = v(r#"[{"joints":[3,2]},{"joints":[1,3]},{"joints":[3],"skeleton":2}]"#);
    let a = gltf_animation::parse(&g.bytes()).unwrap();
    let roots: Vec<_> = a.skins.iter().map(|s| s.root).collect();
    assert_eq!(roots, [Some(0), Some(1), Some(2)]);
    assert_eq!(a.warnings.len(), 1, "{:?}", a.warnings);
    assert!(a.warnings[0].contains("skin 2") && a.warnings[0].contains("node 2"));
    let mut g = Glb::new();
    g.json["nodes"] = v(r#"[{},{}]"#);
    g.json["skins"] = v(r#"[{"joints":[0,1]}]"#);
    assert_eq!(
        gltf_animation::parse(&g.bytes()).unwrap().skins[0].root,
        None
    );
}

#[test]
fn morph_targets_without_normals() {
    let Some(mut g) = Glb::load("AnimatedMorphCube.glb") else {
        return;
    };
    let want = read(&original_bytes(&g));
    for t in 0..2 {
        let target = g.json["meshes"][0]["primitives"][0]["targets"][t]
            .as_object_mut()
            .unwrap();
        target.remove("NORMAL");
        target.remove("TANGENT");
    }
    let got = read(&g.bytes());
    for (a, b) in first(&got).targets.iter().zip(&first(&want).targets) {
        assert_eq!(a.normals, None);
        assert!(b.normals.is_some());
        assert_eq!(a.positions, b.positions);
    }
    assert_eq!(first(&got).normals, first(&want).normals);
    assert_eq!(posed(&got, Some(0), 1.5), posed(&want, Some(0), 1.5));
}

/// Each vertex's normalized weights as unsigned `levels` steps that sum to exactly
/// `levels` (largest remainders get the rounding), as the specification requires.
fn quantize_weights(weights: &[f32], levels: f64) -> Vec<u32> {
    let mut out = Vec::with_capacity(weights.len());
    for w in weights.chunks(4) {
        let scaled: Vec<f64> = w.iter().map(|&x| f64::from(x) * levels).collect();
        let mut q: Vec<u32> = scaled.iter().map(|x| x.floor() as u32).collect();
        let mut missing = (levels as u32).saturating_sub(q.iter().sum::<u32>());
        let mut order: Vec<usize> = (0..4).collect();
        order.sort_by(|&a, &b| {
            (scaled[b] - scaled[b].floor()).total_cmp(&(scaled[a] - scaled[a].floor()))
        });
        for &k in &order {
            if missing == 0 {
                break;
            }
            q[k] += 1;
            missing -= 1;
        }
        out.extend(q);
    }
    out
}

/// Joint bytes and component type, weight bytes and component type, whether the
/// weights are normalized, and their step.
type Case = (Vec<u8>, u32, Vec<u8>, u32, bool, f32);

#[test]
fn joints_as_bytes_or_shorts_and_normalized_integer_weights() {
    let Some(base) = Glb::load("CesiumMan.glb") else {
        return;
    };
    let want = read(&original_bytes(&base));
    let raw = first(&want).influences.clone().unwrap();
    assert_eq!(raw.slots, 4);
    let n = raw.joints.len() / 4;
    let joints_u8: Vec<u8> = raw.joints.iter().map(|&j| j as u8).collect();
    let joints_u16: Vec<u16> = raw.joints.iter().map(|&j| j as u16).collect();
    let w8: Vec<u8> = quantize_weights(&raw.weights, 255.0)
        .iter()
        .map(|&x| x as u8)
        .collect();
    let w16: Vec<u16> = quantize_weights(&raw.weights, 65535.0)
        .iter()
        .map(|&x| x as u16)
        .collect();
    let cases: [Case; 3] = [
        (joints_u8.clone(), U8, f32s(&raw.weights), F32, false, 0.0),
        (joints_u8, U8, w8, U8, true, 1.0 / 255.0),
        (u16s(&joints_u16), U16, u16s(&w16), U16, true, 1.0 / 65535.0),
    ];
    for (joints, jt, weights, wt, normalized, step) in cases {
        let mut g = Glb {
            json: base.json.clone(),
            bin: base.bin.clone(),
        };
        let a = g.accessor(&joints, jt, "VEC4", n, false, "");
        g.set_attribute("JOINTS_0", a);
        let a = g.accessor(&weights, wt, "VEC4", n, normalized, "");
        g.set_attribute("WEIGHTS_0", a);
        let got = read(&g.bytes());
        let case = format!("joints {jt}, weights {wt}");
        // The sums are exact, so no weight warning.
        assert!(
            weight_warnings(&got).is_empty(),
            "{case}: {:?}",
            got.warnings
        );
        let r = first(&got).influences.as_ref().unwrap();
        assert_eq!(r.joints, raw.joints, "{case}");
        let worst = r
            .weights
            .iter()
            .zip(&raw.weights)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(worst <= step + 1e-6, "{case}: {worst}");
        // A weight error of `step` moves a vertex by at most `step` times the distance
        // between where two of its joints take it (under 2 m on this model).
        let moved = max_distance(&posed(&got, Some(0), 1.0), &posed(&want, Some(0), 1.0));
        assert!(moved <= 4.0 * step * 2.0 + 2e-6, "{case}: {moved}");
    }
}

#[test]
fn eight_influences_in_two_sets() {
    // Closed form: eight joints, joint i translated by t_i; a vertex moves by
    // sum_i w_i t_i.
    let t: Vec<Vec3> = (0..8)
        .map(|i| Vec3::new(i as f32 + 1.0, 0.1 * (i * i) as f32, -(i as f32)))
        .collect();
    let w = [0.05f32, 0.1, 0.15, 0.2, 0.1, 0.15, 0.15, 0.1];
    let mut g = Glb::new();
    let p = g.accessor(
        &f32s(&[0., 0., 0., 1., 0., 0., 0., 1., 0.]),
        F32,
        "VEC3",
        3,
        false,
        r#""min":[0,0,0],"max":[1,1,0]"#,
    );
    let j0 = g.accessor(&[0u8, 1, 2, 3].repeat(3), U8, "VEC4", 3, false, "");
    let j1 = g.accessor(&u16s(&[4, 5, 6, 7].repeat(3)), U16, "VEC4", 3, false, "");
    let w0 = g.accessor(&f32s(&w[..4].repeat(3)), F32, "VEC4", 3, false, "");
    let w1 = g.accessor(&f32s(&w[4..].repeat(3)), F32, "VEC4", 3, false, "");
    g.json["meshes"] = v(&format!(
        r#"[{{"primitives":[{{"attributes":{{"POSITION":{p},"JOINTS_0":{j0},"JOINTS_1":{j1},"WEIGHTS_0":{w0},"WEIGHTS_1":{w1}}}}}]}}]"#
    ));
    let mut nodes = vec![v(r#"{"mesh":0,"skin":0}"#)];
    for d in &t {
        nodes.push(v(&format!(
            r#"{{"translation":[{},{},{}]}}"#,
            d.x, d.y, d.z
        )));
    }
    g.json["nodes"] = Value::Array(nodes);
    g.json["skins"] = v(r#"[{"joints":[1,2,3,4,5,6,7,8]}]"#);
    g.json["scenes"] = v(r#"[{"nodes":[0,1,2,3,4,5,6,7,8]}]"#);
    let s = read(&g.bytes());
    assert_eq!(first(&s).influences.as_ref().unwrap().slots, 8);
    let shift: Vec3 = w.iter().zip(&t).map(|(w, t)| *w * *t).sum();
    let want = [Vec3::ZERO, Vec3::X, Vec3::Y].map(|p| p + shift).to_vec();
    assert!(max_distance(&posed(&s, None, 0.0), &want) < 1e-5);

    // CesiumMan's four influences split into JOINTS_0 + JOINTS_1, two each (the other
    // slots zero): the skinned result equals the f32 original's.
    let Some(mut g) = Glb::load("CesiumMan.glb") else {
        return;
    };
    let want = read(&original_bytes(&g));
    let raw = first(&want).influences.clone().unwrap();
    let n = raw.joints.len() / 4;
    let mut sets = [(Vec::new(), Vec::new()), (Vec::new(), Vec::new())];
    for v in 0..n {
        for (k, (j, w)) in sets.iter_mut().enumerate() {
            for c in 0..4 {
                let s = 4 * v + 2 * k + c;
                j.push(if c < 2 { raw.joints[s] as u16 } else { 0 });
                w.push(if c < 2 { raw.weights[s] } else { 0.0 });
            }
        }
    }
    for (k, (j, w)) in sets.iter().enumerate() {
        let a = g.accessor(&u16s(j), U16, "VEC4", n, false, "");
        g.set_attribute(&format!("JOINTS_{k}"), a);
        let a = g.accessor(&f32s(w), F32, "VEC4", n, false, "");
        g.set_attribute(&format!("WEIGHTS_{k}"), a);
    }
    let got = read(&g.bytes());
    assert_eq!(first(&got).influences.as_ref().unwrap().slots, 8);
    for t in [0.3, 1.1] {
        let worst = max_distance(&posed(&got, Some(0), t), &posed(&want, Some(0), t));
        assert!(worst < 1e-6, "t = {t}: {worst}");
    }
}

#[test]
fn texture_coordinates_are_kept() {
    let Some(base) = Glb::load("CesiumMan.glb") else {
        return;
    };
    let uv_acc = base.attribute("TEXCOORD_0");
    let file: Vec<Vec2> = base
        .floats(uv_acc)
        .chunks(2)
        .map(|c| Vec2::new(c[0], c[1]))
        .collect();
    let s = read(&original_bytes(&base));
    // Before: the reader dropped them.
    assert_eq!(first(&s).texcoords, vec![file.clone()]);
    // As normalized bytes (TEXCOORD_0) and shorts (TEXCOORD_1).
    let mut g = Glb {
        json: base.json.clone(),
        bin: base.bin.clone(),
    };
    let to = |levels: f32| -> Vec<u32> {
        file.iter()
            .flat_map(|t| (*t * levels).round().to_array())
            .map(|c| c as u32)
            .collect()
    };
    let bytes: Vec<u8> = to(255.0).iter().map(|&c| c as u8).collect();
    let shorts: Vec<u16> = to(65535.0).iter().map(|&c| c as u16).collect();
    let a = g.accessor(&bytes, U8, "VEC2", file.len(), true, "");
    g.set_attribute("TEXCOORD_0", a);
    let a = g.accessor(&u16s(&shorts), U16, "VEC2", file.len(), true, "");
    g.set_attribute("TEXCOORD_1", a);
    let got = read(&g.bytes());
    let uv = &first(&got).texcoords;
    assert_eq!(uv.len(), 2);
    for (set, step) in [(0, 1.0 / 255.0), (1, 1.0 / 65535.0)] {
        let worst = uv[set]
            .iter()
            .zip(&file)
            .map(|(a, b)| (*a - *b).abs().max_element())
            .fold(0.0, f32::max);
        assert!(worst <= 0.5 * step + 1e-7, "TEXCOORD_{set}: {worst}");
    }
}

#[test]
fn a_required_unsupported_extension_is_refused_by_name() {
    let Some(mut g) = Glb::load("RiggedSimple.glb") else {
        return;
    };
    g.json["extensionsUsed"] = v(r#"["KHR_mesh_quantization","KHR_draco_mesh_compression"]"#);
    g.json["extensionsRequired"] = v(r#"["KHR_mesh_quantization","KHR_draco_mesh_compression"]"#);
    let bytes = g.bytes();
    let named = |e: Error| match e {
        Error::UnsupportedExtension(name) => name,
        other => panic!("{other}"),
    };
    assert_eq!(
        named(gltf_skin::parse(&bytes).unwrap_err()),
        "KHR_draco_mesh_compression"
    );
    assert_eq!(
        named(gltf_animation::parse(&bytes).unwrap_err()),
        "KHR_draco_mesh_compression"
    );
    let e = gltf_mesh::parse(&bytes, &GltfReadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("KHR_draco_mesh_compression"), "{e}");
    // Required extensions that are supported, or only about materials, are accepted.
    g.json["extensionsRequired"] = v(r#"["KHR_mesh_quantization","KHR_materials_unlit"]"#);
    g.json["extensionsUsed"] = g.json["extensionsRequired"].clone();
    let s = read(&g.bytes());
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
}

#[test]
fn an_optional_unsupported_extension_is_skipped_with_a_warning() {
    let Some(mut g) = Glb::load("RiggedSimple.glb") else {
        return;
    };
    let want = read(&original_bytes(&g));
    g.json["extensionsUsed"] = v(r#"["EXT_mesh_gpu_instancing"]"#);
    g.json["nodes"][1]["extensions"] =
        v(r#"{"EXT_mesh_gpu_instancing":{"attributes":{"TRANSLATION":0}}}"#);
    let bytes = g.bytes();
    let got = read(&bytes);
    assert_eq!(got.warnings.len(), 1, "{:?}", got.warnings);
    assert!(got.warnings[0].contains("EXT_mesh_gpu_instancing"));
    assert_eq!(got.instances, want.instances);
    assert_eq!(posed(&got, Some(0), 1.0), posed(&want, Some(0), 1.0));
    let a = gltf_animation::parse(&bytes).unwrap();
    assert!(a.warnings[0].contains("EXT_mesh_gpu_instancing"));
    let m = gltf_mesh::parse_scene(&bytes, &GltfReadOptions::default(), None).unwrap();
    assert!(m.warnings[0].contains("EXT_mesh_gpu_instancing"));
}

#[test]
fn weights_that_do_not_sum_to_one_are_normalized_with_a_warning() {
    let Some(g) = Glb::load("RiggedFigure.glb") else {
        return;
    };
    let s = read(&original_bytes(&g));
    let warnings = weight_warnings(&s);
    assert_eq!(warnings.len(), 1, "{:?}", s.warnings);
    // Vertex 45's weights sum to 0.2000908 in the file (computed here from its bytes).
    let file = g.floats(g.attribute("WEIGHTS_0"));
    let sums: Vec<f64> = file
        .chunks(4)
        .map(|w| w.iter().map(|&x| f64::from(x)).sum())
        .collect();
    let off = sums.iter().filter(|s| (**s - 1.0).abs() > 2e-3).count();
    // The first of the vertices furthest from 1 (several tie).
    let error = |v: usize| (sums[v] - 1.0).abs();
    let worst = (0..sums.len()).fold(0, |w, v| if error(v) > error(w) { v } else { w });
    assert_eq!((off, worst), (31, 45));
    let w = warnings[0];
    assert!(w.contains("31 of 370 vertices"), "{w}");
    assert!(w.contains("vertex 45") && w.contains("0.200091"), "{w}");
    assert!(w.contains("normalized"), "{w}");
    // The weights returned are the file's divided by each vertex's sum.
    let r = first(&s).influences.as_ref().unwrap();
    for (v, sum) in sums.iter().enumerate() {
        for k in 0..4 {
            let want = (f64::from(file[4 * v + k]) / sum) as f32;
            assert!((r.weights[4 * v + k] - want).abs() <= 1e-7, "vertex {v}");
        }
        let total: f32 = r.weights[4 * v..4 * v + 4].iter().sum();
        assert!((total - 1.0).abs() < 1e-6, "vertex {v}: {total}");
    }
}
