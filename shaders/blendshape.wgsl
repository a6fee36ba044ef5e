// Blendshapes (morph targets) with sparse deltas, the glTF 2.0 morph rule
// (the glTF 2.0 specification, "Morph Targets"):
//   p = P0 + sum_t w_t dP_t,   n = normalize(N0 + sum_t w_t dN_t)
// glTF adds weighted normal deltas to the base normal; the sum is not unit length, so it
// is renormalized here (a zero sum stays zero).
// The deltas are stored per vertex as CSR: vertex v owns entries offsets[v]..offsets[v+1],
// each (target index, position delta, normal delta), so each invocation loops over its
// own entries only; any number of targets, weights uploaded per frame.
//
// CPU twin: sinew_solver::gpu::blendshape::blend_shapes_cpu.
// Bindings (same order in the Rust layout, BlendshapeMeshGpu's buffers and the CPU twin):
//   0: params   (uniform MorphParams)
//   1: base     (read) array<f32>, 6 per vertex: px py pz nx ny nz
//   2: offsets  (read) array<u32>, vertex_count + 1 (CSR row starts)
//   3: deltas   (read) array<MorphDelta>
//   4: weights  (read) array<f32>, one per target
//   5: output   (read_write) array<f32>, 6 per vertex: px py pz nx ny nz (stride 24 bytes,
//               the app's MeshVertex; also the input layout of skin_lbs / skin_dqs)

// WORKGROUP_SIZE comes from shared/common.wgsl (composed in front of this file).

struct MorphParams {
    vertex_count: u32,
    target_count: u32,
    _pad0: u32,
    _pad1: u32,
}

struct MorphDelta {
    target_index: u32,
    dpx: f32,
    dpy: f32,
    dpz: f32,
    dnx: f32,
    dny: f32,
    dnz: f32,
}

@group(0) @binding(0) var<uniform> params: MorphParams;
@group(0) @binding(1) var<storage, read> base_vertices: array<f32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read> deltas: array<MorphDelta>;
@group(0) @binding(4) var<storage, read> weights: array<f32>;
@group(0) @binding(5) var<storage, read_write> output: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if (v >= params.vertex_count) {
        return;
    }
    let base = 6u * v;
    var p = vec3<f32>(base_vertices[base], base_vertices[base + 1u], base_vertices[base + 2u]);
    var n = vec3<f32>(base_vertices[base + 3u], base_vertices[base + 4u], base_vertices[base + 5u]);
    let start = offsets[v];
    let end = offsets[v + 1u];
    for (var k = start; k < end; k = k + 1u) {
        let d = deltas[k];
        if (d.target_index >= params.target_count) {
            continue;
        }
        let w = weights[d.target_index];
        p = p + w * vec3<f32>(d.dpx, d.dpy, d.dpz);
        n = n + w * vec3<f32>(d.dnx, d.dny, d.dnz);
    }
    let len = length(n);
    if (len > 0.0) {
        n = n / len;
    }
    output[base] = p.x;
    output[base + 1u] = p.y;
    output[base + 2u] = p.z;
    output[base + 3u] = n.x;
    output[base + 4u] = n.y;
    output[base + 5u] = n.z;
}
