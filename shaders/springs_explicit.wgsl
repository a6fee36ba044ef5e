// One symplectic (semi-implicit) Euler step of a mass-spring system, in f32.
//
// Per particle i, with inverse mass w_i (0 = pinned) and its incident springs s (each with
// the other end j, rest length L, stiffness k and damping c along the spring):
//   x_ij = x_i - x_j,  l = |x_ij|,  d = x_ij / l,  v_ij = v_i - v_j
//   f_i  = sum_s [ -k (l - L) d - c (v_ij . d) d ]  -  drag (v_i - wind)
//   a_i  = g + w_i f_i                     (gravity is an acceleration, m g w = g)
//   v_i' = v_i + h a_i,  x_i' = x_i + h v_i'
// A pinned particle (w_i = 0) keeps its velocity (zero) and moves by h v_i.
//
// One pass with ping-pong buffers: every invocation reads the whole state from the input
// buffers (its own particle and its springs' other ends) and writes only its own particle
// into the output buffers, so the gather needs no atomics and no second pass; the host
// swaps input and output between steps. Each spring's force is evaluated twice (once per
// end), with x_ij taken from the gathering particle, so the two ends see exactly opposite
// forces.
//
// The spring force is spring_force of shared/springs.wgsl, composed in front of this
// file with shared/common.wgsl (this file validates only once composed).
//
// CPU twin: sinew_solver::gpu::springs::springs_explicit_step_cpu (and, in f64,
// sinew_solver::sim::Simulator with Integrator::SymplecticEuler).
// Bindings (same order in the Rust layout, ExplicitSpringsGpu's buffers and the CPU twin):
//   0: params    (uniform SpringParams)
//   1: inv_mass  (read) array<f32>, particle_count
//   2: offsets   (read) array<u32>, particle_count + 1 (CSR row starts of the incidence)
//   3: incidence (read) array<Incidence>, two per spring (one at each end); an entry
//               whose `other` is out of range is skipped
//   4: pos_in    (read) array<vec4<f32>>, xyz = position, w unused
//   5: vel_in    (read) array<vec4<f32>>, xyz = velocity, w unused
//   6: pos_out   (read_write) array<vec4<f32>>
//   7: vel_out   (read_write) array<vec4<f32>>

// WORKGROUP_SIZE comes from shared/common.wgsl (composed in front of this file).

struct SpringParams {
    gravity: vec3<f32>,
    drag: f32,
    wind: vec3<f32>,
    h: f32,
    particle_count: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

struct Incidence {
    // The spring's other end.
    other: u32,
    rest: f32,
    stiffness: f32,
    damping: f32,
}

@group(0) @binding(0) var<uniform> params: SpringParams;
@group(0) @binding(1) var<storage, read> inv_mass: array<f32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read> incidence: array<Incidence>;
@group(0) @binding(4) var<storage, read> pos_in: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> vel_in: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> pos_out: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> vel_out: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= params.particle_count) {
        return;
    }
    let x = pos_in[i].xyz;
    var v = vel_in[i].xyz;
    let w = inv_mass[i];
    if (w > 0.0) {
        var f = -params.drag * (v - params.wind);
        let start = offsets[i];
        let end = offsets[i + 1u];
        for (var k = start; k < end; k = k + 1u) {
            let s = incidence[k];
            if (s.other >= params.particle_count) {
                continue;
            }
            let xij = x - pos_in[s.other].xyz;
            let vij = v - vel_in[s.other].xyz;
            f = f + spring_force(xij, vij, s.rest, s.stiffness, s.damping);
        }
        v = v + params.h * (params.gravity + w * f);
    }
    pos_out[i] = vec4<f32>(x + params.h * v, 0.0);
    vel_out[i] = vec4<f32>(v, 0.0);
}
