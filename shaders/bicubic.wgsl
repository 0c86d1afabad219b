// Bicubic resize of [planes, h, w] maps to any size, torch's upsample_bicubic2d
// with align_corners = false: source index (dst + 0.5) * in / out - 0.5 (not
// clamped, unlike bilinear), Keys' cubic convolution with A = -0.75 over the
// 4 x 4 neighbourhood, tap indices clamped to the border.
//
// lavapipe scalarises every per-lane load, and pays for loads in branches no
// invocation takes, so the cost is the loads written. Where the output is at
// least as wide as the input, an output's taps start at most one column right
// of the last one's: `bicubic_up` computes OUTPUTS adjacent outputs of a row,
// keeps a window on the last output's 4 source columns (each its 4 tap rows
// interpolated along y) and loads one column per output, 4 loads instead of 16.

struct Params {
    planes: u32,
    in_h: u32,
    in_w: u32,
    out_h: u32,
    out_w: u32,
    scale_y: f32,
    scale_x: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

const A: f32 = -0.75;

fn linear_id(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * 256u;
}

// |x| <= 1
fn near(x: f32) -> f32 {
    return ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0;
}

// 1 < |x| < 2
fn far(x: f32) -> f32 {
    return ((A * x - 5.0 * A) * x + 8.0 * A) * x - 4.0 * A;
}

struct Taps {
    first: i32,
    w: vec4<f32>,
}

fn taps(d: u32, scale: f32) -> Taps {
    let s = (f32(d) + 0.5) * scale - 0.5;
    let f = floor(s);
    let t = s - f;
    return Taps(i32(f) - 1, vec4<f32>(far(t + 1.0), near(t), near(1.0 - t), far(2.0 - t)));
}

fn clamped(i: i32, extent: u32) -> u32 {
    return u32(clamp(i, 0, i32(extent) - 1));
}

// Any sizes: one invocation per output.
@compute @workgroup_size(256)
fn bicubic(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.planes * p.out_h * p.out_w {
        return;
    }
    let ty = taps((i / p.out_w) % p.out_h, p.scale_y);
    let tx = taps(i % p.out_w, p.scale_x);
    let base = (i / (p.out_w * p.out_h)) * p.in_h;
    let x0 = clamped(tx.first, p.in_w);
    let x1 = clamped(tx.first + 1, p.in_w);
    let x2 = clamped(tx.first + 2, p.in_w);
    let x3 = clamped(tx.first + 3, p.in_w);
    var acc = 0.0;
    for (var k = 0; k < 4; k++) {
        let row = (base + clamped(ty.first + k, p.in_h)) * p.in_w;
        let v = vec4<f32>(src[row + x0], src[row + x1], src[row + x2], src[row + x3]);
        acc += ty.w[k] * dot(tx.w, v);
    }
    dst[i] = acc;
}

const OUTPUTS: u32 = 8u;

// Source column x (unclamped) on the 4 tap rows, interpolated along y.
fn column(rows: vec4<u32>, wy: vec4<f32>, x: i32) -> f32 {
    let c = clamped(x, p.in_w);
    return dot(wy, vec4<f32>(src[rows.x + c], src[rows.y + c], src[rows.z + c], src[rows.w + c]));
}

// Outputs at least as wide as the input (see the top): one invocation per
// OUTPUTS adjacent outputs of a row.
@compute @workgroup_size(256)
fn bicubic_up(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    let per_row = (p.out_w + OUTPUTS - 1u) / OUTPUTS;
    if i >= p.planes * p.out_h * per_row {
        return;
    }
    let x0 = (i % per_row) * OUTPUTS;
    let row = i / per_row;
    let ty = taps(row % p.out_h, p.scale_y);
    let base = (row / p.out_h) * p.in_h;
    let rows = vec4<u32>(
        (base + clamped(ty.first, p.in_h)) * p.in_w,
        (base + clamped(ty.first + 1, p.in_h)) * p.in_w,
        (base + clamped(ty.first + 2, p.in_h)) * p.in_w,
        (base + clamped(ty.first + 3, p.in_h)) * p.in_w,
    );
    // columns first .. first + 3 of the last output; the fourth comes with each output
    var first = taps(x0, p.scale_x).first;
    var window = vec4<f32>(column(rows, ty.w, first), column(rows, ty.w, first + 1), column(rows, ty.w, first + 2), 0.0);
    let end = min(x0 + OUTPUTS, p.out_w);
    for (var x = x0; x < end; x++) {
        let tx = taps(x, p.scale_x);
        let next = column(rows, ty.w, tx.first + 3);
        window = select(vec4<f32>(window.xyz, next), vec4<f32>(window.yzw, next), tx.first != first);
        first = tx.first;
        dst[row * p.out_w + x] = dot(tx.w, window);
    }
}
