//! Mass-spring systems on the GPU: one explicit (symplectic Euler) step
//! (`shaders/springs_explicit.wgsl`) and the XPBD distance-constraint substep with
//! graph-coloured Gauss-Seidel (`shaders/xpbd_cloth.wgsl`), both in f32, with the state
//! resident on the GPU between steps.
//!
//! # The two models
//!
//! [`ExplicitSprings`] and [`XpbdCloth`] are the f32 images of a
//! [`MassSpringSystem`]: exactly the arrays the kernels bind, in binding order, built
//! once from the f64 system. Each has a CPU twin that runs the kernel's arithmetic in
//! f32 ([`springs_explicit_step_cpu`], [`xpbd_substep_cpu`]), and the GPU objects
//! [`ExplicitSpringsGpu`] and [`XpbdClothGpu`] upload them once and then step on the
//! device, reading back only when asked.
//!
//! - **Explicit springs** (symplectic Euler, the scheme of
//!   [`MassSpringIntegrator::SymplecticEuler`](crate::sim::MassSpringIntegrator)): per particle,
//!   `f_i = sum_s [-k (l - L) d - c (v_ij . d) d] - drag (v_i - wind)`, gathered from a
//!   per-particle CSR incidence (each particle lists its springs' other ends), so no
//!   atomics; then `v += h (g + w f)`, `x += h v`; a pinned particle (`w = 0`) keeps its
//!   (zero) velocity. One pass per step with ping-pong buffers: the kernel reads the whole
//!   state from one pair of buffers and writes its own particle into the other, and the
//!   pair is swapped between steps (two bind groups, no copy).
//! - **XPBD** (Macklin, Muller and Chentanez 2016, equations 18 and 26; the scheme of
//!   [`crate::sim::xpbd`]): predict `v += h (g - drag w (v - wind))`, `x* = x + h v`
//!   (that is `x + h v + h^2 g` without drag), then `iterations` sweeps, each one
//!   dispatch per colour projecting that colour's constraints with compliance
//!   `alpha~ = 1/(k h^2)` and a per-constraint multiplier `lambda` accumulated across the
//!   iterations of a substep, then `v = (x - x_prev)/h`. The colours and their order are
//!   those of the CPU solver ([`Xpbd::sweep_order`](crate::sim::xpbd::Xpbd::sweep_order)), so the GPU runs the same
//!   Gauss-Seidel sweep as [`crate::sim::MassSpringSimulation`] with [`crate::sim::MassSpringIntegrator::Xpbd`].
//!
//! The XPBD kernels also resolve contacts with the system's static colliders (planes,
//! spheres, capsules: the `collide` kernel after each substep applies
//! [`crate::sim::Collider::resolve`] to every free particle, colliders in order) and
//! drive its animated handles (pinned particles whose target positions the caller writes
//! before each substep, [`XpbdCloth::set_handle_targets`] and
//! [`XpbdClothGpu::write_handles`]; the `drive_handles` and `settle_handles` kernels do
//! what [`crate::sim::MassSpringSimulation`] does to a handle particle at the start and the end of a
//! substep). The explicit kernel does neither; it refuses systems with colliders or
//! handles ([`Error::InvalidParameter`]). Pins (inverse mass 0) are supported by both.
//!
//! Positions and velocities are `vec4<f32>` on the GPU (16-byte stride; `w` is unused
//! and zero), mirrored here by [`Vec4`].

//!
//! The code is split by kernel: `explicit` (the explicit kernel's mirrors, model, CPU
//! twin and GPU object) and `xpbd` (the same for the XPBD kernels), with the
//! conversions and pipeline helpers both use here; every item is re-exported here. The
//! spring force and the XPBD projection the twins compute are the one definition of
//! [`crate::sim::model`], which the WGSL kernels share as `shared/springs.wgsl`.

use glam::{DVec3, Vec3, Vec4};

use super::skinning::to_u32;
use super::{GpuContext, workgroup_count};
use crate::error::{Error, Result};
use crate::sim::MassSpringSystem;

mod explicit;
mod xpbd;

pub use explicit::{
    ExplicitSprings, ExplicitSpringsGpu, Incidence, SpringParams, springs_explicit_step_cpu,
};
pub use xpbd::{
    COLLIDER_CAPSULE, COLLIDER_PLANE, COLLIDER_SPHERE, ColourRange, DistanceConstraint,
    GpuCollider, GpuHandleTarget, XpbdCloth, XpbdClothGpu, XpbdParams, xpbd_substep_cpu,
};

/// Source of the explicit mass-spring kernel.
pub const EXPLICIT_SOURCE: &str = sinew_shaders::SPRINGS_EXPLICIT;

/// Source of the XPBD kernels (entry points `predict`, `project`, `update_velocity`).
pub const XPBD_SOURCE: &str = sinew_shaders::XPBD_CLOTH;

/// Invocations per workgroup of both kernels: the one workgroup size of every kernel,
/// [`sinew_shaders::WORKGROUP_SIZE`] (tested against each entry point).
pub const WORKGROUP_SIZE: u32 = sinew_shaders::WORKGROUP_SIZE;

// ---------------------------------------------------------------------------------------
// Conversion from the f64 system.

/// `x` as f32, or [`Error::NonFinite`] when it is not finite in f32 (NaN, infinite, or
/// beyond f32's range).
fn to_f32(what: &'static str, index: usize, x: f64) -> Result<f32> {
    let y = x as f32;
    if y.is_finite() {
        Ok(y)
    } else {
        Err(Error::NonFinite { what, index })
    }
}

fn to_f32x3(what: &'static str, index: usize, v: DVec3) -> Result<[f32; 3]> {
    Ok([
        to_f32(what, index, v.x)?,
        to_f32(what, index, v.y)?,
        to_f32(what, index, v.z)?,
    ])
}

fn to_vec4s(what: &'static str, values: &[DVec3]) -> Result<Vec<Vec4>> {
    values
        .iter()
        .enumerate()
        .map(|(i, &v)| Ok(Vec3::from_array(to_f32x3(what, i, v)?).extend(0.0)))
        .collect()
}

/// What both kernels need of a system: checks it and returns the f32 environment,
/// inverse masses, positions and velocities.
#[allow(clippy::type_complexity)]
fn common(
    system: &MassSpringSystem,
    h: f64,
    contacts_and_handles: bool,
) -> Result<([f32; 3], f32, [f32; 3], f32, Vec<f32>, Vec<Vec4>, Vec<Vec4>)> {
    if !(h.is_finite() && h > 0.0) {
        return Err(Error::invalid_parameter(
            "h",
            format!("the time step must be positive and finite, got {h}"),
        ));
    }
    let h32 = h as f32;
    if !(h32.is_finite() && h32 > 0.0) {
        return Err(Error::invalid_parameter(
            "h",
            format!("the time step {h} is not a positive f32"),
        ));
    }
    if system.is_empty() {
        return Err(Error::invalid_parameter("system", "no particles"));
    }
    if !contacts_and_handles && !system.colliders.is_empty() {
        return Err(Error::invalid_parameter(
            "colliders",
            "the GPU mass-spring kernels do not resolve contacts; remove the colliders or use the CPU simulator",
        ));
    }
    if !contacts_and_handles && !system.handles().is_empty() {
        return Err(Error::invalid_parameter(
            "handles",
            "the GPU mass-spring kernels do not drive animated handles; pin the particles instead or use the CPU simulator",
        ));
    }
    let p = &system.particles;
    let n = p.len();
    for (what, len) in [
        ("particle velocities", p.vel.len()),
        ("particle inverse masses", p.inv_mass.len()),
    ] {
        if len != n {
            return Err(Error::DimensionMismatch {
                what,
                expected: n,
                got: len,
            });
        }
    }
    to_u32("system (particle count)", n)?;
    let mut inv_mass = Vec::with_capacity(n);
    for (i, &w) in p.inv_mass.iter().enumerate() {
        let w32 = to_f32("particle inverse masses", i, w)?;
        if w32 < 0.0 {
            return Err(Error::invalid_parameter(
                "inv_mass",
                format!("particle {i}: inverse mass must be non-negative, got {w}"),
            ));
        }
        inv_mass.push(w32);
    }
    let env = system.environment;
    let gravity = to_f32x3("environment gravity", 0, env.gravity)?;
    let drag = to_f32("environment drag", 0, env.drag)?;
    let wind = to_f32x3("environment wind", 0, env.wind)?;
    let pos = to_vec4s("particle positions", &p.pos)?;
    let vel = to_vec4s("particle velocities", &p.vel)?;
    Ok((gravity, drag, wind, h32, inv_mass, pos, vel))
}

/// Fails with [`Error::DimensionMismatch`] unless `got == expected`.
fn check_len(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if got == expected {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what,
            expected,
            got,
        })
    }
}

// ---------------------------------------------------------------------------------------
// Pipeline helpers of both GPU objects.

/// A compute pipeline from `source`'s entry point `entry` with bind-group layout
/// `layout` (inside the caller's error scope).
fn pipeline(
    device: &wgpu::Device,
    name: &'static str,
    module: &wgpu::ShaderModule,
    entry: &'static str,
    layout: &wgpu::BindGroupLayout,
) -> wgpu::ComputePipeline {
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(name),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(name),
        layout: Some(&pipeline_layout),
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// Binding `binding` to the whole of `buffer`.
fn whole(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

/// Workgroups for `count` invocations, checked against the device's dispatch limit.
fn workgroups(ctx: &GpuContext, what: &'static str, count: u32) -> Result<u32> {
    let groups = workgroup_count(count, WORKGROUP_SIZE);
    let limit = ctx.device.limits().max_compute_workgroups_per_dimension;
    if groups > limit {
        return Err(Error::invalid_parameter(
            what,
            format!(
                "{count} invocations need {groups} workgroups; the device allows {limit} per dispatch"
            ),
        ));
    }
    Ok(groups)
}

/// Reads `count` `vec4<f32>` back and drops the `w` component.
#[cfg(not(target_arch = "wasm32"))]
fn read_vec3s(ctx: &GpuContext, buffer: &wgpu::Buffer, count: usize) -> Result<Vec<Vec3>> {
    Ok(ctx
        .read_buffer::<Vec4>(buffer, count)?
        .into_iter()
        .map(|v| v.truncate())
        .collect())
}
