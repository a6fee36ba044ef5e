//! The 3D viewport's GPU side: the mesh and wireframe pipelines, kept in egui-wgpu's
//! `callback_resources`, and the paint callback that draws with them inside egui's pass.

use std::borrow::Cow;
use std::num::NonZeroU64;

use glam::{Mat4, Vec3, Vec4};

use super::mesh_buffers::{GpuMesh, MeshVertex};
use super::overlay::{OverlayVertex, vertex_color_buffer_layout};

/// The WGSL of the overlays (lines, point sprites, colour-mapped surfaces).
pub const OVERLAY_WGSL: &str = sinew_shaders::OVERLAY;

/// A vertex buffer that grows (doubling) when the data outgrow it and is otherwise
/// rewritten in place, so steady per-frame overlays do not reallocate.
#[derive(Debug)]
struct GrowingBuffer {
    buffer: wgpu::Buffer,
    capacity: u64,
    label: &'static str,
}

impl GrowingBuffer {
    fn new(device: &wgpu::Device, label: &'static str) -> Self {
        let capacity = 4096;
        GrowingBuffer {
            buffer: Self::create(device, label, capacity),
            capacity,
            label,
        }
    }

    fn create(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8]) {
        let needed = bytes.len() as u64;
        if needed > self.capacity {
            let mut capacity = self.capacity;
            while capacity < needed {
                capacity *= 2;
            }
            self.buffer = Self::create(device, self.label, capacity);
            self.capacity = capacity;
        }
        if !bytes.is_empty() {
            queue.write_buffer(&self.buffer, 0, bytes);
        }
    }
}

/// One frame's overlay geometry, all in one vertex buffer: depth-tested lines, lines on
/// top, and point sprites (triangles, on top), in that order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OverlayDraw {
    /// The vertices of the three ranges below.
    pub vertices: Vec<OverlayVertex>,
    /// Depth-tested line list.
    pub lines: std::ops::Range<u32>,
    /// Line list drawn over everything.
    pub lines_on_top: std::ops::Range<u32>,
    /// Triangle list (point sprites) drawn over everything.
    pub sprites: std::ops::Range<u32>,
}

/// Depth buffer bits asked of eframe (`NativeOptions::depth_buffer`,
/// `WebOptions::depth_buffer`); egui-wgpu turns 32 into [`wgpu::TextureFormat::Depth32Float`].
pub const DEPTH_BUFFER_BITS: u8 = 32;

/// The depth format of egui's render pass when eframe was started with
/// [`DEPTH_BUFFER_BITS`]; the viewport pipelines must use the same one.
pub fn viewport_depth_format() -> Option<wgpu::TextureFormat> {
    egui_wgpu::depth_format_from_bits(DEPTH_BUFFER_BITS, 0)
}

/// The WGSL of the viewport's drawing (the project keeps every WGSL file in `shaders/`).
pub const RENDER_MESH_WGSL: &str = sinew_shaders::RENDER_MESH;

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
    colored_surface_pipeline: wgpu::RenderPipeline,
    overlay_line_pipeline: wgpu::RenderPipeline,
    overlay_line_top_pipeline: wgpu::RenderPipeline,
    overlay_sprite_pipeline: wgpu::RenderPipeline,
    overlay_buffer: GrowingBuffer,
    color_buffer: GrowingBuffer,
    color_count: u32,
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

        let overlay_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("sinew overlay.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(OVERLAY_WGSL)),
        });
        let depth_state = |depth_compare: wgpu::CompareFunction| {
            depth_format.map(|format| wgpu::DepthStencilState {
                format,
                depth_write_enabled: Some(depth_compare != wgpu::CompareFunction::Always),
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
        let build = |label: &str,
                     module: &wgpu::ShaderModule,
                     buffers: &[Option<wgpu::VertexBufferLayout<'static>>],
                     vertex_entry: &str,
                     fragment_entry: &str,
                     topology: wgpu::PrimitiveTopology,
                     depth_compare: wgpu::CompareFunction| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module,
                    entry_point: Some(vertex_entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    buffers,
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
                    module,
                    entry_point: Some(fragment_entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    targets: &color_targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let mesh_buffers = [Some(MeshVertex::buffer_layout())];
        let pipeline = |label: &str,
                        vertex_entry: &str,
                        fragment_entry: &str,
                        topology: wgpu::PrimitiveTopology,
                        depth_compare: wgpu::CompareFunction| {
            build(
                label,
                &shader,
                &mesh_buffers,
                vertex_entry,
                fragment_entry,
                topology,
                depth_compare,
            )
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

        let colored_surface_pipeline = build(
            "sinew colour-mapped surface",
            &overlay_shader,
            &[
                Some(MeshVertex::buffer_layout()),
                Some(vertex_color_buffer_layout()),
            ],
            "vs_colored",
            "fs_colored",
            wgpu::PrimitiveTopology::TriangleList,
            wgpu::CompareFunction::Less,
        );
        let overlay_buffers = [Some(OverlayVertex::buffer_layout())];
        let overlay = |label: &str, topology, depth_compare| {
            build(
                label,
                &overlay_shader,
                &overlay_buffers,
                "vs_overlay",
                "fs_overlay",
                topology,
                depth_compare,
            )
        };
        let overlay_line_pipeline = overlay(
            "sinew overlay lines",
            wgpu::PrimitiveTopology::LineList,
            wgpu::CompareFunction::LessEqual,
        );
        let overlay_line_top_pipeline = overlay(
            "sinew overlay lines on top",
            wgpu::PrimitiveTopology::LineList,
            wgpu::CompareFunction::Always,
        );
        let overlay_sprite_pipeline = overlay(
            "sinew overlay points",
            wgpu::PrimitiveTopology::TriangleList,
            wgpu::CompareFunction::Always,
        );

        ViewportRenderer {
            surface_pipeline,
            wireframe_pipeline,
            colored_surface_pipeline,
            overlay_line_pipeline,
            overlay_line_top_pipeline,
            overlay_sprite_pipeline,
            overlay_buffer: GrowingBuffer::new(device, "sinew overlay vertices"),
            color_buffer: GrowingBuffer::new(device, "sinew vertex colours"),
            color_count: 0,
            uniform_buffer,
            uniform_bind_group,
            mesh: GpuMesh::new(device),
            encode_srgb: !target_format.is_srgb(),
        }
    }

    /// Uploads one linear RGBA colour per mesh vertex for the colour-mapped surface
    /// (drawn instead of the plain surface when [`ViewportPaint::colored`] is set and the
    /// count matches the mesh).
    pub fn upload_vertex_colors(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        colors: &[[f32; 4]],
    ) {
        self.color_buffer
            .write(device, queue, bytemuck::cast_slice(colors));
        self.color_count = u32::try_from(colors.len()).unwrap_or(0);
    }

    /// Whether the colour target leaves sRGB encoding to the shader.
    pub fn encodes_srgb_in_shader(&self) -> bool {
        self.encode_srgb
    }
}

/// Vertices a scene computes on the GPU (skinning, cloth), drawn straight from the
/// buffer the compute kernels write, with no CPU round trip ([`crate::scenes::Scene::gpu_vertices`]).
///
/// The buffer holds `vertex_count` [`MeshVertex`] values (interleaved position and normal,
/// f32, stride 24 bytes: the layout of `sinew_solver::gpu::skinning::SkinnedVertex`) and
/// has `VERTEX` usage. The triangles and wireframe edges still come from the scene's
/// `TriMesh`, uploaded when its revision changes, so `vertex_count` must equal that mesh's
/// vertex count; otherwise the viewport draws the uploaded mesh instead.
#[derive(Clone, Debug)]
pub struct GpuVertices {
    /// The vertex buffer (a clone of the scene's handle: no copy of the data).
    pub buffer: wgpu::Buffer,
    /// Number of vertices in it.
    pub vertex_count: u32,
    /// A number the scene changes whenever it writes new contents or replaces the buffer.
    pub revision: u64,
}

impl GpuVertices {
    /// Whether the buffer can stand in for a mesh of `mesh_vertex_count` vertices: the
    /// counts agree and the buffer is large enough and usable as a vertex buffer.
    pub fn fits(&self, mesh_vertex_count: u32) -> bool {
        self.vertex_count == mesh_vertex_count
            && self.buffer.size()
                >= u64::from(self.vertex_count) * std::mem::size_of::<MeshVertex>() as u64
            && self.buffer.usage().contains(wgpu::BufferUsages::VERTEX)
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
    /// Draw the surface with the per-vertex colours of
    /// [`ViewportRenderer::upload_vertex_colors`].
    pub colored: bool,
    /// Lines and points of this frame.
    pub overlay: std::sync::Arc<OverlayDraw>,
    /// The scene's GPU-computed vertices, drawn instead of the uploaded ones when they
    /// fit the uploaded mesh ([`GpuVertices::fits`]).
    pub vertices: Option<GpuVertices>,
}

impl egui_wgpu::CallbackTrait for ViewportPaint {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen_descriptor: &egui_wgpu::ScreenDescriptor,
        _egui_encoder: &mut wgpu::CommandEncoder,
        callback_resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(renderer) = callback_resources.get_mut::<ViewportRenderer>() {
            let uniforms = ViewUniforms::new(&self.params, renderer.encode_srgb);
            queue.write_buffer(&renderer.uniform_buffer, 0, bytemuck::bytes_of(&uniforms));
            renderer.overlay_buffer.write(
                device,
                queue,
                bytemuck::cast_slice(&self.overlay.vertices),
            );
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
        render_pass.set_bind_group(0, &renderer.uniform_bind_group, &[]);
        if mesh.vertex_count() > 0 {
            self.paint_mesh(renderer, render_pass);
        }
        let overlay = &self.overlay;
        if overlay.vertices.is_empty() {
            return;
        }
        render_pass.set_vertex_buffer(0, renderer.overlay_buffer.buffer.slice(..));
        for (pipeline, range) in [
            (&renderer.overlay_line_pipeline, &overlay.lines),
            (&renderer.overlay_line_top_pipeline, &overlay.lines_on_top),
            (&renderer.overlay_sprite_pipeline, &overlay.sprites),
        ] {
            if !range.is_empty() {
                render_pass.set_pipeline(pipeline);
                render_pass.draw(range.clone(), 0..1);
            }
        }
    }
}

impl ViewportPaint {
    fn paint_mesh(&self, renderer: &ViewportRenderer, render_pass: &mut wgpu::RenderPass<'static>) {
        let mesh = &renderer.mesh;
        let vertex_buffer = match &self.vertices {
            Some(vertices) if vertices.fits(mesh.vertex_count()) => &vertices.buffer,
            _ => mesh.vertex_buffer(),
        };
        render_pass.set_vertex_buffer(0, vertex_buffer.slice(..));
        let colored = self.colored && renderer.color_count == mesh.vertex_count();
        if self.draw_surface && mesh.triangle_index_count() > 0 {
            if colored {
                render_pass.set_pipeline(&renderer.colored_surface_pipeline);
                render_pass.set_vertex_buffer(1, renderer.color_buffer.buffer.slice(..));
            } else {
                render_pass.set_pipeline(&renderer.surface_pipeline);
            }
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
