//! A [`TriMesh`] on the GPU: interleaved f32 vertices, triangle indices and the unique
//! edges as a line list for the wireframe.
//!
//! [`GpuMesh::upload`] is made to be called every frame by animated scenes: buffers are
//! only created again when the vertex count (or the index count) changes; otherwise the
//! new data goes through `queue.write_buffer` into the existing buffers, and the CPU-side
//! staging vectors are reused, so a steady animation allocates nothing on the GPU side.

use sinew_geometry::TriMesh;
use wgpu::util::DeviceExt;

/// One vertex as the mesh pipeline reads it: position and unit normal, both f32.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MeshVertex {
    /// Object-space position.
    pub position: [f32; 3],
    /// Object-space unit normal (zero where the mesh has no defined normal).
    pub normal: [f32; 3],
}

impl MeshVertex {
    /// Shader locations: 0 = position, 1 = normal.
    pub const ATTRIBUTES: [wgpu::VertexAttribute; 2] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];

    /// The vertex buffer layout of a `MeshVertex` buffer.
    pub fn buffer_layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<MeshVertex>() as wgpu::BufferAddress,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

/// Fills `out` with the mesh's positions and angle-weighted vertex normals converted to
/// f32, one [`MeshVertex`] per mesh vertex, in the mesh's vertex order. `out` is cleared
/// first and its capacity reused.
pub fn fill_mesh_vertices(mesh: &TriMesh, out: &mut Vec<MeshVertex>) {
    let normals = mesh.vertex_normals();
    out.clear();
    out.extend(
        mesh.positions()
            .iter()
            .zip(&normals)
            .map(|(position, normal)| MeshVertex {
                position: position.as_vec3().to_array(),
                normal: normal.as_vec3().to_array(),
            }),
    );
}

/// Fills `out` with the triangles' vertex indices, three per triangle (a triangle list).
pub fn fill_triangle_indices(triangles: &[[u32; 3]], out: &mut Vec<u32>) {
    out.clear();
    out.extend(triangles.iter().flatten());
}

/// Fills `out` with every undirected edge of the triangles once, as index pairs for a
/// line list, sorted by `(smaller index, larger index)`.
pub fn fill_edge_indices(triangles: &[[u32; 3]], out: &mut Vec<u32>) {
    let mut edges: Vec<(u32, u32)> = triangles
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .map(|(i, j)| (i.min(j), i.max(j)))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    out.clear();
    out.extend(edges.iter().flat_map(|&(i, j)| [i, j]));
}

/// Buffers are never created smaller than this (bytes), so an empty mesh still has
/// valid buffers to bind.
const MIN_BUFFER_SIZE: u64 = 16;

/// Creates a buffer holding `contents` (padded to [`MIN_BUFFER_SIZE`]) with the given use.
fn create_buffer_with(
    device: &wgpu::Device,
    label: &str,
    contents: &[u8],
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    if (contents.len() as u64) < MIN_BUFFER_SIZE {
        let mut padded = vec![0u8; MIN_BUFFER_SIZE as usize];
        padded[..contents.len()].copy_from_slice(contents);
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: &padded,
            usage: usage | wgpu::BufferUsages::COPY_DST,
        })
    } else {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: usage | wgpu::BufferUsages::COPY_DST,
        })
    }
}

/// A GPU buffer with the number of elements it currently holds.
#[derive(Debug)]
struct SizedBuffer {
    buffer: wgpu::Buffer,
    len: u32,
}

impl SizedBuffer {
    fn empty(device: &wgpu::Device, label: &str, usage: wgpu::BufferUsages) -> Self {
        SizedBuffer {
            buffer: create_buffer_with(device, label, &[], usage),
            len: 0,
        }
    }

    /// Writes `data` into the buffer when the element count is unchanged, or replaces the
    /// buffer otherwise. Returns true when a new buffer was created.
    fn update<T: bytemuck::Pod>(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        label: &str,
        usage: wgpu::BufferUsages,
        data: &[T],
    ) -> bool {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if data.len() == self.len as usize {
            if !bytes.is_empty() {
                queue.write_buffer(&self.buffer, 0, bytes);
            }
            false
        } else {
            self.buffer = create_buffer_with(device, label, bytes, usage);
            self.len = u32::try_from(data.len()).unwrap_or(u32::MAX);
            true
        }
    }
}

/// A triangle mesh uploaded for drawing: vertices, triangle indices and wireframe edges.
#[derive(Debug)]
pub struct GpuMesh {
    vertices: SizedBuffer,
    triangle_indices: SizedBuffer,
    edge_indices: SizedBuffer,
    /// The connectivity last uploaded, to skip rebuilding indices for an animated mesh.
    uploaded_triangles: Vec<[u32; 3]>,
    vertex_staging: Vec<MeshVertex>,
    index_staging: Vec<u32>,
    buffers_created: u64,
}

impl GpuMesh {
    /// An empty mesh (valid buffers, nothing to draw).
    pub fn new(device: &wgpu::Device) -> Self {
        GpuMesh {
            vertices: SizedBuffer::empty(device, "sinew mesh vertices", wgpu::BufferUsages::VERTEX),
            triangle_indices: SizedBuffer::empty(
                device,
                "sinew mesh triangles",
                wgpu::BufferUsages::INDEX,
            ),
            edge_indices: SizedBuffer::empty(device, "sinew mesh edges", wgpu::BufferUsages::INDEX),
            uploaded_triangles: Vec::new(),
            vertex_staging: Vec::new(),
            index_staging: Vec::new(),
            buffers_created: 3,
        }
    }

    /// Sends `mesh` to the GPU. Vertices (f32 positions and normals) are written every
    /// call; buffers are only created again when their element count changes; index
    /// buffers are only touched when the connectivity differs from the last upload.
    pub fn upload(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, mesh: &TriMesh) {
        fill_mesh_vertices(mesh, &mut self.vertex_staging);
        if self.vertices.update(
            device,
            queue,
            "sinew mesh vertices",
            wgpu::BufferUsages::VERTEX,
            &self.vertex_staging,
        ) {
            self.buffers_created += 1;
        }

        if mesh.triangles() == self.uploaded_triangles.as_slice() {
            return;
        }
        fill_triangle_indices(mesh.triangles(), &mut self.index_staging);
        if self.triangle_indices.update(
            device,
            queue,
            "sinew mesh triangles",
            wgpu::BufferUsages::INDEX,
            &self.index_staging,
        ) {
            self.buffers_created += 1;
        }
        fill_edge_indices(mesh.triangles(), &mut self.index_staging);
        if self.edge_indices.update(
            device,
            queue,
            "sinew mesh edges",
            wgpu::BufferUsages::INDEX,
            &self.index_staging,
        ) {
            self.buffers_created += 1;
        }
        self.uploaded_triangles.clear();
        self.uploaded_triangles.extend_from_slice(mesh.triangles());
    }

    /// Number of vertices uploaded.
    pub fn vertex_count(&self) -> u32 {
        self.vertices.len
    }

    /// Number of triangle indices (three per triangle).
    pub fn triangle_index_count(&self) -> u32 {
        self.triangle_indices.len
    }

    /// Number of edge indices (two per edge).
    pub fn edge_index_count(&self) -> u32 {
        self.edge_indices.len
    }

    /// How many GPU buffers this mesh has created so far (3 for a new, empty mesh); lets
    /// tests and diagnostics check that steady animation does not reallocate.
    pub fn buffers_created(&self) -> u64 {
        self.buffers_created
    }

    /// The vertex buffer ([`MeshVertex`] layout).
    pub fn vertex_buffer(&self) -> &wgpu::Buffer {
        &self.vertices.buffer
    }

    /// The triangle-list index buffer (u32).
    pub fn triangle_index_buffer(&self) -> &wgpu::Buffer {
        &self.triangle_indices.buffer
    }

    /// The line-list index buffer of unique edges (u32).
    pub fn edge_index_buffer(&self) -> &wgpu::Buffer {
        &self.edge_indices.buffer
    }
}
