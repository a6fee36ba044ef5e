//! The hyperelastic energies against independent float64 numpy values
//! (`$SINEW_TESTDATA/reference/fem_single_F.json`, `armadillo_4k_*`).

use sinew_testsupport::testdata;

use glam::{DMat3, DVec3};
use sinew_geometry::io;
use sinew_solver::fem::{FemParams, FemSystem, Hyperelastic, Lame, Material, Model};

fn row_major(v: &serde_json::Value) -> DMat3 {
    let a: Vec<f64> = v
        .as_array()
        .expect("a 9-array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect();
    let a: [f64; 9] = a.try_into().expect("9 entries");
    DMat3::from_cols_array(&a).transpose()
}

fn frobenius(m: DMat3) -> f64 {
    (m.x_axis.length_squared() + m.y_axis.length_squared() + m.z_axis.length_squared()).sqrt()
}

/// psi and P for every material and F within 1e-10 relative (relative to the reference
/// value, or to the moduli `lambda + mu` where the reference is zero). `null` references
/// (Neo-Hookean at `J <= 0`, fixed corotated at a pure reflection) must be reported as
/// undefined by Neo-Hookean; fixed corotated's pure-reflection case is skipped.
#[test]
fn single_deformation_gradients_match_numpy() {
    let Some(path) = testdata::file("reference/fem_single_F.json") else {
        return;
    };
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let lame = Lame::new(doc["lambda"].as_f64().unwrap(), doc["mu"].as_f64().unwrap()).unwrap();
    let scale = lame.lambda + lame.mu;
    let mut checked = 0;
    for case in doc["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let f = row_major(&case["F_row_major"]);
        assert!((f.determinant() - case["det_F"].as_f64().unwrap()).abs() < 1e-14);
        for (key, value) in case["materials"].as_object().unwrap() {
            let model = Model::parse(key, "material").unwrap();
            let m = Material::new(model, lame).unwrap();
            if value.is_null() {
                if model == Model::NeoHookean {
                    assert_eq!(m.psi(f), f64::INFINITY, "{name}");
                    assert!(m.pk1(f).is_err(), "{name}");
                }
                continue;
            }
            let psi_ref = value["psi"].as_f64().unwrap();
            let p_ref = row_major(&value["P_row_major"]);
            let psi = m.psi(f);
            let p = m.pk1(f).unwrap();
            let psi_err = (psi - psi_ref).abs() / psi_ref.abs().max(1e-3 * scale);
            let p_err = frobenius(p - p_ref) / frobenius(p_ref).max(1e-3 * scale);
            assert!(
                psi_err <= 1e-10,
                "{key} at {name}: psi {psi} vs {psi_ref} ({psi_err:.1e})"
            );
            assert!(
                p_err <= 1e-10,
                "{key} at {name}: P {p} vs {p_ref} ({p_err:.1e})"
            );
            checked += 1;
        }
    }
    // Ten cases times six materials, less the four `null` entries.
    assert_eq!(checked, 10 * 6 - 4, "every non-null entry was compared");
}

fn read_vectors(path: &std::path::Path) -> Vec<DVec3> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            DVec3::new(v[0], v[1], v[2])
        })
        .collect()
}

/// Total energy `sum_e vol_e psi(F_e)` (which for the SNH energies includes their rest
/// constant, as the file's `energy_at_rest` states) and per-node gradients of the
/// armadillo within 1e-9 relative: the energy relative to its value, each node's
/// gradient relative to the largest node gradient.
#[test]
fn armadillo_energies_and_gradients_match_numpy() {
    let (Some(node), Some(deformed), Some(energies)) = (
        testdata::file("assets/tet/armadillo_4k.node"),
        testdata::file("reference/armadillo_4k_deformed_nodes.txt"),
        testdata::file("reference/armadillo_4k_energies_numpy.json"),
    ) else {
        return;
    };
    let mesh = io::read_tet_mesh(&node).unwrap();
    let x = read_vectors(&deformed);
    assert_eq!(x.len(), mesh.vertex_count());
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(energies).unwrap()).unwrap();
    let lame =
        Lame::from_young_poisson(doc["Y"].as_f64().unwrap(), doc["nu"].as_f64().unwrap()).unwrap();
    assert!((lame.mu - doc["mu"].as_f64().unwrap()).abs() <= 1e-12 * lame.mu);
    assert!((lame.lambda - doc["lambda"].as_f64().unwrap()).abs() <= 1e-12 * lame.lambda);
    for (key, value) in doc["materials"].as_object().unwrap() {
        let model = Model::parse(key, "material").unwrap();
        let mut sys = FemSystem::new(
            &mesh,
            Material::new(model, lame).unwrap(),
            &FemParams::default(),
            &[],
        )
        .unwrap();
        let volume: f64 = sys.elements().volumes().iter().sum();
        assert!((volume - doc["rest_volume"].as_f64().unwrap()).abs() <= 1e-12 * volume);
        let at_rest = sys.elastic_energy(mesh.positions()).unwrap();
        let rest_ref = value["energy_at_rest"].as_f64().unwrap();
        assert!(
            (at_rest - rest_ref).abs() <= 1e-9 * rest_ref.abs().max(1.0),
            "{key}: rest {at_rest} vs {rest_ref}"
        );
        let energy = sys.elastic_energy(&x).unwrap();
        let energy_ref = value["energy"].as_f64().unwrap();
        let rel = (energy - energy_ref).abs() / energy_ref.abs();
        assert!(
            rel <= 1e-9,
            "{key}: energy {energy} vs {energy_ref} ({rel:.1e})"
        );

        let gradient_file =
            testdata::file(&format!("reference/armadillo_4k_{key}_gradient.txt")).unwrap();
        let g_ref = read_vectors(&gradient_file);
        let mut g = vec![DVec3::ZERO; x.len()];
        sys.gradient(&x, None, &mut g).unwrap();
        let norm: f64 = g.iter().map(|v| v.length_squared()).sum::<f64>().sqrt();
        let norm_ref = value["gradient_norm"].as_f64().unwrap();
        assert!(
            (norm - norm_ref).abs() <= 1e-9 * norm_ref,
            "{key}: |g| {norm} vs {norm_ref}"
        );
        let largest = g_ref.iter().map(|v| v.length()).fold(0.0, f64::max);
        let worst = g
            .iter()
            .zip(&g_ref)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max)
            / largest;
        println!(
            "{key}: energy rel. error {rel:.1e}, worst node gradient error {worst:.1e} (of the largest)"
        );
        assert!(worst <= 1e-9, "{key}: node gradient error {worst:.1e}");
    }
}
