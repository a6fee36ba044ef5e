//! The explicit (symplectic Euler) mass-spring kernel, `springs_explicit.wgsl`: its
//! `#[repr(C)]` mirrors, the f32 model, the CPU twin and the GPU object.

use glam::{Vec3, Vec4};
use wgpu::util::DeviceExt;

#[cfg(not(target_arch = "wasm32"))]
use super::read_vec3s;
use super::{EXPLICIT_SOURCE, check_len, common, pipeline, to_f32, workgroups};
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::gpu::skinning::{checked, layout_entry, require_compute, storage_buffer, to_u32};
use crate::sim::MassSpringSystem;
use crate::sim::model::spring;

/// Mirror of the WGSL `SpringParams` uniform (binding 0 of `springs_explicit.wgsl`),
/// 48 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SpringParams {
    /// Gravitational acceleration (m/s^2).
    pub gravity: [f32; 3],
    /// Linear air drag (N s/m per particle).
    pub drag: f32,
    /// Wind velocity the drag pulls toward (m/s).
    pub wind: [f32; 3],
    /// Time step (s).
    pub h: f32,
    /// Number of particles (the bounds guard).
    pub particle_count: u32,
    /// Padding to 48 bytes.
    pub _pad: [u32; 3],
}

/// Mirror of the WGSL `Incidence`: one spring seen from one of its ends, 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Incidence {
    /// The spring's other end.
    pub other: u32,
    /// Rest length (m).
    pub rest: f32,
    /// Stiffness (N/m).
    pub stiffness: f32,
    /// Damping along the spring (N s/m).
    pub damping: f32,
}

// ---------------------------------------------------------------------------------------
// Explicit springs: the model and its CPU twin.

/// The f32 image of a mass-spring system for the explicit kernel: its uniform, inverse
/// masses, CSR incidence and state, in binding order.
#[derive(Clone, Debug, PartialEq)]
pub struct ExplicitSprings {
    /// Binding 0.
    pub params: SpringParams,
    /// Binding 1: inverse masses (0 = pinned).
    pub inv_mass: Vec<f32>,
    /// Binding 2: particle `p` owns `incidence[offsets[p]..offsets[p + 1]]`.
    pub offsets: Vec<u32>,
    /// Binding 3: each spring twice, once from each end.
    pub incidence: Vec<Incidence>,
    /// Bindings 4 / 6: positions.
    pub pos: Vec<Vec4>,
    /// Bindings 5 / 7: velocities.
    pub vel: Vec<Vec4>,
    /// The CPU twin's output buffers (the ping-pong partner of `pos` and `vel`).
    scratch_pos: Vec<Vec4>,
    scratch_vel: Vec<Vec4>,
}

impl ExplicitSprings {
    /// The f32 image of `system` for steps of `h` (s), in the incidence order of
    /// [`crate::sim::Springs::incident`].
    ///
    /// Errors: [`Error::InvalidParameter`] for a non-positive `h`, an empty system, one
    /// with colliders or handles, or a negative inverse mass; [`Error::NonFinite`] for a
    /// value that is not finite in f32 (positions, velocities, environment, springs).
    pub fn new(system: &MassSpringSystem, h: f64) -> Result<Self> {
        let (gravity, drag, wind, h, inv_mass, pos, vel) = common(system, h, false)?;
        let n = pos.len();
        let springs = &system.springs;
        check_len("springs' particle count", n, springs.particle_count())?;
        let mut offsets = Vec::with_capacity(n + 1);
        let mut incidence = Vec::with_capacity(2 * springs.len());
        offsets.push(0u32);
        for p in 0..n {
            for &(s, sign) in springs.incident(p) {
                let s = s as usize;
                let [i, j] = springs.ends[s];
                incidence.push(Incidence {
                    other: if sign > 0.0 { j } else { i },
                    rest: to_f32("spring rest lengths", s, springs.rest[s])?,
                    stiffness: to_f32("spring stiffnesses", s, springs.stiffness[s])?,
                    damping: to_f32("spring damping coefficients", s, springs.damping[s])?,
                });
            }
            offsets.push(to_u32("springs (incidence count)", incidence.len())?);
        }
        Ok(ExplicitSprings {
            params: SpringParams {
                gravity,
                drag,
                wind,
                h,
                particle_count: n as u32,
                _pad: [0; 3],
            },
            inv_mass,
            offsets,
            incidence,
            scratch_pos: vec![Vec4::ZERO; n],
            scratch_vel: vec![Vec4::ZERO; n],
            pos,
            vel,
        })
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether there are no particles (never, for a model made by [`ExplicitSprings::new`]).
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// `steps` steps of the CPU twin on this model's state (allocation-free).
    ///
    /// Errors: as [`springs_explicit_step_cpu`] when the public arrays were resized.
    pub fn step_cpu(&mut self, steps: usize) -> Result<()> {
        for _ in 0..steps {
            springs_explicit_step_cpu(
                &self.params,
                &self.inv_mass,
                &self.offsets,
                &self.incidence,
                &self.pos,
                &self.vel,
                &mut self.scratch_pos,
                &mut self.scratch_vel,
            )?;
            std::mem::swap(&mut self.pos, &mut self.scratch_pos);
            std::mem::swap(&mut self.vel, &mut self.scratch_vel);
        }
        Ok(())
    }

    /// Positions as 3-vectors.
    pub fn positions(&self) -> Vec<Vec3> {
        self.pos.iter().map(|p| p.truncate()).collect()
    }
}

/// CPU twin of `springs_explicit.wgsl`: one symplectic Euler step in f32, the kernel's
/// arithmetic in the kernel's order (the spring force is [`spring::force`], which the
/// kernel computes as `spring_force` of `shared/springs.wgsl`), arguments in binding
/// order. Incidence entries whose
/// `other` is out of range are skipped (as the kernel does).
///
/// Errors: [`Error::DimensionMismatch`] when an array's length does not match
/// `params.particle_count` (`offsets` needs one more), or an offset runs past
/// `incidence`.
#[allow(clippy::too_many_arguments)]
pub fn springs_explicit_step_cpu(
    params: &SpringParams,
    inv_mass: &[f32],
    offsets: &[u32],
    incidence: &[Incidence],
    pos_in: &[Vec4],
    vel_in: &[Vec4],
    pos_out: &mut [Vec4],
    vel_out: &mut [Vec4],
) -> Result<()> {
    let n = params.particle_count as usize;
    check_len("inv_mass", n, inv_mass.len())?;
    check_len("offsets", n + 1, offsets.len())?;
    check_len("pos_in", n, pos_in.len())?;
    check_len("vel_in", n, vel_in.len())?;
    check_len("pos_out", n, pos_out.len())?;
    check_len("vel_out", n, vel_out.len())?;
    if let Some(&last) = offsets.last()
        && last as usize > incidence.len()
    {
        return Err(Error::DimensionMismatch {
            what: "incidence (the last offset)",
            expected: last as usize,
            got: incidence.len(),
        });
    }
    let gravity = Vec3::from_array(params.gravity);
    let wind = Vec3::from_array(params.wind);
    let h = params.h;
    for i in 0..n {
        let x = pos_in[i].truncate();
        let mut v = vel_in[i].truncate();
        let w = inv_mass[i];
        if w > 0.0 {
            let mut f = -params.drag * (v - wind);
            let (start, end) = (offsets[i] as usize, offsets[i + 1] as usize);
            for s in incidence.get(start..end).unwrap_or(&[]) {
                if s.other >= params.particle_count {
                    continue;
                }
                let xij = x - pos_in[s.other as usize].truncate();
                let vij = v - vel_in[s.other as usize].truncate();
                f += spring::force(xij, vij, s.rest, s.stiffness, s.damping);
            }
            v += h * (gravity + w * f);
        }
        pos_out[i] = (x + h * v).extend(0.0);
        vel_out[i] = v.extend(0.0);
    }
    Ok(())
}

/// A mass-spring system resident on the GPU, stepped by the explicit kernel
/// (`springs_explicit.wgsl`): inverse masses, incidence and two position/velocity pairs
/// (ping-pong) stay on the device; only [`ExplicitSpringsGpu::positions`] and
/// [`ExplicitSpringsGpu::velocities`] read back.
#[derive(Debug)]
pub struct ExplicitSpringsGpu {
    pipeline: wgpu::ComputePipeline,
    /// `bind_groups[c]` reads pair `c` and writes pair `1 - c`.
    bind_groups: [wgpu::BindGroup; 2],
    pos: [wgpu::Buffer; 2],
    vel: [wgpu::Buffer; 2],
    /// The pair holding the current state.
    current: usize,
    particle_count: usize,
    workgroups: u32,
}

impl ExplicitSpringsGpu {
    /// Compiles the kernel and uploads `model` (made by [`ExplicitSprings::new`]).
    ///
    /// Errors: [`Error::NoAdapter`] when the device has no compute shaders,
    /// [`Error::DimensionMismatch`] for a model whose arrays disagree,
    /// [`Error::InvalidParameter`] for buffers or dispatches over the device's limits,
    /// [`Error::Gpu`] when wgpu rejects the shader or a resource.
    pub fn new(ctx: &GpuContext, model: &ExplicitSprings) -> Result<Self> {
        require_compute(ctx)?;
        let n = model.params.particle_count as usize;
        if n == 0 {
            return Err(Error::invalid_parameter("model", "no particles"));
        }
        check_len("inv_mass", n, model.inv_mass.len())?;
        check_len("offsets", n + 1, model.offsets.len())?;
        check_len("pos", n, model.pos.len())?;
        check_len("vel", n, model.vel.len())?;
        check_len(
            "incidence (the last offset)",
            model.offsets[n] as usize,
            model.incidence.len(),
        )?;
        let workgroups = workgroups(ctx, "model (particle count)", n as u32)?;
        let device = &ctx.device;
        let empty = wgpu::BufferUsages::empty();
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("springs params"),
            contents: bytemuck::bytes_of(&model.params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let inv_mass = storage_buffer(
            ctx,
            "springs inverse masses",
            bytemuck::cast_slice(&model.inv_mass),
            empty,
        )?;
        let offsets = storage_buffer(
            ctx,
            "springs offsets",
            bytemuck::cast_slice(&model.offsets),
            empty,
        )?;
        let incidence = storage_buffer(
            ctx,
            "springs incidence",
            bytemuck::cast_slice(&model.incidence),
            empty,
        )?;
        let copy = wgpu::BufferUsages::COPY_SRC;
        let pos_bytes = bytemuck::cast_slice(&model.pos);
        let vel_bytes = bytemuck::cast_slice(&model.vel);
        let pos = [
            storage_buffer(ctx, "springs positions A", pos_bytes, copy)?,
            storage_buffer(ctx, "springs positions B", pos_bytes, copy)?,
        ];
        let vel = [
            storage_buffer(ctx, "springs velocities A", vel_bytes, copy)?,
            storage_buffer(ctx, "springs velocities B", vel_bytes, copy)?,
        ];
        let (pipeline, bind_groups) = checked(ctx, "springs_explicit.wgsl", || {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("springs_explicit.wgsl"),
                source: wgpu::ShaderSource::Wgsl(EXPLICIT_SOURCE.into()),
            });
            let read = wgpu::BufferBindingType::Storage { read_only: true };
            let write = wgpu::BufferBindingType::Storage { read_only: false };
            let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("springs_explicit layout"),
                entries: &[
                    layout_entry(0, wgpu::BufferBindingType::Uniform),
                    layout_entry(1, read),
                    layout_entry(2, read),
                    layout_entry(3, read),
                    layout_entry(4, read),
                    layout_entry(5, read),
                    layout_entry(6, write),
                    layout_entry(7, write),
                ],
            });
            let pipeline = pipeline(device, "springs_explicit", &module, "main", &layout);
            let group = |c: usize| {
                let buffers = [
                    &params,
                    &inv_mass,
                    &offsets,
                    &incidence,
                    &pos[c],
                    &vel[c],
                    &pos[1 - c],
                    &vel[1 - c],
                ];
                let entries: Vec<wgpu::BindGroupEntry> = buffers
                    .iter()
                    .enumerate()
                    .map(|(b, buffer)| wgpu::BindGroupEntry {
                        binding: b as u32,
                        resource: buffer.as_entire_binding(),
                    })
                    .collect();
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("springs_explicit bind group"),
                    layout: &layout,
                    entries: &entries,
                })
            };
            (pipeline, [group(0), group(1)])
        })?;
        Ok(ExplicitSpringsGpu {
            pipeline,
            bind_groups,
            pos,
            vel,
            current: 0,
            particle_count: n,
            workgroups,
        })
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particle_count
    }

    /// Whether there are no particles (never: [`ExplicitSpringsGpu::new`] refuses that).
    pub fn is_empty(&self) -> bool {
        self.particle_count == 0
    }

    /// Records `steps` steps into `encoder` (one compute pass, one dispatch per step,
    /// alternating the ping-pong bind groups); nothing is submitted. The object then
    /// points at the buffers the last step writes, so submit this encoder before the
    /// next [`ExplicitSpringsGpu::positions`].
    pub fn dispatch(&mut self, encoder: &mut wgpu::CommandEncoder, steps: usize) {
        if steps == 0 {
            return;
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("springs_explicit"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        for _ in 0..steps {
            pass.set_bind_group(0, &self.bind_groups[self.current], &[]);
            pass.dispatch_workgroups(self.workgroups, 1, 1);
            self.current = 1 - self.current;
        }
    }

    /// Records and submits `steps` steps (does not wait).
    ///
    /// Errors: [`Error::Gpu`] when wgpu reports a validation error.
    pub fn step(&mut self, ctx: &GpuContext, steps: usize) -> Result<()> {
        checked(ctx, "springs_explicit dispatch", || {
            let mut encoder = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("springs_explicit"),
                });
            self.dispatch(&mut encoder, steps);
            ctx.queue.submit([encoder.finish()]);
        })
    }

    /// The buffer holding the current positions (`vec4<f32>` per particle, `w` = 0,
    /// usage `STORAGE | COPY_SRC | COPY_DST`); it alternates between steps.
    pub fn position_buffer(&self) -> &wgpu::Buffer {
        &self.pos[self.current]
    }

    /// The buffer holding the current velocities (`vec4<f32>` per particle, `w` = 0);
    /// it alternates between steps like [`ExplicitSpringsGpu::position_buffer`].
    pub fn velocity_buffer(&self) -> &wgpu::Buffer {
        &self.vel[self.current]
    }

    /// Reads the current positions back (blocking; native only).
    ///
    /// Errors: [`Error::Gpu`] when the readback fails.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn positions(&self, ctx: &GpuContext) -> Result<Vec<Vec3>> {
        read_vec3s(ctx, &self.pos[self.current], self.particle_count)
    }

    /// Reads the current velocities back (blocking; native only).
    ///
    /// Errors: [`Error::Gpu`] when the readback fails.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn velocities(&self, ctx: &GpuContext) -> Result<Vec<Vec3>> {
        read_vec3s(ctx, &self.vel[self.current], self.particle_count)
    }
}
