//! The first kernel: one affine transform applied to a buffer of points
//! (`shaders/transform_points.wgsl`). It proves the whole GPU path (WGSL, layout
//! mirrors, dispatch, readback) against its CPU twin, and is the template every other
//! kernel follows.

use glam::{Mat4, Vec4};
use wgpu::util::DeviceExt;

use super::{GpuContext, workgroup_count};
use crate::error::{Error, Result};

/// The kernel's source.
pub const SOURCE: &str = sinew_shaders::TRANSFORM_POINTS;

/// Invocations per workgroup: the one workgroup size of every kernel,
/// [`sinew_shaders::WORKGROUP_SIZE`] (tested against each entry point).
pub const WORKGROUP_SIZE: u32 = sinew_shaders::WORKGROUP_SIZE;

/// Mirror of the WGSL `TransformParams` uniform (80 bytes, std140-compatible).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TransformParams {
    /// Column-major affine matrix.
    pub matrix: [[f32; 4]; 4],
    /// Number of points.
    pub count: u32,
    /// Padding to a multiple of 16 bytes.
    pub _pad: [u32; 3],
}

/// CPU twin of the kernel: `output[i] = matrix * (input[i].xyz, 1)`.
pub fn transform_points_cpu(matrix: Mat4, input: &[Vec4], output: &mut [Vec4]) {
    for (o, p) in output.iter_mut().zip(input) {
        *o = matrix * p.truncate().extend(1.0);
    }
}

/// The compiled pipeline, made once per device.
#[derive(Debug)]
pub struct TransformPipeline {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl TransformPipeline {
    /// Compiles the kernel on `ctx`'s device.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        if !ctx.supports_compute() {
            return Err(Error::NoAdapter("the device has no compute shaders".into()));
        }
        let device = &ctx.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("transform_points.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SOURCE.into()),
        });
        let storage = |binding, read_only| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("transform_points layout"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: wgpu::BufferSize::new(
                            std::mem::size_of::<TransformParams>() as u64,
                        ),
                    },
                    count: None,
                },
                storage(1, true),
                storage(2, false),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("transform_points pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("transform_points"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(TransformPipeline { pipeline, layout })
    }

    /// Transforms `input` on the GPU and reads the result back (native only).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn run(&self, ctx: &GpuContext, matrix: Mat4, input: &[Vec4]) -> Result<Vec<Vec4>> {
        if input.is_empty() {
            return Ok(Vec::new());
        }
        let output = self.dispatch(ctx, matrix, input)?;
        ctx.read_buffer::<Vec4>(&output, input.len())
    }

    /// Uploads `input`, submits the transform and returns the output storage buffer
    /// (`COPY_SRC`, one `vec4<f32>` per point), without waiting. `input` must not be empty.
    pub fn dispatch(&self, ctx: &GpuContext, matrix: Mat4, input: &[Vec4]) -> Result<wgpu::Buffer> {
        if input.is_empty() {
            return Err(Error::invalid_parameter("input", "no points to transform"));
        }
        let count = u32::try_from(input.len())
            .map_err(|_| Error::invalid_parameter("input", "more than 2^32 points"))?;
        let device = &ctx.device;
        let params = TransformParams {
            matrix: matrix.to_cols_array_2d(),
            count,
            _pad: [0; 3],
        };
        let params_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("transform params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let input_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("transform input"),
            contents: bytemuck::cast_slice(input),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let output_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("transform output"),
            size: std::mem::size_of_val(input) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("transform bind group"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: params_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: input_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: output_buffer.as_entire_binding(),
                },
            ],
        });
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("transform"),
        });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("transform"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(workgroup_count(count, WORKGROUP_SIZE), 1, 1);
        }
        ctx.queue.submit([encoder.finish()]);
        Ok(output_buffer)
    }
}
