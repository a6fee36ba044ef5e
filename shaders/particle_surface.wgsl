// Particle positions to drawable vertices: for each vertex v of a triangle mesh whose
// vertices are simulation particles, writes the app's interleaved vertex
// [px, py, pz, nx, ny, nz] (f32, stride 24 bytes, sinew_solver::gpu::skinning::SkinnedVertex
// and the app's MeshVertex) with the area-weighted vertex normal
//
//   n_v = normalize( sum_{t incident to v} (p_b - p_a) x (p_c - p_a) ),  t = (a, b, c)
//
// (the cross product is twice the triangle's area times its unit normal, so large
// triangles count more; zero when every incident triangle is degenerate). The incident
// triangles come from a per-vertex CSR list, so each invocation gathers its own sum: no
// atomics.
//
// CPU twin: sinew_solver::gpu::surface::particle_surface_cpu.
// Bindings (same order in the Rust layout, ParticleSurfaceGpu and the CPU twin):
//   0: params    (uniform SurfaceParams)
//   1: pos       (read) array<vec4<f32>>, xyz = particle position
//   2: offsets   (read) array<u32>, vertex_count + 1: vertex v owns incident[offsets[v]..offsets[v + 1]]
//   3: incident  (read) array<u32>, triangle numbers
//   4: triangles (read) array<u32>, three vertex indices per triangle
//   5: out       (read_write) array<f32>, six per vertex (the first vertex_count vertices)

// WORKGROUP_SIZE comes from shared/common.wgsl (composed in front of this file).

struct SurfaceParams {
    vertex_count: u32,
    triangle_count: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: SurfaceParams;
@group(0) @binding(1) var<storage, read> pos: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read> incident: array<u32>;
@group(0) @binding(4) var<storage, read> triangles: array<u32>;
@group(0) @binding(5) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if (v >= params.vertex_count) {
        return;
    }
    var sum = vec3<f32>(0.0, 0.0, 0.0);
    for (var k = offsets[v]; k < offsets[v + 1u]; k = k + 1u) {
        let t = incident[k];
        if (t >= params.triangle_count) {
            continue;
        }
        let a = triangles[3u * t];
        let b = triangles[3u * t + 1u];
        let c = triangles[3u * t + 2u];
        if (a >= params.vertex_count || b >= params.vertex_count || c >= params.vertex_count) {
            continue;
        }
        let pa = pos[a].xyz;
        sum = sum + cross(pos[b].xyz - pa, pos[c].xyz - pa);
    }
    let len = length(sum);
    var n = vec3<f32>(0.0, 0.0, 0.0);
    if (len > 0.0) {
        n = sum / len;
    }
    let p = pos[v].xyz;
    let o = 6u * v;
    out[o] = p.x;
    out[o + 1u] = p.y;
    out[o + 2u] = p.z;
    out[o + 3u] = n.x;
    out[o + 4u] = n.y;
    out[o + 5u] = n.z;
}
