//! `sinew info` lists every defect of a mesh as scanned, in its text and its `--json`
//! output: unreferenced vertices, duplicate vertices, degenerate and duplicate faces,
//! non-manifold edges and vertices, boundary loops with their sizes, components and
//! inconsistent orientation. The mesh is built here from a clean one (the shared bunny
//! when `SINEW_TESTDATA` is set, an icosphere otherwise).

// Index loops over several parallel arrays read like the expectations they check.
#![allow(clippy::needless_range_loop)]

use sinew_testsupport::testdata;

use std::path::PathBuf;
use std::process::Command;

use sinew::geometry::glam::DVec3;
use sinew::geometry::io;
use sinew::geometry::{TriMesh, generate};

fn sinew() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sinew"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sinew-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// What was put into the mesh, to check the report against.
struct Planted {
    unreferenced: Vec<u32>,
    duplicate_pair: [u32; 2],
    zero_area_face: usize,
    duplicate_face: (usize, usize),
    fin_edge: [u32; 2],
    bowtie: u32,
    flipped_face: usize,
    hole_face: [u32; 3],
}

/// The clean mesh twice (the second copy moved away), with defects planted in it.
fn scanned(base: &TriMesh) -> (TriMesh, Planted) {
    let n = base.vertex_count() as u32;
    let far = 4.0 * base.bounds().unwrap().diagonal();
    let mut positions = base.positions().to_vec();
    positions.extend(
        base.positions()
            .iter()
            .map(|p| *p + DVec3::new(far, 0.0, 0.0)),
    );
    let mut triangles: Vec<[u32; 3]> = base.triangles().to_vec();
    triangles.extend(base.triangles().iter().map(|t| t.map(|v| v + n)));
    // A hole: remove the second copy's first face.
    let hole_face = triangles.remove(base.triangle_count());
    // A flipped face in the first copy (far from the others).
    let flipped_face = base.triangle_count() / 2;
    triangles[flipped_face].swap(0, 1);
    // A duplicate face.
    let duplicate_face = (triangles.len(), 10);
    triangles.push(triangles[10]);
    // A zero-area face on an edge of face 20, to a new vertex at the edge's midpoint.
    let [a, b, _] = triangles[20];
    positions.push(0.5 * (positions[a as usize] + positions[b as usize]));
    let zero_area_face = triangles.len();
    triangles.push([a, b, positions.len() as u32 - 1]);
    // A fin on an edge of face 30.
    let [c, d, _] = triangles[30];
    positions.push(positions[c as usize] + DVec3::new(0.0, 0.0, 0.1 * far));
    triangles.push([c, d, positions.len() as u32 - 1]);
    // A bowtie: a lone triangle touching vertex e of face 40 at one point.
    let e = triangles[40][0];
    positions.push(positions[e as usize] + DVec3::new(0.0, 0.05 * far, 0.0));
    positions.push(positions[e as usize] + DVec3::new(0.05 * far, 0.05 * far, 0.0));
    let len = positions.len() as u32;
    triangles.push([e, len - 2, len - 1]);
    // A duplicate vertex: a copy of vertex 0's position, used by nothing... and one
    // coincident vertex that is used: the lone triangle's tip, copied.
    positions.push(positions[len as usize - 1]);
    let duplicate_pair = [len - 1, len];
    // Unreferenced vertices, far away and distinct.
    let mut unreferenced = vec![len];
    for k in 0..20 {
        unreferenced.push(positions.len() as u32);
        positions.push(DVec3::new(-far, k as f64, 0.0));
    }
    (
        TriMesh::new(positions, triangles).unwrap(),
        Planted {
            unreferenced,
            duplicate_pair,
            zero_area_face,
            duplicate_face,
            fin_edge: [c.min(d), c.max(d)],
            bowtie: e,
            flipped_face,
            hole_face,
        },
    )
}

#[test]
fn info_lists_every_defect_in_text_and_json() {
    let base = match testdata::file("assets/mesh/bunny.off") {
        Some(path) => io::off::read(&path).unwrap(),
        None => generate::icosphere(1.0, 3).unwrap(),
    };
    let (mesh, planted) = scanned(&base);
    let dir = scratch("info-defects");
    let path = dir.join("scanned.off");
    io::off::write_file(&path, &mesh).unwrap();
    let clean_path = dir.join("clean.off");
    io::off::write_file(&clean_path, &base).unwrap();
    let clean = info_json(&clean_path)["defects"].clone();

    let json = info_json(&path);
    let d = &json["defects"];
    assert_eq!(d["clean"], false);
    let count = |key: &str| d[key]["count"].as_u64().unwrap() as usize;
    let clean_count = |key: &str| clean[key]["count"].as_u64().unwrap() as usize;

    // Unreferenced vertices: count and indices.
    assert_eq!(
        count("unreferenced_vertices"),
        2 * clean_count("unreferenced_vertices") + planted.unreferenced.len()
    );
    let indices: Vec<u64> = d["unreferenced_vertices"]["indices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    for v in &planted.unreferenced {
        assert!(indices.contains(&(*v as u64)), "unreferenced vertex {v}");
    }
    // Duplicate vertices: the planted pair is a group (the two copies of the mesh are
    // apart, so nothing else coincides beyond what the clean mesh has).
    let groups = d["duplicate_vertices"]["groups"].as_array().unwrap();
    assert!(
        groups.iter().any(
            |g| g == &serde_json::json!([planted.duplicate_pair[0], planted.duplicate_pair[1]])
        )
    );
    // Degenerate faces.
    let degenerate = d["degenerate_faces"]["indices"].as_array().unwrap();
    assert!(degenerate.contains(&serde_json::json!(planted.zero_area_face)));
    // Duplicate faces.
    let pairs = d["duplicate_faces"]["pairs"].as_array().unwrap();
    assert!(pairs.contains(
        &serde_json::json!({"face": planted.duplicate_face.0, "first": planted.duplicate_face.1})
    ));
    // Non-manifold edges: the fin's edge, with its three faces.
    let edges = d["non_manifold_edges"]["edges"].as_array().unwrap();
    let fin = edges
        .iter()
        .find(|e| e["edge"] == serde_json::json!(planted.fin_edge))
        .expect("the fin's edge is listed");
    assert_eq!(fin["faces"].as_array().unwrap().len(), 3);
    // Non-manifold vertices: the bowtie.
    let vertices = d["non_manifold_vertices"]["indices"].as_array().unwrap();
    assert!(vertices.contains(&serde_json::json!(planted.bowtie)));
    // Boundary loops with sizes: the hole of three edges is among them.
    let sizes = d["boundary_loops"]["sizes"].as_array().unwrap();
    assert_eq!(sizes.len(), count("boundary_loops"));
    assert!(count("boundary_loops") > clean_count("boundary_loops"));
    let loops = d["boundary_loops"]["loops"].as_array().unwrap();
    let mut hole: Vec<u64> = planted.hole_face.iter().map(|&v| v as u64).collect();
    hole.sort_unstable();
    assert!(loops.iter().any(|l| {
        let mut l: Vec<u64> = l
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        l.sort_unstable();
        l == hole
    }));
    // Components: both copies (the fin, bowtie and zero-area face hang on the first).
    assert_eq!(count("components"), 2 * clean_count("components"));
    // Orientation: the flipped face's edges.
    assert_eq!(d["orientation"]["consistent"], false);
    let flipped = mesh.triangles()[planted.flipped_face];
    let inconsistent = d["orientation"]["inconsistent_edges"].as_array().unwrap();
    let [p, q, _] = flipped;
    assert!(inconsistent.contains(&serde_json::json!([p.min(q), p.max(q)])));
    // The warnings repeat them, one line per kind.
    let warnings: Vec<String> = json["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap().to_string())
        .collect();

    // Text output: every kind of defect, with counts and first indices.
    let out = sinew().arg("info").arg(&path).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for kind in [
        "unreferenced vertices",
        "duplicate vertices",
        "degenerate (zero-area) faces",
        "duplicate faces",
        "non-manifold edges",
        "non-manifold vertices",
        "boundary loops (holes), sizes",
        "connected components",
        "inconsistent orientation",
    ] {
        assert!(text.contains(kind), "text lacks {kind}:\n{text}");
        assert!(
            warnings.iter().any(|w| w.contains(kind)),
            "json warnings lack {kind}"
        );
    }
    assert!(text.contains(&format!(
        "warning: {} unreferenced vertices: ",
        count("unreferenced_vertices")
    )));
    assert!(text.contains(&format!("components: {}", count("components"))));
    assert!(text.contains("orientation: inconsistent"));
}

#[test]
fn info_on_a_clean_closed_mesh_reports_no_defect() {
    let dir = scratch("info-clean");
    let path = dir.join("sphere.off");
    io::off::write_file(&path, &generate::icosphere(1.0, 2).unwrap()).unwrap();
    let json = info_json(&path);
    assert_eq!(json["defects"]["clean"], true);
    assert_eq!(json["defects"]["components"]["count"], 1);
    assert_eq!(json["defects"]["boundary_loops"]["count"], 0);
    assert_eq!(json["warnings"].as_array().unwrap().len(), 0);
    let out = sinew().arg("info").arg(&path).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("validation: clean") && text.contains("components: 1"));
}

fn info_json(path: &std::path::Path) -> serde_json::Value {
    let out = sinew()
        .arg("info")
        .arg(path)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}
