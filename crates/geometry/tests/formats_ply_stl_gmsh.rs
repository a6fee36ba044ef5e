//! PLY, STL and binary Gmsh: round trips through every writer and encoding, closed-form
//! meshes, and files shaped like the ones real tools write, built in the test from the
//! shared meshes (`$SINEW_TESTDATA/assets/`): a Stanford-style big-endian PLY scan with
//! per-vertex normals, confidence and intensity; CAD-style binary STL whose header starts
//! with "solid"; binary Gmsh 2.2 and 4.1 with sparse, shuffled node tags, physical tags,
//! `$PhysicalNames`, `$Entities` and `$NodeData`, in both byte orders.

use sinew_testsupport::testdata;

use std::path::PathBuf;

use sinew_geometry::glam::DVec3;
use sinew_geometry::io::{self, Mesh, MixedMesh, gmsh, medit, off, ply, stl, tetgen};
use sinew_geometry::{Error, TriMesh, generate};

// ---------------------------------------------------------------------------------------
// Helpers

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-formats-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn assert_bits_equal(a: &[DVec3], b: &[DVec3]) {
    assert_eq!(a.len(), b.len());
    for (k, (p, q)) in a.iter().zip(b).enumerate() {
        for c in 0..3 {
            assert_eq!(p[c].to_bits(), q[c].to_bits(), "vertex {k}: {p} vs {q}");
        }
    }
}

/// A grid with full-precision jittered positions and some extreme magnitudes.
fn awkward_mesh() -> TriMesh {
    let m = generate::grid(7, 5, 2.0, 1.0).unwrap();
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut positions: Vec<DVec3> = m
        .positions()
        .iter()
        .map(|&p| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            p + DVec3::new(
                (s >> 11) as f64 / (1u64 << 53) as f64 / 7.0,
                0.1 / 3.0,
                1.0 / 3.0,
            )
        })
        .collect();
    positions[0] = DVec3::new(-0.0, 1e-300, 5e-324);
    positions[1] = DVec3::new(1.2345678901234567e20, -9.87654321e-7, -1e300);
    TriMesh::new(positions, m.triangles().to_vec()).unwrap()
}

/// A unit cube, 8 vertices and 12 outward triangles.
fn cube() -> TriMesh {
    let p: Vec<DVec3> = (0..8)
        .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let t = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh::new(p, t).unwrap()
}

fn ply_bytes(mesh: &TriMesh, encoding: ply::PlyEncoding) -> Vec<u8> {
    let mut out = Vec::new();
    ply::write(&mut out, mesh, encoding).unwrap();
    out
}

const PLY_ENCODINGS: [ply::PlyEncoding; 3] = [
    ply::PlyEncoding::Ascii,
    ply::PlyEncoding::BinaryLittleEndian,
    ply::PlyEncoding::BinaryBigEndian,
];

/// The shared bunny (OFF), or `None` with a printed reason when the data is not set up.
fn bunny() -> Option<TriMesh> {
    let path = testdata::file("assets/mesh/bunny.off")?;
    Some(off::read(&path).unwrap())
}

/// The shared octopus (Medit: triangles and tets).
fn octopus() -> Option<MixedMesh> {
    let path = testdata::file("assets/tet/octopus-low.mesh")?;
    Some(medit::read(&path).unwrap())
}

// ---------------------------------------------------------------------------------------
// PLY

#[test]
fn ply_round_trips_bit_exact_in_every_encoding() {
    for mesh in [awkward_mesh(), generate::icosphere(1.0, 2).unwrap(), cube()] {
        for encoding in PLY_ENCODINGS {
            let back = ply::parse(&ply_bytes(&mesh, encoding)).unwrap();
            assert_bits_equal(back.positions(), mesh.positions());
            assert_eq!(back.triangles(), mesh.triangles(), "{encoding:?}");
        }
    }
    let dir = temp_dir("ply");
    let path = dir.join("sphere.ply");
    let sphere = generate::uv_sphere(2.0, 12, 7).unwrap();
    ply::write_file(&path, &sphere, ply::PlyEncoding::BinaryBigEndian).unwrap();
    let Mesh::Tri(back) = io::read_mesh(&path).unwrap() else {
        panic!("a PLY file reads as a surface");
    };
    assert_eq!(back, sphere);
    assert_eq!(ply::read(&path).unwrap(), sphere);
}

/// Encodes `v` as the PLY type `ty` in the given byte order.
fn ply_scalar(out: &mut Vec<u8>, ty: &str, v: f64, big: bool) {
    macro_rules! put {
        ($t:ty) => {{
            let x = v as $t;
            out.extend_from_slice(&if big {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            });
        }};
    }
    match ty {
        "char" | "int8" => put!(i8),
        "uchar" | "uint8" => put!(u8),
        "short" | "int16" => put!(i16),
        "ushort" | "uint16" => put!(u16),
        "int" | "int32" => put!(i32),
        "uint" | "uint32" => put!(u32),
        "float" | "float32" => put!(f32),
        "double" | "float64" => put!(f64),
        other => panic!("no PLY type {other}"),
    }
}

/// A PLY in the layout of the Stanford scans: `x y z nx ny nz confidence intensity` per
/// vertex (coordinates of type `xyz_type`), a header comment and `obj_info`, faces with a
/// leading `flags` property and the list in `count_type`/`index_type`, written as quads
/// where `quads` pairs up consecutive triangles, and an extra `material` element.
fn stanford_ply(
    mesh: &TriMesh,
    encoding: ply::PlyEncoding,
    xyz_type: &str,
    count_type: &str,
    index_type: &str,
) -> Vec<u8> {
    let big = encoding == ply::PlyEncoding::BinaryBigEndian;
    let format = match encoding {
        ply::PlyEncoding::Ascii => "ascii",
        ply::PlyEncoding::BinaryLittleEndian => "binary_little_endian",
        ply::PlyEncoding::BinaryBigEndian => "binary_big_endian",
    };
    let normals = mesh.vertex_normals();
    let mut out = format!(
        "ply\r\nformat {format} 1.0\r\ncomment zipper output\r\nobj_info scanned by a test\r\n\
         element vertex {}\r\nproperty {xyz_type} x\r\nproperty {xyz_type} y\r\nproperty {xyz_type} z\r\n\
         property float nx\r\nproperty float ny\r\nproperty float nz\r\n\
         property float confidence\r\nproperty float intensity\r\n\
         element face {}\r\nproperty uchar flags\r\nproperty list {count_type} {index_type} vertex_indices\r\n\
         element material 2\r\nproperty list uchar float name\r\nproperty double shininess\r\nend_header\r\n",
        mesh.vertex_count(),
        mesh.triangle_count()
    )
    .into_bytes();
    let ascii = encoding == ply::PlyEncoding::Ascii;
    let put = |out: &mut Vec<u8>, ty: &str, v: f64| {
        if ascii {
            out.extend_from_slice(format!("{v} ").as_bytes());
        } else {
            ply_scalar(out, ty, v, big);
        }
    };
    for (p, n) in mesh.positions().iter().zip(&normals) {
        for c in p.to_array() {
            let c = if xyz_type.starts_with("float") && xyz_type != "float64" {
                c as f32 as f64
            } else {
                c
            };
            put(&mut out, xyz_type, c);
        }
        for c in n.to_array() {
            put(&mut out, "float", c as f32 as f64);
        }
        put(&mut out, "float", 0.75);
        put(&mut out, "float", 0.5);
        if ascii {
            out.push(b'\n');
        }
    }
    for t in mesh.triangles() {
        put(&mut out, "uchar", 1.0);
        put(&mut out, count_type, 3.0);
        for &v in t {
            put(&mut out, index_type, f64::from(v));
        }
        if ascii {
            out.push(b'\n');
        }
    }
    for _ in 0..2 {
        put(&mut out, "uchar", 2.0);
        put(&mut out, "float", 1.5);
        put(&mut out, "float", -2.5);
        put(&mut out, "double", 30.0);
        if ascii {
            out.push(b'\n');
        }
    }
    out
}

#[test]
fn ply_stanford_layouts_of_every_type_read_back() {
    let mesh = generate::icosphere(1.5, 1).unwrap();
    let f32_positions: Vec<DVec3> = mesh
        .positions()
        .iter()
        .map(|p| p.as_vec3().as_dvec3())
        .collect();
    for encoding in PLY_ENCODINGS {
        for (xyz, exact) in [("float", false), ("float32", false), ("double", true)] {
            for (count, index) in [
                ("uchar", "int"),
                ("uint8", "uint32"),
                ("int", "uint"),
                ("ushort", "int"),
            ] {
                let bytes = stanford_ply(&mesh, encoding, xyz, count, index);
                let back = ply::parse(&bytes)
                    .unwrap_or_else(|e| panic!("{encoding:?} {xyz} {count} {index}: {e}"));
                assert_eq!(back.triangles(), mesh.triangles());
                if exact {
                    assert_bits_equal(back.positions(), mesh.positions());
                } else {
                    assert_bits_equal(back.positions(), &f32_positions);
                }
            }
        }
    }
    // Integer coordinates (a voxel's corners) in small integer types.
    let voxel = cube();
    for ty in ["uchar", "short", "int8", "uint16", "int", "uint"] {
        for encoding in PLY_ENCODINGS {
            let bytes = stanford_ply(&voxel, encoding, ty, "uchar", "int");
            let back = ply::parse(&bytes).unwrap();
            assert_bits_equal(back.positions(), voxel.positions());
        }
    }
}

#[test]
fn ply_polygons_are_fan_triangulated() {
    let src = b"ply\nformat ascii 1.0\nelement vertex 5\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar int vertex_index\nend_header\n0 0 0\n1 0 0\n2 1 0\n1 2 0\n0 1 0\n5 0 1 2 3 4\n";
    let m = ply::parse(src).unwrap();
    assert_eq!(m.triangles(), &[[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    // A point cloud (no faces) is a mesh without triangles.
    let cloud = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 2 3\n";
    let m = ply::parse(cloud).unwrap();
    assert_eq!((m.vertex_count(), m.triangle_count()), (2, 0));
}

#[test]
fn ply_bunny_as_a_big_endian_scan_matches_the_off() {
    let Some(bunny) = bunny() else { return };
    let bytes = stanford_ply(
        &bunny,
        ply::PlyEncoding::BinaryBigEndian,
        "float",
        "uchar",
        "int",
    );
    let back = ply::parse(&bytes).unwrap();
    assert_eq!(back.vertex_count(), bunny.vertex_count());
    assert_eq!(back.triangles(), bunny.triangles());
    for (p, q) in back.positions().iter().zip(bunny.positions()) {
        assert_eq!(*p, q.as_vec3().as_dvec3());
    }
    // Doubles and the ASCII encoding keep the OFF's values exactly.
    for encoding in [
        ply::PlyEncoding::Ascii,
        ply::PlyEncoding::BinaryLittleEndian,
    ] {
        let bytes = stanford_ply(&bunny, encoding, "double", "uchar", "int");
        let back = ply::parse(&bytes).unwrap();
        assert_bits_equal(back.positions(), bunny.positions());
        assert_eq!(back.triangles(), bunny.triangles());
    }
}

// ---------------------------------------------------------------------------------------
// STL

fn stl_bytes(mesh: &TriMesh, encoding: stl::StlEncoding) -> Vec<u8> {
    let mut out = Vec::new();
    stl::write(&mut out, mesh, encoding).unwrap();
    out
}

/// The corners of every triangle, in order.
fn corners(mesh: &TriMesh) -> Vec<[DVec3; 3]> {
    (0..mesh.triangle_count())
        .map(|t| mesh.corners(t))
        .collect()
}

#[test]
fn stl_cube_welds_to_eight_vertices_with_unit_normals() {
    let cube = cube();
    let ascii = stl_bytes(&cube, stl::StlEncoding::Ascii);
    let binary = stl_bytes(&cube, stl::StlEncoding::Binary);
    assert_eq!(binary.len(), 84 + 12 * 50);
    assert!(!binary.starts_with(b"solid"));
    for bytes in [&ascii, &binary] {
        let back = stl::parse(bytes).unwrap();
        assert_eq!(back.vertex_count(), 8);
        assert_eq!(back.triangle_count(), 12);
        assert_eq!(corners(&back), corners(&cube));
    }
    // The first facet's stored normal is the outward -z.
    let n: Vec<f32> = (0..3)
        .map(|c| f32::from_le_bytes(binary[84 + 4 * c..88 + 4 * c].try_into().unwrap()))
        .collect();
    assert_eq!(n, [0.0, 0.0, -1.0]);
    let text = String::from_utf8(ascii).unwrap();
    assert!(text.starts_with("solid sinew\n  facet normal 0 0 -1\n    outer loop\n"));
}

#[test]
fn stl_round_trips_and_read_mesh_picks_it() {
    // Vertices come out in order of first use; the corners keep every bit in ASCII.
    let mesh = awkward_mesh();
    let back = stl::parse(&stl_bytes(&mesh, stl::StlEncoding::Ascii)).unwrap();
    assert_eq!(back.vertex_count(), mesh.vertex_count());
    for (a, b) in corners(&back).iter().zip(corners(&mesh)) {
        assert_bits_equal(a, &b);
    }
    let sphere = generate::icosphere(1.0, 2).unwrap();
    let f32_corners: Vec<[DVec3; 3]> = corners(&sphere)
        .iter()
        .map(|c| c.map(|p| p.as_vec3().as_dvec3()))
        .collect();
    let back = stl::parse(&stl_bytes(&sphere, stl::StlEncoding::Binary)).unwrap();
    assert_eq!(back.vertex_count(), sphere.vertex_count());
    assert_eq!(corners(&back), f32_corners);
    let dir = temp_dir("stl");
    let path = dir.join("sphere.STL");
    stl::write_file(&path, &sphere, stl::StlEncoding::Ascii).unwrap();
    let back = io::read_tri_mesh(&path).unwrap();
    assert_eq!(back.vertex_count(), sphere.vertex_count());
    assert_eq!(corners(&back), corners(&sphere));
    assert_eq!(
        stl::read_with(&path, &stl::StlReadOptions::default()).unwrap(),
        back
    );
}

#[test]
fn stl_binary_with_a_solid_header_is_detected_by_its_size() {
    let sphere = generate::icosphere(1.0, 1).unwrap();
    let mut bytes = stl_bytes(&sphere, stl::StlEncoding::Binary);
    let header = b"solid part exported by a CAD tool";
    bytes[..header.len()].copy_from_slice(header);
    let back = stl::parse(&bytes).unwrap();
    assert_eq!(back.vertex_count(), sphere.vertex_count());
    // One byte more and it is neither binary nor ASCII.
    bytes.push(0);
    assert!(stl::parse(&bytes).is_err());
}

#[test]
fn stl_bunny_welds_back_to_the_off() {
    let Some(bunny) = bunny() else { return };
    let used = {
        let mut used = vec![false; bunny.vertex_count()];
        bunny
            .triangles()
            .iter()
            .flatten()
            .for_each(|&v| used[v as usize] = true);
        used.iter().filter(|&&u| u).count()
    };
    let mut binary = stl_bytes(&bunny, stl::StlEncoding::Binary);
    binary[..11].copy_from_slice(b"solid bunny");
    for (bytes, exact) in [
        (stl_bytes(&bunny, stl::StlEncoding::Ascii), true),
        (binary, false),
    ] {
        let back = stl::parse(&bytes).unwrap();
        assert_eq!(back.vertex_count(), used, "every referenced vertex once");
        assert_eq!(back.triangle_count(), bunny.triangle_count());
        for (a, b) in corners(&back).iter().zip(corners(&bunny)) {
            for k in 0..3 {
                let want = if exact {
                    b[k]
                } else {
                    b[k].as_vec3().as_dvec3()
                };
                assert_eq!(a[k], want);
            }
        }
    }
    // A tolerance of 1e-9 of the diagonal welds nothing more on a clean scan.
    let ascii = stl_bytes(&bunny, stl::StlEncoding::Ascii);
    let tolerant = stl::parse_with(
        &ascii,
        &stl::StlReadOptions {
            weld_tolerance: 1e-9,
        },
    )
    .unwrap();
    assert_eq!(tolerant.vertex_count(), used);
}

#[test]
fn stl_degenerate_facets_are_dropped_and_ascii_may_hold_several_solids() {
    let one = "solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nfacet normal nan nan nan\nouter loop\nvertex 0 0 0\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid a\n";
    let two = format!("{one}{}", one.replace("0 1 0", "0 0 1"));
    let m = stl::parse(two.as_bytes()).unwrap();
    assert_eq!((m.vertex_count(), m.triangle_count()), (4, 2));
}

// ---------------------------------------------------------------------------------------
// Binary Gmsh

/// Byte order for the test's own binary `.msh` writer.
#[derive(Clone, Copy, Debug)]
enum Order {
    Little,
    Big,
}

struct Bin {
    out: Vec<u8>,
    order: Order,
    size_t: usize,
}

impl Bin {
    fn i32(&mut self, v: i32) {
        self.out.extend_from_slice(&match self.order {
            Order::Little => v.to_le_bytes(),
            Order::Big => v.to_be_bytes(),
        });
    }
    fn f64(&mut self, v: f64) {
        self.out.extend_from_slice(&match self.order {
            Order::Little => v.to_le_bytes(),
            Order::Big => v.to_be_bytes(),
        });
    }
    fn size(&mut self, v: u64) {
        match (self.size_t, self.order) {
            (4, Order::Little) => self.out.extend_from_slice(&(v as u32).to_le_bytes()),
            (4, Order::Big) => self.out.extend_from_slice(&(v as u32).to_be_bytes()),
            (_, Order::Little) => self.out.extend_from_slice(&v.to_le_bytes()),
            (_, Order::Big) => self.out.extend_from_slice(&v.to_be_bytes()),
        }
    }
    fn text(&mut self, s: &str) {
        self.out.extend_from_slice(s.as_bytes());
    }
}

/// The order the test writes nodes in (a permutation of `0..n`) and each node's sparse tag.
fn node_order_and_tags(n: usize) -> (Vec<usize>, Vec<u64>) {
    // Odd nodes first, then even ones backwards; tags 1000 + 7 i.
    let mut order: Vec<usize> = (1..n).step_by(2).collect();
    order.extend((0..n).step_by(2).rev());
    let tags = (0..n).map(|i| 1000 + 7 * i as u64).collect();
    (order, tags)
}

/// `mesh` as binary Gmsh 2.2, as Gmsh writes it: `$PhysicalNames`, nodes in a shuffled
/// order with sparse tags, a point and a line element (skipped by the reader), triangles
/// and tets in blocks with two tags each (physical, elementary), and a `$NodeData` section.
fn gmsh22(mesh: &MixedMesh, order: Order) -> Vec<u8> {
    let n = mesh.positions.len();
    let (node_order, tags) = node_order_and_tags(n);
    let mut b = Bin {
        out: Vec::new(),
        order,
        size_t: 8,
    };
    b.text("$MeshFormat\n2.2 1 8\n");
    b.i32(1);
    b.text("\n$EndMeshFormat\n$PhysicalNames\n2\n2 1 \"skin\"\n3 2 \"body\"\n$EndPhysicalNames\n");
    b.text(&format!("$Nodes\n{n}\n"));
    for &i in &node_order {
        b.i32(tags[i] as i32);
        for c in mesh.positions[i].to_array() {
            b.f64(c);
        }
    }
    b.text("\n$EndNodes\n");
    let count = 2 + mesh.triangles.len() + mesh.tets.len();
    b.text(&format!("$Elements\n{count}\n"));
    let mut tag = 500;
    // A point (type 15) and a line (type 1), one block each.
    for (ty, nodes) in [(15, vec![0usize]), (1, vec![0, 1])] {
        b.i32(ty);
        b.i32(1);
        b.i32(2);
        b.i32(tag);
        tag += 3;
        b.i32(9);
        b.i32(9);
        for v in nodes {
            b.i32(tags[v] as i32);
        }
    }
    let blocks: [(i32, i32, Vec<Vec<u32>>); 2] = [
        (2, 1, mesh.triangles.iter().map(|t| t.to_vec()).collect()),
        (4, 2, mesh.tets.iter().map(|t| t.to_vec()).collect()),
    ];
    for (ty, physical, elements) in blocks {
        // Two blocks per type, as Gmsh writes one per entity.
        let half = elements.len() / 2;
        for part in [&elements[..half], &elements[half..]] {
            if part.is_empty() {
                continue;
            }
            b.i32(ty);
            b.i32(part.len() as i32);
            b.i32(2);
            for e in part {
                b.i32(tag);
                tag += 3;
                b.i32(physical);
                b.i32(physical + 10);
                for &v in e {
                    b.i32(tags[v as usize] as i32);
                }
            }
        }
    }
    b.text("\n$EndElements\n");
    b.text("$NodeData\n1\n\"temperature\"\n1\n0.0\n3\n0\n1\n2\n");
    for &t in &tags[..2] {
        b.i32(t as i32);
        b.f64(20.5);
    }
    b.text("\n$EndNodeData\n");
    b.out
}

/// `mesh` as binary Gmsh 4.1 with `size_t` of `size_t` bytes: `$Entities` (a point, a
/// surface and a volume with physical tags and bounding entities), nodes in three blocks
/// (the last parametric on a curve) in a shuffled order with sparse tags, and elements in
/// blocks by type, including a line block the reader skips.
fn gmsh41(mesh: &MixedMesh, order: Order, size_t: usize) -> Vec<u8> {
    let n = mesh.positions.len();
    let (node_order, tags) = node_order_and_tags(n);
    let mut b = Bin {
        out: Vec::new(),
        order,
        size_t,
    };
    b.text(&format!("$MeshFormat\n4.1 1 {size_t}\n"));
    b.i32(1);
    b.text("\n$EndMeshFormat\n$PhysicalNames\n1\n3 7 \"body\"\n$EndPhysicalNames\n$Entities\n");
    for count in [1, 0, 1, 1] {
        b.size(count);
    }
    // Point 1: tag, x y z, physical tags.
    b.i32(1);
    for c in [0.0, 0.0, 0.0] {
        b.f64(c);
    }
    b.size(0);
    // Surface 4 and volume 8: tag, bounding box, physical tags, bounding entities.
    for (tag, bounding) in [(4, vec![-3, 5]), (8, vec![4])] {
        b.i32(tag);
        for c in [-1.0, -1.0, -1.0, 1.0, 1.0, 1.0] {
            b.f64(c);
        }
        b.size(1);
        b.i32(7);
        b.size(bounding.len() as u64);
        for t in bounding {
            b.i32(t);
        }
    }
    b.text("\n$EndEntities\n$Nodes\n");
    let (lo, hi) = (tags[0], tags[n - 1]);
    let third = n / 3;
    let parts = [
        &node_order[..third],
        &node_order[third..2 * third],
        &node_order[2 * third..],
    ];
    b.size(parts.len() as u64);
    b.size(n as u64);
    b.size(lo);
    b.size(hi);
    for (k, part) in parts.iter().enumerate() {
        let (dim, parametric) = if k == 2 { (1, 1) } else { (3, 0) };
        b.i32(dim);
        b.i32(k as i32 + 1);
        b.i32(parametric);
        b.size(part.len() as u64);
        for &i in part.iter() {
            b.size(tags[i]);
        }
        for &i in part.iter() {
            for c in mesh.positions[i].to_array() {
                b.f64(c);
            }
            if parametric == 1 {
                b.f64(0.25);
            }
        }
    }
    b.text("\n$EndNodes\n$Elements\n");
    let nt = mesh.triangles.len() as u64;
    let nk = mesh.tets.len() as u64;
    b.size(3);
    b.size(1 + nt + nk);
    b.size(1);
    b.size(1 + nt + nk + 40);
    // A line block.
    b.i32(1);
    b.i32(3);
    b.i32(1);
    b.size(1);
    b.size(41 + nt + nk);
    b.size(tags[0]);
    b.size(tags[1]);
    let mut tag = 1;
    for (dim, entity, ty, elements) in [
        (
            2,
            4,
            2,
            mesh.triangles
                .iter()
                .map(|t| t.to_vec())
                .collect::<Vec<_>>(),
        ),
        (3, 8, 4, mesh.tets.iter().map(|t| t.to_vec()).collect()),
    ] {
        b.i32(dim);
        b.i32(entity);
        b.i32(ty);
        b.size(elements.len() as u64);
        for e in elements {
            b.size(tag);
            tag += 1;
            for v in e {
                b.size(tags[v as usize]);
            }
        }
    }
    b.text("\n$EndElements\n");
    b.out
}

/// `read` is the reader's result for a file written by `gmsh22`/`gmsh41`: its positions
/// are in the shuffled file order. Checks it is `original` under that order.
fn assert_same_mesh_in_file_order(read: &MixedMesh, original: &MixedMesh) {
    let n = original.positions.len();
    let (node_order, _) = node_order_and_tags(n);
    let mut file_index = vec![0u32; n];
    for (k, &i) in node_order.iter().enumerate() {
        file_index[i] = k as u32;
    }
    let positions: Vec<DVec3> = node_order.iter().map(|&i| original.positions[i]).collect();
    assert_bits_equal(&read.positions, &positions);
    let triangles: Vec<[u32; 3]> = original
        .triangles
        .iter()
        .map(|t| t.map(|v| file_index[v as usize]))
        .collect();
    let tets: Vec<[u32; 4]> = original
        .tets
        .iter()
        .map(|t| t.map(|v| file_index[v as usize]))
        .collect();
    assert_eq!(read.triangles, triangles);
    assert_eq!(read.tets, tets);
}

/// A closed-form volume: the tet box, with its boundary as triangles.
fn tet_box_mixed() -> MixedMesh {
    let tets = generate::tet_box(DVec3::new(2.0, 1.0, 0.5), [3, 2, 2]).unwrap();
    MixedMesh {
        positions: tets.positions().to_vec(),
        triangles: tets.boundary_triangles(),
        tets: tets.tets().to_vec(),
    }
}

#[test]
fn gmsh_binary_of_both_versions_and_byte_orders_reads_back() {
    let mut meshes = vec![("tet box", tet_box_mixed())];
    meshes.extend(octopus().map(|m| ("octopus", m)));
    if let Some(node) = testdata::file("assets/tet/armadillo_4k.node") {
        let t = tetgen::read(&node).unwrap();
        meshes.push((
            "armadillo",
            MixedMesh {
                positions: t.positions().to_vec(),
                triangles: t.boundary_triangles(),
                tets: t.tets().to_vec(),
            },
        ));
    }
    for (name, mesh) in &meshes {
        for order in [Order::Little, Order::Big] {
            let read = gmsh::parse(&gmsh22(mesh, order))
                .unwrap_or_else(|e| panic!("{name} 2.2 {order:?}: {e}"));
            assert_same_mesh_in_file_order(&read, mesh);
            for size_t in [8, 4] {
                let read = gmsh::parse(&gmsh41(mesh, order, size_t))
                    .unwrap_or_else(|e| panic!("{name} 4.1 {order:?} size_t {size_t}: {e}"));
                assert_same_mesh_in_file_order(&read, mesh);
            }
        }
    }
}

#[test]
fn gmsh_writer_round_trips_every_version_and_encoding() {
    let mut meshes = vec![tet_box_mixed()];
    meshes.extend(octopus());
    let surface = generate::icosphere(1.0, 1).unwrap();
    meshes.push(MixedMesh {
        positions: awkward_mesh().positions().to_vec(),
        triangles: awkward_mesh().triangles().to_vec(),
        tets: Vec::new(),
    });
    let dir = temp_dir("gmsh");
    for mesh in &meshes {
        for version in [gmsh::WriteVersion::V22, gmsh::WriteVersion::V41] {
            for binary in [false, true] {
                let options = gmsh::WriteOptions { version, binary };
                let mut out = Vec::new();
                gmsh::write(&mut out, mesh, &options).unwrap();
                let back = gmsh::parse(&out).unwrap_or_else(|e| panic!("{options:?}: {e}"));
                assert_bits_equal(&back.positions, &mesh.positions);
                assert_eq!(back.triangles, mesh.triangles, "{options:?}");
                assert_eq!(back.tets, mesh.tets, "{options:?}");
            }
        }
    }
    let path = dir.join("sphere.msh");
    let options = gmsh::WriteOptions {
        version: gmsh::WriteVersion::V22,
        binary: true,
    };
    let mixed = MixedMesh {
        positions: surface.positions().to_vec(),
        triangles: surface.triangles().to_vec(),
        tets: Vec::new(),
    };
    gmsh::write_file(&path, &mixed, &options).unwrap();
    assert_eq!(io::read_mesh(&path).unwrap(), Mesh::Tri(surface));
}

#[test]
fn gmsh_binary_errors_give_the_byte_offset() {
    let mesh = tet_box_mixed();
    let good = gmsh22(&mesh, Order::Little);
    // A wrong endianness check.
    let mut bad = good.clone();
    bad[20..24].copy_from_slice(&[0, 1, 0, 0]);
    match gmsh::parse(&bad).unwrap_err() {
        Error::ParseBinary {
            offset, message, ..
        } => {
            assert_eq!(offset, 20);
            assert!(message.contains("endianness"), "{message}");
        }
        other => panic!("expected a binary parse error, got {other}"),
    }
    // Every truncation is an error, never a panic.
    for len in (0..good.len() - 1).step_by(7) {
        assert!(gmsh::parse(&good[..len]).is_err(), "truncated at {len}");
    }
    let good41 = gmsh41(&mesh, Order::Big, 8);
    for len in (0..good41.len() - 1).step_by(5) {
        assert!(gmsh::parse(&good41[..len]).is_err(), "truncated at {len}");
    }
}
