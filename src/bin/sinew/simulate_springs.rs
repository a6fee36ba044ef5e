//! Mass-spring scenes of `sinew simulate` (cloth, rope, triangle meshes, tet edges).
//!
//! The scene keys are documented in `docs/scenes.md`. The scene is read into a
//! [`MassSpringSystem`] and handed over as a [`Stepper`] that steps it with the chosen
//! integrator: on the f32 real-time path when the precision is f32 and the integrator
//! has one (`symplectic-euler`: [`ExplicitClothF32`]; `xpbd`: [`XpbdF32`]; scenes have
//! no animated handles, the one thing those refuse), else with the f64
//! [`MassSpringSimulation`]. Vertices are the particles in order; faces the cloth's or
//! mesh's triangles, a tet body's boundary, none for a rope. A run whose explicit
//! integrator blows up fails with the critical-time-step error (the f64 path's energy
//! test, or a non-finite state on either path).

use serde_json::{Map, Value};
use sinew::geometry::glam::{DVec3, Vec3, Vec3A};
use sinew::geometry::{generate, io};
use sinew::solver::Error as SolverError;
use sinew::solver::sim::realtime::{ExplicitClothF32, XpbdF32};
use sinew::solver::sim::{
    ClothParams, Collider, Energy, MassSpringIntegrator, MassSpringSimulation,
    MassSpringStepOptions, MassSpringSystem, Shape, cloth_from_mesh, cloth_grid, grid_corner, rope,
    tet_springs,
};

use crate::Failure;
use crate::simulate::{FrameStats, Precision, Run, Stepper};

/// A built scene: the system, the faces to write, and the names pins may use.
struct Body {
    system: MassSpringSystem,
    faces: Vec<[u32; 3]>,
    /// `(columns, rows)` for a grid cloth (corner names), `None` otherwise.
    grid: Option<(usize, usize)>,
}

fn field<'a>(map: &'a Map<String, Value>, key: &str) -> Option<&'a Value> {
    map.get(key)
}

fn number(value: &Value, name: &str) -> Result<f64, Failure> {
    value
        .as_f64()
        .ok_or_else(|| format!("scene: `{name}` must be a number, got {value}").into())
}

fn opt_number(
    map: &Map<String, Value>,
    key: &str,
    name: &str,
    default: f64,
) -> Result<f64, Failure> {
    match field(map, key) {
        Some(v) => number(v, name),
        None => Ok(default),
    }
}

fn count(value: &Value, name: &str) -> Result<usize, Failure> {
    value.as_u64().map(|v| v as usize).ok_or_else(|| {
        format!("scene: `{name}` must be a non-negative integer, got {value}").into()
    })
}

fn vec3(value: &Value, name: &str) -> Result<DVec3, Failure> {
    let a = value
        .as_array()
        .filter(|a| a.len() == 3)
        .ok_or_else(|| format!("scene: `{name}` must be an array of 3 numbers, got {value}"))?;
    let mut out = [0.0; 3];
    for (k, v) in a.iter().enumerate() {
        out[k] = number(v, &format!("{name}[{k}]"))?;
    }
    Ok(DVec3::from_array(out))
}

fn pair<'a>(value: &'a Value, name: &str) -> Result<[&'a Value; 2], Failure> {
    match value.as_array().map(Vec::as_slice) {
        Some([a, b]) => Ok([a, b]),
        _ => Err(format!("scene: `{name}` must be an array of 2 numbers, got {value}").into()),
    }
}

/// `material.*`, checked with the field named.
fn material(scene: &Value) -> Result<ClothParams, Failure> {
    let defaults = ClothParams::default();
    let Some(m) = scene.get("material") else {
        return Ok(defaults);
    };
    let m = m.as_object().ok_or("scene: `material` must be an object")?;
    for key in m.keys() {
        if !["stretch", "shear", "bend", "damping", "mass"].contains(&key.as_str()) {
            return Err(format!(
                "scene: unknown key `material.{key}` (expected stretch, shear, bend, damping, mass)"
            )
            .into());
        }
    }
    let params = ClothParams {
        stretch: opt_number(m, "stretch", "material.stretch", defaults.stretch)?,
        shear: opt_number(m, "shear", "material.shear", defaults.shear)?,
        bend: opt_number(m, "bend", "material.bend", defaults.bend)?,
        damping: opt_number(m, "damping", "material.damping", defaults.damping)?,
        mass: opt_number(m, "mass", "material.mass", defaults.mass)?,
    };
    params.validate().map_err(|e| match e {
        SolverError::InvalidParameter { name, message } => {
            format!("scene: `material.{name}` {message}")
        }
        other => format!("scene: material: {other}"),
    })?;
    Ok(params)
}

/// `object`: the system and its faces.
fn body(run: &Run, params: &ClothParams) -> Result<Body, Failure> {
    let object = run
        .scene
        .get("object")
        .and_then(Value::as_object)
        .ok_or("scene: `object` is missing")?;
    let (kind, spec) = object.iter().next().ok_or("scene: `object` is empty")?;
    match kind.as_str() {
        "cloth" => {
            let spec = spec
                .as_object()
                .ok_or("scene: `object.cloth` must be an object")?;
            let [c, r] = match spec.get("resolution") {
                Some(v) => pair(v, "object.cloth.resolution")?,
                None => return Err("scene: `object.cloth.resolution` is missing".into()),
            };
            let columns = count(c, "object.cloth.resolution[0]")?;
            let rows = count(r, "object.cloth.resolution[1]")?;
            let (width, height) = match spec.get("size") {
                Some(v) => {
                    let [w, h] = pair(v, "object.cloth.size")?;
                    (
                        number(w, "object.cloth.size[0]")?,
                        number(h, "object.cloth.size[1]")?,
                    )
                }
                None => (1.0, 1.0),
            };
            let mesh = generate::grid(columns, rows, width, height)
                .map_err(|e| format!("scene: `object.cloth`: {e}"))?;
            let system = cloth_grid(columns, rows, width, height, params)
                .map_err(|e| format!("scene: `object.cloth`: {e}"))?;
            Ok(Body {
                system,
                faces: mesh.triangles().to_vec(),
                grid: Some((columns, rows)),
            })
        }
        "rope" => {
            let spec = spec
                .as_object()
                .ok_or("scene: `object.rope` must be an object")?;
            let segments = match spec.get("segments") {
                Some(v) => count(v, "object.rope.segments")?,
                None => return Err("scene: `object.rope.segments` is missing".into()),
            };
            let length = opt_number(spec, "length", "object.rope.length", 1.0)?;
            let system =
                rope(segments, length, params).map_err(|e| format!("scene: `object.rope`: {e}"))?;
            Ok(Body {
                system,
                faces: Vec::new(),
                grid: None,
            })
        }
        "mesh" | "tet_springs" => {
            let file = spec
                .as_str()
                .ok_or_else(|| format!("scene: `object.{kind}` must be a file name"))?;
            let path = run.base_dir.join(file);
            if kind == "mesh" {
                let mesh = io::read_tri_mesh(&path)
                    .map_err(|e| format!("scene: `object.mesh` {}: {e}", path.display()))?;
                let system = cloth_from_mesh(&mesh, params)
                    .map_err(|e| format!("scene: `object.mesh`: {e}"))?;
                Ok(Body {
                    system,
                    faces: mesh.triangles().to_vec(),
                    grid: None,
                })
            } else {
                let mesh = io::read_tet_mesh(&path)
                    .map_err(|e| format!("scene: `object.tet_springs` {}: {e}", path.display()))?;
                let system = tet_springs(&mesh, params)
                    .map_err(|e| format!("scene: `object.tet_springs`: {e}"))?;
                Ok(Body {
                    system,
                    faces: mesh.boundary_triangles(),
                    grid: None,
                })
            }
        }
        other => Err(format!("scene: `object.{other}` is not a mass-spring object").into()),
    }
}

/// `pins`: named corners (grid cloth), `first`/`last` (rope and any object), or indices.
fn pins(scene: &Value, body: &mut Body) -> Result<(), Failure> {
    let Some(list) = scene.get("pins") else {
        return Ok(());
    };
    let list = list.as_array().ok_or("scene: `pins` must be an array")?;
    let n = body.system.len();
    for (k, pin) in list.iter().enumerate() {
        let name = format!("pins[{k}]");
        let index = if let Some(i) = pin.as_u64() {
            i as usize
        } else if let Some(s) = pin.as_str() {
            let named = match s {
                "first" => Some(0),
                "last" => Some(n - 1),
                corner => body.grid.and_then(|(c, r)| grid_corner(corner, c, r)),
            };
            named.ok_or_else(|| {
                format!(
                    "scene: `{name}`: unknown pin name `{s}` (corners top-left, top-right, bottom-left, bottom-right on a cloth; first, last; or a vertex index)"
                )
            })?
        } else {
            return Err(format!(
                "scene: `{name}` must be a vertex index or a corner name, got {pin}"
            )
            .into());
        };
        if index >= n {
            return Err(format!(
                "scene: `{name}`: vertex index {index} is out of range (the object has {n} particles)"
            )
            .into());
        }
        body.system
            .particles
            .pin(index)
            .map_err(|e| format!("scene: `{name}`: {e}"))?;
    }
    Ok(())
}

/// `colliders`: planes, spheres and capsules with optional restitution and friction.
fn colliders(scene: &Value) -> Result<Vec<Collider>, Failure> {
    let Some(list) = scene.get("colliders") else {
        return Ok(Vec::new());
    };
    let list = list
        .as_array()
        .ok_or("scene: `colliders` must be an array")?;
    let mut out = Vec::new();
    for (k, c) in list.iter().enumerate() {
        let name = format!("colliders[{k}]");
        let map = c
            .as_object()
            .ok_or_else(|| format!("scene: `{name}` must be an object"))?;
        let mut shape = None;
        for (key, spec) in map {
            let s = |field: &str| -> Result<&Value, Failure> {
                spec.get(field)
                    .ok_or_else(|| format!("scene: `{name}.{key}.{field}` is missing").into())
            };
            match key.as_str() {
                "plane" => {
                    shape = Some(Shape::Plane {
                        point: vec3(s("point")?, &format!("{name}.plane.point"))?,
                        normal: vec3(s("normal")?, &format!("{name}.plane.normal"))?,
                    })
                }
                "sphere" => {
                    shape = Some(Shape::Sphere {
                        center: vec3(s("center")?, &format!("{name}.sphere.center"))?,
                        radius: number(s("radius")?, &format!("{name}.sphere.radius"))?,
                    })
                }
                "capsule" => {
                    shape = Some(Shape::Capsule {
                        a: vec3(s("a")?, &format!("{name}.capsule.a"))?,
                        b: vec3(s("b")?, &format!("{name}.capsule.b"))?,
                        radius: number(s("radius")?, &format!("{name}.capsule.radius"))?,
                    })
                }
                "restitution" | "friction" => {}
                other => {
                    return Err(format!(
                        "scene: `{name}`: unknown key `{other}` (expected plane, sphere or capsule, restitution, friction)"
                    )
                    .into());
                }
            }
        }
        let shape =
            shape.ok_or_else(|| format!("scene: `{name}` needs a plane, sphere or capsule"))?;
        let collider = Collider::new(shape).map_err(|e| format!("scene: `{name}`: {e}"))?;
        let restitution = opt_number(map, "restitution", &format!("{name}.restitution"), 0.0)?;
        let friction = opt_number(map, "friction", &format!("{name}.friction"), 0.5)?;
        let collider = collider
            .with_material(restitution, friction)
            .map_err(|e| format!("scene: `{name}`: {e}"))?;
        out.push(collider);
    }
    Ok(out)
}

/// `integrator`, `dt`, `substeps`, `iterations`.
fn stepping(scene: &Value) -> Result<(MassSpringIntegrator, MassSpringStepOptions), Failure> {
    let name = match scene.get("integrator") {
        Some(v) => v.as_str().ok_or("scene: `integrator` must be a string")?,
        None => "implicit-euler",
    };
    let integrator = MassSpringIntegrator::from_name(name).ok_or_else(|| {
        let known: Vec<&str> = MassSpringIntegrator::ALL.iter().map(|i| i.name()).collect();
        format!(
            "scene: `integrator`: unknown integrator `{name}` (expected one of {})",
            known.join(", ")
        )
    })?;
    let defaults = MassSpringStepOptions::default();
    let map = scene.as_object().ok_or("scene must be a JSON object")?;
    let dt = opt_number(map, "dt", "dt", defaults.dt)?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(format!("scene: `dt` must be positive, got {dt}").into());
    }
    let substeps = match map.get("substeps") {
        Some(v) => count(v, "substeps")?,
        None => defaults.substeps,
    };
    let iterations = match map.get("iterations") {
        Some(v) => count(v, "iterations")?,
        None => defaults.iterations,
    };
    let settings = MassSpringStepOptions {
        dt,
        substeps,
        iterations,
        ..defaults
    };
    settings.validate().map_err(|e| format!("scene: {e}"))?;
    Ok((integrator, settings))
}

/// `gravity`, `drag`, `wind`.
fn environment(scene: &Value, system: &mut MassSpringSystem) -> Result<(), Failure> {
    if let Some(g) = scene.get("gravity") {
        system.environment.gravity = vec3(g, "gravity")?;
    }
    if let Some(w) = scene.get("wind") {
        system.environment.wind = vec3(w, "wind")?;
    }
    if let Some(d) = scene.get("drag") {
        let drag = number(d, "drag")?;
        if !(drag.is_finite() && drag >= 0.0) {
            return Err(format!("scene: `drag` must be non-negative, got {drag}").into());
        }
        system.environment.drag = drag;
    }
    Ok(())
}

const KNOWN_KEYS: [&str; 13] = [
    "object",
    "material",
    "pins",
    "colliders",
    "gravity",
    "drag",
    "wind",
    "integrator",
    "dt",
    "substeps",
    "iterations",
    "name",
    "description",
];

/// Builds a mass-spring scene's stepper (see the module documentation).
pub fn build(run: &Run, precision: Precision) -> Result<Box<dyn Stepper>, Failure> {
    let scene = run.scene;
    let map = scene.as_object().ok_or("scene must be a JSON object")?;
    for key in map.keys() {
        if !KNOWN_KEYS.contains(&key.as_str()) {
            return Err(format!("scene: unknown key `{key}`").into());
        }
    }
    let params = material(scene)?;
    let (integrator, settings) = stepping(scene)?;
    let mut body = body(run, &params)?;
    pins(scene, &mut body)?;
    body.system.colliders = colliders(scene)?;
    environment(scene, &mut body.system)?;
    let faces = std::mem::take(&mut body.faces);
    let n = body.system.len();
    let realtime = match (precision, integrator) {
        (Precision::F32, MassSpringIntegrator::SymplecticEuler) => Some(RealtimeKind::Explicit(
            ExplicitClothF32::new(&body.system, settings).map_err(|e| format!("scene: {e}"))?,
        )),
        (Precision::F32, MassSpringIntegrator::Xpbd) => Some(RealtimeKind::Xpbd(
            XpbdF32::new(&body.system, settings).map_err(|e| format!("scene: {e}"))?,
        )),
        _ => None,
    };
    match realtime {
        Some(kind) => {
            let pos = body.system.particles.pos.clone();
            Ok(Box::new(SpringsF32 {
                kind,
                system: body.system,
                integrator,
                pos,
                faces,
            }))
        }
        None => {
            let sim = MassSpringSimulation::new(body.system, integrator, settings)
                .map_err(|e| format!("scene: {e}"))?;
            Ok(Box::new(SpringsF64 {
                sim,
                integrator,
                faces,
                particles: n,
            }))
        }
    }
}

/// The statistics of one frame of a mass-spring scene.
fn stats(time: f64, energy: Energy, max_strain: f64, finite: bool) -> FrameStats {
    // JSON has no NaN or infinity: non-finite values are written as null.
    let num = |x: f64| {
        if x.is_finite() {
            Value::from(x)
        } else {
            Value::Null
        }
    };
    let mut m = Map::new();
    m.insert("time".into(), num(time));
    m.insert("kinetic".into(), num(energy.kinetic));
    m.insert("potential".into(), num(energy.potential));
    m.insert("total".into(), num(energy.total));
    m.insert("max_strain".into(), num(max_strain));
    m.insert("finite".into(), Value::from(finite));
    m
}

/// A mass-spring scene on the f64 integrators.
struct SpringsF64 {
    sim: MassSpringSimulation,
    integrator: MassSpringIntegrator,
    faces: Vec<[u32; 3]>,
    particles: usize,
}

impl Stepper for SpringsF64 {
    fn vertex_count(&self) -> usize {
        self.particles
    }
    fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }
    fn positions(&mut self) -> (&[DVec3], &[[u32; 3]]) {
        (&self.sim.system.particles.pos, &self.faces)
    }
    fn positions_f32(&self, out: &mut [Vec3]) {
        for (o, p) in out.iter_mut().zip(&self.sim.system.particles.pos) {
            *o = p.as_vec3();
        }
    }
    fn step(&mut self) -> Result<FrameStats, Failure> {
        let r = self.sim.step()?;
        Ok(stats(r.time, r.energy, r.max_strain, r.finite))
    }
    fn dt(&self) -> f64 {
        self.sim.options().dt
    }
    fn path(&self) -> String {
        format!("{}-f64", self.integrator.name())
    }
    fn describe(&self) -> String {
        format!("{} in f64 (MassSpringSimulation)", self.integrator.name())
    }
}

/// The f32 real-time paths.
enum RealtimeKind {
    Explicit(ExplicitClothF32),
    Xpbd(XpbdF32),
}

/// A mass-spring scene on an f32 real-time path; `system` keeps the springs for the
/// strain statistic, `pos` the state converted to f64 after each frame.
struct SpringsF32 {
    kind: RealtimeKind,
    system: MassSpringSystem,
    integrator: MassSpringIntegrator,
    pos: Vec<DVec3>,
    faces: Vec<[u32; 3]>,
}

impl SpringsF32 {
    fn state(&self) -> &[Vec3A] {
        match &self.kind {
            RealtimeKind::Explicit(s) => s.positions(),
            RealtimeKind::Xpbd(s) => s.positions(),
        }
    }
}

impl Stepper for SpringsF32 {
    fn vertex_count(&self) -> usize {
        self.pos.len()
    }
    fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }
    fn positions(&mut self) -> (&[DVec3], &[[u32; 3]]) {
        (&self.pos, &self.faces)
    }
    fn positions_f32(&self, out: &mut [Vec3]) {
        for (o, p) in out.iter_mut().zip(self.state()) {
            *o = Vec3::from(*p);
        }
    }
    fn step(&mut self) -> Result<FrameStats, Failure> {
        let (time, energy) = match &mut self.kind {
            RealtimeKind::Explicit(s) => {
                s.step()?;
                (s.time(), s.energy())
            }
            RealtimeKind::Xpbd(s) => {
                s.step()?;
                (s.time(), s.energy())
            }
        };
        let state = match &self.kind {
            RealtimeKind::Explicit(s) => s.positions(),
            RealtimeKind::Xpbd(s) => s.positions(),
        };
        for (o, p) in self.pos.iter_mut().zip(state) {
            *o = p.as_dvec3();
        }
        let max_strain = self.system.springs.max_strain(&self.pos);
        let finite = energy.total.is_finite() && self.pos.iter().all(|p| p.is_finite());
        Ok(stats(time, energy, max_strain, finite))
    }
    fn dt(&self) -> f64 {
        match &self.kind {
            RealtimeKind::Explicit(s) => s.options().dt,
            RealtimeKind::Xpbd(s) => s.options().dt,
        }
    }
    fn path(&self) -> String {
        format!("{}-f32", self.integrator.name())
    }
    fn describe(&self) -> String {
        format!(
            "{} on the f32 real-time path ({})",
            self.integrator.name(),
            match self.kind {
                RealtimeKind::Explicit(_) => "ExplicitClothF32",
                RealtimeKind::Xpbd(_) => "XpbdF32",
            }
        )
    }
}
