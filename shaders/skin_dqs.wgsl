// Dual quaternion skinning (Kavan, Collins, Zara, O'Sullivan 2008, "Geometric skinning
// with approximate dual quaternion blending") with the two-phase handling of scale
// (ibid., section 4.2, "non-rigid transformations"): each bone matrix's 3x3 part is
// split on the CPU by a polar decomposition A_b = R_b S_b; per vertex
//   1. x1 = (sum_b w_b S_b) x,  n1 = cof(sum_b w_b S_b) n    (linear blend of scale/shear)
//   2. q  = sum_b s_b w_b q_b,  s_b = sign(<r_b, r_first>)   (hemisphere of the first bone)
//      q <- q / |real(q)|, and x' = q x1 q*, n' = normalize(rotation(q) n1),
// where q_b = r_b + eps d_b is the unit dual quaternion of the rigid part (R_b, t_b):
// r_b the rotation's quaternion and d_b = (t_b, 0) r_b / 2. A rigid bone has S_b = I and
// phase 1 is the identity. For a unit dual quaternion (r, d) the motion is
//   x' = x + 2 r.xyz x (r.xyz x x + r.w x) + 2 (r.w d.xyz - d.w r.xyz + r.xyz x d.xyz).
//
// CPU twin: sinew_solver::gpu::skinning::skin_dqs_cpu (positions also match
// sinew_solver::rig::dual_quaternion for rigid bones).
// Bindings (same order in the Rust layout, SkinnedMeshGpu's buffers and the CPU twin):
//   0: params   (uniform SkinParams)
//   1: rest     (read) array<f32>, 6 per vertex: px py pz nx ny nz
//   2: offsets  (read) array<u32>, vertex_count + 1 (CSR row starts)
//   3: joints   (read) array<u32>, bone index of each influence
//   4: weights  (read) array<f32>, weight of each influence
//   5: bones    (read) array<DqsBone>, bone_count
//   6: output   (read_write) array<f32>, 6 per vertex: px py pz nx ny nz (stride 24 bytes,
//               the app's MeshVertex)

// WORKGROUP_SIZE comes from shared/common.wgsl (composed in front of this file).

struct SkinParams {
    vertex_count: u32,
    bone_count: u32,
    _pad0: u32,
    _pad1: u32,
}

struct DqsBone {
    // Unit quaternion of the rigid rotation R_b, (x, y, z, w).
    real: vec4<f32>,
    // Dual part (t_b, 0) r_b / 2, (x, y, z, w).
    dual: vec4<f32>,
    // Columns of the scale/shear matrix S_b = R_b^T A_b (w unused).
    scale0: vec4<f32>,
    scale1: vec4<f32>,
    scale2: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: SkinParams;
@group(0) @binding(1) var<storage, read> rest: array<f32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read> joints: array<u32>;
@group(0) @binding(4) var<storage, read> weights: array<f32>;
@group(0) @binding(5) var<storage, read> bones: array<DqsBone>;
@group(0) @binding(6) var<storage, read_write> output: array<f32>;

// Rotates x by the unit quaternion r: x + 2 r.xyz x (r.xyz x x + r.w x).
fn rotate(r: vec4<f32>, x: vec3<f32>) -> vec3<f32> {
    return x + 2.0 * cross(r.xyz, cross(r.xyz, x) + r.w * x);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if (v >= params.vertex_count) {
        return;
    }
    let base = 6u * v;
    let x = vec3<f32>(rest[base], rest[base + 1u], rest[base + 2u]);
    let n = vec3<f32>(rest[base + 3u], rest[base + 4u], rest[base + 5u]);

    let start = offsets[v];
    let end = offsets[v + 1u];
    var pivot = vec4<f32>(0.0, 0.0, 0.0, 1.0);
    if (start < end && joints[start] < params.bone_count) {
        pivot = bones[joints[start]].real;
    }
    var s0 = vec3<f32>(0.0);
    var s1 = vec3<f32>(0.0);
    var s2 = vec3<f32>(0.0);
    var real = vec4<f32>(0.0);
    var dual = vec4<f32>(0.0);
    for (var k = start; k < end; k = k + 1u) {
        let b = joints[k];
        if (b >= params.bone_count) {
            continue;
        }
        let bone = bones[b];
        let w = weights[k];
        s0 = s0 + w * bone.scale0.xyz;
        s1 = s1 + w * bone.scale1.xyz;
        s2 = s2 + w * bone.scale2.xyz;
        // q and -q are the same motion: blend every bone in the first one's hemisphere.
        var sw = w;
        if (dot(bone.real, pivot) < 0.0) {
            sw = -w;
        }
        real = real + sw * bone.real;
        dual = dual + sw * bone.dual;
    }
    let len = length(real);
    if (len == 0.0) {
        // No usable influence: leave the vertex at rest.
        for (var c = 0u; c < 6u; c = c + 1u) {
            output[base + c] = rest[base + c];
        }
        return;
    }
    real = real / len;
    dual = dual / len;

    // Phase 1: the blended scale/shear, normals by its cofactor matrix.
    let s = mat3x3<f32>(s0, s1, s2);
    let x1 = s * x;
    let cof = mat3x3<f32>(cross(s1, s2), cross(s2, s0), cross(s0, s1));
    let n1 = cof * n;

    // Phase 2: the blended rigid motion.
    let t = 2.0 * (real.w * dual.xyz - dual.w * real.xyz + cross(real.xyz, dual.xyz));
    let q = rotate(real, x1) + t;
    var m = rotate(real, n1);
    let mlen = length(m);
    if (mlen > 0.0) {
        m = m / mlen;
    }

    output[base] = q.x;
    output[base + 1u] = q.y;
    output[base + 2u] = q.z;
    output[base + 3u] = m.x;
    output[base + 4u] = m.y;
    output[base + 5u] = m.z;
}
