//! Skinning on the GPU: linear blend skinning (`shaders/skin_lbs.wgsl`) and dual
//! quaternion skinning with two-phase scale (`shaders/skin_dqs.wgsl`), of positions and
//! normals, with any number of influences per vertex and any number of bones.
//!
//! # Data on the GPU
//!
//! [`SkinnedMeshGpu::new`] uploads, once, the rest vertices and the weights as CSR
//! (`offsets` of length `n + 1`, `joints`, `weights`, exactly the layout of
//! [`SkinWeights`]); per frame [`SkinnedMeshGpu::set_bones`] uploads only the bone
//! palette (a storage buffer, so the number of bones has no fixed cap), and
//! [`SkinnedMeshGpu::dispatch`] records the kernel into the caller's command encoder.
//!
//! Every vertex buffer here (rest input, output, and the blendshape output that can feed
//! skinning) has one layout, [`SkinnedVertex`]: interleaved `[px, py, pz, nx, ny, nz]`
//! f32, stride 24 bytes, the app's `MeshVertex`. WGSL arrays of `vec3<f32>` have a
//! 16-byte stride, so the kernels read and write `array<f32>` indexed by `6 * v`. The
//! output buffer has usage `STORAGE | VERTEX | COPY_SRC` and is drawn directly with
//! [`SkinnedVertex::buffer_layout`] (locations 0 = position, 1 = normal, `Float32x3`).
//!
//! # The formulas
//!
//! - LBS (Magnenat-Thalmann et al. 1988): `p' = sum_b w_b M_b p`; normals by the
//!   cofactor matrix of the blended 3x3 `A = sum_b w_b A_b`, then normalized. The
//!   cofactor `cof(A) = det(A) A^-T` is the inverse transpose up to the scalar `det(A)`,
//!   which normalization removes when `det A > 0`; it needs no division (defined for a
//!   singular blend) and it maps a triangle's `e1 x e2` to `(A e1) x (A e2)`, so it is
//!   always the normal of the skinned triangle, with its winding.
//! - DQS (Kavan, Collins, Zara, O'Sullivan 2008): each bone's 3x3 is split on the CPU by
//!   a polar decomposition `A_b = R_b S_b` ([`crate::linalg::closest_rotation`], f64), `S_b = R_b^T A_b`;
//!   the kernel first applies the linearly blended `sum_b w_b S_b` (the paper's two-phase
//!   method for scale and shear) and then the normalized blend of the unit dual
//!   quaternions of the rigid parts `(R_b, t_b)`, each flipped into the hemisphere of the
//!   vertex's first influence. A rigid bone has `S_b = I`, so rigid poses are skinned by
//!   plain DQS and one rigid motion for all bones is reproduced exactly (to f32 rounding).
//!
//! The CPU twins [`skin_lbs_cpu`] and [`skin_dqs_cpu`] evaluate the same formulas in f64;
//! for rigid bones their positions equal [`crate::rig::linear_blend`] and
//! [`crate::rig::dual_quaternion`].

use glam::{DMat3, DMat4, DQuat, DVec3, DVec4, Mat4, Vec3};
use wgpu::util::DeviceExt;

use super::{GpuContext, workgroup_count};
use crate::error::{Error, Result};
use crate::rig::SkinWeights;
pub use crate::rig::SkinningMethod;
pub use crate::rig::skinning::BoneSplit;

/// Source of the linear blend skinning kernel.
pub const LBS_SOURCE: &str = sinew_shaders::SKIN_LBS;

/// Source of the dual quaternion skinning kernel.
pub const DQS_SOURCE: &str = sinew_shaders::SKIN_DQS;

/// Invocations per workgroup: the one workgroup size of every kernel,
/// [`sinew_shaders::WORKGROUP_SIZE`] (tested against each entry point).
pub const WORKGROUP_SIZE: u32 = sinew_shaders::WORKGROUP_SIZE;

/// Mirror of the WGSL `SkinParams` uniform (binding 0 of both kernels), 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SkinParams {
    /// Number of vertices (the bounds guard).
    pub vertex_count: u32,
    /// Number of bones in the palette; influences naming a larger index are skipped.
    pub bone_count: u32,
    /// Padding to 16 bytes.
    pub _pad: [u32; 2],
}

/// Mirror of the WGSL `LbsBone` (one palette entry of the LBS kernel), 64 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct LbsBone {
    /// Column-major affine bone matrix (rest pose to posed, model space).
    pub matrix: [[f32; 4]; 4],
}

/// Mirror of the WGSL `DqsBone` (one palette entry of the DQS kernel), 80 bytes: the
/// unit dual quaternion of the bone's rigid part and its scale/shear matrix.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct DqsBone {
    /// Real part: the unit quaternion of `R_b`, `(x, y, z, w)`.
    pub real: [f32; 4],
    /// Dual part `(t_b, 0) r_b / 2`, `(x, y, z, w)`.
    pub dual: [f32; 4],
    /// Columns of `S_b = R_b^T A_b` (the fourth component of each is 0 and unused).
    pub scale: [[f32; 4]; 3],
}

/// The DQS kernel's palette entry (f32) of a bone split.
impl BoneSplit {
    /// The kernel's palette entry (f32).
    pub fn to_gpu(&self) -> DqsBone {
        let q = |q: DQuat| [q.x as f32, q.y as f32, q.z as f32, q.w as f32];
        let c = |v: DVec3| [v.x as f32, v.y as f32, v.z as f32, 0.0];
        DqsBone {
            real: q(self.rotation),
            dual: q(self.dual()),
            scale: [
                c(self.scale.x_axis),
                c(self.scale.y_axis),
                c(self.scale.z_axis),
            ],
        }
    }
}

/// One vertex of every vertex buffer of the skinning and blendshape kernels: position
/// and unit normal, interleaved, 24 bytes (the app's `MeshVertex`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SkinnedVertex {
    /// Position.
    pub position: [f32; 3],
    /// Unit normal (zero where the input normal was zero).
    pub normal: [f32; 3],
}

impl SkinnedVertex {
    /// Bytes per vertex.
    pub const STRIDE: u64 = 24;

    /// Shader locations: 0 = position, 1 = normal, both `Float32x3`.
    pub const ATTRIBUTES: [wgpu::VertexAttribute; 2] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];

    /// The vertex buffer layout with which a render pipeline draws an output buffer.
    pub fn buffer_layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: Self::STRIDE,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &Self::ATTRIBUTES,
        }
    }

    /// Position as a vector.
    pub fn position(&self) -> Vec3 {
        Vec3::from_array(self.position)
    }

    /// Normal as a vector.
    pub fn normal(&self) -> Vec3 {
        Vec3::from_array(self.normal)
    }
}

impl SkinningMethod {
    fn source(self) -> (&'static str, &'static str) {
        match self {
            SkinningMethod::Linear => ("skin_lbs.wgsl", LBS_SOURCE),
            SkinningMethod::DualQuaternion => ("skin_dqs.wgsl", DQS_SOURCE),
        }
    }

    fn bone_size(self) -> usize {
        match self {
            SkinningMethod::Linear => std::mem::size_of::<LbsBone>(),
            SkinningMethod::DualQuaternion => std::mem::size_of::<DqsBone>(),
        }
    }
}

// ---------------------------------------------------------------------------------------
// Helpers shared with the blendshape kernel.

/// Records one compute pass of `pipeline` over `vertex_count` invocations (one per
/// vertex, [`WORKGROUP_SIZE`] per group) with bind group 0.
pub(super) fn record_vertex_pass(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    pipeline: &wgpu::ComputePipeline,
    bind_group: &wgpu::BindGroup,
    vertex_count: u32,
) {
    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: Some(label),
        timestamp_writes: None,
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind_group, &[]);
    pass.dispatch_workgroups(workgroup_count(vertex_count, WORKGROUP_SIZE), 1, 1);
}

/// Records with `record` into a new encoder and submits it (does not wait), inside a
/// validation error scope ([`Error::Gpu`] on a wgpu validation error).
pub(super) fn submit(
    ctx: &GpuContext,
    label: &str,
    record: impl FnOnce(&mut wgpu::CommandEncoder),
) -> Result<()> {
    checked(ctx, &format!("{label} dispatch"), || {
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        record(&mut encoder);
        ctx.queue.submit([encoder.finish()]);
    })
}

/// Copies `vertex_count` [`SkinnedVertex`] values back from `buffer` (blocking; native
/// only).
#[cfg(not(target_arch = "wasm32"))]
pub(super) fn read_vertices(
    ctx: &GpuContext,
    buffer: &wgpu::Buffer,
    vertex_count: u32,
) -> Result<Vec<SkinnedVertex>> {
    let floats = ctx.read_buffer::<f32>(buffer, 6 * vertex_count as usize)?;
    Ok(bytemuck::cast_slice(&floats).to_vec())
}

/// Runs `f` inside a validation error scope and turns a captured wgpu validation error
/// into [`Error::Gpu`] (native; on the web the error goes to the device's handler).
pub(super) fn checked<T>(ctx: &GpuContext, what: &str, f: impl FnOnce() -> T) -> Result<T> {
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let value = f();
    let error = scope.pop();
    #[cfg(not(target_arch = "wasm32"))]
    if let Some(e) = pollster::block_on(error) {
        return Err(Error::Gpu(format!("{what}: {e}")));
    }
    #[cfg(target_arch = "wasm32")]
    drop((error, what));
    Ok(value)
}

/// Fails unless the device runs compute shaders.
pub(super) fn require_compute(ctx: &GpuContext) -> Result<()> {
    if ctx.supports_compute() {
        Ok(())
    } else {
        Err(Error::NoAdapter(
            "the device has no compute shaders (WebGL2?); use the CPU twin".into(),
        ))
    }
}

/// A storage buffer holding `bytes`, at least 16 bytes long (an empty array still binds),
/// checked against the device's storage binding limit.
pub(super) fn storage_buffer(
    ctx: &GpuContext,
    name: &'static str,
    bytes: &[u8],
    usage: wgpu::BufferUsages,
) -> Result<wgpu::Buffer> {
    let limit = ctx.device.limits().max_storage_buffer_binding_size;
    if bytes.len() as u64 > limit {
        return Err(Error::invalid_parameter(
            name,
            format!(
                "{} bytes exceed the device's storage binding limit of {limit}",
                bytes.len()
            ),
        ));
    }
    let usage = usage | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
    Ok(if bytes.len() < 16 {
        let mut padded = [0u8; 16];
        padded[..bytes.len()].copy_from_slice(bytes);
        ctx.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(name),
                contents: &padded,
                usage,
            })
    } else {
        ctx.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(name),
                contents: bytes,
                usage,
            })
    })
}

/// An empty output vertex buffer for `vertex_count` vertices
/// (`STORAGE | VERTEX | COPY_SRC`).
pub(super) fn output_buffer(
    ctx: &GpuContext,
    name: &'static str,
    vertex_count: u32,
) -> Result<wgpu::Buffer> {
    let size = u64::from(vertex_count) * SkinnedVertex::STRIDE;
    let limit = ctx.device.limits().max_storage_buffer_binding_size;
    if size > limit {
        return Err(Error::invalid_parameter(
            name,
            format!("{size} bytes exceed the device's storage binding limit of {limit}"),
        ));
    }
    Ok(ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(name),
        size,
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::VERTEX
            | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    }))
}

/// Interleaves positions and normals into [`SkinnedVertex`] values, checking lengths and
/// finiteness (errors name `positions_name` / `normals_name` and the vertex).
pub(super) fn interleave(
    positions: &[Vec3],
    normals: &[Vec3],
    positions_name: &'static str,
    normals_name: &'static str,
) -> Result<Vec<SkinnedVertex>> {
    if normals.len() != positions.len() {
        return Err(Error::DimensionMismatch {
            what: normals_name,
            expected: positions.len(),
            got: normals.len(),
        });
    }
    let mut out = Vec::with_capacity(positions.len());
    for (v, (p, n)) in positions.iter().zip(normals).enumerate() {
        if !p.is_finite() {
            return Err(Error::NonFinite {
                what: positions_name,
                index: v,
            });
        }
        if !n.is_finite() {
            return Err(Error::NonFinite {
                what: normals_name,
                index: v,
            });
        }
        out.push(SkinnedVertex {
            position: p.to_array(),
            normal: n.to_array(),
        });
    }
    Ok(out)
}

/// A bind-group layout entry for binding `binding` of a compute kernel.
pub(super) fn layout_entry(
    binding: u32,
    ty: wgpu::BufferBindingType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// Compiles `source` with a layout of one uniform (binding 0), `read_only_count`
/// read-only storage buffers (bindings 1..) and one read-write storage buffer (last).
pub(super) fn compile(
    ctx: &GpuContext,
    name: &'static str,
    source: &'static str,
    read_only_count: u32,
) -> Result<(wgpu::ComputePipeline, wgpu::BindGroupLayout)> {
    require_compute(ctx)?;
    checked(ctx, name, || {
        let device = &ctx.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(name),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let mut entries = vec![layout_entry(0, wgpu::BufferBindingType::Uniform)];
        for b in 1..=read_only_count {
            entries.push(layout_entry(
                b,
                wgpu::BufferBindingType::Storage { read_only: true },
            ));
        }
        entries.push(layout_entry(
            read_only_count + 1,
            wgpu::BufferBindingType::Storage { read_only: false },
        ));
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(name),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(name),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(name),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        (pipeline, layout)
    })
}

/// `value` as a `u32`, or [`Error::InvalidParameter`] naming `name`.
pub(super) fn to_u32(name: &'static str, value: usize) -> Result<u32> {
    u32::try_from(value)
        .map_err(|_| Error::invalid_parameter(name, format!("{value} exceeds 2^32 - 1")))
}

// ---------------------------------------------------------------------------------------
// Pipeline and mesh.

/// A compiled skinning kernel (LBS or DQS), made once per device and shared by meshes.
#[derive(Debug)]
pub struct SkinningPipeline {
    method: SkinningMethod,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl SkinningPipeline {
    /// Compiles the kernel of `method` on `ctx`'s device.
    ///
    /// Errors: [`Error::NoAdapter`] when the device has no compute shaders,
    /// [`Error::Gpu`] when wgpu rejects the shader or the layout.
    pub fn new(ctx: &GpuContext, method: SkinningMethod) -> Result<Self> {
        let (name, source) = method.source();
        let (pipeline, layout) = compile(ctx, name, source, 5)?;
        Ok(SkinningPipeline {
            method,
            pipeline,
            layout,
        })
    }

    /// The formula this pipeline runs.
    pub fn method(&self) -> SkinningMethod {
        self.method
    }
}

/// Where the rest vertices of a [`SkinnedMeshGpu`] come from.
#[derive(Debug)]
enum RestInput {
    /// Uploaded by [`SkinnedMeshGpu::new`].
    Owned,
    /// Another kernel's output (a blendshape pass), bound as is.
    External,
}

/// A skinned mesh resident on the GPU: rest vertices, CSR weights, the bone palette and
/// the output vertex buffer, with the bind group that ties them to a [`SkinningPipeline`].
#[derive(Debug)]
pub struct SkinnedMeshGpu {
    method: SkinningMethod,
    pipeline: wgpu::ComputePipeline,
    bind_group: wgpu::BindGroup,
    bones: wgpu::Buffer,
    output: wgpu::Buffer,
    vertex_count: u32,
    bone_count: u32,
    rest_input: RestInput,
    /// Per-frame palette staging, allocated once (one of the two is used).
    lbs_staging: Vec<LbsBone>,
    dqs_staging: Vec<DqsBone>,
}

impl SkinnedMeshGpu {
    /// Uploads the rest pose (`rest_positions`, `rest_normals`, one per vertex) and the
    /// weights once. The palette starts at the identity (the rest pose).
    ///
    /// Errors: [`Error::DimensionMismatch`] when the lengths differ from
    /// `weights.vertex_count()`, [`Error::NonFinite`] for a NaN or infinite input,
    /// [`Error::InvalidParameter`] for an empty mesh or buffers over the device limits,
    /// [`Error::Gpu`] when wgpu rejects a resource.
    pub fn new(
        ctx: &GpuContext,
        pipeline: &SkinningPipeline,
        rest_positions: &[Vec3],
        rest_normals: &[Vec3],
        weights: &SkinWeights,
    ) -> Result<Self> {
        if rest_positions.len() != weights.vertex_count() {
            return Err(Error::DimensionMismatch {
                what: "rest_positions (one per weighted vertex)",
                expected: weights.vertex_count(),
                got: rest_positions.len(),
            });
        }
        let rest = interleave(
            rest_positions,
            rest_normals,
            "rest_positions",
            "rest_normals",
        )?;
        let buffer = storage_buffer(
            ctx,
            "skinning rest vertices",
            bytemuck::cast_slice(&rest),
            wgpu::BufferUsages::empty(),
        )?;
        Self::build(
            ctx,
            pipeline,
            &buffer,
            rest.len(),
            weights,
            RestInput::Owned,
        )
    }

    /// Skins the vertices in `input`, a buffer another kernel writes (for instance
    /// [`super::blendshape::BlendshapeMeshGpu::output_buffer`]: morph, then skin, with no
    /// CPU round trip). `input` holds `vertex_count` [`SkinnedVertex`] values and must
    /// have `STORAGE` usage; it is read at every dispatch, so record the producing pass
    /// first in the same encoder (wgpu orders the passes).
    ///
    /// Errors: as [`SkinnedMeshGpu::new`], and [`Error::InvalidParameter`] naming `input`
    /// when it is too small or lacks `STORAGE` usage.
    pub fn from_vertex_buffer(
        ctx: &GpuContext,
        pipeline: &SkinningPipeline,
        input: &wgpu::Buffer,
        vertex_count: usize,
        weights: &SkinWeights,
    ) -> Result<Self> {
        if vertex_count != weights.vertex_count() {
            return Err(Error::DimensionMismatch {
                what: "vertex_count (one per weighted vertex)",
                expected: weights.vertex_count(),
                got: vertex_count,
            });
        }
        if !input.usage().contains(wgpu::BufferUsages::STORAGE) {
            return Err(Error::invalid_parameter(
                "input",
                "the buffer lacks STORAGE usage",
            ));
        }
        let needed = vertex_count as u64 * SkinnedVertex::STRIDE;
        if input.size() < needed {
            return Err(Error::invalid_parameter(
                "input",
                format!(
                    "{} bytes, but {vertex_count} vertices need {needed}",
                    input.size()
                ),
            ));
        }
        Self::build(
            ctx,
            pipeline,
            input,
            vertex_count,
            weights,
            RestInput::External,
        )
    }

    fn build(
        ctx: &GpuContext,
        pipeline: &SkinningPipeline,
        rest: &wgpu::Buffer,
        vertex_count: usize,
        weights: &SkinWeights,
        rest_input: RestInput,
    ) -> Result<Self> {
        require_compute(ctx)?;
        if vertex_count == 0 {
            return Err(Error::invalid_parameter(
                "weights",
                "the mesh has no vertices",
            ));
        }
        let vertex_count_u32 = to_u32("rest_positions", vertex_count)?;
        let bone_count = weights.bone_count();
        let bone_count_u32 = to_u32("weights (bone count)", bone_count)?;
        if bone_count == 0 {
            return Err(Error::invalid_parameter("weights", "no bones"));
        }
        // CSR from the weights, in u32 / f32.
        let mut offsets = Vec::with_capacity(vertex_count + 1);
        let mut joints = Vec::new();
        let mut values = Vec::new();
        offsets.push(0u32);
        for v in 0..vertex_count {
            let (ids, ws) = weights.vertex(v).unwrap_or((&[], &[]));
            joints.extend_from_slice(ids);
            values.extend(ws.iter().map(|&w| w as f32));
            offsets.push(to_u32("weights (influence count)", joints.len())?);
        }
        let method = pipeline.method;
        let params = SkinParams {
            vertex_count: vertex_count_u32,
            bone_count: bone_count_u32,
            _pad: [0; 2],
        };
        let mut lbs_staging = Vec::new();
        let mut dqs_staging = Vec::new();
        let identity_bytes: Vec<u8> = match method {
            SkinningMethod::Linear => {
                lbs_staging = vec![
                    LbsBone {
                        matrix: Mat4::IDENTITY.to_cols_array_2d(),
                    };
                    bone_count
                ];
                bytemuck::cast_slice(&lbs_staging).to_vec()
            }
            SkinningMethod::DualQuaternion => {
                dqs_staging = vec![BoneSplit::from_dmat4(DMat4::IDENTITY).to_gpu(); bone_count];
                bytemuck::cast_slice(&dqs_staging).to_vec()
            }
        };
        debug_assert_eq!(identity_bytes.len(), bone_count * method.bone_size());
        let device = &ctx.device;
        let params_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("skinning params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let offsets_buffer = storage_buffer(
            ctx,
            "skinning offsets",
            bytemuck::cast_slice(&offsets),
            wgpu::BufferUsages::empty(),
        )?;
        let joints_buffer = storage_buffer(
            ctx,
            "skinning joints",
            bytemuck::cast_slice(&joints),
            wgpu::BufferUsages::empty(),
        )?;
        let weights_buffer = storage_buffer(
            ctx,
            "skinning weights",
            bytemuck::cast_slice(&values),
            wgpu::BufferUsages::empty(),
        )?;
        let bones = storage_buffer(
            ctx,
            "skinning bones",
            &identity_bytes,
            wgpu::BufferUsages::empty(),
        )?;
        let output = output_buffer(ctx, "skinned vertices", vertex_count_u32)?;
        let bind_group = checked(ctx, "skinning bind group", || {
            let buffers = [
                &params_buffer,
                rest,
                &offsets_buffer,
                &joints_buffer,
                &weights_buffer,
                &bones,
                &output,
            ];
            let entries: Vec<wgpu::BindGroupEntry> = buffers
                .iter()
                .enumerate()
                .map(|(i, b)| wgpu::BindGroupEntry {
                    binding: i as u32,
                    resource: b.as_entire_binding(),
                })
                .collect();
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("skinning bind group"),
                layout: &pipeline.layout,
                entries: &entries,
            })
        })?;
        Ok(SkinnedMeshGpu {
            method,
            pipeline: pipeline.pipeline.clone(),
            bind_group,
            bones,
            output,
            vertex_count: vertex_count_u32,
            bone_count: bone_count_u32,
            rest_input,
            lbs_staging,
            dqs_staging,
        })
    }

    /// Uploads this frame's bone matrices (rest pose to posed, model space), one per bone
    /// of the weights. LBS sends them as they are; DQS splits each into its rigid part and
    /// scale/shear on the CPU ([`BoneSplit`], f64) first. Allocation-free.
    ///
    /// Errors: [`Error::DimensionMismatch`] for the wrong number of bones,
    /// [`Error::NonFinite`] (`what = "bones"`, the bone index) for a NaN or infinite
    /// matrix entry; nothing is uploaded then.
    pub fn set_bones(&mut self, ctx: &GpuContext, bones: &[Mat4]) -> Result<()> {
        if bones.len() != self.bone_count as usize {
            return Err(Error::DimensionMismatch {
                what: "bones (one matrix per bone of the weights)",
                expected: self.bone_count as usize,
                got: bones.len(),
            });
        }
        if let Some(index) = bones.iter().position(|m| !m.is_finite()) {
            return Err(Error::NonFinite {
                what: "bones",
                index,
            });
        }
        match self.method {
            SkinningMethod::Linear => {
                for (slot, m) in self.lbs_staging.iter_mut().zip(bones) {
                    slot.matrix = m.to_cols_array_2d();
                }
                ctx.queue
                    .write_buffer(&self.bones, 0, bytemuck::cast_slice(&self.lbs_staging));
            }
            SkinningMethod::DualQuaternion => {
                for (slot, m) in self.dqs_staging.iter_mut().zip(bones) {
                    *slot = BoneSplit::from_dmat4(m.as_dmat4()).to_gpu();
                }
                ctx.queue
                    .write_buffer(&self.bones, 0, bytemuck::cast_slice(&self.dqs_staging));
            }
        }
        Ok(())
    }

    /// Records the skinning pass into `encoder` (nothing is submitted). Bone uploads made
    /// with [`SkinnedMeshGpu::set_bones`] before the encoder is submitted are seen by it.
    pub fn dispatch(&self, encoder: &mut wgpu::CommandEncoder) {
        record_vertex_pass(
            encoder,
            "skinning",
            &self.pipeline,
            &self.bind_group,
            self.vertex_count,
        );
    }

    /// Records and submits the skinning pass on its own (does not wait).
    ///
    /// Errors: [`Error::Gpu`] when wgpu reports a validation error.
    pub fn run(&self, ctx: &GpuContext) -> Result<()> {
        submit(ctx, "skinning", |encoder| self.dispatch(encoder))
    }

    /// Copies the output vertices back to the CPU (blocking; native only).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn read_vertices(&self, ctx: &GpuContext) -> Result<Vec<SkinnedVertex>> {
        read_vertices(ctx, &self.output, self.vertex_count)
    }

    /// The output vertex buffer: `vertex_count` [`SkinnedVertex`] values (interleaved
    /// position and normal, f32, stride 24 bytes), usage `STORAGE | VERTEX | COPY_SRC`;
    /// draw it with [`SkinnedVertex::buffer_layout`].
    pub fn output_buffer(&self) -> &wgpu::Buffer {
        &self.output
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count as usize
    }

    /// Number of bones in the palette.
    pub fn bone_count(&self) -> usize {
        self.bone_count as usize
    }

    /// The formula this mesh is skinned with.
    pub fn method(&self) -> SkinningMethod {
        self.method
    }

    /// Whether the rest vertices are another kernel's output
    /// ([`SkinnedMeshGpu::from_vertex_buffer`]) rather than uploaded by this mesh.
    pub fn reads_external_input(&self) -> bool {
        matches!(self.rest_input, RestInput::External)
    }
}

// ---------------------------------------------------------------------------------------
// CPU twins.

fn check_twin(
    rest_positions: &[Vec3],
    rest_normals: &[Vec3],
    weights: &SkinWeights,
    bones: &[Mat4],
    out: &[SkinnedVertex],
) -> Result<()> {
    for (what, expected, got) in [
        (
            "rest_positions (one per weighted vertex)",
            weights.vertex_count(),
            rest_positions.len(),
        ),
        ("rest_normals", rest_positions.len(), rest_normals.len()),
        ("bones", weights.bone_count(), bones.len()),
        ("out", rest_positions.len(), out.len()),
    ] {
        if expected != got {
            return Err(Error::DimensionMismatch {
                what,
                expected,
                got,
            });
        }
    }
    if let Some(index) = bones.iter().position(|m| !m.is_finite()) {
        return Err(Error::NonFinite {
            what: "bones",
            index,
        });
    }
    Ok(())
}

/// The cofactor matrix `det(A) A^-T` of `a`, column by column.
fn cofactor(a: DMat3) -> DMat3 {
    DMat3::from_cols(
        a.y_axis.cross(a.z_axis),
        a.z_axis.cross(a.x_axis),
        a.x_axis.cross(a.y_axis),
    )
}

fn to_vertex(p: DVec3, n: DVec3) -> SkinnedVertex {
    let n = n.normalize_or_zero();
    SkinnedVertex {
        position: p.as_vec3().to_array(),
        normal: n.as_vec3().to_array(),
    }
}

/// CPU twin of `skin_lbs.wgsl`, in f64: `p' = sum_b w_b M_b p`,
/// `n' = normalize(cof(sum_b w_b A_b) n)`.
///
/// Errors: [`Error::DimensionMismatch`] for lengths that disagree with `weights`,
/// [`Error::NonFinite`] for a non-finite bone matrix.
pub fn skin_lbs_cpu(
    rest_positions: &[Vec3],
    rest_normals: &[Vec3],
    weights: &SkinWeights,
    bones: &[Mat4],
    out: &mut [SkinnedVertex],
) -> Result<()> {
    check_twin(rest_positions, rest_normals, weights, bones, out)?;
    for (v, o) in out.iter_mut().enumerate() {
        let (ids, ws) = weights.vertex(v).unwrap_or((&[], &[]));
        let mut blended = DMat4::ZERO;
        for (&b, &w) in ids.iter().zip(ws) {
            blended += bones[b as usize].as_dmat4() * w;
        }
        let p = blended * rest_positions[v].as_dvec3().extend(1.0);
        let a = DMat3::from_cols(
            blended.x_axis.truncate(),
            blended.y_axis.truncate(),
            blended.z_axis.truncate(),
        );
        *o = to_vertex(p.truncate(), cofactor(a) * rest_normals[v].as_dvec3());
    }
    Ok(())
}

/// CPU twin of `skin_dqs.wgsl`, in f64: two-phase dual quaternion skinning (Kavan et
/// al. 2008): `x1 = (sum_b w_b S_b) x`, then the normalized, hemisphere-aligned blend of
/// the rigid parts' dual quaternions applied to `x1`; normals by the cofactor of the
/// blended `S`, then the blended rotation. Bones are split with [`BoneSplit`].
///
/// Errors: as [`skin_lbs_cpu`].
pub fn skin_dqs_cpu(
    rest_positions: &[Vec3],
    rest_normals: &[Vec3],
    weights: &SkinWeights,
    bones: &[Mat4],
    out: &mut [SkinnedVertex],
) -> Result<()> {
    check_twin(rest_positions, rest_normals, weights, bones, out)?;
    let splits: Vec<(BoneSplit, DQuat)> = bones
        .iter()
        .map(|m| {
            let s = BoneSplit::from_dmat4(m.as_dmat4());
            (s, s.dual())
        })
        .collect();
    for (v, o) in out.iter_mut().enumerate() {
        let x = rest_positions[v].as_dvec3();
        let n = rest_normals[v].as_dvec3();
        let (ids, ws) = weights.vertex(v).unwrap_or((&[], &[]));
        let Some(&first) = ids.first() else {
            *o = to_vertex(x, n);
            continue;
        };
        let pivot = DVec4::from(splits[first as usize].0.rotation);
        let mut scale = DMat3::ZERO;
        let mut real = DVec4::ZERO;
        let mut dual = DVec4::ZERO;
        for (&b, &w) in ids.iter().zip(ws) {
            let (split, d) = &splits[b as usize];
            scale += split.scale * w;
            let r = DVec4::from(split.rotation);
            let s = if r.dot(pivot) < 0.0 { -w } else { w };
            real += r * s;
            dual += DVec4::from(*d) * s;
        }
        let length = real.length();
        if length == 0.0 {
            *o = to_vertex(x, n);
            continue;
        }
        let r = DQuat::from_vec4(real / length);
        let d = DQuat::from_vec4(dual / length);
        let t = d * r.conjugate() * 2.0;
        let p = r * (scale * x) + DVec3::new(t.x, t.y, t.z);
        *o = to_vertex(p, r * (cofactor(scale) * n));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The split reproduces the matrix: `R S x + t = M x`, `R` a rotation.
    #[test]
    fn bone_split_reproduces_the_matrix() {
        let m = Mat4::from_scale_rotation_translation(
            Vec3::new(1.5, 0.5, 2.0),
            glam::Quat::from_axis_angle(Vec3::new(1.0, -2.0, 0.5).normalize(), 1.1),
            Vec3::new(0.3, -0.2, 0.9),
        ) * Mat4::from_cols_array(&[
            1.0, 0.2, 0.0, 0.0, 0.0, 1.0, 0.1, 0.0, 0.3, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]);
        let split = BoneSplit::from_matrix(m).unwrap();
        let x = DVec3::new(0.4, -0.7, 1.3);
        let want = m.as_dmat4().transform_point3(x);
        let got = split.rotation * (split.scale * x) + split.translation;
        assert!((got - want).length() < 1e-12, "{got} vs {want}");
        assert!((split.rotation.length() - 1.0).abs() < 1e-14);
        // S is symmetric for det A > 0 (polar decomposition).
        let s = split.scale;
        assert!(
            (s - s.transpose())
                .abs()
                .to_cols_array()
                .iter()
                .all(|e| *e < 1e-12)
        );
    }

    #[test]
    fn rigid_bone_has_identity_scale() {
        let m = Mat4::from_rotation_translation(
            glam::Quat::from_axis_angle(Vec3::new(0.0, 1.0, 1.0).normalize(), 2.9),
            Vec3::new(1.0, 2.0, 3.0),
        );
        let s = BoneSplit::from_matrix(m).unwrap().scale;
        assert!(
            (s - DMat3::IDENTITY)
                .abs()
                .to_cols_array()
                .iter()
                .all(|e| *e < 1e-6)
        );
    }

    #[test]
    fn non_finite_bones_are_rejected() {
        let mut m = Mat4::IDENTITY;
        m.x_axis.y = f32::NAN;
        assert!(BoneSplit::from_matrix(m).is_err());
        let weights = SkinWeights::from_dense(1, 1, &[1.0]).unwrap();
        let mut out = [SkinnedVertex::default()];
        let err = skin_lbs_cpu(&[Vec3::ZERO], &[Vec3::Y], &weights, &[m], &mut out);
        assert!(matches!(
            err,
            Err(Error::NonFinite {
                what: "bones",
                index: 0
            })
        ));
        let err = skin_dqs_cpu(&[Vec3::ZERO], &[Vec3::Y], &weights, &[], &mut out);
        assert!(matches!(err, Err(Error::DimensionMismatch { .. })));
    }

    #[test]
    fn vertex_mirror_is_the_app_layout() {
        assert_eq!(
            std::mem::size_of::<SkinnedVertex>() as u64,
            SkinnedVertex::STRIDE
        );
        assert_eq!(std::mem::offset_of!(SkinnedVertex, normal), 12);
    }
}
