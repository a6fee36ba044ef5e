//! `sinew info` on the formats added for real-world inputs: binary Gmsh (2.2 and 4.1), PLY
//! in each encoding and STL (ASCII, binary, binary with a "solid" header), all written in
//! the test, checked against the counts of the meshes they were written from.

use std::path::{Path, PathBuf};
use std::process::Command;

use sinew::geometry::generate;
use sinew::geometry::io::{MixedMesh, gmsh, ply, stl};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-cli-formats-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `sinew info PATH --json`, requires success and returns the parsed output.
fn info_json(path: &Path) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_sinew"))
        .arg("info")
        .arg(path)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "sinew info {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn info_reads_binary_gmsh() {
    let dir = scratch("msh");
    let tets =
        generate::tet_box(sinew::geometry::glam::DVec3::new(1.0, 2.0, 0.5), [2, 3, 1]).unwrap();
    let mesh = MixedMesh {
        positions: tets.positions().to_vec(),
        triangles: tets.boundary_triangles(),
        tets: tets.tets().to_vec(),
    };
    for version in [gmsh::WriteVersion::V22, gmsh::WriteVersion::V41] {
        let path = dir.join(format!("box-{version:?}.msh"));
        gmsh::write_file(
            &path,
            &mesh,
            &gmsh::WriteOptions {
                version,
                binary: true,
            },
        )
        .unwrap();
        let json = info_json(&path);
        assert_eq!(json["format"], "msh");
        assert_eq!(json["mesh"], "tetrahedral");
        assert_eq!(json["vertices"], tets.vertex_count());
        assert_eq!(json["tetrahedra"], tets.tet_count());
        assert_eq!(json["boundary_triangles"], mesh.triangles.len());
    }
}

#[test]
fn info_reads_ply_in_every_encoding() {
    let dir = scratch("ply");
    let sphere = generate::icosphere(1.0, 2).unwrap();
    for encoding in [
        ply::PlyEncoding::Ascii,
        ply::PlyEncoding::BinaryLittleEndian,
        ply::PlyEncoding::BinaryBigEndian,
    ] {
        let path = dir.join(format!("sphere-{encoding:?}.ply"));
        ply::write_file(&path, &sphere, encoding).unwrap();
        let json = info_json(&path);
        assert_eq!(json["format"], "ply");
        assert_eq!(json["mesh"], "triangle");
        assert_eq!(json["vertices"], sphere.vertex_count());
        assert_eq!(json["triangles"], sphere.triangle_count());
        assert!((json["bounds"]["max"][1].as_f64().unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(json["warnings"].as_array().unwrap().len(), 0);
    }
}

#[test]
fn info_reads_stl_welded() {
    let dir = scratch("stl");
    let sphere = generate::icosphere(1.0, 2).unwrap();
    let ascii = dir.join("sphere-ascii.stl");
    stl::write_file(&ascii, &sphere, stl::StlEncoding::Ascii).unwrap();
    let binary = dir.join("sphere-binary.stl");
    stl::write_file(&binary, &sphere, stl::StlEncoding::Binary).unwrap();
    // A CAD-style binary file whose header starts with "solid".
    let cad = dir.join("sphere-cad.stl");
    let mut bytes = std::fs::read(&binary).unwrap();
    bytes[..16].copy_from_slice(b"solid CAD export");
    std::fs::write(&cad, bytes).unwrap();
    for path in [ascii, binary, cad] {
        let json = info_json(&path);
        assert_eq!(json["format"], "stl");
        assert_eq!(json["mesh"], "triangle");
        assert_eq!(
            json["vertices"],
            sphere.vertex_count(),
            "{}",
            path.display()
        );
        assert_eq!(json["triangles"], sphere.triangle_count());
        assert_eq!(json["warnings"].as_array().unwrap().len(), 0);
    }
}
