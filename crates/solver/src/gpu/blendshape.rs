//! Blendshapes (morph targets) on the GPU (`shaders/blendshape.wgsl`), with sparse
//! deltas and any number of targets.
//!
//! The rule is glTF 2.0's morph rule (the specification's "Morph Targets"): with base
//! positions `P0`, base normals `N0` and per-target deltas `dP_t`, `dN_t`,
//!
//! ```text
//! p = P0 + sum_t w_t dP_t,    n = normalize(N0 + sum_t w_t dN_t)
//! ```
//!
//! glTF adds the weighted normal deltas to the base normal; the sum is not of unit
//! length, so it is renormalized (a zero sum stays zero).
//!
//! Targets are sparse ([`SparseMorphTarget`]: the vertices it moves and their deltas, as a
//! glTF sparse accessor stores them). [`BlendshapeMeshGpu::new`] regroups them once into
//! a per-vertex CSR of `(target, position delta, normal delta)` entries, so each GPU
//! invocation loops over its own vertex's entries only; per frame only the weights are
//! uploaded ([`BlendshapeMeshGpu::set_weights`]).
//!
//! The output buffer has the layout of every vertex buffer of the GPU kernels,
//! [`SkinnedVertex`] (interleaved position and normal, f32, stride 24 bytes), with usage
//! `STORAGE | VERTEX | COPY_SRC`: it is drawn directly, or fed to skinning on the GPU
//! with [`super::skinning::SkinnedMeshGpu::from_vertex_buffer`] (morph, then skin).
//!
//! [`blend_shapes_cpu`] is the kernel's CPU twin: the formula above over the targets
//! as given (dense loop over targets, f64 accumulation), not over the CSR.

use glam::{DVec3, Vec3};
use wgpu::util::DeviceExt;

use super::GpuContext;
#[cfg(not(target_arch = "wasm32"))]
use super::skinning::read_vertices;
use super::skinning::{
    SkinnedVertex, checked, compile, interleave, output_buffer, record_vertex_pass,
    require_compute, storage_buffer, submit, to_u32,
};
use crate::error::{Error, Result};

/// The kernel's source.
pub const SOURCE: &str = sinew_shaders::BLENDSHAPE;

/// Invocations per workgroup: the one workgroup size of every kernel,
/// [`sinew_shaders::WORKGROUP_SIZE`] (tested against each entry point).
pub const WORKGROUP_SIZE: u32 = sinew_shaders::WORKGROUP_SIZE;

/// Mirror of the WGSL `MorphParams` uniform (binding 0), 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MorphParams {
    /// Number of vertices (the bounds guard).
    pub vertex_count: u32,
    /// Number of targets (length of the weights).
    pub target_count: u32,
    /// Padding to 16 bytes.
    pub _pad: [u32; 2],
}

/// Mirror of the WGSL `MorphDelta`: one CSR entry, 28 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MorphDelta {
    /// Index of the target this delta belongs to.
    pub target_index: u32,
    /// Position delta.
    pub position: [f32; 3],
    /// Normal delta (zero when the target has none).
    pub normal: [f32; 3],
}

/// Renamed to [`SparseMorphTarget`].
#[deprecated(since = "0.2.0", note = "renamed to `SparseMorphTarget`")]
pub type MorphTarget = SparseMorphTarget;

/// One sparse morph target: the vertices it moves and, for each, a position delta and
/// optionally a normal delta.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SparseMorphTarget {
    /// Vertex indices, each at most once.
    pub indices: Vec<u32>,
    /// Position deltas, one per index.
    pub position_deltas: Vec<Vec3>,
    /// Normal deltas, one per index, or empty when the target does not change normals.
    pub normal_deltas: Vec<Vec3>,
}

impl SparseMorphTarget {
    /// Checks the target against a mesh of `vertex_count` vertices; `t` names it in
    /// errors.
    fn validate(&self, t: usize, vertex_count: usize) -> Result<()> {
        if self.position_deltas.len() != self.indices.len() {
            return Err(Error::DimensionMismatch {
                what: "morph target position_deltas (one per index)",
                expected: self.indices.len(),
                got: self.position_deltas.len(),
            });
        }
        if !self.normal_deltas.is_empty() && self.normal_deltas.len() != self.indices.len() {
            return Err(Error::DimensionMismatch {
                what: "morph target normal_deltas (empty or one per index)",
                expected: self.indices.len(),
                got: self.normal_deltas.len(),
            });
        }
        let mut seen = vec![false; vertex_count];
        for (k, &i) in self.indices.iter().enumerate() {
            let Some(slot) = seen.get_mut(i as usize) else {
                return Err(Error::invalid_parameter(
                    "targets",
                    format!(
                        "target {t}, entry {k}: vertex {i} out of range ({vertex_count} vertices)"
                    ),
                ));
            };
            if *slot {
                return Err(Error::invalid_parameter(
                    "targets",
                    format!("target {t}, entry {k}: vertex {i} appears twice"),
                ));
            }
            *slot = true;
            let normal_ok = self.normal_deltas.get(k).is_none_or(|n| n.is_finite());
            if !self.position_deltas[k].is_finite() || !normal_ok {
                return Err(Error::invalid_parameter(
                    "targets",
                    format!("target {t}, entry {k}: non-finite delta"),
                ));
            }
        }
        Ok(())
    }

    /// The normal delta of entry `k` (zero when the target has none).
    fn normal_delta(&self, k: usize) -> Vec3 {
        self.normal_deltas.get(k).copied().unwrap_or(Vec3::ZERO)
    }
}

/// The compiled blendshape kernel, made once per device.
#[derive(Debug)]
pub struct BlendshapePipeline {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl BlendshapePipeline {
    /// Compiles the kernel on `ctx`'s device.
    ///
    /// Errors: [`Error::NoAdapter`] when the device has no compute shaders,
    /// [`Error::Gpu`] when wgpu rejects the shader or the layout.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let (pipeline, layout) = compile(ctx, "blendshape.wgsl", SOURCE, 4)?;
        Ok(BlendshapePipeline { pipeline, layout })
    }
}

/// A morphable mesh resident on the GPU: base vertices, the per-vertex CSR of deltas,
/// the weights and the output vertex buffer.
#[derive(Debug)]
pub struct BlendshapeMeshGpu {
    pipeline: wgpu::ComputePipeline,
    bind_group: wgpu::BindGroup,
    weights: wgpu::Buffer,
    output: wgpu::Buffer,
    vertex_count: u32,
    target_count: u32,
}

impl BlendshapeMeshGpu {
    /// Uploads the base mesh and the targets once (regrouped per vertex); the weights
    /// start at zero (the base mesh).
    ///
    /// Errors: [`Error::DimensionMismatch`] for base normals or deltas of the wrong
    /// length, [`Error::NonFinite`] for a non-finite base vertex,
    /// [`Error::InvalidParameter`] (`targets`, naming the target and entry) for an index
    /// out of range, a repeated index or a non-finite delta, and for an empty mesh or
    /// buffers over the device limits; [`Error::Gpu`] when wgpu rejects a resource.
    pub fn new(
        ctx: &GpuContext,
        pipeline: &BlendshapePipeline,
        base_positions: &[Vec3],
        base_normals: &[Vec3],
        targets: &[SparseMorphTarget],
    ) -> Result<Self> {
        require_compute(ctx)?;
        let base = interleave(
            base_positions,
            base_normals,
            "base_positions",
            "base_normals",
        )?;
        if base.is_empty() {
            return Err(Error::invalid_parameter(
                "base_positions",
                "the mesh has no vertices",
            ));
        }
        let vertex_count = to_u32("base_positions", base.len())?;
        let target_count = to_u32("targets", targets.len())?;
        for (t, target) in targets.iter().enumerate() {
            target.validate(t, base.len())?;
        }
        // Per-vertex CSR by counting sort; filling target by target keeps each vertex's
        // entries in target order.
        let mut offsets = vec![0u32; base.len() + 1];
        for target in targets {
            for &i in &target.indices {
                offsets[i as usize + 1] += 1;
            }
        }
        let mut total = 0u64;
        for o in offsets.iter_mut() {
            total += u64::from(*o);
            *o = u32::try_from(total)
                .map_err(|_| Error::invalid_parameter("targets", "more than 2^32 deltas"))?;
        }
        let mut cursor: Vec<u32> = offsets[..base.len()].to_vec();
        let zero = MorphDelta {
            target_index: 0,
            position: [0.0; 3],
            normal: [0.0; 3],
        };
        let mut entries = vec![zero; total as usize];
        for (t, target) in targets.iter().enumerate() {
            for (k, &i) in target.indices.iter().enumerate() {
                let slot = &mut cursor[i as usize];
                entries[*slot as usize] = MorphDelta {
                    target_index: t as u32,
                    position: target.position_deltas[k].to_array(),
                    normal: target.normal_delta(k).to_array(),
                };
                *slot += 1;
            }
        }
        let params = MorphParams {
            vertex_count,
            target_count,
            _pad: [0; 2],
        };
        let device = &ctx.device;
        let params_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("blendshape params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let none = wgpu::BufferUsages::empty();
        let base_buffer = storage_buffer(
            ctx,
            "blendshape base vertices",
            bytemuck::cast_slice(&base),
            none,
        )?;
        let offsets_buffer = storage_buffer(
            ctx,
            "blendshape offsets",
            bytemuck::cast_slice(&offsets),
            none,
        )?;
        let deltas_buffer = storage_buffer(
            ctx,
            "blendshape deltas",
            bytemuck::cast_slice(&entries),
            none,
        )?;
        let zeros = vec![0f32; targets.len()];
        let weights = storage_buffer(
            ctx,
            "blendshape weights",
            bytemuck::cast_slice(&zeros),
            none,
        )?;
        let output = output_buffer(ctx, "blendshape vertices", vertex_count)?;
        let bind_group = checked(ctx, "blendshape bind group", || {
            let buffers = [
                &params_buffer,
                &base_buffer,
                &offsets_buffer,
                &deltas_buffer,
                &weights,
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
                label: Some("blendshape bind group"),
                layout: &pipeline.layout,
                entries: &entries,
            })
        })?;
        Ok(BlendshapeMeshGpu {
            pipeline: pipeline.pipeline.clone(),
            bind_group,
            weights,
            output,
            vertex_count,
            target_count,
        })
    }

    /// Uploads this frame's target weights (any real values: fractional, negative, above
    /// one), one per target. Allocation-free.
    ///
    /// Errors: [`Error::DimensionMismatch`] for the wrong count, [`Error::NonFinite`]
    /// (`what = "weights"`, the target index) for NaN or infinity; nothing is uploaded
    /// then.
    pub fn set_weights(&mut self, ctx: &GpuContext, weights: &[f32]) -> Result<()> {
        if weights.len() != self.target_count as usize {
            return Err(Error::DimensionMismatch {
                what: "weights (one per morph target)",
                expected: self.target_count as usize,
                got: weights.len(),
            });
        }
        if let Some(index) = weights.iter().position(|w| !w.is_finite()) {
            return Err(Error::NonFinite {
                what: "weights",
                index,
            });
        }
        if !weights.is_empty() {
            ctx.queue
                .write_buffer(&self.weights, 0, bytemuck::cast_slice(weights));
        }
        Ok(())
    }

    /// Records the blendshape pass into `encoder` (nothing is submitted). Record a
    /// skinning pass that reads [`BlendshapeMeshGpu::output_buffer`] after it.
    pub fn dispatch(&self, encoder: &mut wgpu::CommandEncoder) {
        record_vertex_pass(
            encoder,
            "blendshape",
            &self.pipeline,
            &self.bind_group,
            self.vertex_count,
        );
    }

    /// Records and submits the pass on its own (does not wait).
    ///
    /// Errors: [`Error::Gpu`] when wgpu reports a validation error.
    pub fn run(&self, ctx: &GpuContext) -> Result<()> {
        submit(ctx, "blendshape", |encoder| self.dispatch(encoder))
    }

    /// Copies the output vertices back to the CPU (blocking; native only).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn read_vertices(&self, ctx: &GpuContext) -> Result<Vec<SkinnedVertex>> {
        read_vertices(ctx, &self.output, self.vertex_count)
    }

    /// The output vertex buffer: `vertex_count` [`SkinnedVertex`] values, usage
    /// `STORAGE | VERTEX | COPY_SRC`.
    pub fn output_buffer(&self) -> &wgpu::Buffer {
        &self.output
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count as usize
    }

    /// Number of morph targets.
    pub fn target_count(&self) -> usize {
        self.target_count as usize
    }
}

/// CPU twin of `blendshape.wgsl`: `p = P0 + sum_t w_t dP_t`,
/// `n = normalize(N0 + sum_t w_t dN_t)`, accumulated in f64 over the targets as given.
///
/// Errors: as [`BlendshapeMeshGpu::new`] for the mesh and targets, and
/// [`Error::DimensionMismatch`] for `weights` or `out` of the wrong length.
pub fn blend_shapes_cpu(
    base_positions: &[Vec3],
    base_normals: &[Vec3],
    targets: &[SparseMorphTarget],
    weights: &[f32],
    out: &mut [SkinnedVertex],
) -> Result<()> {
    for (what, expected, got) in [
        ("base_normals", base_positions.len(), base_normals.len()),
        (
            "weights (one per morph target)",
            targets.len(),
            weights.len(),
        ),
        ("out", base_positions.len(), out.len()),
    ] {
        if expected != got {
            return Err(Error::DimensionMismatch {
                what,
                expected,
                got,
            });
        }
    }
    for (t, target) in targets.iter().enumerate() {
        target.validate(t, base_positions.len())?;
    }
    let mut positions: Vec<DVec3> = base_positions.iter().map(|p| p.as_dvec3()).collect();
    let mut normals: Vec<DVec3> = base_normals.iter().map(|n| n.as_dvec3()).collect();
    for (target, &w) in targets.iter().zip(weights) {
        let w = f64::from(w);
        for (k, &i) in target.indices.iter().enumerate() {
            positions[i as usize] += w * target.position_deltas[k].as_dvec3();
            normals[i as usize] += w * target.normal_delta(k).as_dvec3();
        }
    }
    for ((o, p), n) in out.iter_mut().zip(&positions).zip(&normals) {
        *o = SkinnedVertex {
            position: p.as_vec3().to_array(),
            normal: n.normalize_or_zero().as_vec3().to_array(),
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_twin_is_the_gltf_rule() {
        let base = [Vec3::ZERO, Vec3::X];
        let normals = [Vec3::Y, Vec3::Y];
        let targets = [
            SparseMorphTarget {
                indices: vec![1],
                position_deltas: vec![Vec3::new(0.0, 1.0, 0.0)],
                normal_deltas: vec![Vec3::new(1.0, 0.0, 0.0)],
            },
            SparseMorphTarget {
                indices: vec![0, 1],
                position_deltas: vec![Vec3::Z, Vec3::Z],
                normal_deltas: vec![],
            },
        ];
        let mut out = [SkinnedVertex::default(); 2];
        blend_shapes_cpu(&base, &normals, &targets, &[0.5, -2.0], &mut out).unwrap();
        assert_eq!(out[0].position(), Vec3::new(0.0, 0.0, -2.0));
        assert_eq!(out[0].normal(), Vec3::Y);
        assert_eq!(out[1].position(), Vec3::new(1.0, 0.5, -2.0));
        // N0 + 0.5 dN = (0.5, 1, 0), renormalized.
        let n = Vec3::new(0.5, 1.0, 0.0).normalize();
        assert!((out[1].normal() - n).length() < 1e-7);
    }

    #[test]
    fn bad_targets_are_rejected() {
        let base = [Vec3::ZERO; 3];
        let normals = [Vec3::Y; 3];
        let mut out = [SkinnedVertex::default(); 3];
        let bad = [
            SparseMorphTarget {
                indices: vec![3],
                position_deltas: vec![Vec3::X],
                normal_deltas: vec![],
            },
            SparseMorphTarget {
                indices: vec![1, 1],
                position_deltas: vec![Vec3::X, Vec3::X],
                normal_deltas: vec![],
            },
            SparseMorphTarget {
                indices: vec![1],
                position_deltas: vec![Vec3::NAN],
                normal_deltas: vec![],
            },
            SparseMorphTarget {
                indices: vec![1],
                position_deltas: vec![],
                normal_deltas: vec![],
            },
            SparseMorphTarget {
                indices: vec![1],
                position_deltas: vec![Vec3::X],
                normal_deltas: vec![Vec3::X, Vec3::Y],
            },
        ];
        for target in bad {
            let result = blend_shapes_cpu(
                &base,
                &normals,
                std::slice::from_ref(&target),
                &[1.0],
                &mut out,
            );
            assert!(result.is_err(), "{target:?} accepted");
        }
    }
}
