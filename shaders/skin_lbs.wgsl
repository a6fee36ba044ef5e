// Linear blend skinning (Magnenat-Thalmann et al. 1988; Lewis et al. 2000) of positions
// and normals, any number of influences per vertex, any number of bones:
//   p' = sum_b w_b M_b p                       (M_b the bone's 4x4 affine matrix)
//   n' = normalize(cof(A) n),  A = sum_b w_b M_b[3x3]
// cof(A) = det(A) A^-T is the inverse transpose up to the factor det(A), which the
// normalization removes (for det A > 0); it needs no division, so it is defined even for
// a singular blend, and it is the matrix that maps a triangle's edge cross product
// e1 x e2 to (A e1) x (A e2), i.e. the normal of the skinned triangle.
//
// CPU twin: sinew_solver::gpu::skinning::skin_lbs_cpu (positions also match
// sinew_solver::rig::linear_blend for rigid bones).
// Bindings (same order in the Rust layout, SkinnedMeshGpu's buffers and the CPU twin):
//   0: params   (uniform SkinParams)
//   1: rest     (read) array<f32>, 6 per vertex: px py pz nx ny nz
//   2: offsets  (read) array<u32>, vertex_count + 1 (CSR row starts)
//   3: joints   (read) array<u32>, bone index of each influence
//   4: weights  (read) array<f32>, weight of each influence
//   5: bones    (read) array<LbsBone>, bone_count
//   6: output   (read_write) array<f32>, 6 per vertex: px py pz nx ny nz (stride 24 bytes,
//               the app's MeshVertex)

// WORKGROUP_SIZE comes from shared/common.wgsl (composed in front of this file).

struct SkinParams {
    vertex_count: u32,
    bone_count: u32,
    _pad0: u32,
    _pad1: u32,
}

struct LbsBone {
    // Column-major affine bone matrix (rest pose to posed, in model space).
    matrix: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> params: SkinParams;
@group(0) @binding(1) var<storage, read> rest: array<f32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read> joints: array<u32>;
@group(0) @binding(4) var<storage, read> weights: array<f32>;
@group(0) @binding(5) var<storage, read> bones: array<LbsBone>;
@group(0) @binding(6) var<storage, read_write> output: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if (v >= params.vertex_count) {
        return;
    }
    let base = 6u * v;
    let p = vec4<f32>(rest[base], rest[base + 1u], rest[base + 2u], 1.0);
    let n = vec3<f32>(rest[base + 3u], rest[base + 4u], rest[base + 5u]);

    // Blend the matrices, then apply once: sum_b w_b (M_b p) = (sum_b w_b M_b) p.
    var blended = mat4x4<f32>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
    let start = offsets[v];
    let end = offsets[v + 1u];
    for (var k = start; k < end; k = k + 1u) {
        let b = joints[k];
        if (b < params.bone_count) {
            blended = blended + bones[b].matrix * weights[k];
        }
    }
    let q = blended * p;

    // Cofactor matrix of the upper 3x3, column by column.
    let a0 = blended[0].xyz;
    let a1 = blended[1].xyz;
    let a2 = blended[2].xyz;
    let cof = mat3x3<f32>(cross(a1, a2), cross(a2, a0), cross(a0, a1));
    var m = cof * n;
    let len = length(m);
    if (len > 0.0) {
        m = m / len;
    }

    output[base] = q.x;
    output[base + 1u] = q.y;
    output[base + 2u] = q.z;
    output[base + 3u] = m.x;
    output[base + 4u] = m.y;
    output[base + 5u] = m.z;
}
