// Rasterises meshes for the synthetic renderer with OpenCV / BOP's camera: a
// model point p maps to K (R p + t), and pixel i is centred at coordinate i,
// which is framebuffer coordinate i + 0.5. Colour: the texture (or the vertex
// colour) times ambient + diffuse (Lambert) light, plus an optional specular
// (Blinn-Phong) highlight; a second target records which instance covers each
// pixel (0 = none), for visibility masks.

struct Instance {
    // rotation rows with the translation in w (mm)
    rotation_x: vec4<f32>,
    rotation_y: vec4<f32>,
    rotation_z: vec4<f32>,
    // fx, fy, cx, cy
    intrinsics: vec4<f32>,
    // width, height, near, far
    viewport: vec4<f32>,
    // light direction towards the light (camera frame, unit), ambient in w
    light: vec4<f32>,
    skew: f32,
    id: u32,
    // 1: colour from the texture, 0: from the vertices
    textured: u32,
    specular: f32,
    shininess: f32,
}

@group(0) @binding(0) var<uniform> inst: Instance;
@group(0) @binding(1) var texture: texture_2d<f32>;
@group(0) @binding(2) var texture_sampler: sampler;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) uv: vec2<f32>,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) camera: vec3<f32>,
}

fn to_camera(p: vec3<f32>, w: f32) -> vec3<f32> {
    let v = vec4<f32>(p, w);
    return vec3<f32>(dot(inst.rotation_x, v), dot(inst.rotation_y, v), dot(inst.rotation_z, v));
}

@vertex
fn vs(v: VertexIn) -> VertexOut {
    let c = to_camera(v.position, 1.0);
    let k = inst.intrinsics;
    let size = inst.viewport.xy;
    let near = inst.viewport.z;
    let far = inst.viewport.w;
    // pixel coordinates times depth, so the rasteriser divides by depth itself
    let u_z = k.x * c.x + inst.skew * c.y + k.z * c.z;
    let v_z = k.y * c.y + k.w * c.z;
    var out: VertexOut;
    out.clip = vec4<f32>(
        2.0 * (u_z + 0.5 * c.z) / size.x - c.z,
        c.z - 2.0 * (v_z + 0.5 * c.z) / size.y,
        far * (c.z - near) / (far - near),
        c.z,
    );
    out.normal = to_camera(v.normal, 0.0);
    out.color = v.color;
    out.uv = v.uv;
    out.camera = c;
    return out;
}

struct FragmentOut {
    @location(0) color: vec4<f32>,
    @location(1) id: u32,
}

@fragment
fn fs(f: VertexOut) -> FragmentOut {
    let n = normalize(f.normal);
    let ambient = inst.light.w;
    // two-sided: a face seen from behind is lit like its front
    let diffuse = abs(dot(n, inst.light.xyz));
    // texture coordinates have v up (OBJ / PLY), images have row 0 on top
    let texel = textureSample(texture, texture_sampler, vec2<f32>(f.uv.x, 1.0 - f.uv.y)).rgb;
    let albedo = select(f.color, texel, inst.textured == 1u);
    let half_vector = normalize(inst.light.xyz - normalize(f.camera));
    let highlight = inst.specular * pow(abs(dot(n, half_vector)), inst.shininess);
    var out: FragmentOut;
    out.color = vec4<f32>(min(albedo * (ambient + (1.0 - ambient) * diffuse) + highlight, vec3<f32>(1.0)), 1.0);
    out.id = inst.id;
    return out;
}
