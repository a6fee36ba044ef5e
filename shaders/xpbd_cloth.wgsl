// One XPBD substep of h for distance constraints (Macklin, Muller and Chentanez 2016,
// "XPBD: position-based simulation of compliant constrained dynamics", equations 18 and
// 26), Gauss-Seidel over graph colours, in f32, with static colliders and animated
// handles. Six entry points, dispatched in order each substep:
//
// drive_handles (one invocation per handle; skipped without handles):
//   v_p = (target_p - x_p) / h   for the handle's (pinned, w = 0) particle p, so the
//   prediction below moves it onto its target at the end of the substep
// predict (one invocation per particle and per constraint, max(n, m)):
//   prev_i = x_i;  v_i += h (g - drag w_i (v_i - wind)) if w_i > 0;  x_i += h v_i
//   lambda_k = 0
// project (once per colour per iteration, one invocation per constraint of the colour):
//   (distance_project of shared/springs.wgsl)
//   C = |x_i - x_j| - L,  n = (x_i - x_j)/|x_i - x_j|,  alpha~ = alpha / h^2 (alpha = 1/k),
//   gamma = alpha beta / h,  damp = gamma n . ((x_i - prev_i) - (x_j - prev_j)),
//   dlambda = (-C - alpha~ lambda - damp) / ((1 + gamma)(w_i + w_j) + alpha~),
//   lambda += dlambda,  x_i += w_i dlambda n,  x_j -= w_j dlambda n
//   No two constraints of a colour share a particle (greedy edge colouring of
//   sinew_solver::sim::xpbd::Xpbd, the same sweep order), so the invocations write
//   disjoint particles: no races, and the result equals the serial sweep's.
// update_velocity (one invocation per particle):
//   v_i = (x_i - prev_i) / h
// collide (one invocation per particle; skipped without colliders): for each collider
//   in order, if the signed distance phi of a free particle (w_i > 0) is negative (outward
//   normal n): x_i -= phi n, and if v_n = v_i . n < 0, with v_t = v_i - v_n n,
//   v_i = -e v_n n + max(0, 1 - mu (1 + e) |v_n| / |v_t|) v_t  (restitution e, Coulomb
//   friction mu; Bridson, Fedkiw and Anderson 2002, section 7.2), the rule of
//   sinew_solver::sim::Collider::resolve
// settle_handles (one invocation per handle; skipped without handles):
//   x_p = target_p,  v_p = 0
//
// The projection is distance_project of shared/springs.wgsl, composed in front of this
// file with shared/common.wgsl (this file validates only once composed).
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
//   8: colliders   (read) array<Collider>, collider_count
//   9: handles     (read) array<HandleTarget>, handle_count, this substep's targets

// WORKGROUP_SIZE comes from shared/common.wgsl (composed in front of this file).

struct XpbdParams {
    gravity: vec3<f32>,
    drag: f32,
    wind: vec3<f32>,
    h: f32,
    particle_count: u32,
    constraint_count: u32,
    inv_h: f32,
    inv_h2: f32,
    collider_count: u32,
    handle_count: u32,
    _pad0: u32,
    _pad1: u32,
}

// A static collider. kind 0: plane through `a` with outward unit normal `b`; kind 1:
// sphere of centre `a`; kind 2: capsule of axis `a b`; both of radius `radius`.
struct Collider {
    a: vec3<f32>,
    kind: u32,
    b: vec3<f32>,
    radius: f32,
    restitution: f32,
    friction: f32,
    _pad0: u32,
    _pad1: u32,
}

// Where handle particle `particle` must be at the end of the substep.
struct HandleTarget {
    position: vec3<f32>,
    particle: u32,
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
@group(0) @binding(8) var<storage, read> colliders: array<Collider>;
@group(0) @binding(9) var<storage, read> handles: array<HandleTarget>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn drive_handles(@builtin(global_invocation_id) id: vec3<u32>) {
    let k = id.x;
    if (k >= params.handle_count) {
        return;
    }
    let p = handles[k].particle;
    if (p >= params.particle_count) {
        return;
    }
    vel[p] = vec4<f32>((handles[k].position - pos[p].xyz) / params.h, 0.0);
}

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
    let constants = distance_constants(
        con.rest,
        con.compliance,
        con.damping,
        wsum,
        params.inv_h,
        params.inv_h2,
    );
    let step = distance_project(
        pos[con.i].xyz,
        pos[con.j].xyz,
        prev[con.i].xyz,
        prev[con.j].xyz,
        wi,
        wj,
        lambda[k],
        constants,
    );
    lambda[k] = lambda[k] + step.delta_lambda;
    pos[con.i] = vec4<f32>(step.xi, 0.0);
    pos[con.j] = vec4<f32>(step.xj, 0.0);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn update_velocity(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= params.particle_count) {
        return;
    }
    vel[i] = vec4<f32>((pos[i].xyz - prev[i].xyz) / params.h, 0.0);
}

// Signed distance of x to the collider's surface (xyz: outward unit normal, w: distance).
fn signed_distance(c: Collider, x: vec3<f32>) -> vec4<f32> {
    if (c.kind == 0u) {
        return vec4<f32>(c.b, dot(x - c.a, c.b));
    }
    var center = c.a;
    if (c.kind == 2u) {
        let ab = c.b - c.a;
        let len2 = dot(ab, ab);
        var t = 0.0;
        if (len2 > 0.0) {
            t = clamp(dot(x - c.a, ab) / len2, 0.0, 1.0);
        }
        center = c.a + t * ab;
    }
    let r = x - center;
    let len = length(r);
    var n = vec3<f32>(0.0, 1.0, 0.0);
    if (len > 0.0) {
        n = r / len;
    }
    return vec4<f32>(n, len - c.radius);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn collide(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i >= params.particle_count || inv_mass[i] == 0.0) {
        return;
    }
    var x = pos[i].xyz;
    var v = vel[i].xyz;
    for (var k = 0u; k < params.collider_count; k = k + 1u) {
        let c = colliders[k];
        let sd = signed_distance(c, x);
        let phi = sd.w;
        if (phi >= 0.0) {
            continue;
        }
        let n = sd.xyz;
        x = x - phi * n;
        let vn = dot(v, n);
        if (vn < 0.0) {
            let vt = v - vn * n;
            let normal_impulse = (1.0 + c.restitution) * -vn;
            let speed = length(vt);
            var keep = 0.0;
            if (speed > 0.0) {
                keep = max(1.0 - c.friction * normal_impulse / speed, 0.0);
            }
            v = -c.restitution * vn * n + keep * vt;
        }
    }
    pos[i] = vec4<f32>(x, 0.0);
    vel[i] = vec4<f32>(v, 0.0);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn settle_handles(@builtin(global_invocation_id) id: vec3<u32>) {
    let k = id.x;
    if (k >= params.handle_count) {
        return;
    }
    let p = handles[k].particle;
    if (p >= params.particle_count) {
        return;
    }
    pos[p] = vec4<f32>(handles[k].position, 0.0);
    vel[p] = vec4<f32>(0.0, 0.0, 0.0, 0.0);
}
