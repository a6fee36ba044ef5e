//! Mesh upload: the f64 -> f32 conversion, indices and wireframe edges, and (where a wgpu
//! adapter exists, e.g. lavapipe) buffer reuse and an offscreen draw through the
//! viewport pipelines.

use glam::{DVec3, Mat4, Vec3};
use sinew_app::render::mesh_buffers::{
    GpuMesh, MeshVertex, fill_edge_indices, fill_mesh_vertices, fill_triangle_indices,
};
use sinew_app::render::{
    GpuVertices, OrbitCamera, ViewParameters, ViewUniforms, ViewportPaint, ViewportRenderer,
};
use sinew_geometry::TriMesh;
use sinew_geometry::generate::torus;

/// Two triangles making the unit square in the XY plane, facing +Z.
fn square() -> TriMesh {
    TriMesh::new(
        vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
    .expect("valid square")
}

#[test]
fn vertex_layout_is_24_bytes_position_then_normal() {
    assert_eq!(std::mem::size_of::<MeshVertex>(), 24);
    let layout = MeshVertex::buffer_layout();
    assert_eq!(layout.array_stride, 24);
    assert_eq!(layout.attributes[0].offset, 0);
    assert_eq!(layout.attributes[1].offset, 12);
    assert_eq!(layout.attributes[1].shader_location, 1);
}

#[test]
fn uniforms_match_the_wgsl_struct_size() {
    // 3 mat4x4<f32> + 4 vec4<f32> in shaders/render_mesh.wgsl.
    assert_eq!(std::mem::size_of::<ViewUniforms>(), 3 * 64 + 4 * 16);
}

#[test]
fn conversion_keeps_order_and_converts_to_f32() {
    let positions = vec![
        DVec3::new(0.1, 0.2, 0.3),
        DVec3::new(1.0 + 1e-12, -2.5, 3.25),
        DVec3::new(-4.0, 5.0, 1e-3),
    ];
    let mesh = TriMesh::new(positions.clone(), vec![[0, 1, 2]]).expect("valid triangle");
    let mut vertices = vec![MeshVertex::default(); 7]; // stale content must go
    fill_mesh_vertices(&mesh, &mut vertices);
    assert_eq!(vertices.len(), 3);
    let normals = mesh.vertex_normals();
    for ((vertex, position), normal) in vertices.iter().zip(&positions).zip(&normals) {
        assert_eq!(vertex.position, position.as_vec3().to_array());
        assert_eq!(vertex.normal, normal.as_vec3().to_array());
        assert!((Vec3::from(vertex.normal).length() - 1.0).abs() < 1e-6);
    }
}

#[test]
fn flat_square_normals_point_along_z() {
    let mut vertices = Vec::new();
    fill_mesh_vertices(&square(), &mut vertices);
    for vertex in &vertices {
        assert!((Vec3::from(vertex.normal) - Vec3::Z).length() < 1e-6);
    }
}

#[test]
fn triangle_indices_are_a_flat_list() {
    let mut indices = vec![99];
    fill_triangle_indices(square().triangles(), &mut indices);
    assert_eq!(indices, vec![0, 1, 2, 0, 2, 3]);
}

#[test]
fn edges_are_unique_and_undirected() {
    let mut edges = Vec::new();
    fill_edge_indices(square().triangles(), &mut edges);
    // 4 sides and the shared diagonal, once each.
    assert_eq!(edges, vec![0, 1, 0, 2, 0, 3, 1, 2, 2, 3]);

    // A closed torus: E = V + F - V... Euler characteristic 0 gives E = V + F.
    let mesh = torus(1.0, 0.3, 12, 8).expect("valid torus");
    fill_edge_indices(mesh.triangles(), &mut edges);
    assert_eq!(edges.len() / 2, mesh.vertex_count() + mesh.triangle_count());
}

/// A headless device, or `None` (with the reason printed) when there is no adapter and
/// `SINEW_REQUIRE_GPU` is not `1`.
fn headless_device() -> Option<(wgpu::Device, wgpu::Queue)> {
    let required = std::env::var("SINEW_REQUIRE_GPU").is_ok_and(|value| value == "1");
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env());
    let adapter =
        match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
        {
            Ok(adapter) => adapter,
            Err(error) => {
                assert!(
                    !required,
                    "SINEW_REQUIRE_GPU=1 but no wgpu adapter: {error}"
                );
                eprintln!("skipped: no wgpu adapter ({error})");
                return None;
            }
        };
    match pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default())) {
        Ok(pair) => Some(pair),
        Err(error) => {
            assert!(!required, "SINEW_REQUIRE_GPU=1 but no wgpu device: {error}");
            eprintln!("skipped: no wgpu device ({error})");
            None
        }
    }
}

#[test]
fn upload_reuses_buffers_while_the_vertex_count_stays() {
    let Some((device, queue)) = headless_device() else {
        return;
    };
    let mut gpu_mesh = GpuMesh::new(&device);
    let created_empty = gpu_mesh.buffers_created();

    let mut mesh = torus(1.0, 0.3, 16, 8).expect("valid torus");
    gpu_mesh.upload(&device, &queue, &mesh);
    assert_eq!(gpu_mesh.vertex_count() as usize, mesh.vertex_count());
    assert_eq!(
        gpu_mesh.triangle_index_count() as usize,
        3 * mesh.triangle_count()
    );
    let created_first = gpu_mesh.buffers_created();
    assert_eq!(
        created_first,
        created_empty + 3,
        "vertices, triangles and edges are new"
    );

    // Animated frames: same topology, moved vertices: nothing is created.
    for frame in 0..5 {
        mesh.map_positions(|p| p * (1.0 + 0.01 * f64::from(frame)))
            .expect("finite positions");
        gpu_mesh.upload(&device, &queue, &mesh);
    }
    assert_eq!(gpu_mesh.buffers_created(), created_first);

    // A different resolution changes the vertex count: buffers are created again.
    let finer = torus(1.0, 0.3, 24, 8).expect("valid torus");
    gpu_mesh.upload(&device, &queue, &finer);
    assert_eq!(gpu_mesh.vertex_count() as usize, finer.vertex_count());
    assert!(gpu_mesh.buffers_created() > created_first);
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("device poll");
}

#[test]
fn offscreen_draw_covers_the_centre_and_leaves_the_corners() {
    let Some((device, queue)) = headless_device() else {
        return;
    };
    let mut resources = egui_wgpu::CallbackResources::default();
    let mut renderer = ViewportRenderer::new(&device, COLOR_FORMAT, Some(DEPTH_FORMAT));
    // A square centred on the origin, facing the camera.
    let mut mesh = square();
    mesh.map_positions(|p| (p - DVec3::new(0.5, 0.5, 0.0)) * 1.0)
        .expect("finite positions");
    renderer.mesh.upload(&device, &queue, &mesh);
    resources.insert(renderer);

    let camera = OrbitCamera {
        target: Vec3::ZERO,
        distance: 3.0,
        yaw: 0.0,
        pitch: 0.0,
        ..OrbitCamera::default()
    };
    let paint = ViewportPaint {
        params: ViewParameters {
            view_projection: camera.view_projection(1.0),
            model: Mat4::IDENTITY,
            eye: camera.eye(),
            light_direction: Vec3::Z,
            ambient: 0.2,
            base_color: Vec3::new(1.0, 0.0, 0.0),
            specular: 0.0,
            wire_color: Vec3::ZERO,
        },
        draw_surface: true,
        draw_wireframe: true,
        colored: false,
        overlay: Default::default(),
        vertices: None,
    };

    let pixels = render(&device, &queue, &mut resources, &paint);
    let pixel = |x: u32, y: u32| pixel_at(&pixels, x, y);
    // Somewhere off the diagonal edge (wireframe) but inside the square: lit red.
    let inside = pixel(SIZE / 2 + 6, SIZE / 2 - 3);
    assert!(
        inside[0] > 150 && inside[1] < 40 && inside[2] < 40,
        "inside pixel {inside:?}"
    );
    assert_eq!(
        pixel(1, 1),
        [0, 0, 0, 255],
        "corner must keep the clear colour"
    );
}

/// Side of the offscreen target, pixels.
const SIZE: u32 = 64;
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// RGBA of pixel `(x, y)` of a [`render`] result.
fn pixel_at(pixels: &[u8], x: u32, y: u32) -> [u8; 4] {
    let i = ((y * SIZE + x) * 4) as usize;
    [pixels[i], pixels[i + 1], pixels[i + 2], pixels[i + 3]]
}

/// Runs `paint` (prepare, then paint inside a render pass cleared to black) on a
/// `SIZE` x `SIZE` target and returns its RGBA pixels.
fn render(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    resources: &mut egui_wgpu::CallbackResources,
    paint: &ViewportPaint,
) -> Vec<u8> {
    let texture = |format, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: None,
            size: wgpu::Extent3d {
                width: SIZE,
                height: SIZE,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let color = texture(
        COLOR_FORMAT,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
    );
    let depth = texture(DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
    let color_view = color.create_view(&Default::default());
    let depth_view = depth.create_view(&Default::default());
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(SIZE * SIZE * 4),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });

    let mut encoder = device.create_command_encoder(&Default::default());
    let screen = egui_wgpu::ScreenDescriptor {
        size_in_pixels: [SIZE, SIZE],
        pixels_per_point: 1.0,
    };
    use egui_wgpu::CallbackTrait;
    let extra = paint.prepare(device, queue, &screen, &mut encoder, resources);
    {
        let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        let mut pass = pass.forget_lifetime();
        let rect =
            egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(SIZE as f32, SIZE as f32));
        let info = egui::PaintCallbackInfo {
            viewport: rect,
            clip_rect: rect,
            pixels_per_point: 1.0,
            screen_size_px: [SIZE, SIZE],
        };
        paint.paint(info, &mut pass, resources);
    }
    encoder.copy_texture_to_buffer(
        color.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &readback,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(SIZE * 4),
                rows_per_image: Some(SIZE),
            },
        },
        wgpu::Extent3d {
            width: SIZE,
            height: SIZE,
            depth_or_array_layers: 1,
        },
    );
    queue.submit(extra.into_iter().chain([encoder.finish()]));
    readback.slice(..).map_async(wgpu::MapMode::Read, |result| {
        result.expect("map the readback buffer");
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("device poll");
    readback
        .slice(..)
        .get_mapped_range()
        .expect("mapped range")
        .to_vec()
}

/// A camera looking at the origin down -z from 3 m, and a red surface.
fn front_view() -> ViewParameters {
    let camera = OrbitCamera {
        target: Vec3::ZERO,
        distance: 3.0,
        yaw: 0.0,
        pitch: 0.0,
        ..OrbitCamera::default()
    };
    ViewParameters {
        view_projection: camera.view_projection(1.0),
        model: Mat4::IDENTITY,
        eye: camera.eye(),
        light_direction: Vec3::Z,
        ambient: 0.2,
        base_color: Vec3::new(1.0, 0.0, 0.0),
        specular: 0.0,
        wire_color: Vec3::ZERO,
    }
}

/// With [`GpuVertices`] that fit the uploaded mesh the viewport draws the GPU buffer's
/// positions (a square moved to the right), with the mesh's indices; with a vertex count
/// that does not fit, it draws the uploaded mesh.
#[test]
fn the_viewport_draws_from_a_gpu_vertex_buffer_when_it_fits() {
    let Some((device, queue)) = headless_device() else {
        return;
    };
    let mut resources = egui_wgpu::CallbackResources::default();
    let mut renderer = ViewportRenderer::new(&device, COLOR_FORMAT, Some(DEPTH_FORMAT));
    // The uploaded square sits left of the centre ...
    let mut mesh = square();
    mesh.map_positions(|p| (p - DVec3::new(1.05, 0.5, 0.0)) * 1.0)
        .expect("finite positions");
    renderer.mesh.upload(&device, &queue, &mesh);
    resources.insert(renderer);
    // ... the GPU buffer's copy right of it.
    let mut right = mesh.clone();
    right
        .map_positions(|p| p + DVec3::new(1.1, 0.0, 0.0))
        .expect("finite positions");
    let mut vertices = Vec::new();
    fill_mesh_vertices(&right, &mut vertices);
    let buffer = wgpu::util::DeviceExt::create_buffer_init(
        &device,
        &wgpu::util::BufferInitDescriptor {
            label: Some("test GPU vertices"),
            contents: bytemuck::cast_slice(&vertices),
            usage: wgpu::BufferUsages::VERTEX,
        },
    );
    let paint = |count: u32| ViewportPaint {
        params: front_view(),
        draw_surface: true,
        draw_wireframe: false,
        colored: false,
        overlay: Default::default(),
        vertices: Some(GpuVertices {
            buffer: buffer.clone(),
            vertex_count: count,
            revision: 1,
        }),
    };
    let red = |p: [u8; 4]| p[0] > 150 && p[1] < 40 && p[2] < 40;
    let black = |p: [u8; 4]| p == [0, 0, 0, 255];
    // Where the centres of the two copies land on the target.
    let pixel_of = |x: f32| {
        let ndc = front_view()
            .view_projection
            .project_point3(Vec3::new(x, 0.0, 0.0));
        let px = ((ndc.x + 1.0) * 0.5 * SIZE as f32) as u32;
        let py = ((1.0 - ndc.y) * 0.5 * SIZE as f32) as u32;
        (px.min(SIZE - 1), py.min(SIZE - 1))
    };
    let (uploaded, gpu) = (pixel_of(-0.55), pixel_of(0.55));
    assert_ne!(uploaded.0, gpu.0);

    let pixels = render(&device, &queue, &mut resources, &paint(4));
    assert!(red(pixel_at(&pixels, gpu.0, gpu.1)), "GPU copy drawn");
    assert!(
        black(pixel_at(&pixels, uploaded.0, uploaded.1)),
        "uploaded copy not drawn"
    );

    // Three vertices do not fit a four-vertex mesh: the uploaded mesh is drawn.
    let pixels = render(&device, &queue, &mut resources, &paint(3));
    assert!(
        red(pixel_at(&pixels, uploaded.0, uploaded.1)),
        "uploaded copy drawn"
    );
    assert!(black(pixel_at(&pixels, gpu.0, gpu.1)), "GPU copy not drawn");
}
