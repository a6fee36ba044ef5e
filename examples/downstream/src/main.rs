//! Sinew as a dependency: a mesh from a file deformed by ARAP with two handles, CesiumMan
//! skinned at t = 0.5 s with dual quaternions (on the GPU too when there is an adapter),
//! and ten implicit Euler steps of an FEM beam. Data: `$SINEW_TESTDATA` (default
//! `../../../shared`).

use std::error::Error;
use std::path::PathBuf;

use sinew::geometry::glam::DVec3;
use sinew::geometry::{generate, io};
use sinew::solver::deform::arap::{ArapDeformer, ArapOptions};
use sinew::solver::fem::{FemIntegrator, FemParams, FemSimulation, FemStepOptions};
use sinew::solver::fem::{FemSystem, Fixed, Lame, Material, Model};
use sinew::solver::gpu::{GpuContext, character::CharacterSkinnerGpu};
use sinew::solver::rig::{GltfCharacter, SkinningMethod};

fn main() -> Result<(), Box<dyn Error>> {
    let data = PathBuf::from(std::env::var("SINEW_TESTDATA").unwrap_or("../../../shared".into()));

    let mesh = io::read_tri_mesh(&data.join("assets/mesh/decimated-knight.off"))?;
    let by_height = |a: &usize, b: &usize| mesh.positions()[*a].y.total_cmp(&mesh.positions()[*b].y);
    let low = (0..mesh.vertex_count()).min_by(by_height).ok_or("empty mesh")?;
    let high = (0..mesh.vertex_count()).max_by(by_height).ok_or("empty mesh")?;
    let lift = 0.2 * (mesh.positions()[high].y - mesh.positions()[low].y);
    let targets = [mesh.positions()[low], mesh.positions()[high] + DVec3::Y * lift];
    let mut arap = ArapDeformer::new(&mesh, &[low, high], &ArapOptions::default())?;
    let mut deformed = mesh.positions().to_vec();
    let energies = arap.solve(&targets, 20, &mut deformed)?.energies;
    println!("ARAP, {} vertices: energy {:.4e} -> {:.4e}", deformed.len(), energies[0], energies[20]);

    let scene = io::gltf_skin::read(&data.join("assets/gltf/CesiumMan.glb"))?;
    let mut man = GltfCharacter::new(scene)?;
    man.evaluate(Some(0), 0.5, SkinningMethod::DualQuaternion)?;
    let cpu = man.primitives()[0].positions.clone();
    println!("CesiumMan at 0.5 s (DQS, CPU): bounds {:?}", man.bounds().ok_or("no mesh")?);
    match GpuContext::headless() {
        Ok(ctx) => {
            let mut skinner = CharacterSkinnerGpu::new(&ctx, SkinningMethod::DualQuaternion)?;
            skinner.evaluate(&ctx, &mut man, Some(0), 0.5)?;
            let gpu = &man.primitives()[0].positions;
            let worst = cpu.iter().zip(gpu).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max);
            println!("  on the GPU ({}): largest difference {worst:.2e}", ctx.adapter_info.name);
        }
        Err(e) => println!("  no GPU adapter ({e}): CPU only"),
    }

    let beam = generate::tet_box(DVec3::new(4.0, 0.5, 0.5), [16, 2, 2])?;
    let fixed: Vec<Fixed> = (beam.positions().iter().enumerate())
        .filter(|(_, p)| p.x <= 1e-9)
        .map(|(vertex, &position)| Fixed { vertex, position })
        .collect();
    let material = Material::new(Model::NeoHookean, Lame::from_young_poisson(2e5, 0.3)?)?;
    let params = FemParams { gravity: DVec3::new(0.0, -9.81, 0.0), ..FemParams::default() };
    let system = FemSystem::new(&beam, material, &params, &fixed)?;
    let options = FemStepOptions { dt: 0.02, ..FemStepOptions::default() };
    let mut sim = FemSimulation::new(system, FemIntegrator::ImplicitEuler, options)?;
    for _ in 0..10 {
        sim.step()?;
    }
    let sag = sim.positions().iter().map(|p| -p.y).fold(f64::MIN, f64::max);
    println!("beam, {} tets: tip sag {sag:.4} m after 10 implicit Euler steps", beam.tet_count());
    Ok(())
}
