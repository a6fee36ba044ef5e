//! `sinew convert`: every input kind written as glTF, read back with Sinew's readers and
//! compared with an independent expectation, and its errors.

use sinew_testsupport::testdata;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sinew::geometry::glam::{DVec3, Mat4, Vec3};
use sinew::geometry::io::gltf_skin::{GltfScene, Primitive, RawInfluences};
use sinew::geometry::io::{self, Mesh, bvh, gltf_animation, gltf_skin};
use sinew::geometry::{TriMesh, generate};
use sinew::solver::rig::{self, BoneHeatOptions, BoneSegment};

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

fn out_dir(sub: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-cli-convert-{sub}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&std::ffi::OsStr]) -> Output {
    let out = sinew().arg("convert").args(args).output().unwrap();
    assert!(
        out.status.success(),
        "sinew convert {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn fails(args: &[&std::ffi::OsStr]) -> String {
    let out = sinew().arg("convert").args(args).output().unwrap();
    assert!(!out.status.success(), "sinew convert {args:?} succeeded");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn os<P: AsRef<std::ffi::OsStr> + ?Sized>(p: &P) -> &std::ffi::OsStr {
    p.as_ref()
}

fn max_diff3(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).abs().max_element())
        .fold(0.0, f32::max)
}

/// Each vertex's (joint, weight) pairs with positive weight, divided by their sum,
/// sorted by joint.
fn normalized_influences(inf: &RawInfluences, vertices: usize) -> Vec<Vec<(u32, f32)>> {
    (0..vertices)
        .map(|v| {
            let slots = v * inf.slots..(v + 1) * inf.slots;
            let mut list: Vec<(u32, f32)> = inf.joints[slots.clone()]
                .iter()
                .zip(&inf.weights[slots])
                .filter(|(_, w)| **w > 0.0)
                .map(|(j, w)| (*j, *w))
                .collect();
            list.sort_by_key(|p| p.0);
            let mut merged: Vec<(u32, f32)> = Vec::new();
            for (j, w) in list {
                match merged.last_mut() {
                    Some(last) if last.0 == j => last.1 += w,
                    _ => merged.push((j, w)),
                }
            }
            let sum: f32 = merged.iter().map(|p| p.1).sum();
            merged.iter().map(|&(j, w)| (j, w / sum)).collect()
        })
        .collect()
}

fn check_influences(what: &str, a: &[Vec<(u32, f32)>], b: &[Vec<(u32, f32)>]) -> f32 {
    assert_eq!(a.len(), b.len(), "{what}");
    let mut worst = 0.0f32;
    for (v, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.len(), y.len(), "{what}: vertex {v}: {x:?} vs {y:?}");
        for (p, q) in x.iter().zip(y) {
            assert_eq!(p.0, q.0, "{what}: vertex {v}");
            worst = worst.max((p.1 - q.1).abs());
        }
    }
    assert!(worst <= 1e-6, "{what}: weights differ by {worst}");
    worst
}

fn check_primitive(what: &str, a: &Primitive, b: &Primitive) -> f32 {
    let mut worst = max_diff3(&a.positions, &b.positions);
    assert_eq!(a.triangles, b.triangles, "{what}: triangles");
    assert_eq!(a.normals.is_some(), b.normals.is_some(), "{what}: normals");
    if let (Some(x), Some(y)) = (&a.normals, &b.normals) {
        // The writer keeps normals as given.
        worst = worst.max(max_diff3(x, y));
    }
    assert_eq!(a.texcoords.len(), b.texcoords.len(), "{what}: texcoords");
    assert_eq!(a.targets.len(), b.targets.len(), "{what}: morph targets");
    for (k, (x, y)) in a.targets.iter().zip(&b.targets).enumerate() {
        if let (Some(p), Some(q)) = (&x.positions, &y.positions) {
            worst = worst.max(max_diff3(p, q));
        } else {
            assert_eq!(
                x.positions.is_some(),
                y.positions.is_some(),
                "{what}: target {k}"
            );
        }
    }
    assert_eq!(
        a.influences.is_some(),
        b.influences.is_some(),
        "{what}: skin"
    );
    if let (Some(x), Some(y)) = (&a.influences, &b.influences) {
        let n = a.positions.len();
        worst = worst.max(check_influences(
            what,
            &normalized_influences(x, n),
            &normalized_influences(y, n),
        ));
    }
    assert!(worst <= 1e-6, "{what}: {worst}");
    worst
}

/// Every node's world matrix and every morph weight, at every key time and between.
fn check_clips(what: &str, a: &GltfScene, b: &GltfScene) -> f32 {
    let (a, b) = (&a.animation, &b.animation);
    assert_eq!(a.clips.len(), b.clips.len(), "{what}: clips");
    assert_eq!(a.nodes().joint_count(), b.nodes().joint_count(), "{what}");
    let mut worst = 0.0f32;
    for c in 0..a.clips.len() {
        let keys = a.key_times(c);
        let mut times = keys.clone();
        times.extend(keys.windows(2).map(|w| 0.5 * (w[0] + w[1])));
        let (mut pa, mut pb) = (a.rest_pose(), b.rest_pose());
        let n = a.nodes().joint_count();
        let (mut wa, mut wb) = (vec![Mat4::IDENTITY; n], vec![Mat4::IDENTITY; n]);
        for &t in &times {
            a.world(Some(c), t, &mut pa, &mut wa).unwrap();
            b.world(Some(c), t, &mut pb, &mut wb).unwrap();
            for node in 0..n {
                let (ja, jb) = (
                    a.joint_of_node(node).unwrap(),
                    b.joint_of_node(node).unwrap(),
                );
                let d = (wa[ja] - wb[jb]).abs().to_cols_array();
                let scale = 1.0f32.max(
                    wa[ja]
                        .abs()
                        .to_cols_array()
                        .iter()
                        .fold(0.0f32, |m, x| m.max(*x)),
                );
                worst = worst.max(d.iter().fold(0.0f32, |m, x| m.max(*x)) / scale);
            }
            for (x, y) in pa.weights.iter().zip(&pb.weights) {
                worst = worst.max((x - y).abs());
            }
        }
    }
    assert!(worst <= 1e-6, "{what}: clips differ by {worst}");
    worst
}

/// glTF re-export keeps meshes, skins, morphs and clips (to 1e-6).
#[test]
fn gltf_reexport_keeps_meshes_skins_morphs_and_clips() {
    let dir = out_dir("gltf");
    for (model, out_name) in [
        ("CesiumMan.glb", "CesiumMan.gltf"),
        ("AnimatedMorphCube.glb", "AnimatedMorphCube.glb"),
        ("RiggedFigure.glb", "RiggedFigure.glb"),
        ("SimpleSkin.gltf", "SimpleSkin.glb"),
        ("BoxAnimated.glb", "BoxAnimated.glb"),
    ] {
        let Some(file) = testdata::file(&format!("assets/gltf/{model}")) else {
            return;
        };
        let out_path = dir.join(out_name);
        run(&[os(&file), os("--out"), os(&out_path)]);
        let a = gltf_skin::read(&file).unwrap();
        let b = gltf_skin::read(&out_path).unwrap();
        assert_eq!(a.instances.len(), b.instances.len(), "{model}");
        let mut worst = 0.0f32;
        for (x, y) in a.instances.iter().zip(&b.instances) {
            assert_eq!(x.node, y.node, "{model}");
            assert_eq!(x.skin, y.skin, "{model}");
            assert_eq!(x.primitives.len(), y.primitives.len(), "{model}");
            for (p, q) in x.primitives.iter().zip(&y.primitives) {
                worst = worst.max(check_primitive(model, p, q));
            }
        }
        assert_eq!(a.animation.skins.len(), b.animation.skins.len());
        for (s, t) in a.animation.skins.iter().zip(&b.animation.skins) {
            assert_eq!(s.joints, t.joints, "{model}");
            for (m, n) in s.inverse_bind.iter().zip(&t.inverse_bind) {
                let d = (*m - *n).abs().to_cols_array();
                worst = worst.max(d.iter().fold(0.0f32, |a, x| a.max(*x)));
            }
        }
        worst = worst.max(check_clips(model, &a, &b));
        assert!(worst <= 1e-6, "{model}: {worst}");
        eprintln!("{model} -> {out_name}: max difference {worst:e}");
    }
}

/// Static and tet meshes: positions and triangles as read (tet: the boundary,
/// compacted), unit normals pointing like the faces.
#[test]
fn meshes_are_written_with_normals() {
    let dir = out_dir("mesh");
    let sphere = dir.join("sphere.obj");
    io::obj::write_file(&sphere, &generate::icosphere(2.0, 2).unwrap()).unwrap();
    let mut inputs = vec![sphere];
    for rel in [
        "assets/mesh/bunny.off",
        "assets/tet/octopus-low.mesh",
        "assets/tet/armadillo_4k.node",
    ] {
        let Some(f) = testdata::file(rel) else {
            return;
        };
        inputs.push(f);
    }
    for input in &inputs {
        let name = input.file_name().unwrap().to_string_lossy().into_owned();
        let out_path = dir.join(format!("{name}.glb"));
        run(&[os(input), os("--out"), os(&out_path)]);
        let expected: TriMesh = match io::read_mesh(input).unwrap() {
            Mesh::Tri(m) => m,
            Mesh::Tet(t) => {
                let b = t.boundary_mesh();
                let mut used = vec![false; b.vertex_count()];
                for tri in b.triangles() {
                    for &i in tri {
                        used[i as usize] = true;
                    }
                }
                let mut map = vec![0u32; used.len()];
                let mut positions = Vec::new();
                for (i, u) in used.iter().enumerate() {
                    if *u {
                        map[i] = positions.len() as u32;
                        positions.push(b.positions()[i]);
                    }
                }
                let tris = b
                    .triangles()
                    .iter()
                    .map(|t| t.map(|i| map[i as usize]))
                    .collect();
                TriMesh::new(positions, tris).unwrap()
            }
        };
        let scene = gltf_skin::read(&out_path).unwrap();
        assert_eq!(scene.instances.len(), 1, "{name}");
        let p = &scene.instances[0].primitives[0];
        let want: Vec<Vec3> = expected.positions().iter().map(|v| v.as_vec3()).collect();
        let diag = expected.positions().iter().fold(
            (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)),
            |(lo, hi), v| (lo.min(*v), hi.max(*v)),
        );
        let diag = (diag.1 - diag.0).length() as f32;
        let error = max_diff3(&p.positions, &want);
        assert!(error <= 1e-6 * diag.max(1.0), "{name}: {error}");
        assert_eq!(p.triangles, expected.triangles(), "{name}");
        let normals = p.normals.as_ref().expect("normals");
        let mut area_normal = vec![DVec3::ZERO; want.len()];
        for t in expected.triangles() {
            let [a, b, c] = t.map(|i| expected.positions()[i as usize]);
            for &i in t {
                area_normal[i as usize] += (b - a).cross(c - a);
            }
        }
        let mut worst = 0.0f64;
        for (n, m) in normals.iter().zip(&area_normal) {
            if m.length() > 0.0 {
                assert!((n.length() - 1.0).abs() < 1e-5, "{name}: {n}");
                worst = worst.max((n.as_dvec3() - m.normalize()).abs().max_element());
            }
        }
        assert!(worst <= 1e-6, "{name}: normals off by {worst}");
        eprintln!(
            "{name}: {} vertices, position error {error:e}, normal error {worst:e}",
            want.len()
        );
    }
}

/// BVH: world joint positions of the written clip equal the BVH's forward kinematics at
/// several frames (to 1e-5 of the skeleton's height); `--mesh bones` adds a skinned mesh.
#[test]
fn bvh_motion_matches_forward_kinematics() {
    let dir = out_dir("bvh");
    for rel in ["assets/bvh/01_01.bvh", "assets/bvh/sinusoidal.bvh"] {
        let Some(file) = testdata::file(rel) else {
            return;
        };
        let motion = bvh::read(&file, &bvh::BvhReadOptions::default()).unwrap();
        for bones in [false, true] {
            let out_path = dir.join(format!("{}-{bones}.glb", motion.joints()[0].name));
            let mut args = vec![os(&file), os("--out"), os(&out_path)];
            if bones {
                args.extend([os("--mesh"), os("bones")]);
            }
            run(&args);
            let doc = gltf_animation::read(&out_path).unwrap();
            assert_eq!(doc.clips.len(), 1);
            let rest = motion.world_positions(0).unwrap();
            let (lo, hi) = rest
                .iter()
                .fold((Vec3::MAX, Vec3::MIN), |(l, h), p| (l.min(*p), h.max(*p)));
            let height = (hi - lo).max_element();
            let n = motion.joints().len();
            let count = motion.frame_count();
            let mut pose = doc.rest_pose();
            let mut world = vec![Mat4::IDENTITY; doc.nodes().joint_count()];
            let mut worst = 0.0f32;
            for f in [0, 1, count / 3, count / 2, count - 1] {
                let t = (f as f64 * motion.frame_time()) as f32;
                doc.world(Some(0), t, &mut pose, &mut world).unwrap();
                let expected = motion.world_positions(f).unwrap();
                for (j, e) in expected.iter().enumerate().take(n) {
                    let got = world[doc.joint_of_node(j).unwrap()].w_axis.truncate();
                    worst = worst.max((got - *e).length());
                }
            }
            assert!(worst <= 1e-5 * height, "{rel}: {worst} (height {height})");
            eprintln!("{rel} bones={bones}: worst joint error {worst:e}, height {height}");
            if bones {
                let scene = gltf_skin::read(&out_path).unwrap();
                assert_eq!(scene.instances.len(), 1);
                assert_eq!(scene.animation.skins.len(), 1);
                let p = &scene.instances[0].primitives[0];
                let inf = p.influences.as_ref().unwrap();
                for v in 0..p.positions.len() {
                    assert_eq!(inf.weights[v * inf.slots], 1.0);
                }
                // Skinned by Sinew's glTF character path, the bones follow the joints:
                // every non-root joint (no position channels) has a bone tip on it.
                let f = count / 2;
                let t = (f as f64 * motion.frame_time()) as f32;
                let obj = dir.join("bones-posed.obj");
                let posed = skin_obj(&[
                    os(&out_path),
                    os("--clip"),
                    os("0"),
                    os("--time"),
                    os(&t.to_string()),
                    os("--out"),
                    os(&obj),
                ]);
                let expected = motion.world_positions(f).unwrap();
                let mut tip_error = 0.0f64;
                for (j, joint) in motion.joints().iter().enumerate() {
                    if joint.parent.is_none() || joint.channels.iter().any(|c| !c.is_rotation()) {
                        continue;
                    }
                    let e = expected[j].as_dvec3();
                    let nearest = posed
                        .iter()
                        .map(|v| (*v - e).length())
                        .fold(f64::MAX, f64::min);
                    tip_error = tip_error.max(nearest);
                }
                assert!(tip_error <= 1e-5 * f64::from(height), "{rel}: {tip_error}");
                eprintln!("{rel}: bone tips off the joints by at most {tip_error:e}");
            }
        }
    }
}

fn write_pose(path: &Path, rotations: &[[f64; 4]]) {
    let text: String = rotations
        .iter()
        .map(|q| format!("{} {} {} {}\n", q[0], q[1], q[2], q[3]))
        .collect();
    std::fs::write(path, text).unwrap();
}

fn skin_obj(args: &[&std::ffi::OsStr]) -> Vec<DVec3> {
    let out = sinew().arg("skin").args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let i = args.iter().position(|a| *a == "--out").unwrap();
    io::obj::read(Path::new(args[i + 1]))
        .unwrap()
        .positions()
        .to_vec()
}

fn diagonal(p: &[DVec3]) -> f64 {
    let (lo, hi) = p
        .iter()
        .fold((DVec3::MAX, DVec3::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
    (hi - lo).length()
}

fn max_dist(a: &[DVec3], b: &[DVec3]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length())
        .fold(0.0, f64::max)
}

/// A libigl rig: LBS of the written glTF at each key time equals `sinew skin` of the
/// libigl form with the same pose (weights normalized on both sides).
#[test]
fn libigl_rig_skins_like_sinew_skin() {
    let (Some(mesh), Some(tgf), Some(weights), Some(pose)) = (
        testdata::file("assets/skin/arm.obj"),
        testdata::file("assets/skin/arm.tgf"),
        testdata::file("assets/skin/arm-weights.dmat"),
        testdata::file("reference/arm_pose_local_rotations_xyzw.txt"),
    ) else {
        return;
    };
    let dir = out_dir("rig");
    let second = dir.join("second.txt");
    let (s, c) = (0.3f64.sin(), 0.3f64.cos());
    let (s2, c2) = (0.2f64.sin(), 0.2f64.cos());
    write_pose(
        &second,
        &[
            [s2, 0.0, 0.0, c2],
            [0.0, s, 0.0, c],
            [0.0, 0.0, -s, c],
            [s2, 0.0, 0.0, c2],
        ],
    );
    let glb = dir.join("arm.glb");
    let out = run(&[
        os(&mesh),
        os("--skeleton"),
        os(&tgf),
        os("--weights"),
        os(&weights),
        os("--pose"),
        os(&pose),
        os("--pose"),
        os(&second),
        os("--fps"),
        os("4"),
        os("--out"),
        os(&glb),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    let rest = io::obj::read(&mesh).unwrap().positions().to_vec();
    let diag = diagonal(&rest);
    // The rest pose at t = 0 is the rest mesh.
    let got = skin_obj(&[
        os(&glb),
        os("--clip"),
        os("0"),
        os("--time"),
        os("0"),
        os("--method"),
        os("lbs"),
        os("--out"),
        os(&dir.join("t0.obj")),
    ]);
    let e0 = max_dist(&got, &rest);
    assert!(e0 <= 1e-5 * diag, "rest: {e0}");
    for (k, (p, time)) in [(&pose, "0.25"), (&second, "0.5")].into_iter().enumerate() {
        let got = skin_obj(&[
            os(&glb),
            os("--clip"),
            os("0"),
            os("--time"),
            os(time),
            os("--method"),
            os("lbs"),
            os("--out"),
            os(&dir.join(format!("gltf{k}.obj"))),
        ]);
        let want = skin_obj(&[
            os(&mesh),
            os("--skeleton"),
            os(&tgf),
            os("--weights"),
            os(&weights),
            os("--pose"),
            os(p),
            os("--normalize-weights"),
            os("--method"),
            os("lbs"),
            os("--out"),
            os(&dir.join(format!("igl{k}.obj"))),
        ]);
        let e = max_dist(&got, &want);
        eprintln!("pose {k} at t = {time}: max distance {e:e} (diagonal {diag})");
        assert!(e <= 1e-5 * diag, "pose {k}: {e} vs diagonal {diag}");
    }
}

/// Bone heat: the file's weights equal `bone_heat_weights` computed here, normalized,
/// and the rest pose skins to the rest mesh.
#[test]
fn bone_heat_weights_are_written() {
    let (Some(mesh), Some(tgf)) = (
        testdata::file("assets/skin/arm.obj"),
        testdata::file("assets/skin/arm.tgf"),
    ) else {
        return;
    };
    let dir = out_dir("heat");
    let glb = dir.join("heat.gltf");
    run(&[
        os(&mesh),
        os("--skeleton"),
        os(&tgf),
        os("--weights"),
        os("bone-heat"),
        os("--influences"),
        os("3"),
        os("--out"),
        os(&glb),
    ]);
    let m = io::obj::read(&mesh).unwrap();
    let t = io::tgf::read(&tgf).unwrap();
    let segments: Vec<BoneSegment> = t
        .bones
        .iter()
        .map(|&[a, b]| BoneSegment {
            head: t.joints[a],
            tail: t.joints[b],
        })
        .collect();
    let options = BoneHeatOptions {
        influences: 3,
        ..Default::default()
    };
    let (w, _) = rig::bone_heat_weights(&m, &segments, &options).unwrap();
    let expected: Vec<Vec<(u32, f32)>> = (0..w.vertex_count())
        .map(|v| {
            let (bones, ws) = w.vertex(v).unwrap();
            let mut list: Vec<(u32, f64)> = bones
                .iter()
                .zip(ws)
                .filter(|(_, w)| **w > 0.0)
                .map(|(b, w)| (*b, *w))
                .collect();
            list.sort_by_key(|p| p.0);
            let sum: f64 = list.iter().map(|p| p.1).sum();
            list.iter().map(|&(b, x)| (b, (x / sum) as f32)).collect()
        })
        .collect();
    let scene = gltf_skin::read(&glb).unwrap();
    let p = &scene.instances[0].primitives[0];
    let got = normalized_influences(p.influences.as_ref().unwrap(), p.positions.len());
    let worst = check_influences("bone heat", &got, &expected);
    eprintln!("bone heat: weights differ by at most {worst:e}");
    let rest = skin_obj(&[
        os(&glb),
        os("--rest"),
        os("--out"),
        os(&dir.join("rest.obj")),
    ]);
    let e = max_dist(&rest, m.positions());
    let diag = diagonal(m.positions());
    eprintln!("bone heat: rest pose off by {e:e} (diagonal {diag})");
    assert!(e <= 1e-5 * diag, "{e}");
}

#[test]
fn errors_name_the_file() {
    let dir = out_dir("errors");
    let sphere = dir.join("sphere.obj");
    io::obj::write_file(&sphere, &generate::icosphere(1.0, 1).unwrap()).unwrap();
    // Unknown input and output extensions.
    let odd = dir.join("thing.xyz");
    std::fs::write(&odd, "x").unwrap();
    let err = fails(&[os(&odd), os("--out"), os(&dir.join("o.glb"))]);
    assert!(err.contains("thing.xyz") && err.contains("xyz"), "{err}");
    let err = fails(&[os(&sphere), os("--out"), os(&dir.join("o.fbx"))]);
    assert!(
        err.contains("o.fbx") && err.contains("glb or gltf"),
        "{err}"
    );
    // An unwritable output path.
    let nowhere = dir.join("no-such-dir").join("o.glb");
    let err = fails(&[os(&sphere), os("--out"), os(&nowhere)]);
    assert!(err.contains("no-such-dir"), "{err}");
    let (Some(mesh), Some(tgf), Some(weights), Some(pose)) = (
        testdata::file("assets/skin/arm.obj"),
        testdata::file("assets/skin/arm.tgf"),
        testdata::file("assets/skin/arm-weights.dmat"),
        testdata::file("reference/arm_pose_local_rotations_xyzw.txt"),
    ) else {
        return;
    };
    // A DMAT for another mesh.
    let err = fails(&[
        os(&sphere),
        os("--skeleton"),
        os(&tgf),
        os("--weights"),
        os(&weights),
        os("--out"),
        os(&dir.join("o.glb")),
    ]);
    assert!(
        err.contains("arm-weights.dmat") && err.contains("8311 x 4"),
        "{err}"
    );
    // A pose file with the wrong number of lines.
    let short = dir.join("short.txt");
    write_pose(&short, &[[0.0, 0.0, 0.0, 1.0]; 3]);
    let err = fails(&[
        os(&mesh),
        os("--skeleton"),
        os(&tgf),
        os("--weights"),
        os(&weights),
        os("--pose"),
        os(&pose),
        os("--pose"),
        os(&short),
        os("--out"),
        os(&dir.join("o.glb")),
    ]);
    assert!(
        err.contains("short.txt") && err.contains("4 bones"),
        "{err}"
    );
    assert!(!dir.join("o.glb").exists());
}
