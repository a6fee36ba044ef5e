// The spring and constraint models of the mass-spring kernels (springs_explicit.wgsl,
// xpbd_cloth.wgsl), defined once and composed in front of both. They are the WGSL
// images of sinew_solver::sim::model, in the same operation order, so the kernels' CPU
// twins (which call that module) follow them to within the driver's rounding.

// Hooke spring with damping along the spring. With x = x_i - x_j, l = |x|, v = v_i - v_j:
//   F_i = -k (l - L) d - c (v . d) d = -(k (l - L) + c (v . x) / l) / l  x,   F_j = -F_i
// (d = x / l; 0 for l = 0). Rest length L, stiffness k (N/m), damping c (N s/m).
fn spring_force(x: vec3<f32>, v: vec3<f32>, rest: f32, k: f32, c: f32) -> vec3<f32> {
    let len = sqrt(dot(x, x));
    var inv = 0.0;
    if (len > 0.0) {
        inv = 1.0 / len;
    }
    let along = dot(v, x);
    return x * (-(k * (len - rest) + c * along * inv) * inv);
}

// The constants of one XPBD distance constraint over a substep h (Macklin, Muller and
// Chentanez 2016, equations 18 and 26): alpha~ = alpha / h^2 (alpha = 1/k, the
// compliance), gamma = alpha beta / h (beta the damping), and the reciprocal of the
// denominator (1 + gamma)(w_i + w_j) + alpha~.
struct Distance {
    rest: f32,
    alpha_tilde: f32,
    gamma: f32,
    inv_denominator: f32,
}

fn distance_constants(
    rest: f32,
    compliance: f32,
    damping: f32,
    w_sum: f32,
    inv_h: f32,
    inv_h2: f32,
) -> Distance {
    let alpha_tilde = compliance * inv_h2;
    let gamma = compliance * damping * inv_h;
    return Distance(rest, alpha_tilde, gamma, 1.0 / ((1.0 + gamma) * w_sum + alpha_tilde));
}

// One projection from the multiplier lambda: the new positions of both ends and dlambda, with C = |x_i - x_j| - L,
// n = (x_i - x_j)/|x_i - x_j| and x^n the positions at the start of the substep:
//   dlambda = (-C - alpha~ lambda - gamma n.((x_i - x^n_i) - (x_j - x^n_j)))
//             / ((1 + gamma)(w_i + w_j) + alpha~)
//   x_i += w_i dlambda n,  x_j -= w_j dlambda n   (dlambda = 0 for coincident ends).
struct DistanceStep {
    xi: vec3<f32>,
    xj: vec3<f32>,
    delta_lambda: f32,
}

fn distance_project(
    xi: vec3<f32>,
    xj: vec3<f32>,
    prev_i: vec3<f32>,
    prev_j: vec3<f32>,
    wi: f32,
    wj: f32,
    multiplier: f32,
    k: Distance,
) -> DistanceStep {
    let d = xi - xj;
    let len = sqrt(dot(d, d));
    var inv = 0.0;
    if (len > 0.0) {
        inv = 1.0 / len;
    }
    let n = d * inv;
    let damp = k.gamma * dot(n, (xi - prev_i) - (xj - prev_j));
    var dl = (((k.rest - len) - k.alpha_tilde * multiplier) - damp) * k.inv_denominator;
    if (!(len > 0.0)) {
        dl = 0.0;
    }
    return DistanceStep(xi + n * (wi * dl), xj - n * (wj * dl), dl);
}
