//! The XPBD cloth kernels, `xpbd_cloth.wgsl`: their `#[repr(C)]` mirrors, the f32
//! model in the CPU solver's sweep order, the CPU twin and the GPU object.

use glam::{DVec3, Vec3, Vec4};
use wgpu::util::DeviceExt;

#[cfg(not(target_arch = "wasm32"))]
use super::read_vec3s;
use super::{XPBD_SOURCE, check_len, common, pipeline, to_f32, to_f32x3, whole, workgroups};
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::gpu::skinning::{checked, layout_entry, require_compute, storage_buffer, to_u32};
use crate::sim::model::distance::{self, Distance};
use crate::sim::xpbd::Xpbd;
use crate::sim::{Collider, MassSpringSystem, Shape};

/// Mirror of the WGSL `XpbdParams` uniform (binding 0 of `xpbd_cloth.wgsl`), 64 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct XpbdParams {
    /// Gravitational acceleration (m/s^2).
    pub gravity: [f32; 3],
    /// Linear air drag (N s/m per particle).
    pub drag: f32,
    /// Wind velocity (m/s).
    pub wind: [f32; 3],
    /// Substep (s).
    pub h: f32,
    /// Number of particles.
    pub particle_count: u32,
    /// Number of constraints.
    pub constraint_count: u32,
    /// `1 / h`.
    pub inv_h: f32,
    /// `1 / h^2`.
    pub inv_h2: f32,
    /// Number of colliders (binding 8).
    pub collider_count: u32,
    /// Number of handles (binding 9).
    pub handle_count: u32,
    /// Padding to 64 bytes.
    pub _pad: [u32; 2],
}

/// [`GpuCollider::kind`] of a plane.
pub const COLLIDER_PLANE: u32 = 0;
/// [`GpuCollider::kind`] of a sphere.
pub const COLLIDER_SPHERE: u32 = 1;
/// [`GpuCollider::kind`] of a capsule.
pub const COLLIDER_CAPSULE: u32 = 2;

/// Mirror of the WGSL `Collider` (binding 8 of `xpbd_cloth.wgsl`): one static collider
/// of [`crate::sim::Collider`] in f32, 48 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuCollider {
    /// Plane: a point on it; sphere: the centre; capsule: one end of the axis.
    pub a: [f32; 3],
    /// [`COLLIDER_PLANE`], [`COLLIDER_SPHERE`] or [`COLLIDER_CAPSULE`].
    pub kind: u32,
    /// Plane: the outward unit normal; capsule: the other end of the axis; sphere: unused.
    pub b: [f32; 3],
    /// Radius of a sphere or capsule (m); unused for a plane.
    pub radius: f32,
    /// Coefficient of restitution in `[0, 1]`.
    pub restitution: f32,
    /// Coulomb friction coefficient.
    pub friction: f32,
    /// Padding to 48 bytes.
    pub _pad: [u32; 2],
}

/// Mirror of the WGSL `HandleTarget` (binding 9 of `xpbd_cloth.wgsl`): where a handle's
/// particle must be at the end of the substep, 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuHandleTarget {
    /// Target position (m).
    pub position: [f32; 3],
    /// The handle's particle (pinned: inverse mass 0).
    pub particle: u32,
}

/// Mirror of the WGSL `ColourRange` uniform (binding 1 of `xpbd_cloth.wgsl`): the sweep
/// slots of one colour, 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ColourRange {
    /// First sweep slot.
    pub offset: u32,
    /// Number of constraints.
    pub count: u32,
    /// Padding to 16 bytes.
    pub _pad: [u32; 2],
}

/// Mirror of the WGSL `DistanceConstraint`: one spring as an XPBD constraint, 32 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct DistanceConstraint {
    /// First end.
    pub i: u32,
    /// Second end.
    pub j: u32,
    /// Rest length (m).
    pub rest: f32,
    /// Compliance `alpha = 1/k` (m/N); read only when `enabled` is 1.
    pub compliance: f32,
    /// Damping `beta` along the constraint (N s/m).
    pub damping: f32,
    /// 0 for a spring of stiffness 0 (infinite compliance, no constraint), else 1.
    pub enabled: u32,
    /// Padding to 32 bytes.
    pub _pad: [u32; 2],
}

// ---------------------------------------------------------------------------------------
// XPBD: the model and its CPU twin.

/// The f32 image of a mass-spring system for the XPBD kernels: uniform, colour ranges,
/// inverse masses, constraints in the CPU solver's sweep order, state and multipliers.
#[derive(Clone, Debug, PartialEq)]
pub struct XpbdCloth {
    /// Binding 0.
    pub params: XpbdParams,
    /// Binding 1, one per colour: the sweep slots of each colour.
    pub colours: Vec<ColourRange>,
    /// Gauss-Seidel sweeps per substep.
    pub iterations: usize,
    /// Binding 2: inverse masses (0 = pinned).
    pub inv_mass: Vec<f32>,
    /// Binding 3: constraints in sweep order.
    pub constraints: Vec<DistanceConstraint>,
    /// Binding 4: positions.
    pub pos: Vec<Vec4>,
    /// Binding 5: positions at the start of the substep.
    pub prev: Vec<Vec4>,
    /// Binding 6: velocities.
    pub vel: Vec<Vec4>,
    /// Binding 7: multipliers, one per constraint.
    pub lambda: Vec<f32>,
    /// Binding 8: the system's colliders, in order.
    pub colliders: Vec<GpuCollider>,
    /// Binding 9: the system's handles, in order, with the targets of the next substep
    /// ([`XpbdCloth::set_handle_targets`]).
    pub handles: Vec<GpuHandleTarget>,
}

/// The f32 image of a collider.
fn gpu_collider(index: usize, collider: &Collider) -> Result<GpuCollider> {
    let what = "colliders";
    let (kind, a, b, radius) = match collider.shape {
        Shape::Plane { point, normal } => (COLLIDER_PLANE, point, normal, 0.0),
        Shape::Sphere { center, radius } => (COLLIDER_SPHERE, center, DVec3::ZERO, radius),
        Shape::Capsule { a, b, radius } => (COLLIDER_CAPSULE, a, b, radius),
    };
    Ok(GpuCollider {
        a: to_f32x3(what, index, a)?,
        kind,
        b: to_f32x3(what, index, b)?,
        radius: to_f32(what, index, radius)?,
        restitution: to_f32(what, index, collider.restitution)?,
        friction: to_f32(what, index, collider.friction)?,
        _pad: [0; 2],
    })
}

impl XpbdCloth {
    /// The f32 image of `system` for substeps of `h` (s) with `iterations` sweeps each,
    /// coloured and ordered exactly as [`Xpbd::new`] colours the system (compliance
    /// `1/k`, damping `c` of each spring; a spring of stiffness 0 is disabled, as the CPU
    /// solver skips it). The system's colliders (every [`Shape`]) and handles are taken
    /// along, the handles' targets at time 0 (set them with
    /// [`XpbdCloth::set_handle_targets`] before each substep when they move).
    ///
    /// Errors: [`Error::InvalidParameter`] for a non-positive `h`, an empty system, a
    /// negative inverse mass or `iterations == 0`; [`Error::NonFinite`] for a value that is
    /// not finite in f32 (positions, velocities, environment, springs, colliders, handle
    /// targets).
    pub fn new(system: &MassSpringSystem, h: f64, iterations: usize) -> Result<Self> {
        if iterations == 0 {
            return Err(Error::invalid_parameter("iterations", "must be at least 1"));
        }
        let (gravity, drag, wind, h32, inv_mass, pos, vel) = common(system, h, true)?;
        let n = pos.len();
        let springs = &system.springs;
        let xpbd = Xpbd::new(system)?;
        let mut constraints = Vec::with_capacity(springs.len());
        for s in xpbd.sweep_order() {
            let [i, j] = springs.ends[s];
            let k = springs.stiffness[s];
            let enabled = k > 0.0 && (1.0 / k) as f32 > 0.0;
            constraints.push(DistanceConstraint {
                i,
                j,
                rest: to_f32("spring rest lengths", s, springs.rest[s])?,
                compliance: if enabled {
                    to_f32("spring compliances (1 / stiffness)", s, 1.0 / k)?
                } else {
                    0.0
                },
                damping: to_f32("spring damping coefficients", s, springs.damping[s])?,
                enabled: u32::from(enabled),
                _pad: [0; 2],
            });
        }
        let m = to_u32("springs (constraint count)", constraints.len())?;
        let colliders = system
            .colliders
            .iter()
            .enumerate()
            .map(|(c, collider)| gpu_collider(c, collider))
            .collect::<Result<Vec<_>>>()?;
        let collider_count = to_u32("colliders", colliders.len())?;
        let mut handles = Vec::with_capacity(system.handles().len());
        for (k, handle) in system.handles().iter().enumerate() {
            handles.push(GpuHandleTarget {
                position: to_f32x3("handle targets", k, handle.target.at(0.0))?,
                particle: to_u32("handles (particle)", handle.particle)?,
            });
        }
        let handle_count = to_u32("handles", handles.len())?;
        let offsets = xpbd.colour_offsets();
        let colours = offsets
            .windows(2)
            .map(|w| {
                Ok(ColourRange {
                    offset: to_u32("colour offsets", w[0])?,
                    count: to_u32("colour sizes", w[1] - w[0])?,
                    _pad: [0; 2],
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(XpbdCloth {
            params: XpbdParams {
                gravity,
                drag,
                wind,
                h: h32,
                particle_count: n as u32,
                constraint_count: m,
                inv_h: (1.0 / h) as f32,
                inv_h2: (1.0 / (h * h)) as f32,
                collider_count,
                handle_count,
                _pad: [0; 2],
            },
            colours,
            iterations,
            inv_mass,
            lambda: vec![0.0; constraints.len()],
            constraints,
            prev: pos.clone(),
            pos,
            vel,
            colliders,
            handles,
        })
    }

    /// Sets every handle's target to where `system`'s handle of the same number is at time
    /// `t` (s): call it with the end time of the next substep before stepping it (the
    /// targets of [`crate::sim::MassSpringSimulation`] at a substep from `t - h` to `t`).
    /// Allocation-free.
    ///
    /// Errors: [`Error::DimensionMismatch`] when `system` has a different number of
    /// handles, [`Error::NonFinite`] (`"handle targets"`, the handle) for a target that is
    /// not finite in f32.
    pub fn set_handle_targets(&mut self, system: &MassSpringSystem, t: f64) -> Result<()> {
        check_len("handles", self.handles.len(), system.handles().len())?;
        for (k, (slot, handle)) in self.handles.iter_mut().zip(system.handles()).enumerate() {
            slot.position = to_f32x3("handle targets", k, handle.target.at(t))?;
        }
        Ok(())
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether there are no particles (never, for a model made by [`XpbdCloth::new`]).
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// `substeps` substeps of the CPU twin on this model's state (allocation-free).
    ///
    /// Errors: as [`xpbd_substep_cpu`] when the public arrays were resized.
    pub fn substep_cpu(&mut self, substeps: usize) -> Result<()> {
        for _ in 0..substeps {
            xpbd_substep_cpu(
                &self.params,
                &self.colours,
                self.iterations,
                &self.inv_mass,
                &self.constraints,
                &mut self.pos,
                &mut self.prev,
                &mut self.vel,
                &mut self.lambda,
                &self.colliders,
                &self.handles,
            )?;
        }
        Ok(())
    }

    /// Positions as 3-vectors.
    pub fn positions(&self) -> Vec<Vec3> {
        self.pos.iter().map(|p| p.truncate()).collect()
    }
}

/// CPU twin of `xpbd_cloth.wgsl`: one XPBD substep in f32 (drive the handles, predict,
/// `iterations` sweeps over `colours` in order, velocity update, contacts with
/// `colliders`, settle the handles), the kernels' arithmetic in their order (the
/// projection is [`distance::project`], which the kernel computes as
/// `distance_project` of `shared/springs.wgsl`), arguments in binding order.
/// Constraints and handles with a particle out of range are skipped (as the kernels
/// do); colour ranges are clipped to the constraints.
///
/// Errors: [`Error::DimensionMismatch`] when an array's length does not match
/// `params.particle_count` or `params.constraint_count`.
#[allow(clippy::too_many_arguments)]
pub fn xpbd_substep_cpu(
    params: &XpbdParams,
    colours: &[ColourRange],
    iterations: usize,
    inv_mass: &[f32],
    constraints: &[DistanceConstraint],
    pos: &mut [Vec4],
    prev: &mut [Vec4],
    vel: &mut [Vec4],
    lambda: &mut [f32],
    colliders: &[GpuCollider],
    handles: &[GpuHandleTarget],
) -> Result<()> {
    let n = params.particle_count as usize;
    let m = params.constraint_count as usize;
    check_len("colliders", params.collider_count as usize, colliders.len())?;
    check_len("handles", params.handle_count as usize, handles.len())?;
    check_len("inv_mass", n, inv_mass.len())?;
    check_len("constraints", m, constraints.len())?;
    check_len("pos", n, pos.len())?;
    check_len("prev", n, prev.len())?;
    check_len("vel", n, vel.len())?;
    check_len("lambda", m, lambda.len())?;
    let gravity = Vec3::from_array(params.gravity);
    let wind = Vec3::from_array(params.wind);
    let h = params.h;
    // drive_handles
    for handle in handles {
        let p = handle.particle as usize;
        if p < n {
            vel[p] = ((Vec3::from_array(handle.position) - pos[p].truncate()) / h).extend(0.0);
        }
    }
    // predict
    for i in 0..n {
        let x = pos[i].truncate();
        let mut v = vel[i].truncate();
        let w = inv_mass[i];
        if w > 0.0 {
            v += h * (gravity - params.drag * w * (v - wind));
        }
        prev[i] = x.extend(0.0);
        vel[i] = v.extend(0.0);
        pos[i] = (x + h * v).extend(0.0);
    }
    lambda.fill(0.0);
    // project, colour by colour
    for _ in 0..iterations {
        for colour in colours {
            let start = (colour.offset as usize).min(m);
            let end = start.saturating_add(colour.count as usize).min(m);
            for k in start..end {
                let con = constraints[k];
                if con.enabled == 0 || con.i as usize >= n || con.j as usize >= n {
                    continue;
                }
                let (i, j) = (con.i as usize, con.j as usize);
                let (wi, wj) = (inv_mass[i], inv_mass[j]);
                let wsum = wi + wj;
                if wsum == 0.0 {
                    continue;
                }
                let constants = Distance::new(
                    con.rest,
                    con.compliance,
                    con.damping,
                    wsum,
                    params.inv_h,
                    params.inv_h2,
                );
                let (pi, pj, dlambda) = distance::project(
                    pos[i].truncate(),
                    pos[j].truncate(),
                    prev[i].truncate(),
                    prev[j].truncate(),
                    wi,
                    wj,
                    lambda[k],
                    &constants,
                );
                lambda[k] += dlambda;
                pos[i] = pi.extend(0.0);
                pos[j] = pj.extend(0.0);
            }
        }
    }
    // update velocities
    for i in 0..n {
        vel[i] = ((pos[i].truncate() - prev[i].truncate()) / h).extend(0.0);
    }
    // collide
    if !colliders.is_empty() {
        for i in 0..n {
            if inv_mass[i] == 0.0 {
                continue;
            }
            let mut x = pos[i].truncate();
            let mut v = vel[i].truncate();
            for c in colliders {
                resolve_contact_f32(c, &mut x, &mut v);
            }
            pos[i] = x.extend(0.0);
            vel[i] = v.extend(0.0);
        }
    }
    // settle_handles
    for handle in handles {
        let p = handle.particle as usize;
        if p < n {
            pos[p] = Vec3::from_array(handle.position).extend(0.0);
            vel[p] = Vec4::ZERO;
        }
    }
    Ok(())
}

/// Signed distance of `x` to `c`'s surface and the outward unit normal there, in f32 as
/// the kernel's `signed_distance` computes them (the formulas of
/// [`Collider::signed_distance`]).
fn signed_distance_f32(c: &GpuCollider, x: Vec3) -> (f32, Vec3) {
    let a = Vec3::from_array(c.a);
    let b = Vec3::from_array(c.b);
    if c.kind == COLLIDER_PLANE {
        return ((x - a).dot(b), b);
    }
    let mut center = a;
    if c.kind == COLLIDER_CAPSULE {
        let ab = b - a;
        let len2 = ab.dot(ab);
        let t = if len2 > 0.0 {
            ((x - a).dot(ab) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        center = a + t * ab;
    }
    let r = x - center;
    let len = r.length();
    let n = if len > 0.0 { r / len } else { Vec3::Y };
    (len - c.radius, n)
}

/// [`Collider::resolve`] in f32, as the kernel's `collide` computes it for one collider.
fn resolve_contact_f32(c: &GpuCollider, x: &mut Vec3, v: &mut Vec3) {
    let (phi, n) = signed_distance_f32(c, *x);
    if phi >= 0.0 {
        return;
    }
    *x -= phi * n;
    let vn = v.dot(n);
    if vn < 0.0 {
        let vt = *v - vn * n;
        let normal_impulse = (1.0 + c.restitution) * -vn;
        let speed = vt.length();
        let keep = if speed > 0.0 {
            (1.0 - c.friction * normal_impulse / speed).max(0.0)
        } else {
            0.0
        };
        *v = -c.restitution * vn * n + keep * vt;
    }
}

/// A cloth (any mass-spring system) resident on the GPU, stepped by the XPBD kernels
/// (`xpbd_cloth.wgsl`): per substep one `drive_handles` dispatch (with handles), one
/// `predict` dispatch, `iterations` times one `project` dispatch per colour, one
/// `update_velocity` dispatch, one `collide` dispatch (with colliders) and one
/// `settle_handles` dispatch (with handles), all in one compute pass (wgpu orders the
/// dispatches of a pass, so each sees the previous one's writes).
#[derive(Debug)]
pub struct XpbdClothGpu {
    drive_handles: wgpu::ComputePipeline,
    predict: wgpu::ComputePipeline,
    project: wgpu::ComputePipeline,
    update_velocity: wgpu::ComputePipeline,
    collide: wgpu::ComputePipeline,
    settle_handles: wgpu::ComputePipeline,
    handles: wgpu::Buffer,
    handle_count: usize,
    /// Workgroups of the handle kernels (0: no handles) and of `collide` (0: no colliders).
    handle_workgroups: u32,
    collide_workgroups: u32,
    /// One per colour (at least one): the same buffers, each with its colour's range.
    bind_groups: Vec<wgpu::BindGroup>,
    /// Workgroups of each colour's `project` dispatch.
    colour_workgroups: Vec<u32>,
    pos: wgpu::Buffer,
    vel: wgpu::Buffer,
    particle_count: usize,
    iterations: usize,
    particle_workgroups: u32,
    predict_workgroups: u32,
}

impl XpbdClothGpu {
    /// Compiles the three entry points and uploads `model` (made by [`XpbdCloth::new`]).
    ///
    /// Errors: [`Error::NoAdapter`] when the device has no compute shaders,
    /// [`Error::DimensionMismatch`] for a model whose arrays disagree,
    /// [`Error::InvalidParameter`] for zero iterations, a colour range past the
    /// constraints, buffers or dispatches over the device's limits, [`Error::Gpu`] when
    /// wgpu rejects the shader or a resource.
    pub fn new(ctx: &GpuContext, model: &XpbdCloth) -> Result<Self> {
        require_compute(ctx)?;
        let n = model.params.particle_count as usize;
        let m = model.params.constraint_count as usize;
        if n == 0 {
            return Err(Error::invalid_parameter("model", "no particles"));
        }
        if model.iterations == 0 {
            return Err(Error::invalid_parameter("iterations", "must be at least 1"));
        }
        check_len("inv_mass", n, model.inv_mass.len())?;
        check_len("constraints", m, model.constraints.len())?;
        check_len("pos", n, model.pos.len())?;
        check_len("prev", n, model.prev.len())?;
        check_len("vel", n, model.vel.len())?;
        check_len("lambda", m, model.lambda.len())?;
        check_len(
            "colliders",
            model.params.collider_count as usize,
            model.colliders.len(),
        )?;
        check_len(
            "handles",
            model.params.handle_count as usize,
            model.handles.len(),
        )?;
        for (c, colour) in model.colours.iter().enumerate() {
            if colour.offset as u64 + colour.count as u64 > m as u64 {
                return Err(Error::invalid_parameter(
                    "colours",
                    format!(
                        "colour {c} spans slots {}..{}, past the {m} constraints",
                        colour.offset,
                        colour.offset as u64 + colour.count as u64
                    ),
                ));
            }
        }
        let particle_workgroups = workgroups(ctx, "model (particle count)", n as u32)?;
        let predict_workgroups = workgroups(ctx, "model (constraint count)", n.max(m) as u32)?;
        let handle_workgroups = workgroups(ctx, "handles", model.params.handle_count)?;
        let collide_workgroups = if model.colliders.is_empty() {
            0
        } else {
            particle_workgroups
        };
        let colour_workgroups = model
            .colours
            .iter()
            .map(|c| workgroups(ctx, "colours (constraints per colour)", c.count))
            .collect::<Result<Vec<_>>>()?;
        let device = &ctx.device;
        let empty = wgpu::BufferUsages::empty();
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("xpbd params"),
            contents: bytemuck::bytes_of(&model.params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        // All colour ranges in one uniform buffer, each at an offset the device accepts.
        let align = u64::from(device.limits().min_uniform_buffer_offset_alignment);
        let record = std::mem::size_of::<ColourRange>() as u64;
        let stride = record.div_ceil(align) * align;
        let ranges: Vec<ColourRange> = if model.colours.is_empty() {
            vec![ColourRange {
                offset: 0,
                count: 0,
                _pad: [0; 2],
            }]
        } else {
            model.colours.clone()
        };
        let mut colour_bytes = vec![0u8; stride as usize * ranges.len()];
        for (c, range) in ranges.iter().enumerate() {
            let at = c * stride as usize;
            colour_bytes[at..at + record as usize].copy_from_slice(bytemuck::bytes_of(range));
        }
        let colour_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("xpbd colours"),
            contents: &colour_bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let inv_mass = storage_buffer(
            ctx,
            "xpbd inverse masses",
            bytemuck::cast_slice(&model.inv_mass),
            empty,
        )?;
        let constraints = storage_buffer(
            ctx,
            "xpbd constraints",
            bytemuck::cast_slice(&model.constraints),
            empty,
        )?;
        let copy = wgpu::BufferUsages::COPY_SRC;
        let pos = storage_buffer(
            ctx,
            "xpbd positions",
            bytemuck::cast_slice(&model.pos),
            copy,
        )?;
        let prev = storage_buffer(
            ctx,
            "xpbd previous positions",
            bytemuck::cast_slice(&model.prev),
            copy,
        )?;
        let vel = storage_buffer(
            ctx,
            "xpbd velocities",
            bytemuck::cast_slice(&model.vel),
            copy,
        )?;
        let lambda = storage_buffer(
            ctx,
            "xpbd multipliers",
            bytemuck::cast_slice(&model.lambda),
            copy,
        )?;
        let colliders = storage_buffer(
            ctx,
            "xpbd colliders",
            bytemuck::cast_slice(&model.colliders),
            empty,
        )?;
        let handles = storage_buffer(
            ctx,
            "xpbd handle targets",
            bytemuck::cast_slice(&model.handles),
            empty,
        )?;
        let (kernels, bind_groups) = checked(ctx, "xpbd_cloth.wgsl", || {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("xpbd_cloth.wgsl"),
                source: wgpu::ShaderSource::Wgsl(XPBD_SOURCE.into()),
            });
            let read = wgpu::BufferBindingType::Storage { read_only: true };
            let write = wgpu::BufferBindingType::Storage { read_only: false };
            let uniform = wgpu::BufferBindingType::Uniform;
            let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("xpbd_cloth layout"),
                entries: &[
                    layout_entry(0, uniform),
                    layout_entry(1, uniform),
                    layout_entry(2, read),
                    layout_entry(3, read),
                    layout_entry(4, write),
                    layout_entry(5, write),
                    layout_entry(6, write),
                    layout_entry(7, write),
                    layout_entry(8, read),
                    layout_entry(9, read),
                ],
            });
            let kernels = [
                "drive_handles",
                "predict",
                "project",
                "update_velocity",
                "collide",
                "settle_handles",
            ]
            .map(|entry| pipeline(device, entry, &module, entry, &layout));
            let groups = (0..ranges.len())
                .map(|c| {
                    device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("xpbd_cloth bind group"),
                        layout: &layout,
                        entries: &[
                            whole(0, &params),
                            wgpu::BindGroupEntry {
                                binding: 1,
                                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                    buffer: &colour_buffer,
                                    offset: c as u64 * stride,
                                    size: wgpu::BufferSize::new(record),
                                }),
                            },
                            whole(2, &inv_mass),
                            whole(3, &constraints),
                            whole(4, &pos),
                            whole(5, &prev),
                            whole(6, &vel),
                            whole(7, &lambda),
                            whole(8, &colliders),
                            whole(9, &handles),
                        ],
                    })
                })
                .collect::<Vec<_>>();
            (kernels, groups)
        })?;
        let [
            drive_handles,
            predict,
            project,
            update_velocity,
            collide,
            settle_handles,
        ] = kernels;
        Ok(XpbdClothGpu {
            drive_handles,
            predict,
            project,
            update_velocity,
            collide,
            settle_handles,
            handles,
            handle_count: model.handles.len(),
            handle_workgroups,
            collide_workgroups,
            bind_groups,
            colour_workgroups,
            pos,
            vel,
            particle_count: n,
            iterations: model.iterations,
            particle_workgroups,
            predict_workgroups,
        })
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particle_count
    }

    /// Whether there are no particles (never: [`XpbdClothGpu::new`] refuses that).
    pub fn is_empty(&self) -> bool {
        self.particle_count == 0
    }

    /// Records `substeps` substeps into `encoder` (one compute pass); nothing is
    /// submitted.
    pub fn dispatch(&self, encoder: &mut wgpu::CommandEncoder, substeps: usize) {
        if substeps == 0 {
            return;
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("xpbd_cloth"),
            timestamp_writes: None,
        });
        for _ in 0..substeps {
            pass.set_bind_group(0, &self.bind_groups[0], &[]);
            if self.handle_workgroups > 0 {
                pass.set_pipeline(&self.drive_handles);
                pass.dispatch_workgroups(self.handle_workgroups, 1, 1);
            }
            pass.set_pipeline(&self.predict);
            pass.dispatch_workgroups(self.predict_workgroups, 1, 1);
            pass.set_pipeline(&self.project);
            for _ in 0..self.iterations {
                for (group, &count) in self.bind_groups.iter().zip(&self.colour_workgroups) {
                    if count > 0 {
                        pass.set_bind_group(0, group, &[]);
                        pass.dispatch_workgroups(count, 1, 1);
                    }
                }
            }
            pass.set_pipeline(&self.update_velocity);
            pass.set_bind_group(0, &self.bind_groups[0], &[]);
            pass.dispatch_workgroups(self.particle_workgroups, 1, 1);
            if self.collide_workgroups > 0 {
                pass.set_pipeline(&self.collide);
                pass.dispatch_workgroups(self.collide_workgroups, 1, 1);
            }
            if self.handle_workgroups > 0 {
                pass.set_pipeline(&self.settle_handles);
                pass.dispatch_workgroups(self.handle_workgroups, 1, 1);
            }
        }
    }

    /// Uploads the handle targets of `model` ([`XpbdCloth::set_handle_targets`]) for the
    /// substeps submitted after this call (wgpu applies the write before the next
    /// submission). Moving handles need one target per substep: write, then submit one
    /// substep, and again; fixed handles need nothing after [`XpbdClothGpu::new`].
    ///
    /// Errors: [`Error::DimensionMismatch`] when `model` has a different number of
    /// handles.
    pub fn write_handles(&self, ctx: &GpuContext, model: &XpbdCloth) -> Result<()> {
        check_len("handles", self.handle_count, model.handles.len())?;
        if !model.handles.is_empty() {
            ctx.queue
                .write_buffer(&self.handles, 0, bytemuck::cast_slice(&model.handles));
        }
        Ok(())
    }

    /// Records and submits `substeps` substeps (does not wait).
    ///
    /// Errors: [`Error::Gpu`] when wgpu reports a validation error.
    pub fn step(&self, ctx: &GpuContext, substeps: usize) -> Result<()> {
        checked(ctx, "xpbd_cloth dispatch", || {
            let mut encoder = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("xpbd_cloth"),
                });
            self.dispatch(&mut encoder, substeps);
            ctx.queue.submit([encoder.finish()]);
        })
    }

    /// The positions buffer (`vec4<f32>` per particle, `w` = 0, usage
    /// `STORAGE | COPY_SRC | COPY_DST`).
    pub fn position_buffer(&self) -> &wgpu::Buffer {
        &self.pos
    }

    /// The velocities buffer (`vec4<f32>` per particle, `w` = 0, usage
    /// `STORAGE | COPY_SRC | COPY_DST`).
    pub fn velocity_buffer(&self) -> &wgpu::Buffer {
        &self.vel
    }

    /// Reads the positions back (blocking; native only).
    ///
    /// Errors: [`Error::Gpu`] when the readback fails.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn positions(&self, ctx: &GpuContext) -> Result<Vec<Vec3>> {
        read_vec3s(ctx, &self.pos, self.particle_count)
    }

    /// Reads the velocities back (blocking; native only).
    ///
    /// Errors: [`Error::Gpu`] when the readback fails.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn velocities(&self, ctx: &GpuContext) -> Result<Vec<Vec3>> {
        read_vec3s(ctx, &self.vel, self.particle_count)
    }
}
