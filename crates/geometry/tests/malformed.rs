//! Every file of the malformed corpus (`tests/malformed/`) goes through every reader's
//! byte-slice entry point inside `catch_unwind`: no reader may panic on any of them, and
//! the reader that the file's extension names must return an error.
//!
//! Corpus file names say what is broken: `<format>_<what>.<ext>`, e.g.
//! `off_truncated_faces.off`, `glb_json_chunk_too_long.glb`. `.ele` files are read against
//! a valid 0-based four-point `.node` file. Files named `gltf_animation_*` are valid meshes
//! (or have none) with broken animations or skins: the glTF animation reader must reject
//! them. Run with `--nocapture` to see every message.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use sinew_geometry::Error;
use sinew_geometry::io::{
    bvh, dmat, gltf, gltf_animation, gmsh, medit, mtx, obj, off, ply, stl, tetgen, tgf,
};

/// A reader under test: its name, and a call on the file's bytes that gives the error
/// message (or `None` when the reader accepted the input).
type Reader = (&'static str, fn(&[u8]) -> Option<String>);

fn err<T>(r: sinew_geometry::Result<T>) -> Option<String> {
    r.err().map(|e| e.to_string())
}

const VALID_NODES: &[u8] = b"4 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 0 1\n";

fn readers() -> Vec<Reader> {
    vec![
        ("off", |b| err(off::parse(b))),
        ("obj", |b| err(obj::parse(b))),
        ("medit", |b| err(medit::parse(b))),
        ("gmsh", |b| err(gmsh::parse(b))),
        ("tetgen_node", |b| err(tetgen::parse_node(b))),
        ("tetgen_ele", |b| {
            let nodes = tetgen::parse_node(VALID_NODES).expect("the valid .node parses");
            err(tetgen::parse_ele(b, &nodes))
        }),
        ("tetgen_pair", |b| err(tetgen::parse(b, b))),
        ("gltf", |b| {
            err(gltf::parse(b, &gltf::GltfReadOptions::default()))
        }),
        ("gltf_local", |b| {
            let options = gltf::GltfReadOptions {
                apply_node_transforms: false,
            };
            err(gltf::parse(b, &options))
        }),
        ("mtx", |b| err(mtx::parse(b))),
        ("dmat", |b| err(dmat::parse(b))),
        ("bvh", |b| {
            err(bvh::parse(b, &bvh::BvhReadOptions::default()))
        }),
        ("gltf_animation", |b| err(gltf_animation::parse(b))),
        ("tgf", |b| err(tgf::parse(b))),
        ("ply", |b| err(ply::parse(b))),
        ("stl", |b| err(stl::parse(b))),
        ("stl_tolerant", |b| {
            err(stl::parse_with(
                b,
                &stl::StlReadOptions {
                    weld_tolerance: 1e-3,
                },
            ))
        }),
    ]
}

/// The reader that must reject a file with this extension.
fn reader_for(extension: &str) -> Option<&'static str> {
    Some(match extension {
        "off" => "off",
        "obj" => "obj",
        "mesh" => "medit",
        "msh" => "gmsh",
        "node" => "tetgen_node",
        "ele" => "tetgen_ele",
        "gltf" | "glb" => "gltf",
        "mtx" => "mtx",
        "dmat" => "dmat",
        "bvh" => "bvh",
        "tgf" => "tgf",
        "ply" => "ply",
        "stl" => "stl",
        _ => return None,
    })
}

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/malformed")
}

fn corpus() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus_dir())
        .expect("tests/malformed exists")
        .map(|e| e.expect("readable directory entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

#[test]
fn no_reader_panics_and_the_matching_reader_rejects() {
    let files = corpus();
    assert!(
        files.len() >= 40,
        "the corpus has only {} files",
        files.len()
    );
    let mut failures = Vec::new();
    for path in &files {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or_default();
        let expected = if name.starts_with("gltf_animation_") {
            Some("gltf_animation")
        } else {
            reader_for(ext)
        };
        let Some(expected) = expected else {
            failures.push(format!("{name}: no reader for extension '{ext}'"));
            continue;
        };
        let bytes = std::fs::read(path).unwrap();
        for (reader, call) in readers() {
            match catch_unwind(AssertUnwindSafe(|| call(&bytes))) {
                Err(_) => failures.push(format!("{name}: reader {reader} PANICKED")),
                Ok(result) if reader == expected => match result {
                    Some(message) => println!("{name:45} {reader:12} Err: {message}"),
                    None => failures.push(format!("{name}: reader {reader} accepted it")),
                },
                Ok(_) => {}
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

fn read(name: &str) -> Vec<u8> {
    std::fs::read(corpus_dir().join(name)).unwrap()
}

/// Asserts that `error` is a binary parse error at byte `offset` whose message contains
/// `text`.
fn assert_binary_error(error: Error, offset: usize, text: &str) {
    match &error {
        Error::ParseBinary {
            offset: found,
            message,
            ..
        } if *found == offset && message.contains(text) => {}
        _ => panic!(
            "expected a binary parse error at byte {offset} containing {text:?}, got: {error}"
        ),
    }
}

/// Asserts that `error` is a parse error at `line` whose message contains `text`.
fn assert_parse_error(error: Error, line: usize, text: &str) {
    match &error {
        Error::Parse {
            line: found,
            message,
            ..
        } if *found == line && message.contains(text) => {}
        _ => panic!("expected a parse error at line {line} containing {text:?}, got: {error}"),
    }
}

#[test]
fn messages_name_the_line_and_the_culprit() {
    let off_err = |n| off::parse(&read(n)).unwrap_err();
    assert_parse_error(
        off_err("off_truncated_faces.off"),
        6,
        "file ends after 1 of 3 faces",
    );
    assert_parse_error(
        off_err("off_index_out_of_range.off"),
        6,
        "face 0 refers to vertex 900 but there are 3 vertices",
    );
    assert_parse_error(
        off_err("off_short_vertex.off"),
        4,
        "expected 3 coordinates for vertex 1, found 2",
    );
    assert_parse_error(off_err("off_non_utf8.off"), 4, "not UTF-8");
    assert_parse_error(off_err("off_nan.off"), 4, "finite");
    assert_parse_error(
        obj::parse(&read("obj_index_out_of_range.obj")).unwrap_err(),
        4,
        "refers to vertex 4 but there are 3 vertices",
    );
    assert_parse_error(
        medit::parse(&read("medit_index_out_of_range.mesh")).unwrap_err(),
        11,
        "tetrahedron 1 refers to vertex 5 but there are 4 vertices",
    );
    assert_parse_error(
        gmsh::parse(&read("gmsh_v22_missing_node.msh")).unwrap_err(),
        13,
        "node tag 9",
    );
    assert_binary_error(
        gmsh::parse(&read("gmsh_binary.msh")).unwrap_err(),
        47,
        "the node count",
    );
    let nodes = tetgen::parse_node(VALID_NODES).unwrap();
    assert_parse_error(
        tetgen::parse_ele(&read("tetgen_out_of_range.ele"), &nodes).unwrap_err(),
        2,
        "tetrahedron 0 refers to vertex 4 but there are 4 vertices",
    );
    assert_parse_error(
        tetgen::parse_node(&read("tetgen_non_consecutive.node")).unwrap_err(),
        4,
        "expected point number 2, found 3",
    );
    assert_parse_error(
        mtx::parse(&read("mtx_index_out_of_range.mtx")).unwrap_err(),
        3,
        "row 3",
    );
    assert_parse_error(
        dmat::parse(&read("dmat_non_numeric.dmat")).unwrap_err(),
        3,
        "'two'",
    );

    let glb = gltf::parse(&read("glb_json_chunk_too_long.glb"), &Default::default()).unwrap_err();
    assert!(
        matches!(glb, Error::ParseBinary { offset: 12, .. }),
        "expected a GLB error at byte 12, got: {glb}"
    );
    let gltf_err =
        gltf::parse(&read("gltf_index_out_of_range.gltf"), &Default::default()).unwrap_err();
    assert!(
        matches!(&gltf_err, Error::Gltf(m) if m.contains("mesh 0 primitive 0") && m.contains("7")),
        "{gltf_err}"
    );
}

#[test]
fn binary_gmsh_ply_and_stl_errors_name_the_place() {
    assert_binary_error(
        gmsh::parse(&read("gmsh_bin_endianness_marker.msh")).unwrap_err(),
        20,
        "endianness",
    );
    assert_binary_error(
        gmsh::parse(&read("gmsh_bin_huge_node_count.msh")).unwrap_err(),
        47,
        "do not fit",
    );
    assert!(
        gmsh::parse(&read("gmsh_bin_nan.msh"))
            .unwrap_err()
            .to_string()
            .contains("not finite")
    );
    assert!(
        gmsh::parse(&read("gmsh_bin_v41_missing_node.msh"))
            .unwrap_err()
            .to_string()
            .contains("node tag 5")
    );
    assert_parse_error(
        ply::parse(&read("ply_huge_vertex_count.ply")).unwrap_err(),
        3,
        "32-bit",
    );
    assert_parse_error(
        ply::parse(&read("ply_huge_count_u32.ply")).unwrap_err(),
        3,
        "more than the 0 bytes left",
    );
    assert_parse_error(
        ply::parse(&read("ply_index_out_of_range.ply")).unwrap_err(),
        13,
        "face 0 refers to vertex 3 but there are 3 vertices",
    );
    let nan = read("ply_nan_binary.ply");
    let body = nan.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_binary_error(ply::parse(&nan).unwrap_err(), body + 12, "not finite");
    assert_parse_error(
        stl::parse(&read("stl_binary_solid_header_wrong_size.stl")).unwrap_err(),
        1,
        "as binary STL the file's length does not match its triangle count",
    );
    assert_parse_error(
        stl::parse(&read("stl_ascii_four_vertices.stl")).unwrap_err(),
        7,
        "more than 3 vertices",
    );
}
