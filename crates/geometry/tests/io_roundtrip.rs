//! File format round trips (write, then read back) and conformance on real files.
//!
//! The real files live under `$SINEW_TESTDATA/assets/`. When `SINEW_TESTDATA` is unset
//! those tests print "skipped: SINEW_TESTDATA is not set" and pass; when it is set, a
//! missing file is a failure. The rule lives in `tests/common/testdata.rs`: a relative
//! `SINEW_TESTDATA` is taken from the workspace root (CI sets it to `../shared`).

use sinew_testsupport::testdata;

use std::path::{Path, PathBuf};

use sinew_geometry::glam::DVec3;
use sinew_geometry::io::{self, Mesh, dmat, gltf, gmsh, medit, mtx, obj, off, tetgen};
use sinew_geometry::nalgebra_sparse::{CooMatrix, CsrMatrix};
use sinew_geometry::{Error, TetMesh, TriMesh};

// ---------------------------------------------------------------------------------------
// Helpers

/// A small deterministic generator (xorshift64*), so the tests need no extra crate.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [-1, 1) with all 53 bits of mantissa used.
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// A grid of `n x n` quads (two triangles each) with jittered, full-precision positions,
/// plus a few extreme magnitudes.
fn test_mesh(n: u32, seed: u64) -> TriMesh {
    let mut rng = Rng(seed);
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            positions.push(DVec3::new(
                i as f64 + 0.3 * rng.unit(),
                j as f64 + 0.3 * rng.unit(),
                rng.unit() / 3.0,
            ));
        }
    }
    positions[0] = DVec3::new(-0.0, 1e-300, 5e-324);
    positions[1] = DVec3::new(1.2345678901234567e20, -9.87654321e-7, 1.0 / 3.0);
    let mut triangles = Vec::new();
    let v = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            triangles.push([v(i, j), v(i + 1, j), v(i + 1, j + 1)]);
            triangles.push([v(i, j), v(i + 1, j + 1), v(i, j + 1)]);
        }
    }
    TriMesh::new(positions, triangles).unwrap()
}

fn assert_bits_equal(a: &[DVec3], b: &[DVec3]) {
    assert_eq!(a.len(), b.len());
    for (k, (p, q)) in a.iter().zip(b).enumerate() {
        for c in 0..3 {
            assert_eq!(
                p[c].to_bits(),
                q[c].to_bits(),
                "vertex {k} component {c}: {p} vs {q}"
            );
        }
    }
}

/// A fresh temporary folder for this test process.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-io-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

// ---------------------------------------------------------------------------------------
// Round trips

#[test]
fn obj_and_off_round_trip_exactly() {
    let mesh = test_mesh(7, 1);
    let mut bytes = Vec::new();
    obj::write(&mut bytes, &mesh).unwrap();
    let back = obj::parse(&bytes).unwrap();
    assert_bits_equal(back.positions(), mesh.positions());
    assert_eq!(back.triangles(), mesh.triangles());

    let mut bytes = Vec::new();
    off::write(&mut bytes, &mesh).unwrap();
    let back = off::parse(&bytes).unwrap();
    assert_bits_equal(back.positions(), mesh.positions());
    assert_eq!(back.triangles(), mesh.triangles());
}

#[test]
fn gltf_round_trips_to_f32_precision() {
    let mesh = test_mesh(5, 2);
    let mut bytes = Vec::new();
    gltf::write(&mut bytes, &mesh).unwrap();
    let text = std::str::from_utf8(&bytes).unwrap();
    assert!(text.contains("\"NORMAL\":1") && text.contains("\"min\":["));
    for apply_node_transforms in [true, false] {
        let back = gltf::parse(
            &bytes,
            &gltf::GltfReadOptions {
                apply_node_transforms,
            },
        )
        .unwrap();
        assert_eq!(back.triangles(), mesh.triangles());
        let expected: Vec<DVec3> = mesh
            .positions()
            .iter()
            .map(|p| p.as_vec3().as_dvec3())
            .collect();
        assert_bits_equal(back.positions(), &expected);
    }
    // The gltf crate's own reader agrees, and the normals are unit length.
    let (doc, buffers) = {
        let g = ::gltf::Gltf::from_slice(&bytes).unwrap();
        let buffers = ::gltf::import_buffers(&g.document, None, None).unwrap();
        (g.document, buffers)
    };
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    assert_eq!(
        reader.read_positions().unwrap().count(),
        mesh.vertex_count()
    );
    for n in reader.read_normals().unwrap() {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-6, "normal length {len}");
    }
    // An empty mesh cannot be written.
    assert!(matches!(
        gltf::write(&mut Vec::new(), &TriMesh::new(vec![], vec![]).unwrap()),
        Err(Error::Empty(_))
    ));
}

#[test]
fn gltf_node_transforms_are_baked_per_instance() {
    let mesh = test_mesh(2, 3);
    let mut bytes = Vec::new();
    gltf::write(&mut bytes, &mesh).unwrap();
    let text = String::from_utf8(bytes).unwrap();
    // A parent translated by (1, 2, 3) with two children using the mesh: one scaled by 2,
    // one rotated 90 degrees about +Z.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let nodes = format!(
        "\"nodes\":[{{\"children\":[1,2],\"translation\":[1,2,3]}},{{\"mesh\":0,\"scale\":[2,2,2]}},{{\"mesh\":0,\"rotation\":[0,0,{s},{s}]}}]"
    );
    let text = text.replace("\"nodes\":[{\"mesh\":0}]", &nodes);
    let scene = gltf::parse(text.as_bytes(), &gltf::GltfReadOptions::default()).unwrap();
    let local = gltf::parse(
        text.as_bytes(),
        &gltf::GltfReadOptions {
            apply_node_transforms: false,
        },
    )
    .unwrap();
    let n = mesh.vertex_count();
    assert_eq!(local.vertex_count(), n);
    assert_eq!(scene.vertex_count(), 2 * n);
    assert_eq!(scene.triangle_count(), 2 * mesh.triangle_count());
    assert_eq!(
        scene.triangles()[mesh.triangle_count()],
        mesh.triangles()[0].map(|i| i + n as u32)
    );
    let t = DVec3::new(1.0, 2.0, 3.0);
    for (k, p) in local.positions().iter().enumerate() {
        let scaled = scene.positions()[k];
        let rotated = scene.positions()[n + k];
        assert!((scaled - (2.0 * *p + t)).length() < 1e-9 * (1.0 + p.length()));
        let r = DVec3::new(-p.y, p.x, p.z) + t;
        assert!(
            (rotated - r).length() < 1e-6 * (1.0 + p.length()),
            "{rotated} vs {r}"
        );
    }
}

fn sparse_test_matrix(n: usize, seed: u64) -> CsrMatrix<f64> {
    let mut rng = Rng(seed);
    let mut coo = CooMatrix::new(n, n);
    for i in 0..n {
        coo.push(i, i, 4.0 + rng.unit());
        for _ in 0..3 {
            let j = (rng.next_u64() % n as u64) as usize;
            if j < i {
                let v = rng.unit() * 1e-3;
                coo.push(i, j, v);
                coo.push(j, i, v);
            }
        }
    }
    CsrMatrix::from(&coo)
}

fn triplets(m: &CsrMatrix<f64>) -> Vec<(usize, usize, u64)> {
    m.triplet_iter()
        .map(|(i, j, v)| (i, j, v.to_bits()))
        .collect()
}

#[test]
fn matrix_market_round_trips() {
    let m = sparse_test_matrix(40, 4);
    for symmetry in [mtx::Symmetry::General, mtx::Symmetry::Symmetric] {
        let mut bytes = Vec::new();
        mtx::write(&mut bytes, &m, symmetry).unwrap();
        let back = mtx::parse(&bytes).unwrap();
        assert_eq!((back.nrows(), back.ncols()), (40, 40));
        assert_eq!(triplets(&back), triplets(&m), "{symmetry:?}");
    }
    let mut general = Vec::new();
    let mut symmetric = Vec::new();
    mtx::write(&mut general, &m, mtx::Symmetry::General).unwrap();
    mtx::write(&mut symmetric, &m, mtx::Symmetry::Symmetric).unwrap();
    assert!(symmetric.len() < general.len());
    assert!(
        String::from_utf8(symmetric)
            .unwrap()
            .starts_with("%%MatrixMarket matrix coordinate real symmetric")
    );

    // A rectangular, non-symmetric matrix: general only.
    let coo =
        CooMatrix::try_from_triplets(2, 3, vec![0, 1], vec![2, 0], vec![1.5, -2.25e-8]).unwrap();
    let rect = CsrMatrix::from(&coo);
    let mut bytes = Vec::new();
    mtx::write(&mut bytes, &rect, mtx::Symmetry::General).unwrap();
    assert_eq!(triplets(&mtx::parse(&bytes).unwrap()), triplets(&rect));
    assert!(mtx::write(&mut Vec::new(), &rect, mtx::Symmetry::Symmetric).is_err());
}

#[test]
fn dmat_round_trips() {
    let mut rng = Rng(5);
    let rows: Vec<Vec<f64>> = (0..7)
        .map(|_| (0..3).map(|_| rng.unit() * 1e3).collect())
        .collect();
    let m = dmat::DenseMatrix::from_rows(&rows).unwrap();
    let dir = temp_dir("dmat");
    let path = dir.join("m.dmat");
    dmat::write_file(&path, &m).unwrap();
    let back = dmat::read(&path).unwrap();
    assert_eq!(back, m);
    assert_eq!(back.get(6, 2), Some(rows[6][2]));
    let first = std::fs::read_to_string(&path).unwrap();
    assert!(first.starts_with("3 7\n"), "cols then rows");
}

// ---------------------------------------------------------------------------------------
// Gmsh: hand-made files (there are none in the shared assets)

/// The unit cube's corners (`v = x + 2y + 4z`) and its six Kuhn tetrahedra along the
/// diagonal 0 -> 7, each oriented positively.
fn cube_tets() -> (Vec<DVec3>, Vec<[usize; 4]>) {
    let corners: Vec<DVec3> = (0..8)
        .map(|v| DVec3::new((v & 1) as f64, ((v >> 1) & 1) as f64, ((v >> 2) & 1) as f64))
        .collect();
    let mut tets = Vec::new();
    for (a, b) in [(1, 2), (1, 4), (2, 1), (2, 4), (4, 1), (4, 2)] {
        let mut t = [0, a, a + b, 7];
        let [p, q, r, s] = t.map(|i| corners[i]);
        if (q - p).dot((r - p).cross(s - p)) < 0.0 {
            t.swap(1, 2);
        }
        tets.push(t);
    }
    (corners, tets)
}

/// Sparse node tag of cube corner `v`.
fn tag(v: usize) -> usize {
    100 + 7 * v * v
}

fn check_cube(m: &io::MixedMesh) {
    let (corners, tets) = cube_tets();
    // Nodes are numbered densely in file order; the file lists corners 7, 6, ..., 0.
    assert_eq!(m.positions.len(), 8);
    for (k, p) in m.positions.iter().enumerate() {
        assert_eq!(*p, corners[7 - k]);
    }
    let expected: Vec<[u32; 4]> = tets.iter().map(|t| t.map(|v| (7 - v) as u32)).collect();
    assert_eq!(m.tets, expected);
    assert_eq!(m.triangles, vec![[7, 6, 5]]);
    let tet = m.tet_mesh().unwrap();
    let volumes = tet.signed_volumes();
    assert!(volumes.iter().all(|&v| v > 0.0));
    assert!((volumes.iter().sum::<f64>() - 1.0).abs() < 1e-15);
    assert_eq!(tet.boundary_triangles().len(), 12);
    assert!(matches!(m.clone().into_mesh().unwrap(), Mesh::Tet(_)));
}

fn gmsh_v22() -> String {
    let (corners, tets) = cube_tets();
    let mut s = String::from(
        "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$PhysicalNames\n1\n3 1 \"cube volume\"\n$EndPhysicalNames\n",
    );
    s += "$Nodes\n8\n";
    for v in (0..8).rev() {
        let p = corners[v];
        s += &format!("{} {} {} {}\n", tag(v), p.x, p.y, p.z);
    }
    s += "$EndNodes\n$Elements\n9\n";
    s += &format!("1 15 2 0 1 {}\n", tag(0));
    s += &format!("2 1 2 0 1 {} {}\n", tag(0), tag(1));
    for (k, t) in tets.iter().enumerate() {
        let [a, b, c, d] = t.map(tag);
        s += &format!("{} 4 2 1 1 {a} {b} {c} {d}\n", 10 + k);
    }
    s += &format!("30 2 2 0 1 {} {} {}\n", tag(0), tag(1), tag(2));
    s += "$EndElements\n$NodeData\n1\n\"temperature\"\n$EndNodeData\n";
    s
}

fn gmsh_v41() -> String {
    let (corners, tets) = cube_tets();
    let mut s = String::from("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
    s += "$Entities\n1 0 0 1\n1 0 0 0 0\n1 0 0 0 1 1 1 0 0\n$EndEntities\n";
    s += &format!("$Nodes\n2 8 {} {}\n", tag(0), tag(7));
    // Block 1: the volume's seven nodes 7..1 (parametric = 0); block 2: corner 0 on a
    // point entity, with its parametric coordinate count 0 (dim 0).
    s += "3 1 0 7\n";
    for v in (1..8).rev() {
        s += &format!("{}\n", tag(v));
    }
    for v in (1..8).rev() {
        let p = corners[v];
        s += &format!("{} {} {}\n", p.x, p.y, p.z);
    }
    s += &format!("0 1 1 1\n{}\n0 0 0\n", tag(0));
    s += "$EndNodes\n$Elements\n4 9 1 30\n";
    s += &format!("0 1 15 1\n1 {}\n", tag(0));
    s += &format!("1 1 1 1\n2 {} {}\n", tag(0), tag(1));
    s += "3 1 4 6\n";
    for (k, t) in tets.iter().enumerate() {
        let [a, b, c, d] = t.map(tag);
        s += &format!("{} {a} {b} {c} {d}\n", 10 + k);
    }
    s += &format!("2 1 2 1\n30 {} {} {}\n", tag(0), tag(1), tag(2));
    s += "$EndElements\n";
    s
}

#[test]
fn gmsh_22_and_41_cubes() {
    check_cube(&gmsh::parse(gmsh_v22().as_bytes()).unwrap());
    check_cube(&gmsh::parse(gmsh_v41().as_bytes()).unwrap());
    // Elements that the files skip must still have the right node counts.
    let bad = gmsh_v22().replace(
        &format!("2 1 2 0 1 {} {}\n", tag(0), tag(1)),
        &format!("2 1 2 0 1 {}\n", tag(0)),
    );
    assert!(gmsh::parse(bad.as_bytes()).is_err());
}

// ---------------------------------------------------------------------------------------
// The dispatcher

#[test]
fn read_mesh_picks_the_format_from_the_extension() {
    let dir = temp_dir("dispatch");
    let mesh = test_mesh(3, 6);
    obj::write_file(&dir.join("a.obj"), &mesh).unwrap();
    off::write_file(&dir.join("a.OFF"), &mesh).unwrap();
    gltf::write_file(&dir.join("a.gltf"), &mesh).unwrap();
    std::fs::write(dir.join("cube.msh"), gmsh_v41()).unwrap();
    std::fs::write(
        dir.join("cube.1.node"),
        "4 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n",
    )
    .unwrap();
    std::fs::write(dir.join("cube.1.ele"), "1 4 0\n1 1 2 3 4\n").unwrap();
    std::fs::write(dir.join("surface.mesh"), "MeshVersionFormatted 2\nDimension 3\nVertices 3\n0 0 0 1\n1 0 0 1\n0 1 0 1\nTriangles 1\n1 2 3 7\nEnd\n").unwrap();

    for name in ["a.obj", "a.OFF", "a.gltf", "surface.mesh"] {
        match io::read_mesh(&dir.join(name)).unwrap() {
            Mesh::Tri(m) => assert!(m.triangle_count() > 0, "{name}"),
            Mesh::Tet(_) => panic!("{name} is a surface"),
        }
        assert!(io::read_tet_mesh(&dir.join(name)).is_err());
    }
    for name in ["cube.msh", "cube.1.node", "cube.1.ele", "cube.1"] {
        let tet = io::read_tet_mesh(&dir.join(name)).unwrap();
        assert!(tet.tet_count() > 0, "{name}");
        let surface = io::read_tri_mesh(&dir.join(name)).unwrap();
        assert_eq!(surface.triangles(), tet.boundary_triangles().as_slice());
    }
    assert!(matches!(
        io::read_mesh(&dir.join("a.xyz")),
        Err(Error::UnsupportedFormat(_))
    ));
    assert!(matches!(
        io::read_mesh(&dir.join("missing.obj")),
        Err(Error::Io { .. })
    ));
    // I/O errors of the writers name the file.
    let err = obj::write_file(&dir.join("no/such/dir/a.obj"), &mesh).unwrap_err();
    assert!(err.to_string().contains("no/such/dir"), "{err}");
}

// ---------------------------------------------------------------------------------------
// Real files

#[test]
fn knight_and_bunny_off() {
    let Some(knight) = testdata::file("assets/mesh/decimated-knight.off") else {
        return;
    };
    let m = off::read(&knight).unwrap();
    assert_eq!((m.vertex_count(), m.triangle_count()), (502, 1000));
    // Full precision: the first coordinate is the f64 nearest to the text.
    assert_eq!(
        m.positions()[0].x.to_bits(),
        "0.603331983089447".parse::<f64>().unwrap().to_bits()
    );
    let Some(bunny) = testdata::file("assets/mesh/bunny.off") else {
        return;
    };
    let m = off::read(&bunny).unwrap();
    assert_eq!((m.vertex_count(), m.triangle_count()), (3485, 6966));
    assert!(matches!(io::read_mesh(&bunny).unwrap(), Mesh::Tri(_)));
}

#[test]
fn plane_obj_agrees_with_tobj() {
    let Some(path) = testdata::file("assets/mesh/plane_30x30.obj") else {
        return;
    };
    let m = obj::read(&path).unwrap();
    assert_eq!(m.vertex_count(), 961);
    assert_eq!(m.triangle_count(), 1800);
    assert!(m.validate().is_clean(), "{:?}", m.validate().warnings());
    // tobj (f32, renumbered vertices) as an independent reader: the same triangles at the
    // same places.
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(&path, &options).unwrap();
    let mut k = 0;
    for model in &models {
        let p = &model.mesh.positions;
        for t in model.mesh.indices.chunks(3) {
            let ours = m.corners(k);
            for c in 0..3 {
                let i = t[c] as usize * 3;
                let theirs = DVec3::new(p[i] as f64, p[i + 1] as f64, p[i + 2] as f64);
                assert!(
                    (ours[c] - theirs).length() < 1e-6,
                    "triangle {k} corner {c}"
                );
            }
            k += 1;
        }
    }
    assert_eq!(k, 1800);
}

#[test]
fn armadillo_tetgen() {
    let Some(node) = testdata::file("assets/tet/armadillo_4k.node") else {
        return;
    };
    let Some(ele) = testdata::file("assets/tet/armadillo_4k.ele") else {
        return;
    };
    for path in [&node, &ele] {
        let m: TetMesh = tetgen::read(path).unwrap();
        assert_eq!((m.vertex_count(), m.tet_count()), (1180, 3717));
        let report = m.validate();
        assert!(
            report.inverted_elements.is_empty(),
            "{:?}",
            report.warnings()
        );
        assert_eq!(
            m.positions()[0].x.to_bits(),
            "-1.0329299999999999".parse::<f64>().unwrap().to_bits()
        );
    }
    let stem = node.with_extension("");
    assert_eq!(tetgen::read(&stem).unwrap().tet_count(), 3717);
    assert!(matches!(io::read_mesh(&ele).unwrap(), Mesh::Tet(_)));
}

#[test]
fn octopus_medit() {
    let Some(path) = testdata::file("assets/tet/octopus-low.mesh") else {
        return;
    };
    let m = medit::read(&path).unwrap();
    assert_eq!(m.positions.len(), 452);
    assert_eq!(m.tets.len(), 1140);
    assert_eq!(m.triangles.len(), 898);
    match io::read_mesh(&path).unwrap() {
        Mesh::Tet(t) => assert_eq!(t.tet_count(), 1140),
        Mesh::Tri(_) => panic!("the octopus has tets"),
    }
    assert_eq!(io::read_tri_mesh(&path).unwrap().vertex_count(), 452);
}

#[test]
fn libigl_dmat_files() {
    let Some(sel) = testdata::file("assets/mesh/decimated-knight-selection.dmat") else {
        return;
    };
    let m = dmat::read(&sel).unwrap();
    assert_eq!((m.rows(), m.cols()), (502, 1));
    assert!(m.data().iter().all(|v| [-1.0, 0.0, 1.0, 2.0].contains(v)));
    let Some(weights) = testdata::file("assets/skin/arm-weights.dmat") else {
        return;
    };
    let w = dmat::read(&weights).unwrap();
    assert_eq!((w.rows(), w.cols()), (8311, 4));
    for r in 0..w.rows() {
        let sum: f64 = w.row(r).unwrap().iter().sum();
        assert!(
            (sum - 1.0).abs() < 1e-9,
            "weights of vertex {r} sum to {sum}"
        );
    }
}

/// Positions of every triangle primitive read by the gltf crate itself (its accessor
/// iterators and its scene math), as an independent oracle; with `scene`, each mesh
/// instance is transformed by its node's world matrix (skinned nodes excepted).
fn gltf_oracle(path: &Path, scene: bool) -> (Vec<DVec3>, usize) {
    let g = ::gltf::Gltf::open(path).unwrap();
    let buffers = ::gltf::import_buffers(&g.document, path.parent(), g.blob.clone()).unwrap();
    let mut positions = Vec::new();
    let mut triangles = 0;
    let mut add = |mesh: ::gltf::Mesh<'_>, m: [[f32; 4]; 4]| {
        let m = sinew_geometry::glam::Mat4::from_cols_array_2d(&m).as_dmat4();
        for prim in mesh.primitives() {
            let reader = prim.reader(|b| Some(&buffers[b.index()]));
            for p in reader.read_positions().unwrap() {
                positions.push(m.transform_point3(DVec3::new(
                    p[0] as f64,
                    p[1] as f64,
                    p[2] as f64,
                )));
            }
            triangles += reader.read_indices().unwrap().into_u32().count() / 3;
        }
    };
    if scene {
        fn walk(
            node: ::gltf::Node<'_>,
            parent: [[f32; 4]; 4],
            out: &mut Vec<(usize, [[f32; 4]; 4])>,
        ) {
            let p = sinew_geometry::glam::Mat4::from_cols_array_2d(&parent);
            let world =
                (p * sinew_geometry::glam::Mat4::from_cols_array_2d(&node.transform().matrix()))
                    .to_cols_array_2d();
            if let Some(mesh) = node.mesh() {
                let m = if node.skin().is_some() {
                    sinew_geometry::glam::Mat4::IDENTITY.to_cols_array_2d()
                } else {
                    world
                };
                out.push((mesh.index(), m));
            }
            for c in node.children() {
                walk(c, world, out);
            }
        }
        let scene = g.default_scene().or_else(|| g.scenes().next()).unwrap();
        let mut instances = Vec::new();
        for n in scene.nodes() {
            walk(
                n,
                sinew_geometry::glam::Mat4::IDENTITY.to_cols_array_2d(),
                &mut instances,
            );
        }
        for (mesh, m) in instances {
            add(g.meshes().nth(mesh).unwrap(), m);
        }
    } else {
        for mesh in g.meshes() {
            add(
                mesh,
                sinew_geometry::glam::Mat4::IDENTITY.to_cols_array_2d(),
            );
        }
    }
    (positions, triangles)
}

fn check_gltf(rel: &str, vertices: usize, triangles: usize) -> Option<TriMesh> {
    let path = testdata::file(rel)?;
    for scene in [false, true] {
        let options = gltf::GltfReadOptions {
            apply_node_transforms: scene,
        };
        let m = gltf::read(&path, &options).unwrap();
        assert_eq!(
            (m.vertex_count(), m.triangle_count()),
            (vertices, triangles),
            "{rel}"
        );
        let (expected, expected_triangles) = gltf_oracle(&path, scene);
        assert_eq!(
            expected_triangles, triangles,
            "{rel}: the JSON's index counts / 3"
        );
        assert_eq!(expected.len(), vertices);
        for (k, (p, q)) in m.positions().iter().zip(&expected).enumerate() {
            assert!(
                (*p - *q).length() < 1e-5 * (1.0 + q.length()),
                "{rel} vertex {k}: {p} vs {q}"
            );
        }
    }
    // The byte-slice reader gives the same for self-contained files.
    let bytes = std::fs::read(&path).unwrap();
    match gltf::parse(&bytes, &gltf::GltfReadOptions::default()) {
        Ok(m) => assert_eq!(m.vertex_count(), vertices),
        Err(e) => assert!(e.to_string().contains("external file"), "{rel}: {e}"),
    }
    Some(gltf::read(&path, &gltf::GltfReadOptions::default()).unwrap())
}

#[test]
fn khronos_gltf_samples() {
    // Counts checked against the JSON: POSITION accessor count and indices count / 3.
    let Some(glb) = check_gltf("assets/gltf/RiggedSimple.glb", 96, 188) else {
        return;
    };
    let separate = check_gltf(
        "assets/gltf/RiggedSimple_separate/RiggedSimple.gltf",
        96,
        188,
    )
    .unwrap();
    assert_eq!(
        glb, separate,
        "the GLB and the .gltf + .bin hold the same mesh"
    );
    check_gltf("assets/gltf/CesiumMan.glb", 3273, 4672);
    check_gltf("assets/gltf/SimpleSkin.gltf", 10, 8);
    // Node hierarchy with rotations: two meshes, each used once.
    check_gltf("assets/gltf/BoxAnimated.glb", 96 + 224, 62 + 192);
    let Some(path) = testdata::file("assets/gltf/CesiumMan.glb") else {
        return;
    };
    assert!(matches!(io::read_mesh(&path).unwrap(), Mesh::Tri(_)));
}
