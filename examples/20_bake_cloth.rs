//! Baking simulations to glTF vertex animation, and what the writing costs: a 64 x 64
//! cloth (f32 XPBD, the path `sinew bake` takes by default) falls onto a sphere for 240
//! frames, and, with `SINEW_TESTDATA` set, the armadillo tet body
//! (`assets/tet/armadillo_4k`, 1180 nodes, 3717 tets) sags under gravity with its feet
//! held, by implicit Euler in f64, for 240 frames.
//!
//! For each: the simulation alone (the same frames, nothing written), the whole bake
//! (simulating, converting each frame to f32 and streaming it through
//! `io::gltf_bake::VertexAnimationWriter`, then finishing the GLB), the writing's share
//! of the simulation time (converting, pushing and finishing, timed inside the bake)
//! and the file size. The target: writing costs at most 10% of the simulation.
//!
//! `cargo run --release --example 20_bake_cloth [-- OUT_DIR]` (default: the system's
//! temporary folder); `BAKE_CLOTH_ONLY=1` skips the armadillo (four minutes of implicit
//! Euler on a loaded machine).

use std::path::{Path, PathBuf};
use std::time::Instant;

use sinew::geometry::glam::{DVec3, Vec3};
use sinew::geometry::io::gltf_bake::{BakeMesh, BakeOptions, VertexAnimationWriter};
use sinew::geometry::{generate, io};
use sinew::solver::fem::{FemIntegrator, FemParams, FemSimulation, FemStepOptions, FemSystem};
use sinew::solver::fem::{Fixed, Lame, Material, Model};
use sinew::solver::sim::realtime::XpbdF32;
use sinew::solver::sim::{
    ClothParams, Collider, MassSpringStepOptions, MassSpringSystem, Shape, cloth_grid,
    pin_grid_corners,
};

type Failure = Box<dyn std::error::Error>;

const FRAMES: usize = 240;
const DT: f64 = 1.0 / 60.0;

/// What one bake measured.
struct Figures {
    simulation: f64,
    bake: f64,
    writing: f64,
    /// Of `writing`: `finish` (the JSON, and the copy of the body behind it).
    finish: f64,
    bytes: u64,
    keys: usize,
    vertices: usize,
}

impl Figures {
    fn print(&self, what: &str) {
        println!(
            "{what}: {} keys of {} vertices; simulation alone {:.3} s ({:.2} ms a frame), bake {:.3} s, writing {:.3} s ({:.3} ms a frame pushed, {:.3} s to finish) = {:.1}% of the simulation, file {:.2} MB",
            self.keys,
            self.vertices,
            self.simulation,
            1e3 * self.simulation / FRAMES as f64,
            self.bake,
            self.writing,
            1e3 * (self.writing - self.finish) / FRAMES as f64,
            self.finish,
            100.0 * self.writing / self.simulation,
            self.bytes as f64 / 1e6
        );
    }
}

/// Something that steps and shows its positions in f32.
trait Frames {
    fn step(&mut self) -> Result<(), Failure>;
    fn positions_f32(&self, out: &mut [Vec3]);
}

struct Cloth(XpbdF32);

impl Frames for Cloth {
    fn step(&mut self) -> Result<(), Failure> {
        Ok(self.0.step()?)
    }
    fn positions_f32(&self, out: &mut [Vec3]) {
        for (o, p) in out.iter_mut().zip(self.0.positions()) {
            *o = Vec3::from(*p);
        }
    }
}

struct Body(FemSimulation);

impl Frames for Body {
    fn step(&mut self) -> Result<(), Failure> {
        self.0.step()?;
        Ok(())
    }
    fn positions_f32(&self, out: &mut [Vec3]) {
        for (o, p) in out.iter_mut().zip(self.0.positions()) {
            *o = p.as_vec3();
        }
    }
}

/// Times `FRAMES` frames of `make()` alone, then bakes `FRAMES` frames of a fresh
/// `make()` to `path`.
fn measure<F: Frames>(
    make: &dyn Fn() -> Result<F, Failure>,
    triangles: Vec<[u32; 3]>,
    vertices: usize,
    path: &Path,
) -> Result<Figures, Failure> {
    let mut sim = make()?;
    let start = Instant::now();
    for _ in 0..FRAMES {
        sim.step()?;
    }
    let simulation = start.elapsed().as_secs_f64();

    let mut sim = make()?;
    let mut frame = vec![Vec3::ZERO; vertices];
    sim.positions_f32(&mut frame);
    let options = BakeOptions {
        expected_frames: FRAMES,
        ..BakeOptions::default()
    };
    let start = Instant::now();
    let mut writing = 0.0;
    let t = Instant::now();
    let mut writer =
        VertexAnimationWriter::begin(path, BakeMesh::new(frame.clone(), triangles), DT, options)?;
    writing += t.elapsed().as_secs_f64();
    for _ in 0..FRAMES {
        sim.step()?;
        let t = Instant::now();
        sim.positions_f32(&mut frame);
        writer.push_frame(&frame)?;
        writing += t.elapsed().as_secs_f64();
    }
    let t = Instant::now();
    let report = writer.finish()?;
    let finish = t.elapsed().as_secs_f64();
    writing += finish;
    let bake = start.elapsed().as_secs_f64();
    Ok(Figures {
        simulation,
        bake,
        writing,
        finish,
        bytes: report.bytes,
        keys: report.keys,
        vertices: report.vertices,
    })
}

fn cloth(n: usize) -> Result<MassSpringSystem, Failure> {
    let params = ClothParams {
        stretch: 2000.0,
        shear: 200.0,
        bend: 2.0,
        damping: 0.2,
        mass: 1.0 / (n * n) as f64,
    };
    let mut cloth = cloth_grid(n, n, 1.0, 1.0, &params)?;
    for p in cloth.particles.pos.iter_mut() {
        *p = DVec3::new(p.x - 0.5, 0.5, p.y + 0.5);
    }
    pin_grid_corners(&mut cloth, n, n, &["top-left", "top-right"])?;
    cloth.environment.drag = 0.001;
    cloth.colliders.push(
        Collider::new(Shape::Sphere {
            center: DVec3::new(0.0, 0.0, 0.1),
            radius: 0.3,
        })?
        .with_material(0.0, 0.3)?,
    );
    Ok(cloth)
}

fn armadillo(path: &Path) -> Result<(FemSimulation, Vec<[u32; 3]>, usize), Failure> {
    let mesh = io::read_tet_mesh(path)?;
    let min_y = mesh
        .positions()
        .iter()
        .map(|p| p.y)
        .fold(f64::INFINITY, f64::min);
    let max_y = mesh
        .positions()
        .iter()
        .map(|p| p.y)
        .fold(f64::NEG_INFINITY, f64::max);
    // The feet: every node in the lowest tenth of the height, held at rest.
    let fixed: Vec<Fixed> = mesh
        .positions()
        .iter()
        .enumerate()
        .filter(|(_, p)| p.y < min_y + 0.1 * (max_y - min_y))
        .map(|(vertex, &position)| Fixed { vertex, position })
        .collect();
    let params = FemParams {
        density: 1000.0,
        gravity: DVec3::new(0.0, -9.81, 0.0),
        ground: None,
    };
    let material = Material::new(Model::StableNeoHookean, Lame::from_young_poisson(2e5, 0.4)?)?;
    let system = FemSystem::new(&mesh, material, &params, &fixed)?;
    let options = FemStepOptions {
        dt: DT,
        ..FemStepOptions::default()
    };
    let sim = FemSimulation::new(system, FemIntegrator::ImplicitEuler, options)?;
    Ok((sim, mesh.boundary_triangles(), mesh.vertex_count()))
}

fn main() -> Result<(), Failure> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    std::fs::create_dir_all(&dir)?;
    let n = 64;
    let settings = MassSpringStepOptions {
        dt: DT,
        substeps: 8,
        iterations: 2,
        ..MassSpringStepOptions::default()
    };
    let triangles = generate::grid(n, n, 1.0, 1.0)?.triangles().to_vec();
    let make = || -> Result<Cloth, Failure> { Ok(Cloth(XpbdF32::new(&cloth(n)?, settings)?)) };
    let out = dir.join("bake_cloth_64.glb");
    let figures = measure(&make, triangles, n * n, &out)?;
    figures.print(&format!("cloth {n} x {n}, XPBD f32, 8 substeps x 2 sweeps"));
    println!("  wrote {}", out.display());

    match std::env::var_os("SINEW_TESTDATA") {
        _ if std::env::var_os("BAKE_CLOTH_ONLY").is_some() => {}
        None => println!("armadillo: skipped (SINEW_TESTDATA is not set)"),
        Some(root) => {
            let path = PathBuf::from(root).join("assets/tet/armadillo_4k.node");
            let (_, faces, nodes) = armadillo(&path)?;
            let make = || -> Result<Body, Failure> { Ok(Body(armadillo(&path)?.0)) };
            let out = dir.join("bake_armadillo.glb");
            let figures = measure(&make, faces, nodes, &out)?;
            figures.print("armadillo_4k, Stable Neo-Hookean, implicit Euler f64");
            println!("  wrote {}", out.display());
        }
    }
    Ok(())
}
