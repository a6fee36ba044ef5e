// The Sinew app's 3D viewport: a lit, two-sided triangle mesh and a wireframe overlay.
//
// Mirrors `ViewUniforms` in crates/app/src/render/viewport.rs (same field order, 16-byte
// aligned). Vertex buffer 0 holds `MeshVertex { position: vec3, normal: vec3 }`, 24 bytes.
// Everything here is drawing only: no compute entry points.

struct ViewUniforms {
    // World space to clip space (wgpu convention, z in [0, 1]).
    view_proj: mat4x4<f32>,
    // Object space to world space.
    model: mat4x4<f32>,
    // Inverse transpose of `model`, for normals.
    normal_matrix: mat4x4<f32>,
    // xyz: unit direction from the surface towards the light, world space; w: ambient share.
    light_dir: vec4<f32>,
    // xyz: camera position, world space; w: 1 to encode the output as sRGB (linear target
    // formats such as Bgra8Unorm), 0 when the target format encodes by itself.
    eye: vec4<f32>,
    // rgb: linear surface colour; a: specular strength.
    base_color: vec4<f32>,
    // rgb: linear wireframe colour; a: how far lines are pulled towards the camera, as a
    // fraction of the distance to it (keeps visible edges in front of their faces).
    wire_color: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: ViewUniforms;

struct MeshVertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
};

struct SurfaceVarying {
    @builtin(position) clip_position: vec4<f32>,
    @location(0) world_position: vec3<f32>,
    @location(1) world_normal: vec3<f32>,
};

@vertex
fn vs_surface(vertex: MeshVertexIn) -> SurfaceVarying {
    let world = view.model * vec4<f32>(vertex.position, 1.0);
    var out: SurfaceVarying;
    out.clip_position = view.view_proj * world;
    out.world_position = world.xyz;
    out.world_normal = (view.normal_matrix * vec4<f32>(vertex.normal, 0.0)).xyz;
    return out;
}

// Linear to sRGB transfer function, per channel.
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

@fragment
fn fs_surface(in: SurfaceVarying, @builtin(front_facing) front_facing: bool) -> @location(0) vec4<f32> {
    // Degenerate vertex normals (zero length) fall back to the face normal.
    let face_normal = cross(dpdx(in.world_position), dpdy(in.world_position));
    var normal = in.world_normal;
    if dot(normal, normal) < 1e-12 {
        normal = face_normal;
        if !front_facing {
            normal = -normal;
        }
    }
    normal = normalize(normal);
    // Two-sided: the back of an open surface is lit as if it faced the viewer.
    if !front_facing {
        normal = -normal;
    }

    let to_light = normalize(view.light_dir.xyz);
    let to_eye = normalize(view.eye.xyz - in.world_position);
    let half_vector = normalize(to_light + to_eye);
    let ambient = view.light_dir.w;
    let diffuse = max(dot(normal, to_light), 0.0);
    var specular = 0.0;
    if diffuse > 0.0 {
        specular = pow(max(dot(normal, half_vector), 0.0), 64.0) * view.base_color.a;
    }
    // A dim fill light from the opposite side keeps the shadowed side readable.
    let fill = 0.25 * max(dot(normal, -to_light), 0.0);
    let lit = view.base_color.rgb * (ambient + (1.0 - ambient) * (diffuse + fill)) + vec3<f32>(specular);
    return encode_output(lit);
}

@vertex
fn vs_wireframe(vertex: MeshVertexIn) -> @builtin(position) vec4<f32> {
    let world = (view.model * vec4<f32>(vertex.position, 1.0)).xyz;
    let pulled = world + (view.eye.xyz - world) * view.wire_color.a;
    return view.view_proj * vec4<f32>(pulled, 1.0);
}

@fragment
fn fs_wireframe() -> @location(0) vec4<f32> {
    return encode_output(view.wire_color.rgb);
}
