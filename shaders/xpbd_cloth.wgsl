// One XPBD substep of h for distance constraints (Macklin, Muller and Chentanez 2016,
// "XPBD: position-based simulation of compliant constrained dynamics", equations 18 and
// 26), Gauss-Seidel over graph colours, in f32. Three entry points, dispatched in order:
//
// predict (one invocation per particle and per constraint, max(n, m)):
//   prev_i = x_i;  v_i += h (g - drag w_i (v_i - wind)) if w_i > 0;  x_i += h v_i
//   lambda_k = 0
// project (once per colour per iteration, one invocation per constraint of the colour):
//   C = |x_i - x_j| - L,  n = (x_i - x_j)/|x_i - x_j|,  alpha~ = alpha / h^2 (alpha = 1/k),
//   gamma = alpha beta / h,  damp = gamma n . ((x_i - prev_i) - (x_j - prev_j)),
//   dlambda = (-C - alpha~ lambda - damp) / ((1 + gamma)(w_i + w_j) + alpha~),
//   lambda += dlambda,  x_i += w_i dlambda n,  x_j -= w_j dlambda n
//   No two constraints of a colour share a particle (greedy edge colouring of
//   sinew_solver::sim::xpbd::Xpbd, the same sweep order), so the invocations write
//   disjoint particles: no races, and the result equals the serial sweep's.
// update_velocity (one invocation per particle):
//   v_i = (x_i - prev_i) / h
//
// CPU twin: sinew_solver::gpu::springs::xpbd_substep_cpu (and, in f64,
// sinew_solver::sim::Simulator with Integrator::Xpbd).
// Bindings (same order in the Rust layout, XpbdClothGpu's buffers and the CPU twin):
//   0: params      (uniform XpbdParams)
//   1: colour      (uniform ColourRange), the colour `project` works on
//   2: inv_mass    (read) array<f32>, particle_count
//   3: constraints (read) array<DistanceConstraint>, constraint_count, in sweep order
//   4: pos         (read_write) array<vec4<f32>>, xyz = position, w unused
//   5: prev        (read_write) array<vec4<f32>>, positions at the start of the substep
//   6: vel         (read_write) array<vec4<f32>>
//   7: lambda      (read_write) array<f32>, constraint_count

const WORKGROUP_SIZE: u32 = 64u;

struct XpbdParams {
    gravity: vec3<f32>,
    drag: f32,
    wind: vec3<f32>,
    h: f32,
    particle_count: u32,
    constraint_count: u32,
    inv_h: f32,
    inv_h2: f32,
}

struct ColourRange {
    // First sweep slot of the colour.
    offset: u32,
    // Number of constraints in the colour.
    count: u32,
    _pad0: u32,
    _pad1: u32,
}

struct DistanceConstraint {
    i: u32,
    j: u32,
    rest: f32,
    // alpha = 1/k; only read when `enabled` is 1.
    compliance: f32,
    // beta, damping along the constraint (N s/m).
    damping: f32,
    // 0 for a spring of stiffness 0 (infinite compliance: no constraint).
    enabled: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: XpbdParams;
@group(0) @binding(1) var<uniform> colour: ColourRange;
@group(0) @binding(2) var<storage, read> inv_mass: array<f32>;
@group(0) @binding(3) var<storage, read> constraints: array<DistanceConstraint>;
@group(0) @binding(4) var<storage, read_write> pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> prev: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> vel: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> lambda: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn predict(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i < params.particle_count) {
        let x = pos[i].xyz;
        var v = vel[i].xyz;
        let w = inv_mass[i];
        if (w > 0.0) {
            v = v + params.h * (params.gravity - params.drag * w * (v - params.wind));
        }
        prev[i] = vec4<f32>(x, 0.0);
        vel[i] = vec4<f32>(v, 0.0);
        pos[i] = vec4<f32>(x + params.h * v, 0.0);
    }
    if (i < params.constraint_count) {
        lambda[i] = 0.0;
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn project(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= colour.count) {
        return;
    }
    let k = colour.offset + id.x;
    if (k >= params.constraint_count) {
        return;
    }
    let con = constraints[k];
    if (con.enabled == 0u || con.i >= params.particle_count || con.j >= params.particle_count) {
        return;
    }
    let wi = inv_mass[con.i];
    let wj = inv_mass[con.j];
    let wsum = wi + wj;
    if (wsum == 0.0) {
        return;
    }
    let pi = pos[con.i].xyz;
    let pj = pos[con.j].xyz;
    let d = pi - pj;
    let l = length(d);
    if (l <= 0.0) {
        return;
    }
    let n = d * (1.0 / l);
    let c = l - con.rest;
    let alpha = con.compliance * params.inv_h2;
    var damp = 0.0;
    var gamma = 0.0;
    if (con.damping > 0.0) {
        gamma = con.compliance * con.damping * params.inv_h;
        damp = gamma * dot(n, (pi - prev[con.i].xyz) - (pj - prev[con.j].xyz));
    }
    let dlambda = (-c - alpha * lambda[k] - damp) / ((1.0 + gamma) * wsum + alpha);
    lambda[k] = lambda[k] + dlambda;
    pos[con.i] = vec4<f32>(pi + wi * dlambda * n, 0.0);
    pos[con.j] = vec4<f32>(pj - wj * dlambda * n, 0.0);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn update_velocity(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= params.particle_count) {
        return;
    }
    vel[i] = vec4<f32>((pos[i].xyz - prev[i].xyz) / params.h, 0.0);
}
