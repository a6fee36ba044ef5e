//! Mass-spring scenes of `sinew simulate` (cloth, rope, triangle meshes, tet edges).
//!
//! The scene keys are documented in `docs/scenes.md`. The scene is read into a
//! [`MassSpringSystem`], stepped `--frames` times with the chosen integrator, and written
//! as OBJ (particle positions in vertex order, then faces) and per-frame statistics. A
//! run whose explicit integrator blows up exits non-zero with the critical-time-step
//! error, after writing the statistics of the frames it completed.

use std::io::{IsTerminal, Write};
use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{Map, Value};
use sinew::geometry::glam::DVec3;
use sinew::geometry::{generate, io};
use sinew::solver::Error as SolverError;
use sinew::solver::sim::{
    ClothParams, Collider, MassSpringIntegrator, MassSpringSimulation, MassSpringStepOptions,
    MassSpringStepReport, MassSpringSystem, Shape, cloth_from_mesh, cloth_grid, grid_corner, rope,
    tet_springs,
};

use crate::Failure;
use crate::simulate::Run;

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

fn write_obj(path: &Path, positions: &[DVec3], faces: &[[u32; 3]]) -> Result<(), Failure> {
    let file = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    let mut write = || -> std::io::Result<()> {
        for p in positions {
            writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
        }
        for f in faces {
            writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
        }
        w.flush()
    };
    write().map_err(|e| format!("{}: {e}", path.display()).into())
}

fn write_stats(path: &Path, frames: &[MassSpringStepReport]) -> Result<(), Failure> {
    let frames: Vec<Value> = frames
        .iter()
        .map(|r| {
            // JSON has no NaN or infinity: non-finite values are written as null.
            let num = |x: f64| {
                if x.is_finite() {
                    Value::from(x)
                } else {
                    Value::Null
                }
            };
            serde_json::json!({
                "time": num(r.time),
                "kinetic": num(r.energy.kinetic),
                "potential": num(r.energy.potential),
                "total": num(r.energy.total),
                "max_strain": num(r.max_strain),
                "finite": r.finite,
            })
        })
        .collect();
    let text = serde_json::to_string_pretty(&serde_json::json!({ "frames": frames }))?;
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()).into())
}

/// Runs a mass-spring scene.
pub fn run(run: &Run) -> Result<(), Failure> {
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
    let mut sim = MassSpringSimulation::new(body.system, integrator, settings)
        .map_err(|e| format!("scene: {e}"))?;

    let args = run.args;
    if let Some(dir) = &args.out_dir {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let progress = if args.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let bar = ProgressBar::new(args.frames as u64);
        if let Ok(style) = ProgressStyle::with_template("{bar:40} {pos}/{len} frames {msg}") {
            bar.set_style(style);
        }
        bar
    };
    let mut reports = Vec::with_capacity(args.frames);
    let mut failure = None;
    for frame in 0..args.frames {
        match sim.step() {
            Ok(report) => reports.push(report),
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
        if let Some(dir) = &args.out_dir {
            let path = dir.join(format!("frame_{frame:04}.obj"));
            write_obj(&path, &sim.system.particles.pos, &faces)?;
        }
        progress.inc(1);
    }
    progress.finish_and_clear();
    if let Some(path) = &args.stats {
        write_stats(path, &reports)?;
    }
    if let Some(e) = failure {
        return Err(format!("simulation stopped: {e}").into());
    }
    if let Some(path) = &args.out {
        write_obj(path, &sim.system.particles.pos, &faces)?;
    }
    Ok(())
}
