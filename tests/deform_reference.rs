//! Deformation on the decimated knight against libigl 2.6.3 (`$SINEW_TESTDATA/reference`):
//! k-harmonic fields and ARAP with the reference's handle set, plus the properties that
//! hold on any mesh (rigid motions, unmoved handles) on the same real model.

use sinew_testsupport::testdata;

use std::path::Path;

use sinew::geometry::glam::{DMat3, DVec3};
use sinew::geometry::{TriMesh, io};
use sinew::solver::deform::arap::{ArapDeformer, ArapEnergy, ArapOptions};
use sinew::solver::deform::harmonic::HarmonicDeformer;

struct Knight {
    mesh: TriMesh,
    handles: Vec<usize>,
    targets: Vec<DVec3>,
}

fn knight() -> Option<Knight> {
    let mesh_path = testdata::file("assets/mesh/decimated-knight.off")?;
    let handles_path = testdata::file("reference/knight_handles.txt")?;
    let mesh = io::read_tri_mesh(&mesh_path).unwrap();
    let text = std::fs::read_to_string(handles_path).unwrap();
    let mut handles = Vec::new();
    let mut targets = Vec::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<f64> = line
            .split_whitespace()
            .map(|f| f.parse().unwrap())
            .collect();
        assert_eq!(fields.len(), 4, "handle line {line:?}");
        handles.push(fields[0] as usize);
        targets.push(DVec3::new(fields[1], fields[2], fields[3]));
    }
    assert!(!handles.is_empty());
    Some(Knight {
        mesh,
        handles,
        targets,
    })
}

/// A libigl DMAT of vertex positions (n rows, 3 columns).
fn reference_positions(path: &Path) -> Vec<DVec3> {
    let m = io::dmat::read(path).unwrap();
    assert_eq!(m.cols(), 3);
    let d = m.data();
    (0..m.rows())
        .map(|i| DVec3::new(d[3 * i], d[3 * i + 1], d[3 * i + 2]))
        .collect()
}

fn max_difference(a: &[DVec3], b: &[DVec3]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| (*p - *q).abs().max_element())
        .fold(0.0, f64::max)
}

#[test]
fn k_harmonic_fields_match_libigl() {
    let Some(knight) = knight() else { return };
    for (k, file) in [
        (1, "reference/knight_harmonic_k1_deformed.dmat"),
        (2, "reference/knight_harmonic_k2_deformed.dmat"),
    ] {
        let Some(path) = testdata::file(file) else {
            return;
        };
        let expected = reference_positions(&path);
        let mut deformer = HarmonicDeformer::new(&knight.mesh, k, &knight.handles).unwrap();
        let mut out = vec![DVec3::ZERO; knight.mesh.vertex_count()];
        deformer.solve(&knight.targets, &mut out).unwrap();
        let error = max_difference(&out, &expected);
        println!("k = {k}: max |difference| to libigl = {error:.3e}");
        assert!(error <= 1e-8, "k = {k}: {error}");
    }
}

#[test]
fn arap_matches_libigl_after_1_and_10_iterations() {
    let Some(knight) = knight() else { return };
    let options = ArapOptions {
        energy: ArapEnergy::SpokesAndRims,
    };
    let mut arap = ArapDeformer::new(&knight.mesh, &knight.handles, &options).unwrap();
    for (iterations, file) in [
        (1, "reference/knight_arap_1iter.dmat"),
        (10, "reference/knight_arap_10iter.dmat"),
    ] {
        let Some(path) = testdata::file(file) else {
            return;
        };
        let expected = reference_positions(&path);
        let mut x = knight.mesh.positions().to_vec();
        let report = arap.solve(&knight.targets, iterations, &mut x).unwrap();
        let error = max_difference(&x, &expected);
        let reference_energy = arap.energy(&expected).unwrap();
        // E* of our result (the last entry) against E* of libigl's positions.
        let energy = *report.energies.last().unwrap();
        println!(
            "{iterations} iterations: max |difference| to libigl = {error:.3e}; energy {energy:.12e}, libigl's {reference_energy:.12e}"
        );
        if iterations == 1 {
            assert!(error <= 1e-6, "{iterations} iterations: {error}");
        } else {
            // libigl's arap_solve fits its rotations in single precision
            // (`fit_rotations(S, true, R)`, McAdams et al.'s float SVD); ours are double.
            // The float rounding (about 1e-7 per step, see the one-iteration figure) is
            // carried along by the slowly converging iterations and reaches about 1e-5
            // after ten. The deliberate difference must not cost energy: ours is no
            // higher than libigl's at the same iteration count.
            assert!(error <= 1e-4, "{iterations} iterations: {error}");
            assert!(
                energy <= reference_energy,
                "energy {energy} above libigl's {reference_energy}"
            );
        }
        for pair in report.energies.windows(2) {
            assert!(pair[1] <= pair[0] * (1.0 + 1e-12), "energy rose: {pair:?}");
        }
    }
}

/// Rigid motions of every handle give the same rigid motion of the whole mesh.
///
/// From the rest pose ARAP's local/global iterations converge linearly, at a rate set by
/// the mesh: on an icosphere (acute triangles) 200 iterations reach 1e-13; on the
/// decimated knight, whose thin parts and obtuse triangles slow the alternation down,
/// the spokes-and-rims energy falls monotonically towards the rigid motion's zero and
/// the rigid motion is a fixed point. (The plain spokes energy with the knight's
/// negative cotangent weights is not bounded below by zero, so there the rigid motion
/// is not its minimizer; see the module documentation of `deform::arap`.)
#[test]
fn arap_reproduces_rigid_motions_of_the_handles() {
    let Some(knight) = knight() else { return };
    let rotation = DMat3::from_axis_angle(DVec3::new(0.2, 1.0, -0.4).normalize(), 2.0);
    let shift = DVec3::new(0.5, -0.25, 1.0);
    let motion = |p: DVec3| rotation * p + shift;
    let moved = |mesh: &TriMesh, handles: &[usize]| -> (Vec<DVec3>, Vec<DVec3>) {
        (
            handles
                .iter()
                .map(|&h| motion(mesh.positions()[h]))
                .collect(),
            mesh.positions().iter().map(|p| motion(*p)).collect(),
        )
    };

    let sphere = sinew::geometry::generate::icosphere(1.0, 3).unwrap();
    let sphere_handles: Vec<usize> = (0..sphere.vertex_count()).step_by(40).collect();
    let (targets, expected) = moved(&sphere, &sphere_handles);
    for energy in [ArapEnergy::Spokes, ArapEnergy::SpokesAndRims] {
        let mut arap =
            ArapDeformer::new(&sphere, &sphere_handles, &ArapOptions { energy }).unwrap();
        let mut x = sphere.positions().to_vec();
        arap.solve(&targets, 200, &mut x).unwrap();
        let error = max_difference(&x, &expected);
        println!("sphere, {energy:?}: rigid motion reproduced to {error:.3e} from the rest pose");
        assert!(error <= 1e-8, "{energy:?}: {error}");
    }

    let (targets, expected) = moved(&knight.mesh, &knight.handles);
    let mut arap =
        ArapDeformer::new(&knight.mesh, &knight.handles, &ArapOptions::default()).unwrap();
    let mut y = expected.clone();
    arap.solve(&targets, 5, &mut y).unwrap();
    let error = max_difference(&y, &expected);
    println!("knight: rigid motion kept to {error:.3e} when started there");
    assert!(error <= 1e-10);
    let mut x = knight.mesh.positions().to_vec();
    let mut previous = f64::INFINITY;
    for round in 0..4 {
        let report = arap.solve(&targets, 50, &mut x).unwrap();
        let error = max_difference(&x, &expected);
        println!(
            "knight: after {} iterations from rest, distance to the rigid motion {error:.3e}, energy {:.3e}",
            50 * (round + 1),
            report.energies.last().unwrap()
        );
        assert!(error < previous);
        previous = error;
    }
}

#[test]
fn unmoved_handles_keep_the_rest_shape() {
    let Some(knight) = knight() else { return };
    let rest: Vec<DVec3> = knight
        .handles
        .iter()
        .map(|&h| knight.mesh.positions()[h])
        .collect();
    let mut arap =
        ArapDeformer::new(&knight.mesh, &knight.handles, &ArapOptions::default()).unwrap();
    let mut x = knight.mesh.positions().to_vec();
    let report = arap.solve(&rest, 5, &mut x).unwrap();
    assert!(max_difference(&x, knight.mesh.positions()) <= 1e-10);
    assert!(report.energies.iter().all(|e| e.abs() < 1e-12));
    for k in 1..=3 {
        let mut deformer = HarmonicDeformer::new(&knight.mesh, k, &knight.handles).unwrap();
        deformer.solve(&rest, &mut x).unwrap();
        assert!(max_difference(&x, knight.mesh.positions()) <= 1e-10);
    }
}
