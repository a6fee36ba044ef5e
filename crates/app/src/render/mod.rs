//! Drawing the 3D viewport: the orbit camera, meshes on the GPU, and the egui-wgpu paint
//! callback whose pipelines live in the renderer's `callback_resources`.

pub mod camera;
pub mod mesh_buffers;
pub mod overlay;
pub mod viewport;

pub use camera::OrbitCamera;
pub use mesh_buffers::{GpuMesh, MeshVertex};
pub use viewport::{
    DEPTH_BUFFER_BITS, GpuVertices, OverlayDraw, ViewParameters, ViewUniforms, ViewportPaint,
    ViewportRenderer, viewport_depth_format,
};
