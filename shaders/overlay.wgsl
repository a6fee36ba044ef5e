// Overlays of the Sinew viewport: unlit coloured lines and triangles (bones, handles,
// cages, springs, the ground grid, point sprites) and a lit surface coloured per vertex
// (scalar colour maps: weights, geodesic distance, strain).
//
// Shares `ViewUniforms` with shaders/render_mesh.wgsl (same layout, same bind group).
// Drawing only: no compute entry points.

struct ViewUniforms {
    view_proj: mat4x4<f32>,
    model: mat4x4<f32>,
    normal_matrix: mat4x4<f32>,
    light_dir: vec4<f32>,
    eye: vec4<f32>,
    base_color: vec4<f32>,
    wire_color: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: ViewUniforms;

fn linear_to_srgb(linear: vec3<f32>) -> vec3<f32> {
    let c = clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0));
    let low = c * 12.92;
    let high = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(high, low, c <= vec3<f32>(0.0031308));
}

fn encode_output(linear: vec3<f32>) -> vec4<f32> {
    if view.eye.w > 0.5 {
        return vec4<f32>(linear_to_srgb(linear), 1.0);
    }
    return vec4<f32>(linear, 1.0);
}

// ---- Unlit overlay geometry, world space -------------------------------------------

struct OverlayIn {
    @location(0) position: vec3<f32>,
    @location(1) color: vec4<f32>,
};

struct OverlayVarying {
    @builtin(position) clip_position: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_overlay(vertex: OverlayIn) -> OverlayVarying {
    var out: OverlayVarying;
    // Pulled slightly towards the eye so lines on a surface win the depth test.
    let pulled = vertex.position + (view.eye.xyz - vertex.position) * view.wire_color.a;
    out.clip_position = view.view_proj * vec4<f32>(pulled, 1.0);
    out.color = vertex.color;
    return out;
}

@fragment
fn fs_overlay(in: OverlayVarying) -> @location(0) vec4<f32> {
    return encode_output(in.color.rgb);
}

// ---- Lit surface with a per-vertex colour --------------------------------------------

struct ColoredIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

struct ColoredVarying {
    @builtin(position) clip_position: vec4<f32>,
    @location(0) world_position: vec3<f32>,
    @location(1) world_normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

@vertex
fn vs_colored(vertex: ColoredIn) -> ColoredVarying {
    let world = view.model * vec4<f32>(vertex.position, 1.0);
    var out: ColoredVarying;
    out.clip_position = view.view_proj * world;
    out.world_position = world.xyz;
    out.world_normal = (view.normal_matrix * vec4<f32>(vertex.normal, 0.0)).xyz;
    out.color = vertex.color;
    return out;
}

@fragment
fn fs_colored(in: ColoredVarying, @builtin(front_facing) front_facing: bool) -> @location(0) vec4<f32> {
    // Derivatives outside the branch: WGSL allows them only in uniform control flow.
    let face_normal = cross(dpdx(in.world_position), dpdy(in.world_position));
    var normal = in.world_normal;
    if dot(normal, normal) < 1e-12 {
        normal = face_normal;
        if !front_facing {
            normal = -normal;
        }
    }
    normal = normalize(normal);
    if !front_facing {
        normal = -normal;
    }
    let to_light = normalize(view.light_dir.xyz);
    let ambient = max(view.light_dir.w, 0.35);
    let diffuse = max(dot(normal, to_light), 0.0);
    let fill = 0.25 * max(dot(normal, -to_light), 0.0);
    var lit = in.color.rgb * (ambient + (1.0 - ambient) * (diffuse + fill));
    // Isolines: alpha carries t * bands (negative for none); darken within about a pixel
    // of each whole number. fwidth is taken before the branch: WGSL allows derivatives
    // only in uniform control flow (browsers' WebGPU rejects the module otherwise).
    let band = in.color.a;
    let width = max(fwidth(band), 1e-4);
    if band >= 0.0 {
        let distance = abs(band - round(band));
        if distance < width {
            lit = lit * 0.3;
        }
    }
    return encode_output(lit);
}
