//! FEM scenes of `sinew simulate` (tet meshes and generated beams).
//!
//! ```json
//! {"object": {"tet_mesh": "body.mesh"},
//!  "material": {"model": "stable-neo-hookean", "youngs_modulus": 1e5, "poisson_ratio": 0.45, "density": 1000.0},
//!  "fixed": [{"vertices": [0, 5, 9], "offset": [0.0, 0.1, 0.0]}, {"below": {"axis": "y", "value": 0.01}}],
//!  "gravity": [0, -9.81, 0],
//!  "ground": {"height": 0.0},
//!  "integrator": "static", "dt": 0.01, "iterations": 50, "tolerance": 1e-8}
//! ```
//!
//! - `object`: `{"tet_mesh": FILE}` (relative to the scene's folder; TetGen, medit or
//!   gmsh) or `{"beam": {"size": [lx, ly, lz], "resolution": [nx, ny, nz]}}` (a box from
//!   the origin).
//! - `material`: `model` (`linear`, `fixed-corotated`, `stvk`, `neo-hookean`,
//!   `stable-neo-hookean`, `stable-neo-hookean-simple`; default `stable-neo-hookean`),
//!   `youngs_modulus` and `poisson_ratio`, or `lambda` and `mu`; `density` (default 1000
//!   kg/m^3); `lame_mapping`: `"linearized"` applies the Stable Neo-Hookean
//!   reparametrization so that the moduli mean what they mean in linear elasticity
//!   (default `"none"`: the formula's own parameters).
//! - `fixed`: Dirichlet sets, each either explicit `vertices` moved by `offset` from their
//!   rest positions (default no offset) or `below: {axis, value}`: every vertex whose
//!   rest coordinate on `axis` is below `value`, held at rest.
//! - `gravity` (default zero), `ground: {height, stiffness}` (stiffness in N/m per node,
//!   default `10 E l` with `l` the mean rest edge length), `damping` (mass-proportional
//!   Rayleigh coefficient, 1/s, default 0), `stiffness_damping` (stiffness-proportional
//!   Rayleigh coefficient `beta`, s, default 0: the force `-beta K v`).
//! - `integrator`: `static`, `implicit-euler` (default), `lbfgs` (implicit Euler by
//!   L-BFGS) or `explicit` (symplectic Euler); `dt` (default 0.01 s); `iterations` (the
//!   solver's iteration limit per frame, default 50 for Newton, ten times that for
//!   L-BFGS); `tolerance` (relative residual, default 1e-8).
//!
//! Per-frame statistics: `potential` is measured from the rest state (elastic energy less
//! its rest value, work of gravity and loads from the rest positions, ground penalty).
//! Frames whose Dirichlet targets moved (the first frame of a scene with `offset`s) reach
//! them along the solver's load path: `extension` says whether the free nodes started from
//! the elastic extension of the prescribed displacement, `load_steps` how many load steps
//! the frame solved and `rejected_load_steps` how many it retried with half the
//! increment (an inverted start, or no convergence). A frame that finds no feasible path
//! fails with an error naming the element and the fraction of the load reached.

use serde_json::Value;
use sinew::geometry::glam::{DVec3, Vec3};
use sinew::geometry::{TetMesh, generate, io};
use sinew::solver::Error as SolverError;
use sinew::solver::fem::{
    FemIntegrator, FemParams, FemSimulation, FemStepOptions, FemSystem, Fixed, Ground, Lame,
    Material, Model,
};

use crate::Failure;
use crate::simulate::{FrameStats, Run, Stepper};

fn field_error(field: &str, message: impl std::fmt::Display) -> Failure {
    format!("scene: `{field}`: {message}").into()
}

fn number(v: &Value, field: &str) -> Result<f64, Failure> {
    v.as_f64()
        .ok_or_else(|| field_error(field, "expected a number"))
}

fn optional_number(parent: &Value, key: &str, field: &str, default: f64) -> Result<f64, Failure> {
    match parent.get(key) {
        None | Some(Value::Null) => Ok(default),
        Some(v) => number(v, field),
    }
}

fn vec3(v: &Value, field: &str) -> Result<DVec3, Failure> {
    let a = v
        .as_array()
        .filter(|a| a.len() == 3)
        .ok_or_else(|| field_error(field, "expected an array of three numbers"))?;
    Ok(DVec3::new(
        number(&a[0], &format!("{field}[0]"))?,
        number(&a[1], &format!("{field}[1]"))?,
        number(&a[2], &format!("{field}[2]"))?,
    ))
}

fn load_mesh(run: &Run) -> Result<TetMesh, Failure> {
    let object = &run.scene["object"];
    if let Some(file) = object.get("tet_mesh") {
        let file = file
            .as_str()
            .ok_or_else(|| field_error("object.tet_mesh", "expected a file name"))?;
        let path = run.base_dir.join(file);
        return io::read_tet_mesh(&path).map_err(|e| field_error("object.tet_mesh", e));
    }
    if let Some(beam) = object.get("beam") {
        let size = vec3(&beam["size"], "object.beam.size")?;
        let res = beam["resolution"]
            .as_array()
            .filter(|a| a.len() == 3)
            .ok_or_else(|| field_error("object.beam.resolution", "expected three cell counts"))?;
        let mut r = [0usize; 3];
        for (k, v) in res.iter().enumerate() {
            r[k] = v.as_u64().filter(|&n| n >= 1).ok_or_else(|| {
                field_error(
                    &format!("object.beam.resolution[{k}]"),
                    "expected a positive integer",
                )
            })? as usize;
        }
        return generate::tet_box(size, r).map_err(|e| field_error("object.beam", e));
    }
    Err(field_error("object", "expected `tet_mesh` or `beam`"))
}

/// Prefixes a library error about a parameter with its scene field.
fn material_error(e: SolverError) -> Failure {
    match e {
        SolverError::InvalidParameter { name, message } => {
            field_error(&format!("material.{name}"), message)
        }
        SolverError::UnknownMaterial { .. } => field_error("material.model", e),
        other => other.into(),
    }
}

fn load_material(scene: &Value) -> Result<(Material, f64, f64), Failure> {
    let m = scene
        .get("material")
        .filter(|m| m.is_object())
        .ok_or_else(|| field_error("material", "missing or not an object"))?;
    let model = match m.get("model") {
        None => Model::StableNeoHookean,
        Some(v) => {
            let name = v
                .as_str()
                .ok_or_else(|| field_error("material.model", "expected a name"))?;
            Model::parse(name, "material.model").map_err(material_error)?
        }
    };
    let lame = if m.get("youngs_modulus").is_some() || m.get("poisson_ratio").is_some() {
        let e = number(&m["youngs_modulus"], "material.youngs_modulus")?;
        let nu = number(&m["poisson_ratio"], "material.poisson_ratio")?;
        Lame::from_young_poisson(e, nu).map_err(material_error)?
    } else if m.get("lambda").is_some() || m.get("mu").is_some() {
        let lambda = number(&m["lambda"], "material.lambda")?;
        let mu = number(&m["mu"], "material.mu")?;
        Lame::new(lambda, mu).map_err(material_error)?
    } else {
        return Err(field_error(
            "material",
            "give `youngs_modulus` and `poisson_ratio`, or `lambda` and `mu`",
        ));
    };
    let material = match m.get("lame_mapping").and_then(Value::as_str) {
        None | Some("none") => Material::new(model, lame),
        Some("linearized") => Material::linearizing_to(model, lame),
        Some(other) => {
            return Err(field_error(
                "material.lame_mapping",
                format!("unknown mapping `{other}`; expected none or linearized"),
            ));
        }
    }
    .map_err(material_error)?;
    let density = optional_number(m, "density", "material.density", 1000.0)?;
    if !(density.is_finite() && density > 0.0) {
        return Err(field_error(
            "material.density",
            format!("must be positive, got {density}"),
        ));
    }
    Ok((material, density, lame.youngs_modulus()))
}

fn load_fixed(scene: &Value, mesh: &TetMesh) -> Result<Vec<Fixed>, Failure> {
    let Some(list) = scene.get("fixed") else {
        return Ok(Vec::new());
    };
    let list = list
        .as_array()
        .ok_or_else(|| field_error("fixed", "expected an array of Dirichlet sets"))?;
    let rest = mesh.positions();
    let mut fixed = Vec::new();
    let mut seen = vec![false; rest.len()];
    for (k, set) in list.iter().enumerate() {
        let mut push = |vertex: usize, position: DVec3| {
            if !seen[vertex] {
                seen[vertex] = true;
                fixed.push(Fixed { vertex, position });
            }
        };
        if let Some(vertices) = set.get("vertices") {
            let field = format!("fixed[{k}].vertices");
            let vertices = vertices
                .as_array()
                .ok_or_else(|| field_error(&field, "expected an array of vertex indices"))?;
            let offset = match set.get("offset") {
                Some(o) => vec3(o, &format!("fixed[{k}].offset"))?,
                None => DVec3::ZERO,
            };
            for (i, v) in vertices.iter().enumerate() {
                let v = v
                    .as_u64()
                    .map(|v| v as usize)
                    .filter(|&v| v < rest.len())
                    .ok_or_else(|| {
                        field_error(
                            &format!("{field}[{i}]"),
                            format!("expected a vertex index below {}", rest.len()),
                        )
                    })?;
                push(v, rest[v] + offset);
            }
        } else if let Some(below) = set.get("below") {
            let axis_field = format!("fixed[{k}].below.axis");
            let axis = match below.get("axis").and_then(Value::as_str) {
                Some("x") => 0,
                Some("y") => 1,
                Some("z") => 2,
                _ => return Err(field_error(&axis_field, "expected \"x\", \"y\" or \"z\"")),
            };
            let value = number(&below["value"], &format!("fixed[{k}].below.value"))?;
            for (v, p) in rest.iter().enumerate() {
                if p[axis] < value {
                    push(v, *p);
                }
            }
        } else {
            return Err(field_error(
                &format!("fixed[{k}]"),
                "expected `vertices` or `below`",
            ));
        }
    }
    Ok(fixed)
}

fn mean_edge_length(mesh: &TetMesh) -> f64 {
    let volume: f64 = mesh.signed_volumes().iter().map(|v| v.abs()).sum();
    // A regular tet of edge l has volume l^3 / (6 sqrt 2).
    (6.0 * std::f64::consts::SQRT_2 * volume / mesh.tet_count().max(1) as f64).cbrt()
}

/// Builds an FEM scene's stepper (f64 throughout: FEM has no f32 path).
pub fn build(run: &Run) -> Result<Box<dyn Stepper>, Failure> {
    let scene = run.scene;
    let mesh = load_mesh(run)?;
    let (material, density, youngs) = load_material(scene)?;
    let fixed = load_fixed(scene, &mesh)?;
    let gravity = match scene.get("gravity") {
        Some(g) => vec3(g, "gravity")?,
        None => DVec3::ZERO,
    };
    let ground = match scene.get("ground") {
        None => None,
        Some(g) => Some(Ground {
            height: number(&g["height"], "ground.height")?,
            stiffness: optional_number(
                g,
                "stiffness",
                "ground.stiffness",
                10.0 * youngs * mean_edge_length(&mesh),
            )?,
        }),
    };
    let integrator = match scene.get("integrator") {
        None => FemIntegrator::ImplicitEuler,
        Some(v) => {
            let name = v
                .as_str()
                .ok_or_else(|| field_error("integrator", "expected a name"))?;
            FemIntegrator::parse(name, "integrator").map_err(|e| field_error("integrator", e))?
        }
    };
    let dt = optional_number(scene, "dt", "dt", 0.01)?;
    let tolerance = optional_number(scene, "tolerance", "tolerance", 1e-8)?;
    let iterations = match scene.get("iterations") {
        None => None,
        Some(v) => Some(
            v.as_u64()
                .filter(|&n| n >= 1)
                .ok_or_else(|| field_error("iterations", "expected a positive integer"))?
                as usize,
        ),
    };
    let damping = optional_number(scene, "damping", "damping", 0.0)?;
    let stiffness_damping = optional_number(scene, "stiffness_damping", "stiffness_damping", 0.0)?;
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        return Err(field_error("tolerance", "must be non-negative"));
    }
    let params = FemParams {
        density,
        gravity,
        ground,
    };
    let system = FemSystem::new(&mesh, material, &params, &fixed).map_err(|e| match e {
        SolverError::InvalidParameter { name, message } => field_error(name, message),
        other => field_error("object", other),
    })?;
    let mut options = FemStepOptions {
        dt,
        damping,
        stiffness_damping,
        ..FemStepOptions::default()
    };
    options.newton.tolerance = tolerance;
    options.newton.max_iterations = iterations.unwrap_or(50);
    options.lbfgs.tolerance = tolerance;
    options.lbfgs.max_iterations = iterations.map_or(500, |n| 10 * n);
    let sim = FemSimulation::new(system, integrator, options).map_err(|e| match e {
        SolverError::InvalidParameter { name, message } => field_error(name, message),
        other => other.into(),
    })?;

    let faces = mesh.boundary_triangles();
    Ok(Box::new(FemStepper {
        sim,
        integrator,
        faces,
        nodes: mesh.vertex_count(),
    }))
}

/// The scene name of an integrator.
fn integrator_name(i: FemIntegrator) -> &'static str {
    match i {
        FemIntegrator::Static => "static",
        FemIntegrator::ImplicitEuler => "implicit-euler",
        FemIntegrator::ImplicitEulerLbfgs => "lbfgs",
        FemIntegrator::SymplecticEuler => "explicit",
    }
}

/// An FEM scene being simulated.
struct FemStepper {
    sim: FemSimulation,
    integrator: FemIntegrator,
    faces: Vec<[u32; 3]>,
    nodes: usize,
}

impl Stepper for FemStepper {
    fn vertex_count(&self) -> usize {
        self.nodes
    }
    fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }
    fn positions(&mut self) -> (&[DVec3], &[[u32; 3]]) {
        (self.sim.positions(), &self.faces)
    }
    fn positions_f32(&self, out: &mut [Vec3]) {
        for (o, p) in out.iter_mut().zip(self.sim.positions()) {
            *o = p.as_vec3();
        }
    }
    fn step(&mut self) -> Result<FrameStats, Failure> {
        let sim = &mut self.sim;
        let report = sim.step()?;
        let strain = sim.system().strain_stats(sim.positions())?;
        let kinetic = sim.kinetic_energy();
        let potential = sim.potential_energy()?;
        let finite = sim.positions().iter().all(|p| p.is_finite()) && potential.is_finite();
        let num = |x: f64| {
            if x.is_finite() {
                Value::from(x)
            } else {
                Value::Null
            }
        };
        let doc = serde_json::json!({
            "time": num(sim.time()),
            "kinetic": num(kinetic),
            "potential": num(potential),
            "total": num(kinetic + potential),
            "max_strain": num(strain.max_strain),
            "finite": finite,
            "iterations": report.iterations,
            "residual": num(report.residual),
            "converged": report.converged,
            "min_det_f": num(strain.min_det),
            "inverted": strain.inverted,
            "load_steps": report.load_steps,
            "rejected_load_steps": report.rejected_load_steps,
            "extension": report.extended,
        });
        if !finite {
            return Err("the FEM state is no longer finite".into());
        }
        match doc {
            Value::Object(m) => Ok(m),
            _ => Err("internal: frame statistics are not an object".into()),
        }
    }
    fn dt(&self) -> f64 {
        self.sim.options().dt
    }
    fn path(&self) -> String {
        format!("fem-{}-f64", integrator_name(self.integrator))
    }
    fn describe(&self) -> String {
        format!(
            "FEM {} in f64 (FemSimulation)",
            integrator_name(self.integrator)
        )
    }
}
