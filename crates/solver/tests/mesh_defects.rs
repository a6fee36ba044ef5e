//! Meshes as scanned, through the deformers (Laplacian editing, ARAP, k-harmonic),
//! heat geodesics and heat weights, the skin-weight solvers (inverse distance, bone
//! heat) and cloth from a triangle mesh: unreferenced vertices, holes, duplicate (split)
//! vertices, zero-area faces, a non-manifold fin and several components, built in the
//! test from a clean mesh (the shared decimated knight when `SINEW_TESTDATA` is set, an
//! icosphere otherwise).
//!
//! Each case shows the old failure mode is gone (no error where a defined result is
//! documented, no NaN, no panic) and compares the result with an independent
//! expectation: the compacted mesh, the mesh without the defect, each component alone.

// Index loops over several parallel arrays read like the expectations they check.
#![allow(clippy::needless_range_loop)]

use sinew_testsupport::testdata;

use sinew_testsupport::scanned_mesh;

use scanned_mesh::{
    add_fin, add_zero_area, punch_holes, split_vertices, two_components, with_unreferenced,
};

use glam::DVec3;
use sinew_geometry::TriMesh;
use sinew_geometry::generate;
use sinew_solver::Error;
use sinew_solver::deform::arap::{ArapDeformer, ArapOptions};
use sinew_solver::deform::harmonic::HarmonicDeformer;
use sinew_solver::deform::heat::{HeatGeodesic, HeatWeightsOptions, heat_weights};
use sinew_solver::deform::laplacian::{
    HandleConstraints, LaplacianEditor, LaplacianOptions, LaplacianWeights,
};
use sinew_solver::rig::weights::{
    BoneHeatOptions, BoneSegment, bone_heat_weights, inverse_distance_weights,
};
use sinew_solver::sim::{
    ClothParams, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions, cloth_from_mesh,
};

/// The clean mesh every case starts from.
fn base() -> TriMesh {
    match testdata::file("assets/mesh/decimated-knight.off") {
        Some(path) => sinew_geometry::io::off::read(&path).unwrap(),
        None => generate::icosphere(1.0, 2).unwrap(),
    }
}

// ---------- running every deformer ----------

const DEFORMERS: [&str; 6] = [
    "laplacian-uniform",
    "laplacian-cotangent",
    "laplacian-soft",
    "arap",
    "harmonic",
    "biharmonic",
];

/// Runs deformer `name` on `mesh` with `handles` moved to `targets`.
fn deform(
    name: &str,
    mesh: &TriMesh,
    handles: &[usize],
    targets: &[DVec3],
) -> Result<Vec<DVec3>, Error> {
    deform_from(name, mesh, handles, targets, mesh.positions())
}

/// [`deform`] with ARAP's initial guess `initial`.
fn deform_from(
    name: &str,
    mesh: &TriMesh,
    handles: &[usize],
    targets: &[DVec3],
    initial: &[DVec3],
) -> Result<Vec<DVec3>, Error> {
    let mut out = initial.to_vec();
    match name {
        "laplacian-uniform" | "laplacian-cotangent" | "laplacian-soft" => {
            let options = LaplacianOptions {
                weights: if name == "laplacian-uniform" {
                    LaplacianWeights::Uniform
                } else {
                    LaplacianWeights::Cotangent
                },
                constraints: if name == "laplacian-soft" {
                    HandleConstraints::Soft { weight: 100.0 }
                } else {
                    HandleConstraints::Hard
                },
            };
            let mut editor = LaplacianEditor::new(mesh, handles, &options)?;
            editor.solve_rotation_aware(targets, 2, &mut out)?;
        }
        "arap" => {
            let mut arap = ArapDeformer::new(mesh, handles, &ArapOptions::default())?;
            arap.solve(targets, 8, &mut out)?;
        }
        "harmonic" | "biharmonic" => {
            let k = if name == "harmonic" { 1 } else { 2 };
            let mut h = HarmonicDeformer::new(mesh, k, handles)?;
            h.solve(targets, &mut out)?;
        }
        _ => unreachable!(),
    }
    assert!(
        out.iter().all(|p| p.is_finite()),
        "{name}: non-finite output"
    );
    Ok(out)
}

/// Handles spread over the mesh's referenced vertices, and targets that bend it.
fn handles_and_targets(mesh: &TriMesh, every: usize) -> (Vec<usize>, Vec<DVec3>) {
    let mut used = vec![false; mesh.vertex_count()];
    for t in mesh.triangles() {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let handles: Vec<usize> = (0..mesh.vertex_count())
        .filter(|&v| used[v])
        .step_by(every)
        .collect();
    let targets = handles
        .iter()
        .map(|&h| {
            let p = mesh.positions()[h];
            p + DVec3::new(0.0, 0.1 * p.x, 0.05 * p.z * p.z)
        })
        .collect();
    (handles, targets)
}

fn max_gap(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length())
        .fold(0.0, f64::max)
}

fn scale(mesh: &TriMesh) -> f64 {
    mesh.bounds().unwrap().diagonal()
}

// ---------- deformers ----------

#[test]
fn deformers_hold_unreferenced_vertices_and_match_the_compacted_mesh() {
    let compact = base();
    let (padded, new_index, loose) = with_unreferenced(&compact, 60);
    let (handles, targets) = handles_and_targets(&compact, 17);
    let padded_handles: Vec<usize> = handles.iter().map(|&h| new_index[h]).collect();
    for name in DEFORMERS {
        // Before: Unconstrained (every unreferenced vertex was a component of its own).
        let x = deform(name, &padded, &padded_handles, &targets).unwrap();
        let y = deform(name, &compact, &handles, &targets).unwrap();
        for &v in &loose {
            assert_eq!(
                x[v],
                padded.positions()[v],
                "{name}: unreferenced vertex {v} moved"
            );
        }
        let mapped: Vec<DVec3> = new_index.iter().map(|&i| x[i]).collect();
        let gap = max_gap(&mapped, &y);
        assert!(gap <= 1e-8 * scale(&compact), "{name}: {gap}");
    }
}

#[test]
fn deformers_on_a_mesh_with_holes_and_split_vertices() {
    let (holed, _) = punch_holes(&base(), 5);
    let (split, pairs) = split_vertices(&holed, 4);
    for mesh in [&holed, &split] {
        let (handles, targets) = handles_and_targets(mesh, 13);
        let shift = DVec3::new(0.3, -0.2, 0.7);
        let moved: Vec<DVec3> = handles
            .iter()
            .map(|&h| mesh.positions()[h] + shift)
            .collect();
        for name in DEFORMERS {
            deform(name, mesh, &handles, &targets).unwrap();
            // Independent expectation: translating every handle translates the mesh (for
            // ARAP: the translated rest shape is a fixed point of its iteration).
            let expected: Vec<DVec3> = mesh.positions().iter().map(|p| *p + shift).collect();
            let x = deform_from(name, mesh, &handles, &moved, &expected).unwrap();
            let gap = max_gap(&x, &expected);
            assert!(gap <= 1e-8 * scale(mesh), "{name}: {gap}");
        }
    }
    // Split vertices are separate vertices: a handle on one copy only moves that side.
    let (a, b) = pairs[0];
    let mut handles: Vec<usize> = handles_and_targets(&split, 13).0;
    handles.retain(|&h| h != a && h != b);
    handles.push(a);
    let mut targets: Vec<DVec3> = handles.iter().map(|&h| split.positions()[h]).collect();
    *targets.last_mut().unwrap() += DVec3::new(0.0, 0.0, 0.05 * scale(&split));
    for name in DEFORMERS {
        let x = deform(name, &split, &handles, &targets).unwrap();
        if name != "laplacian-soft" {
            assert_eq!(x[a], *targets.last().unwrap(), "{name}");
        }
        assert!(x[a] != x[b], "{name}: the copies stayed together");
    }
}

#[test]
fn zero_area_faces_change_no_cotangent_deformer() {
    let clean = base();
    let (with_zero, added) = add_zero_area(&clean, 4);
    // The mesh without the zero-area faces, same vertices (the midpoints unreferenced).
    let without = TriMesh::new(with_zero.positions().to_vec(), clean.triangles().to_vec()).unwrap();
    let (handles, targets) = handles_and_targets(&clean, 11);
    for name in DEFORMERS {
        // Before: the midpoints (on degenerate faces only) were unconstrained.
        let x = deform(name, &with_zero, &handles, &targets).unwrap();
        if name == "laplacian-uniform" {
            continue; // the graph Laplacian counts the faces' edges by design
        }
        let y = deform(name, &without, &handles, &targets).unwrap();
        let gap = max_gap(&x, &y);
        assert!(gap <= 1e-9 * scale(&clean), "{name}: {gap}");
        for &t in &added {
            let m = with_zero.triangles()[t][2] as usize;
            assert_eq!(
                x[m],
                with_zero.positions()[m],
                "{name}: a loose vertex moved"
            );
        }
    }
}

#[test]
fn a_non_manifold_fin_deforms_with_finite_results() {
    let (mesh, _) = add_fin(&base());
    let (handles, targets) = handles_and_targets(&mesh, 9);
    let shift = DVec3::new(-0.1, 0.4, 0.2);
    let moved: Vec<DVec3> = handles
        .iter()
        .map(|&h| mesh.positions()[h] + shift)
        .collect();
    let expected: Vec<DVec3> = mesh.positions().iter().map(|p| *p + shift).collect();
    for name in DEFORMERS {
        deform(name, &mesh, &handles, &targets).unwrap();
        let x = deform_from(name, &mesh, &handles, &moved, &expected).unwrap();
        assert!(max_gap(&x, &expected) <= 1e-8 * scale(&mesh), "{name}");
    }
}

#[test]
fn components_each_with_a_handle_match_each_alone_and_one_without_is_an_error() {
    let first = base();
    let shift = DVec3::new(3.0 * scale(&first), 0.0, 0.0);
    let (both, second) = two_components(&first, shift);
    let n = first.vertex_count();
    let (h1, t1) = handles_and_targets(&first, 15);
    let (h2, t2) = handles_and_targets(&second, 21);
    let mut handles = h1.clone();
    handles.extend(h2.iter().map(|&h| h + n));
    let mut targets = t1.clone();
    targets.extend_from_slice(&t2);
    for name in DEFORMERS {
        let x = deform(name, &both, &handles, &targets).unwrap();
        let a = deform(name, &first, &h1, &t1).unwrap();
        let b = deform(name, &second, &h2, &t2).unwrap();
        assert!(
            max_gap(&x[..n], &a) <= 1e-8 * scale(&first),
            "{name}: first"
        );
        assert!(
            max_gap(&x[n..], &b) <= 1e-8 * scale(&first),
            "{name}: second"
        );
        // Handles on the first component only: the second is named.
        match deform(name, &both, &h1, &t1) {
            Err(Error::Unconstrained { vertex }) => assert_eq!(vertex, n, "{name}"),
            other => panic!(
                "{name}: expected Unconstrained, got {:?}",
                other.map(|_| ())
            ),
        }
    }
}

// ---------- heat geodesics ----------

fn geodesic(mesh: &TriMesh, sources: &[usize]) -> Vec<f64> {
    let mut heat = HeatGeodesic::new(mesh, None).unwrap();
    let mut d = vec![0.0; mesh.vertex_count()];
    heat.distance(sources, &mut d).unwrap();
    assert!(d.iter().all(|x| !x.is_nan()), "NaN distance");
    d
}

#[test]
fn geodesics_on_defective_meshes() {
    let clean = base();
    let time = Some(operators_mean_edge(&clean).powi(2));
    // Unreferenced vertices: +infinity there; the rest equals the compacted mesh's.
    let (padded, new_index, loose) = with_unreferenced(&clean, 60);
    let mut heat = HeatGeodesic::new(&padded, time).unwrap();
    let mut d = vec![0.0; padded.vertex_count()];
    heat.distance(&[new_index[3]], &mut d).unwrap();
    let mut heat_c = HeatGeodesic::new(&clean, time).unwrap();
    let mut dc = vec![0.0; clean.vertex_count()];
    heat_c.distance(&[3], &mut dc).unwrap();
    for &v in &loose {
        assert_eq!(d[v], f64::INFINITY);
    }
    for (v, &i) in new_index.iter().enumerate() {
        assert!((d[i] - dc[v]).abs() <= 1e-9 * scale(&clean), "vertex {v}");
    }
    // Holes and split vertices: finite everywhere, zero at the source.
    let (holed, _) = punch_holes(&clean, 5);
    let (split, _) = split_vertices(&holed, 4);
    for mesh in [&holed, &split] {
        let d = geodesic(mesh, &[0]);
        assert_eq!(d[0], 0.0);
        assert!(d.iter().all(|x| x.is_finite() && *x >= -1e-6 * scale(mesh)));
    }
    // Zero-area faces: the original vertices get what they get without the faces.
    let (with_zero, added) = add_zero_area(&clean, 4);
    let without = TriMesh::new(with_zero.positions().to_vec(), clean.triangles().to_vec()).unwrap();
    let mut hz = HeatGeodesic::new(&with_zero, time).unwrap();
    let mut hw = HeatGeodesic::new(&without, time).unwrap();
    let (mut dz, mut dw) = (
        vec![0.0; with_zero.vertex_count()],
        vec![0.0; without.vertex_count()],
    );
    hz.distance(&[5], &mut dz).unwrap();
    hw.distance(&[5], &mut dw).unwrap();
    for v in 0..clean.vertex_count() {
        assert!((dz[v] - dw[v]).abs() <= 1e-9 * scale(&clean), "vertex {v}");
    }
    // A midpoint (on zero-area faces only) is its nearest active vertex's distance plus
    // the edge to it: finite.
    for &t in &added {
        let [a, b, m] = with_zero.triangles()[t].map(|v| v as usize);
        let p = with_zero.positions();
        let via = [
            dz[a] + (p[m] - p[a]).length(),
            dz[b] + (p[m] - p[b]).length(),
        ];
        assert!(
            via.iter()
                .any(|x| (dz[m] - x).abs() <= 1e-12 * scale(&clean))
        );
        assert_eq!(dw[m], f64::INFINITY);
    }
    // A fin: finite.
    let (fin, _) = add_fin(&clean);
    assert!(geodesic(&fin, &[0]).iter().all(|x| x.is_finite()));
    // Two components: +infinity on the one without a source; with a source on each,
    // each component gets what it gets alone.
    let (both, second) = two_components(&clean, DVec3::new(0.0, 5.0 * scale(&clean), 0.0));
    let n = clean.vertex_count();
    let d = geodesic(&both, &[2]);
    assert!(d[n..].iter().all(|&x| x == f64::INFINITY));
    let mut hb = HeatGeodesic::new(&both, time).unwrap();
    let mut db = vec![0.0; 2 * n];
    hb.distance(&[2, n + 7], &mut db).unwrap();
    let mut h2 = HeatGeodesic::new(&second, time).unwrap();
    let mut d2 = vec![0.0; n];
    h2.distance(&[7], &mut d2).unwrap();
    let d1 = dc_at(&clean, time, 2);
    for v in 0..n {
        assert!((db[v] - d1[v]).abs() <= 1e-9 * scale(&clean));
        assert!((db[n + v] - d2[v]).abs() <= 1e-9 * scale(&clean));
    }
}

fn operators_mean_edge(mesh: &TriMesh) -> f64 {
    sinew_geometry::operators::mean_edge_length(mesh).unwrap()
}

fn dc_at(mesh: &TriMesh, time: Option<f64>, source: usize) -> Vec<f64> {
    let mut heat = HeatGeodesic::new(mesh, time).unwrap();
    let mut d = vec![0.0; mesh.vertex_count()];
    heat.distance(&[source], &mut d).unwrap();
    d
}

// ---------- heat weights ----------

fn check_partition(w: &sinew_solver::deform::heat::HandleWeights) {
    for v in 0..w.vertex_count() {
        let row = w.vertex(v).unwrap();
        assert!(row.iter().all(|x| x.is_finite() && *x >= 0.0), "vertex {v}");
        assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-9, "vertex {v}");
    }
}

#[test]
fn heat_weights_on_defective_meshes() {
    let clean = base();
    let options = HeatWeightsOptions::default();
    let sets = |mesh: &TriMesh, map: &dyn Fn(usize) -> usize| -> Vec<Vec<usize>> {
        let n = mesh.vertex_count();
        vec![vec![map(0), map(1)], vec![map(n / 2)], vec![map(n - 1)]]
    };
    // Unreferenced vertices: no handle can reach them, so they have no weights: a
    // typed error naming the first one (documented), never NaN. Compacted, the mesh
    // solves.
    let (padded, new_index, loose) = with_unreferenced(&clean, 40);
    let padded_sets = sets(&clean, &|v| new_index[v]);
    match heat_weights(&padded, &padded_sets, &options) {
        Err(Error::Unconstrained { vertex }) => assert_eq!(vertex, loose[0]),
        other => panic!("expected Unconstrained, got {:?}", other.map(|_| ())),
    }
    check_partition(&heat_weights(&clean, &sets(&clean, &|v| v), &options).unwrap());
    // Holes, split vertices, zero-area faces, a fin: partitions of unity, no NaN.
    let (holed, _) = punch_holes(&clean, 5);
    let (split, _) = split_vertices(&holed, 4);
    let (with_zero, _) = add_zero_area(&clean, 4);
    let (fin, _) = add_fin(&clean);
    for mesh in [&holed, &split, &with_zero, &fin] {
        check_partition(
            &heat_weights(
                mesh,
                &sets(mesh, &|v| v.min(clean.vertex_count() - 1)),
                &options,
            )
            .unwrap(),
        );
    }
    // Zero-area faces: the original vertices get what they get without the faces (the
    // clean mesh: the midpoints come after its vertices).
    let s = sets(&clean, &|v| v);
    let wz = heat_weights(&with_zero, &s, &options).unwrap();
    let ww = heat_weights(&clean, &s, &options).unwrap();
    for v in 0..clean.vertex_count() {
        for k in 0..3 {
            assert!((wz.vertex(v).unwrap()[k] - ww.vertex(v).unwrap()[k]).abs() < 1e-8);
        }
    }
    // Two components: handles on both equal each alone; on one only, the other is named.
    let (both, _) = two_components(&clean, DVec3::new(4.0 * scale(&clean), 0.0, 0.0));
    let n = clean.vertex_count();
    let harmonic = HeatWeightsOptions {
        strength: 0.0,
        ..options
    };
    let two_sets = vec![vec![0, n], vec![n / 2, n + n / 2]];
    let w = heat_weights(&both, &two_sets, &harmonic).unwrap();
    let alone = heat_weights(&clean, &[vec![0], vec![n / 2]], &harmonic).unwrap();
    for v in 0..n {
        for k in 0..2 {
            assert!((w.vertex(v).unwrap()[k] - alone.vertex(v).unwrap()[k]).abs() < 1e-8);
            assert!((w.vertex(n + v).unwrap()[k] - alone.vertex(v).unwrap()[k]).abs() < 1e-8);
        }
    }
    match heat_weights(&both, &[vec![0], vec![n / 2]], &options) {
        Err(Error::Unconstrained { vertex }) => assert!(vertex >= n),
        other => panic!("expected Unconstrained, got {:?}", other.map(|_| ())),
    }
}

// ---------- skin weights ----------

/// Two bones through the mesh's bounding box, along its longest axis.
fn bones_of(mesh: &TriMesh) -> Vec<BoneSegment> {
    let b = mesh.bounds().unwrap();
    let (lo, hi, c) = (b.min, b.max, b.center());
    let axis = if (hi - lo).x >= (hi - lo).y.max((hi - lo).z) {
        DVec3::X
    } else if (hi - lo).y >= (hi - lo).z {
        DVec3::Y
    } else {
        DVec3::Z
    };
    let half = 0.3 * (hi - lo).dot(axis);
    vec![
        BoneSegment {
            head: c - half * axis,
            tail: c,
        },
        BoneSegment {
            head: c,
            tail: c + half * axis,
        },
    ]
}

fn dense(w: &sinew_solver::rig::SkinWeights) -> Vec<Vec<f64>> {
    (0..w.vertex_count())
        .map(|v| {
            let mut row = vec![0.0; w.bone_count()];
            let (bones, weights) = w.vertex(v).unwrap();
            for (&b, &x) in bones.iter().zip(weights) {
                row[b as usize] += x;
            }
            assert!(row.iter().all(|x| x.is_finite() && *x >= 0.0), "vertex {v}");
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-6, "vertex {v}");
            row
        })
        .collect()
}

#[test]
fn skin_weights_on_defective_meshes() {
    let clean = base();
    let bones = bones_of(&clean);
    let options = BoneHeatOptions::default();
    // Unreferenced vertices: before, bone heat failed (a zero row: not positive
    // definite, or an unconstrained part); now the nearest bone, the rest as compacted.
    let (padded, new_index, loose) = with_unreferenced(&clean, 40);
    let (wp, report) = bone_heat_weights(&padded, &bones, &options).unwrap();
    let (wc, report_c) = bone_heat_weights(&clean, &bones, &options).unwrap();
    assert_eq!(report.unheated, report_c.unheated);
    let (dp, dc) = (dense(&wp), dense(&wc));
    for (v, &i) in new_index.iter().enumerate() {
        for b in 0..2 {
            assert!((dp[i][b] - dc[v][b]).abs() < 1e-7, "vertex {v}");
        }
    }
    // Unreferenced vertices: the nearest bone, bones within 1% of it sharing equally.
    for &v in &loose {
        let p = padded.positions()[v];
        let d = [bones[0].distance(p), bones[1].distance(p)];
        let near = d[0].min(d[1]);
        let ties: Vec<usize> = (0..2).filter(|&b| d[b] <= 1.01 * near).collect();
        for b in 0..2 {
            let expected = if ties.contains(&b) {
                1.0 / ties.len() as f64
            } else {
                0.0
            };
            assert_eq!(dp[v][b], expected, "unreferenced vertex {v}");
        }
    }
    // Inverse distance works per position: unreferenced vertices included.
    let idw = inverse_distance_weights(padded.positions(), &bones, &Default::default()).unwrap();
    let idw_c = inverse_distance_weights(clean.positions(), &bones, &Default::default()).unwrap();
    let (di, dic) = (dense(&idw), dense(&idw_c));
    for (v, &i) in new_index.iter().enumerate() {
        assert_eq!(di[i], dic[v]);
    }
    // Holes, split vertices, zero-area faces, a fin: partitions of unity, no NaN.
    let (holed, _) = punch_holes(&clean, 5);
    let (split, _) = split_vertices(&holed, 4);
    let (with_zero, added) = add_zero_area(&clean, 4);
    let (fin, _) = add_fin(&clean);
    for mesh in [&holed, &split, &with_zero, &fin] {
        dense(&bone_heat_weights(mesh, &bones, &options).unwrap().0);
        dense(&inverse_distance_weights(mesh.positions(), &bones, &Default::default()).unwrap());
    }
    // Zero-area faces: the original vertices get what they get without the faces.
    let without = TriMesh::new(with_zero.positions().to_vec(), clean.triangles().to_vec()).unwrap();
    let dz = dense(&bone_heat_weights(&with_zero, &bones, &options).unwrap().0);
    let dw = dense(&bone_heat_weights(&without, &bones, &options).unwrap().0);
    for v in 0..with_zero.vertex_count() {
        for b in 0..2 {
            assert!((dz[v][b] - dw[v][b]).abs() < 1e-9, "vertex {v}");
        }
    }
    assert!(!added.is_empty());
    // Two components with bones in each: each as alone. (Without the visibility test:
    // with it, a vertex that sees none of its own bones is heated by the nearest bone
    // it sees, which may be in the other component, as the method defines.)
    let options = BoneHeatOptions {
        visibility: false,
        ..options
    };
    let dc = dense(&bone_heat_weights(&clean, &bones, &options).unwrap().0);
    let shift = DVec3::new(0.0, 0.0, 5.0 * scale(&clean));
    let (both, second) = two_components(&clean, shift);
    let mut all_bones = bones.clone();
    all_bones.extend(bones.iter().map(|b| BoneSegment {
        head: b.head + shift,
        tail: b.tail + shift,
    }));
    let db = dense(&bone_heat_weights(&both, &all_bones, &options).unwrap().0);
    let d2 = dense(
        &bone_heat_weights(&second, &bones_of(&second), &options)
            .unwrap()
            .0,
    );
    let n = clean.vertex_count();
    for v in 0..n {
        for b in 0..2 {
            assert!(
                (db[v][b] - dc[v][b]).abs() < 1e-7,
                "first, vertex {v}: {:?} vs {:?}",
                db[v],
                dc[v]
            );
            assert!(
                (db[n + v][2 + b] - d2[v][b]).abs() < 1e-7,
                "second, vertex {v}"
            );
        }
    }
}

// ---------- cloth ----------

/// Springs as sorted (ends, rest length) pairs.
fn springs_of(system: &sinew_solver::sim::MassSpringSystem) -> Vec<([u32; 2], f64)> {
    let mut s: Vec<([u32; 2], f64)> = system
        .springs
        .ends
        .iter()
        .zip(&system.springs.rest)
        .map(|(&e, &r)| (e, r))
        .collect();
    s.sort_by_key(|a| a.0);
    s
}

/// A few steps of every integrator: finite, pinned particles unmoved.
fn simulate(mesh: &TriMesh, system: &sinew_solver::sim::MassSpringSystem) {
    for integrator in MassSpringIntegrator::ALL {
        let params = ClothParams {
            stretch: 50.0,
            shear: 5.0,
            bend: 0.5,
            damping: 0.1,
            mass: 0.1,
        };
        let mut s = cloth_from_mesh(mesh, &params).unwrap();
        assert_eq!(s.len(), system.len());
        let pinned: Vec<usize> = (0..s.len()).filter(|&i| s.particles.is_pinned(i)).collect();
        let settings = MassSpringStepOptions {
            dt: 1.0 / 240.0,
            ..MassSpringStepOptions::default()
        };
        let mut sim = MassSpringSimulation::new(s, integrator, settings).unwrap();
        for _ in 0..3 {
            sim.step().unwrap();
        }
        s = sim.system;
        assert!(
            s.particles.pos.iter().all(|p| p.is_finite()),
            "{integrator:?}"
        );
        for &i in &pinned {
            assert_eq!(s.particles.pos[i], mesh.positions()[i], "{integrator:?}");
        }
    }
}

#[test]
fn cloth_from_defective_meshes() {
    let clean = base();
    let params = ClothParams::default();
    let clean_cloth = cloth_from_mesh(&clean, &params).unwrap();
    // Unreferenced vertices: pinned particles without springs; the springs are the
    // compacted mesh's.
    let (padded, new_index, loose) = with_unreferenced(&clean, 40);
    let cloth = cloth_from_mesh(&padded, &params).unwrap();
    for &v in &loose {
        assert!(cloth.particles.is_pinned(v));
    }
    let mapped: Vec<([u32; 2], f64)> = {
        let mut m: Vec<_> = springs_of(&clean_cloth)
            .into_iter()
            .map(|([a, b], r)| {
                (
                    [new_index[a as usize] as u32, new_index[b as usize] as u32],
                    r,
                )
            })
            .collect();
        m.sort_by_key(|a| a.0);
        m
    };
    assert_eq!(springs_of(&cloth), mapped);
    simulate(&padded, &cloth);
    // Zero-area faces: before, a zero-length spring or a needle; now the springs of the
    // mesh without them, and the midpoints pinned.
    let (with_zero, added) = add_zero_area(&clean, 4);
    let without = TriMesh::new(with_zero.positions().to_vec(), clean.triangles().to_vec()).unwrap();
    let cz = cloth_from_mesh(&with_zero, &params).unwrap();
    assert_eq!(
        springs_of(&cz),
        springs_of(&cloth_from_mesh(&without, &params).unwrap())
    );
    for &t in &added {
        assert!(cz.particles.is_pinned(with_zero.triangles()[t][2] as usize));
    }
    assert!(cz.springs.rest.iter().all(|&r| r > 0.0));
    simulate(&with_zero, &cz);
    // A zero-area face with coincident vertices: zero-length edges make no spring.
    let mut positions = clean.positions().to_vec();
    positions.push(positions[0]);
    let mut triangles = clean.triangles().to_vec();
    let [a, b, _] = *clean.triangles().iter().find(|t| t.contains(&0)).unwrap();
    let (a, b) = if a == 0 { (a, b) } else { (b, a) };
    triangles.push([a, b, positions.len() as u32 - 1]);
    let coincident = TriMesh::new(positions, triangles).unwrap();
    let cc = cloth_from_mesh(&coincident, &params).unwrap();
    assert_eq!(cc.springs.ends.len(), clean_cloth.springs.ends.len());
    simulate(&coincident, &cc);
    // Holes: no bending spring across a hole, springs otherwise as before.
    let (holed, removed) = punch_holes(&clean, 5);
    let ch = cloth_from_mesh(&holed, &params).unwrap();
    assert_eq!(
        clean_cloth.springs.ends.len() - ch.springs.ends.len(),
        3 * removed.len(),
        "each hole loses its three bending springs"
    );
    simulate(&holed, &ch);
    // Split vertices: separate particles, a seam that can open.
    let (split, pairs) = split_vertices(&holed, 4);
    let cs = cloth_from_mesh(&split, &params).unwrap();
    for &(a, b) in &pairs {
        assert!(
            !cs.springs
                .ends
                .contains(&[a.min(b) as u32, a.max(b) as u32])
        );
    }
    simulate(&split, &cs);
    // A fin: its edge is one structural spring, with no bending spring across it.
    let (fin, edge) = add_fin(&clean);
    let cf = cloth_from_mesh(&fin, &params).unwrap();
    assert_eq!(cf.springs.ends.iter().filter(|&&e| e == edge).count(), 1);
    simulate(&fin, &cf);
    // Two components: the union of both sets of springs.
    let (both, _) = two_components(&clean, DVec3::new(3.0 * scale(&clean), 0.0, 0.0));
    let cb = cloth_from_mesh(&both, &params).unwrap();
    assert_eq!(cb.springs.ends.len(), 2 * clean_cloth.springs.ends.len());
    simulate(&both, &cb);
}

/// A mesh with no triangle at all: every vertex is loose. The deformers hold them all
/// (or refuse with a typed error), never panic.
#[test]
fn a_mesh_of_unreferenced_vertices_only() {
    let mesh = TriMesh::new(vec![DVec3::ZERO, DVec3::X, DVec3::Y], Vec::new()).unwrap();
    for name in DEFORMERS {
        let x = deform(name, &mesh, &[], &[]).unwrap();
        assert_eq!(x, mesh.positions(), "{name}");
        let x = deform(name, &mesh, &[1], &[DVec3::Z]).unwrap();
        assert_eq!(x[1], DVec3::Z, "{name}");
        assert_eq!(x[0], DVec3::ZERO, "{name}");
    }
    assert!(HeatGeodesic::new(&mesh, None).is_err());
    let cloth = cloth_from_mesh(&mesh, &ClothParams::default()).unwrap();
    assert!((0..3).all(|i| cloth.particles.is_pinned(i)));
}

// ---------- mean value cage ----------

/// A defective cage is refused with a typed error naming the defect (the cage must be a
/// closed, consistently oriented, non-degenerate surface, every vertex used); the points
/// it deforms may be any mesh's vertices, defects included (they are only points).
#[test]
fn mean_value_cage_on_defective_meshes() {
    use sinew_solver::deform::cage::MeanValueCage;
    let cage = generate::icosphere(1.0, 1).unwrap();
    let points_of = |m: &TriMesh| -> Vec<DVec3> {
        let s = 0.5 / m.bounds().unwrap().diagonal();
        let c = m.bounds().unwrap().center();
        m.positions().iter().map(|p| (*p - c) * s).collect()
    };
    let message = |m: &TriMesh| match MeanValueCage::new(m, &[DVec3::ZERO]) {
        Err(Error::InvalidParameter {
            name: "cage",
            message,
        }) => message,
        other => panic!("expected a cage error, got {:?}", other.map(|_| ())),
    };
    let (holed, removed) = punch_holes(&cage, 1);
    let [a, b, _] = cage.triangles()[removed[0]];
    let text = message(&holed);
    assert!(text.contains("no oppositely oriented twin"), "{text}");
    assert!(text.contains(&a.to_string()) || text.contains(&b.to_string()));
    let (padded, _, loose) = with_unreferenced(&cage, 3);
    assert!(message(&padded).contains(&format!("vertex {}", loose[0])));
    let (zero, added) = add_zero_area(&cage, 1);
    assert!(message(&zero).contains(&format!("triangle {} is degenerate", added[0])));
    let (fin, _) = add_fin(&cage);
    assert!(message(&fin).contains("edge"));
    let (split, _) = split_vertices(&cage, 1);
    assert!(message(&split).contains("edge"));
    // Points from defective meshes (unreferenced, duplicate, zero-area, fin vertices):
    // finite, and the rest cage reproduces them.
    let clean = base();
    let (p1, _, _) = with_unreferenced(&clean, 20);
    let (p2, _) = add_zero_area(&clean, 3);
    let (p3, _) = add_fin(&clean);
    let (p4, _) = split_vertices(&clean, 3);
    for mesh in [&p1, &p2, &p3, &p4] {
        let points = points_of(mesh);
        let mvc = MeanValueCage::new(&cage, &points).unwrap();
        let mut out = vec![DVec3::ZERO; points.len()];
        mvc.deform(cage.positions(), &mut out).unwrap();
        assert!(mvc.weights().iter().all(|w| w.is_finite()));
        for (o, p) in out.iter().zip(&points) {
            assert!((*o - *p).length() < 1e-9, "{o} vs {p}");
        }
    }
}
