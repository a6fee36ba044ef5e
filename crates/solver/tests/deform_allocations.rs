//! Per-frame calls of the deformers allocate nothing once they have run once: the
//! k-harmonic and Laplacian solves, the affine drag, ARAP iterations (energies into a
//! kept report), heat-method distances and cage deformation.

use sinew_testsupport::allocations;
sinew_testsupport::count_allocations!();

use allocations::allocations_during;
use glam::{DAffine3, DVec3};
use sinew_geometry::generate;
use sinew_solver::deform::arap::{ArapDeformer, ArapOptions, ArapReport};
use sinew_solver::deform::cage::MeanValueCage;
use sinew_solver::deform::harmonic::HarmonicDeformer;
use sinew_solver::deform::heat::HeatGeodesic;
use sinew_solver::deform::laplacian::{LaplacianEditor, LaplacianOptions};

#[test]
fn deformer_frames_do_not_allocate() {
    let mesh = generate::icosphere(1.0, 3).unwrap();
    let n = mesh.vertex_count();
    let handles: Vec<usize> = (0..n)
        .filter(|&i| mesh.positions()[i].y.abs() > 0.9)
        .collect();
    let rest: Vec<DVec3> = handles.iter().map(|&h| mesh.positions()[h]).collect();
    let moved: Vec<DVec3> = rest
        .iter()
        .map(|p| *p + DVec3::new(0.1, 0.2, 0.0))
        .collect();
    let mut out = vec![DVec3::ZERO; n];

    let mut harmonic = HarmonicDeformer::new(&mesh, 2, &handles).unwrap();
    harmonic.solve(&moved, &mut out).unwrap();
    assert_eq!(
        allocations_during(|| harmonic.solve(&moved, &mut out).unwrap()),
        0
    );

    let mut editor = LaplacianEditor::new(&mesh, &handles, &LaplacianOptions::default()).unwrap();
    editor.solve_rotation_aware(&moved, 2, &mut out).unwrap();
    assert_eq!(
        allocations_during(|| editor.solve(&moved, &mut out).unwrap()),
        0
    );
    assert_eq!(
        allocations_during(|| editor.solve_rotation_aware(&moved, 2, &mut out).unwrap()),
        0
    );
    let group: Vec<usize> = (0..handles.len())
        .filter(|&k| mesh.positions()[handles[k]].y > 0.0)
        .collect();
    let drag = editor.affine_drag(&group, &rest).unwrap();
    let transform = DAffine3::from_translation(DVec3::new(0.0, 0.3, 0.0));
    assert_eq!(
        allocations_during(|| drag.apply(&transform, &mut out).unwrap()),
        0
    );

    // ARAP runs its local steps on rayon's pool; this counts the calling thread.
    let mut arap = ArapDeformer::new(&mesh, &handles, &ArapOptions::default()).unwrap();
    let mut x = mesh.positions().to_vec();
    let mut report = ArapReport::default();
    arap.solve_into(&moved, 3, &mut x, &mut report).unwrap();
    assert_eq!(
        allocations_during(|| arap.solve_into(&moved, 3, &mut x, &mut report).unwrap()),
        0
    );
    assert_eq!(report.energies.len(), 4);

    let mut heat = HeatGeodesic::new(&mesh, None).unwrap();
    let mut distance = vec![0.0; n];
    heat.distance(&[0], &mut distance).unwrap();
    assert_eq!(
        allocations_during(|| heat.distance(&[0], &mut distance).unwrap()),
        0
    );

    let cage = generate::icosphere(2.0, 1).unwrap();
    let points: Vec<DVec3> = mesh.positions().to_vec();
    let mvc = MeanValueCage::new(&cage, &points).unwrap();
    let moved_cage: Vec<DVec3> = cage.positions().iter().map(|p| *p * 1.5).collect();
    assert_eq!(
        allocations_during(|| mvc.deform(&moved_cage, &mut out).unwrap()),
        0
    );
}
