// Applies one affine transform to every point: out[i] = matrix * vec4(in[i].xyz, 1).
//
// CPU twin: sinew_solver::gpu::transform::transform_points_cpu.
// Bindings (same order in the Rust layout and the CPU arguments):
//   0: params (uniform TransformParams), 1: input points (read), 2: output points (write).

// WORKGROUP_SIZE comes from shared/common.wgsl (composed in front of this file).

struct TransformParams {
    matrix: mat4x4<f32>,
    count: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: TransformParams;
@group(0) @binding(1) var<storage, read> input_points: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> output_points: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= params.count) {
        return;
    }
    let p = input_points[i];
    output_points[i] = params.matrix * vec4<f32>(p.xyz, 1.0);
}
