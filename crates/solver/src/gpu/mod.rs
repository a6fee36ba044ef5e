//! WGSL compute kernels and their CPU twins.
//!
//! Each kernel lives in one file of the repository's `shaders/` folder and has, here, a
//! pipeline type, `#[repr(C)]` bytemuck mirrors of its uniform structs (whose sizes are
//! tested against naga's layout of the WGSL), and a CPU function computing the same thing,
//! which is the oracle of the GPU tests. Binding order is the same in the WGSL, in the
//! bind-group layout and in the CPU function's arguments.
//!
//! Kernels are dispatched on a [`GpuContext`], made headless (tests, the CLI) or taken
//! from the app's device. Compute needs WebGPU or a native backend: on WebGL2
//! [`GpuContext::supports_compute`] is false and callers use the CPU twin.
//!
//! Kernels: [`transform`] (the template), [`skinning`] (linear blend and dual quaternion
//! skinning with two-phase scale, `skin_lbs.wgsl`, `skin_dqs.wgsl`) and [`blendshape`]
//! (sparse morph targets, `blendshape.wgsl`). Skinning and blendshapes share one vertex
//! layout ([`skinning::SkinnedVertex`], the app's interleaved position + normal), so a
//! blendshape output feeds skinning on the GPU and a skinning output is drawn as is.
//! [`springs`] steps mass-spring systems and cloth on the GPU: explicit springs
//! (`springs_explicit.wgsl`) and XPBD with graph-coloured Gauss-Seidel
//! (`xpbd_cloth.wgsl`, with static colliders and animated handles), the state resident
//! on the device. [`surface`] turns particle positions into drawable vertices with
//! normals on the device (`particle_surface.wgsl`), and [`readback`] reads buffers back
//! without blocking (the browser cannot wait for the GPU).

pub mod blendshape;
#[cfg(not(target_arch = "wasm32"))]
pub mod character;
mod context;
pub mod readback;
pub mod skinning;
pub mod springs;
pub mod surface;
pub mod transform;

pub use context::GpuContext;
/// The shaders crate the kernels come from: each kernel as compiled
/// ([`sinew_shaders::ALL`], composed with the shared modules), the shared modules
/// ([`sinew_shaders::SHARED`]) and the one [`WORKGROUP_SIZE`].
pub use sinew_shaders as shaders;

/// Invocations per workgroup of every compute kernel ([`sinew_shaders::WORKGROUP_SIZE`];
/// each kernel module's `WORKGROUP_SIZE` is this constant).
pub const WORKGROUP_SIZE: u32 = sinew_shaders::WORKGROUP_SIZE;

/// Every compute kernel of the project as compiled (composed with the shared modules of
/// the shaders crate's `shared/`), by its file name, for validation and for pipelines.
pub const SHADERS: &[(&str, &str)] = &[
    ("transform_points.wgsl", sinew_shaders::TRANSFORM_POINTS),
    ("skin_lbs.wgsl", skinning::LBS_SOURCE),
    ("skin_dqs.wgsl", skinning::DQS_SOURCE),
    ("blendshape.wgsl", blendshape::SOURCE),
    ("springs_explicit.wgsl", springs::EXPLICIT_SOURCE),
    ("xpbd_cloth.wgsl", springs::XPBD_SOURCE),
    ("particle_surface.wgsl", surface::SOURCE),
];

/// Number of workgroups to cover `count` invocations at `workgroup_size` per group.
pub fn workgroup_count(count: u32, workgroup_size: u32) -> u32 {
    count.div_ceil(workgroup_size)
}
