//! Drawable vertices from particle positions on the GPU (`shaders/particle_surface.wgsl`):
//! a cloth simulated on the device is drawn from the device, with no CPU round trip.
//!
//! For a triangle mesh whose vertices are particles (a cloth grid), the kernel writes,
//! per vertex, the app's interleaved vertex ([`SkinnedVertex`]: position and normal, f32,
//! stride 24 bytes) with the area-weighted vertex normal
//!
//! ```text
//! n_v = normalize( sum_{t = (a, b, c) incident to v} (p_b - p_a) x (p_c - p_a) )
//! ```
//!
//! (each cross product is twice the triangle's area times its unit normal; zero when all
//! incident triangles are degenerate). The incident triangles of each vertex are a CSR
//! list built once by [`ParticleSurface::new`], so each invocation gathers its own sum.
//! [`particle_surface_cpu`] is the CPU twin.

use glam::{Vec3, Vec4};
use wgpu::util::DeviceExt;

use super::skinning::{
    SkinnedVertex, checked, layout_entry, record_vertex_pass, require_compute, storage_buffer,
    to_u32,
};
use super::{GpuContext, workgroup_count};
use crate::error::{Error, Result};

/// Source of the kernel.
pub const SOURCE: &str = sinew_shaders::PARTICLE_SURFACE;

/// Invocations per workgroup: the one workgroup size of every kernel,
/// [`sinew_shaders::WORKGROUP_SIZE`] (tested against each entry point).
pub const WORKGROUP_SIZE: u32 = sinew_shaders::WORKGROUP_SIZE;

/// Mirror of the WGSL `SurfaceParams` uniform (binding 0), 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SurfaceParams {
    /// Number of vertices (particles) written.
    pub vertex_count: u32,
    /// Number of triangles.
    pub triangle_count: u32,
    /// Padding to 16 bytes.
    pub _pad: [u32; 2],
}

/// The mesh connectivity the kernel reads, in binding order.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleSurface {
    /// Binding 0.
    pub params: SurfaceParams,
    /// Binding 2: vertex `v` owns `incident[offsets[v]..offsets[v + 1]]`.
    pub offsets: Vec<u32>,
    /// Binding 3: triangle numbers.
    pub incident: Vec<u32>,
    /// Binding 4: three vertex indices per triangle.
    pub triangles: Vec<u32>,
}

impl ParticleSurface {
    /// The incidence of `triangles` over `vertex_count` vertices (particles).
    ///
    /// Errors: [`Error::InvalidParameter`] for no vertices or counts past `u32`;
    /// [`Error::ParticleIndex`] (naming the triangle) for a corner that is not a vertex.
    pub fn new(vertex_count: usize, triangles: &[[u32; 3]]) -> Result<Self> {
        if vertex_count == 0 {
            return Err(Error::invalid_parameter("vertex_count", "no vertices"));
        }
        let n = to_u32("vertex_count", vertex_count)?;
        let triangle_count = to_u32("triangles", triangles.len())?;
        let mut counts = vec![0u32; vertex_count + 1];
        for (t, tri) in triangles.iter().enumerate() {
            for &v in tri {
                if v >= n {
                    return Err(Error::ParticleIndex {
                        what: format!("triangle {t}"),
                        index: v as usize,
                        count: vertex_count,
                    });
                }
                counts[v as usize + 1] += 1;
            }
        }
        let mut offsets = counts;
        for v in 0..vertex_count {
            offsets[v + 1] += offsets[v];
        }
        let mut next = offsets.clone();
        let mut incident = vec![0u32; offsets[vertex_count] as usize];
        for (t, tri) in triangles.iter().enumerate() {
            for &v in tri {
                let slot = &mut next[v as usize];
                incident[*slot as usize] = t as u32;
                *slot += 1;
            }
        }
        Ok(ParticleSurface {
            params: SurfaceParams {
                vertex_count: n,
                triangle_count,
                _pad: [0; 2],
            },
            offsets,
            incident,
            triangles: triangles.iter().flatten().copied().collect(),
        })
    }
}

/// CPU twin of `particle_surface.wgsl`: writes `out[v]` for the first
/// `params.vertex_count` vertices from `pos` (arguments in binding order; triangles or
/// corners out of range are skipped, as the kernel does). Allocation-free.
///
/// Errors: [`Error::DimensionMismatch`] when `pos` or `out` holds fewer than
/// `vertex_count` values, `offsets` is not `vertex_count + 1` long or runs past
/// `incident`.
pub fn particle_surface_cpu(
    params: &SurfaceParams,
    pos: &[Vec4],
    offsets: &[u32],
    incident: &[u32],
    triangles: &[u32],
    out: &mut [SkinnedVertex],
) -> Result<()> {
    let n = params.vertex_count as usize;
    let short = |what, got: usize| {
        if got < n {
            Err(Error::DimensionMismatch {
                what,
                expected: n,
                got,
            })
        } else {
            Ok(())
        }
    };
    short("pos", pos.len())?;
    short("out", out.len())?;
    if offsets.len() != n + 1 {
        return Err(Error::DimensionMismatch {
            what: "offsets",
            expected: n + 1,
            got: offsets.len(),
        });
    }
    if offsets[n] as usize > incident.len() {
        return Err(Error::DimensionMismatch {
            what: "incident (the last offset)",
            expected: offsets[n] as usize,
            got: incident.len(),
        });
    }
    for v in 0..n {
        let mut sum = Vec3::ZERO;
        for &t in &incident[offsets[v] as usize..offsets[v + 1] as usize] {
            if t >= params.triangle_count || 3 * t as usize + 2 >= triangles.len() {
                continue;
            }
            let t = 3 * t as usize;
            let (a, b, c) = (triangles[t], triangles[t + 1], triangles[t + 2]);
            if a as usize >= n || b as usize >= n || c as usize >= n {
                continue;
            }
            let pa = pos[a as usize].truncate();
            sum += (pos[b as usize].truncate() - pa).cross(pos[c as usize].truncate() - pa);
        }
        let len = sum.length();
        let normal = if len > 0.0 { sum / len } else { Vec3::ZERO };
        out[v] = SkinnedVertex {
            position: pos[v].truncate().to_array(),
            normal: normal.to_array(),
        };
    }
    Ok(())
}

/// The kernel bound to a particle position buffer and a vertex buffer it writes.
#[derive(Debug)]
pub struct ParticleSurfaceGpu {
    pipeline: wgpu::ComputePipeline,
    bind_group: wgpu::BindGroup,
    vertex_count: u32,
}

impl ParticleSurfaceGpu {
    /// Compiles the kernel and binds `positions` (`vec4<f32>` per particle, as
    /// [`super::springs::XpbdClothGpu::position_buffer`]) and `output`, whose first
    /// `surface.params.vertex_count` [`SkinnedVertex`] values it writes (the rest of the
    /// buffer, other meshes drawn with it, is left alone).
    ///
    /// Errors: [`Error::NoAdapter`] without compute shaders; [`Error::InvalidParameter`]
    /// naming `positions` or `output` when a buffer is too small or lacks `STORAGE`
    /// usage, or for a dispatch over the device's limit; [`Error::Gpu`] when wgpu rejects
    /// the shader or a resource.
    pub fn new(
        ctx: &GpuContext,
        surface: &ParticleSurface,
        positions: &wgpu::Buffer,
        output: &wgpu::Buffer,
    ) -> Result<Self> {
        require_compute(ctx)?;
        let n = surface.params.vertex_count;
        for (name, buffer, needed) in [
            ("positions", positions, u64::from(n) * 16),
            ("output", output, u64::from(n) * SkinnedVertex::STRIDE),
        ] {
            if !buffer.usage().contains(wgpu::BufferUsages::STORAGE) {
                return Err(Error::invalid_parameter(
                    name,
                    "the buffer lacks STORAGE usage",
                ));
            }
            if buffer.size() < needed {
                return Err(Error::invalid_parameter(
                    name,
                    format!("{} bytes, but {n} vertices need {needed}", buffer.size()),
                ));
            }
        }
        let groups = workgroup_count(n, WORKGROUP_SIZE);
        let limit = ctx.device.limits().max_compute_workgroups_per_dimension;
        if groups > limit {
            return Err(Error::invalid_parameter(
                "surface (vertex count)",
                format!("{groups} workgroups; the device allows {limit} per dispatch"),
            ));
        }
        let device = &ctx.device;
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("particle surface params"),
            contents: bytemuck::bytes_of(&surface.params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let empty = wgpu::BufferUsages::empty();
        let offsets = storage_buffer(
            ctx,
            "particle surface offsets",
            bytemuck::cast_slice(&surface.offsets),
            empty,
        )?;
        let incident = storage_buffer(
            ctx,
            "particle surface incidence",
            bytemuck::cast_slice(&surface.incident),
            empty,
        )?;
        let triangles = storage_buffer(
            ctx,
            "particle surface triangles",
            bytemuck::cast_slice(&surface.triangles),
            empty,
        )?;
        let (pipeline, bind_group) = checked(ctx, "particle_surface.wgsl", || {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("particle_surface.wgsl"),
                source: wgpu::ShaderSource::Wgsl(SOURCE.into()),
            });
            let read = wgpu::BufferBindingType::Storage { read_only: true };
            let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("particle_surface layout"),
                entries: &[
                    layout_entry(0, wgpu::BufferBindingType::Uniform),
                    layout_entry(1, read),
                    layout_entry(2, read),
                    layout_entry(3, read),
                    layout_entry(4, read),
                    layout_entry(5, wgpu::BufferBindingType::Storage { read_only: false }),
                ],
            });
            let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("particle_surface"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("particle_surface"),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            });
            let buffers = [&params, positions, &offsets, &incident, &triangles, output];
            let entries: Vec<wgpu::BindGroupEntry> = buffers
                .iter()
                .enumerate()
                .map(|(b, buffer)| wgpu::BindGroupEntry {
                    binding: b as u32,
                    resource: buffer.as_entire_binding(),
                })
                .collect();
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("particle_surface bind group"),
                layout: &layout,
                entries: &entries,
            });
            (pipeline, bind_group)
        })?;
        Ok(ParticleSurfaceGpu {
            pipeline,
            bind_group,
            vertex_count: n,
        })
    }

    /// Records the pass into `encoder` (nothing is submitted); record it after the
    /// passes that write the positions.
    pub fn dispatch(&self, encoder: &mut wgpu::CommandEncoder) {
        record_vertex_pass(
            encoder,
            "particle_surface",
            &self.pipeline,
            &self.bind_group,
            self.vertex_count,
        );
    }

    /// Number of vertices written.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count as usize
    }
}
