//! The 3D viewport's GPU side: the mesh and wireframe pipelines, kept in egui-wgpu's
//! `callback_resources`, and the paint callback that draws with them inside egui's pass.

use std::borrow::Cow;
use std::num::NonZeroU64;

use glam::{Mat4, Vec3, Vec4};

use super::mesh_buffers::{GpuMesh, MeshVertex};

/// Depth buffer bits asked of eframe (`NativeOptions::depth_buffer`,
/// `WebOptions::depth_buffer`); egui-wgpu turns 32 into [`wgpu::TextureFormat::Depth32Float`].
pub const DEPTH_BUFFER_BITS: u8 = 32;

/// The depth format of egui's render pass when eframe was started with
/// [`DEPTH_BUFFER_BITS`]; the viewport pipelines must use the same one.
pub fn viewport_depth_format() -> Option<wgpu::TextureFormat> {
    egui_wgpu::depth_format_from_bits(DEPTH_BUFFER_BITS, 0)
}

/// The WGSL of the viewport's drawing (the project keeps every WGSL file in `shaders/`).
pub const RENDER_MESH_WGSL: &str = include_str!("../../../../shaders/render_mesh.wgsl");

/// How far wireframe vertices are pulled towards the eye, as a fraction of their distance
/// to it, so edges on the visible side win the depth test against their own faces.
pub const WIREFRAME_PULL_TOWARDS_EYE: f32 = 0.002;

/// Uniforms of `shaders/render_mesh.wgsl` (`ViewUniforms` there; same order and layout).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ViewUniforms {
    /// World to clip.
    pub view_proj: [[f32; 4]; 4],
    /// Object to world.
    pub model: [[f32; 4]; 4],
    /// Inverse transpose of `model`.
    pub normal_matrix: [[f32; 4]; 4],
    /// xyz: unit direction towards the light; w: ambient share in `[0, 1]`.
    pub light_dir: [f32; 4],
    /// xyz: eye position; w: 1 when the shader must encode sRGB itself.
    pub eye: [f32; 4],
    /// rgb: linear surface colour; a: specular strength.
    pub base_color: [f32; 4],
    /// rgb: linear wireframe colour; a: pull towards the camera, fraction of the distance.
    pub wire_color: [f32; 4],
}

/// What the app wants drawn this frame, in the terms of the shader.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewParameters {
    /// World to clip.
    pub view_projection: Mat4,
    /// Object to world.
    pub model: Mat4,
    /// Eye position, world space.
    pub eye: Vec3,
    /// Direction from the scene towards the light, world space (normalized here).
    pub light_direction: Vec3,
    /// Share of ambient light, `[0, 1]`.
    pub ambient: f32,
    /// Surface colour, linear RGB.
    pub base_color: Vec3,
    /// Strength of the specular highlight.
    pub specular: f32,
    /// Wireframe colour, linear RGB.
    pub wire_color: Vec3,
}

impl ViewUniforms {
    /// Packs `params` for the shader; `encode_srgb` when the colour target stores the
    /// shader's output as-is (a non-sRGB format such as `Bgra8Unorm`).
    pub fn new(params: &ViewParameters, encode_srgb: bool) -> Self {
        let normal_matrix = params.model.inverse().transpose();
        let normal_matrix = if normal_matrix.is_finite() {
            normal_matrix
        } else {
            Mat4::IDENTITY
        };
        let light = params.light_direction.normalize_or(Vec3::Y);
        ViewUniforms {
            view_proj: params.view_projection.to_cols_array_2d(),
            model: params.model.to_cols_array_2d(),
            normal_matrix: normal_matrix.to_cols_array_2d(),
            light_dir: light.extend(params.ambient.clamp(0.0, 1.0)).to_array(),
            eye: params
                .eye
                .extend(if encode_srgb { 1.0 } else { 0.0 })
                .to_array(),
            base_color: params.base_color.extend(params.specular).to_array(),
            wire_color: Vec4::from((params.wire_color, WIREFRAME_PULL_TOWARDS_EYE)).to_array(),
        }
    }
}

/// The viewport's pipelines and buffers. One lives in `Renderer::callback_resources`.
pub struct ViewportRenderer {
    surface_pipeline: wgpu::RenderPipeline,
    wireframe_pipeline: wgpu::RenderPipeline,
    uniform_buffer: wgpu::Buffer,
    uniform_bind_group: wgpu::BindGroup,
    /// The mesh drawn in the viewport.
    pub mesh: GpuMesh,
    /// Whether the shader must apply the sRGB transfer function itself.
    encode_srgb: bool,
}

impl ViewportRenderer {
    /// Builds the pipelines for egui's colour target `target_format` (take it from
    /// `RenderState::target_format`) and depth format `depth_format` (egui's pass must have
    /// the same depth attachment: see [`viewport_depth_format`]).
    pub fn new(
        device: &wgpu::Device,
        target_format: wgpu::TextureFormat,
        depth_format: Option<wgpu::TextureFormat>,
    ) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("sinew render_mesh.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(RENDER_MESH_WGSL)),
        });
        let uniform_size = std::mem::size_of::<ViewUniforms>() as u64;
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sinew viewport uniforms"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: NonZeroU64::new(uniform_size),
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sinew viewport"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        let uniform_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sinew viewport uniforms"),
            size: uniform_size,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("sinew viewport uniforms"),
            layout: &bind_group_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform_buffer.as_entire_binding(),
            }],
        });

        let depth_state = |depth_compare| {
            depth_format.map(|format| wgpu::DepthStencilState {
                format,
                depth_write_enabled: Some(true),
                depth_compare: Some(depth_compare),
                stencil: wgpu::StencilState::default(),
                bias: wgpu::DepthBiasState::default(),
            })
        };
        let color_targets = [Some(wgpu::ColorTargetState {
            format: target_format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let pipeline = |label: &str,
                        vertex_entry: &str,
                        fragment_entry: &str,
                        topology: wgpu::PrimitiveTopology,
                        depth_compare: wgpu::CompareFunction| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vertex_entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    buffers: &[Some(MeshVertex::buffer_layout())],
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    strip_index_format: None,
                    front_face: wgpu::FrontFace::Ccw,
                    // Two-sided: open meshes show their back faces, lit from the viewer's side.
                    cull_mode: None,
                    unclipped_depth: false,
                    polygon_mode: wgpu::PolygonMode::Fill,
                    conservative: false,
                },
                depth_stencil: depth_state(depth_compare),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fragment_entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    targets: &color_targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let surface_pipeline = pipeline(
            "sinew mesh surface",
            "vs_surface",
            "fs_surface",
            wgpu::PrimitiveTopology::TriangleList,
            wgpu::CompareFunction::Less,
        );
        let wireframe_pipeline = pipeline(
            "sinew mesh wireframe",
            "vs_wireframe",
            "fs_wireframe",
            wgpu::PrimitiveTopology::LineList,
            wgpu::CompareFunction::LessEqual,
        );

        ViewportRenderer {
            surface_pipeline,
            wireframe_pipeline,
            uniform_buffer,
            uniform_bind_group,
            mesh: GpuMesh::new(device),
            encode_srgb: !target_format.is_srgb(),
        }
    }

    /// Whether the colour target leaves sRGB encoding to the shader.
    pub fn encodes_srgb_in_shader(&self) -> bool {
        self.encode_srgb
    }
}

/// One frame's draw of the viewport, handed to egui as a paint callback.
pub struct ViewportPaint {
    /// Camera, model and lighting for this frame.
    pub params: ViewParameters,
    /// Draw the lit surface.
    pub draw_surface: bool,
    /// Draw the wireframe overlay.
    pub draw_wireframe: bool,
}

impl egui_wgpu::CallbackTrait for ViewportPaint {
    fn prepare(
        &self,
        _device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen_descriptor: &egui_wgpu::ScreenDescriptor,
        _egui_encoder: &mut wgpu::CommandEncoder,
        callback_resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(renderer) = callback_resources.get::<ViewportRenderer>() {
            let uniforms = ViewUniforms::new(&self.params, renderer.encode_srgb);
            queue.write_buffer(&renderer.uniform_buffer, 0, bytemuck::bytes_of(&uniforms));
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        callback_resources: &egui_wgpu::CallbackResources,
    ) {
        let Some(renderer) = callback_resources.get::<ViewportRenderer>() else {
            return;
        };
        let mesh = &renderer.mesh;
        if mesh.vertex_count() == 0 {
            return;
        }
        render_pass.set_bind_group(0, &renderer.uniform_bind_group, &[]);
        render_pass.set_vertex_buffer(0, mesh.vertex_buffer().slice(..));
        if self.draw_surface && mesh.triangle_index_count() > 0 {
            render_pass.set_pipeline(&renderer.surface_pipeline);
            render_pass.set_index_buffer(
                mesh.triangle_index_buffer().slice(..),
                wgpu::IndexFormat::Uint32,
            );
            render_pass.draw_indexed(0..mesh.triangle_index_count(), 0, 0..1);
        }
        if self.draw_wireframe && mesh.edge_index_count() > 0 {
            render_pass.set_pipeline(&renderer.wireframe_pipeline);
            render_pass.set_index_buffer(
                mesh.edge_index_buffer().slice(..),
                wgpu::IndexFormat::Uint32,
            );
            render_pass.draw_indexed(0..mesh.edge_index_count(), 0, 0..1);
        }
    }
}
