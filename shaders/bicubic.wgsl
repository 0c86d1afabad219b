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

// The 4 source rows of output row `row` (counted over all planes), as the
// offsets of their first pixel, and their weights.
struct TapRows {
    at: vec4<u32>,
    w: vec4<f32>,
}

fn tap_rows(row: u32) -> TapRows {
    let ty = taps(row % p.out_h, p.scale_y);
    let base = (row / p.out_h) * p.in_h;
    let at = vec4<u32>(
        clamped(ty.first, p.in_h),
        clamped(ty.first + 1, p.in_h),
        clamped(ty.first + 2, p.in_h),
        clamped(ty.first + 3, p.in_h),
    );
    return TapRows((vec4<u32>(base) + at) * p.in_w, ty.w);
}

// Source column x (unclamped) on the 4 tap rows, interpolated along y.
fn column(rows: TapRows, x: i32) -> f32 {
    let c = clamped(x, p.in_w);
    return dot(rows.w, vec4<f32>(src[rows.at.x + c], src[rows.at.y + c], src[rows.at.z + c], src[rows.at.w + c]));
}

// Any sizes: one invocation per output.
@compute @workgroup_size(256)
fn bicubic(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.planes * p.out_h * p.out_w {
        return;
    }
    let rows = tap_rows(i / p.out_w);
    let tx = taps(i % p.out_w, p.scale_x);
    let f = tx.first;
    dst[i] = dot(tx.w, vec4<f32>(column(rows, f), column(rows, f + 1), column(rows, f + 2), column(rows, f + 3)));
}

const OUTPUTS: u32 = 8u;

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
    let rows = tap_rows(row);
    // columns first .. first + 3 of the last output; the fourth comes with each output
    var first = taps(x0, p.scale_x).first;
    var window = vec4<f32>(column(rows, first), column(rows, first + 1), column(rows, first + 2), 0.0);
    let end = min(x0 + OUTPUTS, p.out_w);
    for (var x = x0; x < end; x++) {
        let tx = taps(x, p.scale_x);
        let next = column(rows, tx.first + 3);
        window = select(vec4<f32>(window.xyz, next), vec4<f32>(window.yzw, next), tx.first != first);
        first = tx.first;
        dst[row * p.out_w + x] = dot(tx.w, window);
    }
}
