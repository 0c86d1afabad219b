// Spatial resizing of [planes, h, w] maps (planes = N * C):
// - nearest up-sampling by an integer factor (HRNet's fusion), torch's `nearest`;
// - bilinear with align_corners = false to any size, torch's source-index rule
//   (src = (dst + 0.5) * in / out - 0.5, clamped at 0).
// Backward passes gather, per input pixel, the output pixels that sampled it.
// Where widths allow, an invocation covers 4 adjacent columns (vec4 stores):
// lavapipe has no vector integer division, so per-element index arithmetic
// costs more than the loads.
// Bilinear doubling (ROPE's 56 -> 112) has its own pair of entry points: its
// weights are constant (1/4, 3/4) and each invocation covers 4 input columns
// of one input row, so neighbouring outputs share their loads.

struct Params {
    planes: u32,
    in_h: u32,
    in_w: u32,
    out_h: u32,
    out_w: u32,
    factor: u32,
    scale_y: f32,
    scale_x: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;
// the vec4 kernels' view of dst: widths there are multiples of 4
@group(0) @binding(2) var<storage, read_write> dst4: array<vec4<f32>>;

fn linear_id(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * 256u;
}

@compute @workgroup_size(256)
fn nearest(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.planes * p.out_h * p.out_w {
        return;
    }
    let x = i % p.out_w;
    let y = (i / p.out_w) % p.out_h;
    let plane = i / (p.out_w * p.out_h);
    dst[i] = src[(plane * p.in_h + y / p.factor) * p.in_w + x / p.factor];
}

// i indexes the (small) input grid; src is the output gradient
@compute @workgroup_size(256)
fn nearest_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.planes * p.in_h * p.in_w {
        return;
    }
    let x = i % p.in_w;
    let y = (i / p.in_w) % p.in_h;
    let plane = i / (p.in_w * p.in_h);
    var acc = 0.0;
    for (var a = 0u; a < p.factor; a++) {
        for (var b = 0u; b < p.factor; b++) {
            acc += src[(plane * p.out_h + y * p.factor + a) * p.out_w + x * p.factor + b];
        }
    }
    dst[i] = acc;
}

// The vec4 kernels' invocation i covers input row `row` (of all planes'
// rows, y within its plane) and columns 4q..4q+3 of a row of `quads` vec4s.
struct Quad {
    row: u32,
    y: u32,
    q: u32,
}

fn quad(i: u32, quads: u32) -> Quad {
    let row = i / quads;
    return Quad(row, row % p.in_h, i % quads);
}

// Nearest up-sampling a vec4 of outputs at a time (out_w a multiple of 4, and
// factor 2 or a multiple of 4, so a vec4 comes from at most two inputs),
// stored on each of the factor output rows: a fifth of the index arithmetic.
@compute @workgroup_size(256)
fn nearest4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let quads = p.out_w / 4u;
    let t = quad(linear_id(gid, groups), quads);
    if t.row >= p.planes * p.in_h {
        return;
    }
    // the output rows of input row t.row are factor * t.row + r
    let a = src[t.row * p.in_w + (4u * t.q) / p.factor];
    let b = src[t.row * p.in_w + (4u * t.q + 2u) / p.factor];
    let v = vec4<f32>(a, a, b, b);
    for (var r = 0u; r < p.factor; r++) {
        dst4[(t.row * p.factor + r) * quads + t.q] = v;
    }
}

// nearest_backward for 4 input columns at a time (in_w a multiple of 4)
@compute @workgroup_size(256)
fn nearest_backward4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let t = quad(linear_id(gid, groups), p.in_w / 4u);
    if t.row >= p.planes * p.in_h {
        return;
    }
    let f = p.factor;
    var acc = vec4<f32>(0.0);
    for (var a = 0u; a < f; a++) {
        let at = (t.row * f + a) * p.out_w + 4u * t.q * f;
        for (var b = 0u; b < f; b++) {
            acc += vec4<f32>(src[at + b], src[at + f + b], src[at + 2u * f + b], src[at + 3u * f + b]);
        }
    }
    dst4[t.row * (p.in_w / 4u) + t.q] = acc;
}

struct Taps {
    lo: u32,
    hi: u32,
    w_lo: f32,
    w_hi: f32,
}

// The two input cells an output coordinate interpolates, and their weights.
fn taps(d: u32, scale: f32, extent: u32) -> Taps {
    let s = max((f32(d) + 0.5) * scale - 0.5, 0.0);
    let lo = min(u32(s), extent - 1u);
    let hi = select(lo, lo + 1u, lo < extent - 1u);
    let w_hi = s - f32(lo);
    return Taps(lo, hi, 1.0 - w_hi, w_hi);
}

@compute @workgroup_size(256)
fn bilinear(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.planes * p.out_h * p.out_w {
        return;
    }
    let ty = taps((i / p.out_w) % p.out_h, p.scale_y, p.in_h);
    let tx = taps(i % p.out_w, p.scale_x, p.in_w);
    let base = (i / (p.out_w * p.out_h)) * p.in_h;
    let top = ty.w_lo * (tx.w_lo * src[(base + ty.lo) * p.in_w + tx.lo] + tx.w_hi * src[(base + ty.lo) * p.in_w + tx.hi]);
    let bottom = ty.w_hi * (tx.w_lo * src[(base + ty.hi) * p.in_w + tx.lo] + tx.w_hi * src[(base + ty.hi) * p.in_w + tx.hi]);
    dst[i] = top + bottom;
}

// How much output coordinate d draws from input cell c.
fn weight_of(d: u32, c: u32, scale: f32, extent: u32) -> f32 {
    let t = taps(d, scale, extent);
    return select(0.0, t.w_lo, t.lo == c) + select(0.0, t.w_hi, t.hi == c);
}

// The output coordinates whose taps can reach input cell c (a superset).
fn reach(c: u32, scale: f32, out_extent: u32) -> vec2<u32> {
    let lo = i32(floor((f32(c) - 0.5) / scale - 0.5)) - 1;
    let hi = i32(ceil((f32(c) + 1.5) / scale - 0.5)) + 1;
    return vec2<u32>(u32(max(lo, 0)), u32(clamp(hi, 0, i32(out_extent) - 1)));
}

@compute @workgroup_size(256)
fn bilinear_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.planes * p.in_h * p.in_w {
        return;
    }
    let cx = i % p.in_w;
    let cy = (i / p.in_w) % p.in_h;
    let plane = i / (p.in_w * p.in_h);
    let ry = reach(cy, p.scale_y, p.out_h);
    let rx = reach(cx, p.scale_x, p.out_w);
    var acc = 0.0;
    for (var y = ry.x; y <= ry.y; y++) {
        let wy = weight_of(y, cy, p.scale_y, p.in_h);
        if wy == 0.0 {
            continue;
        }
        for (var x = rx.x; x <= rx.y; x++) {
            acc += wy * weight_of(x, cx, p.scale_x, p.in_w) * src[(plane * p.out_h + y) * p.out_w + x];
        }
    }
    dst[i] = acc;
}

// Bilinear doubling (in_w a multiple of 4; out_h = 2 in_h, so input row t.row
// has output rows 2 t.row and 2 t.row + 1 over all planes).
// An input row's 4 columns of quad q and their clamped neighbours (x = -1..4)
// doubled: outputs 8q..8q+7 as two vec4s. out[2k] = (in[k-1] + 3 in[k]) / 4,
// out[2k+1] = (3 in[k] + in[k+1]) / 4, indices clamped: torch's
// align_corners = false taps at scale 1/2.
fn doubled_row(row: u32, q: u32) -> array<vec4<f32>, 2> {
    let at = row * p.in_w + 4u * q;
    let left = select(at, at - 1u, q > 0u);
    let right = select(at + 3u, at + 4u, 4u * q + 4u < p.in_w);
    let v = array<f32, 6>(src[left], src[at], src[at + 1u], src[at + 2u], src[at + 3u], src[right]);
    return array<vec4<f32>, 2>(
        vec4<f32>(0.25 * v[0] + 0.75 * v[1], 0.75 * v[1] + 0.25 * v[2], 0.25 * v[1] + 0.75 * v[2], 0.75 * v[2] + 0.25 * v[3]),
        vec4<f32>(0.25 * v[2] + 0.75 * v[3], 0.75 * v[3] + 0.25 * v[4], 0.25 * v[3] + 0.75 * v[4], 0.75 * v[4] + 0.25 * v[5]),
    );
}

@compute @workgroup_size(256)
fn bilinear_double(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let t = quad(linear_id(gid, groups), p.in_w / 4u);
    if t.row >= p.planes * p.in_h {
        return;
    }
    let above = doubled_row(select(t.row, t.row - 1u, t.y > 0u), t.q);
    let middle = doubled_row(t.row, t.q);
    let below = doubled_row(select(t.row, t.row + 1u, t.y + 1u < p.in_h), t.q);
    let top = t.row * (p.out_w / 2u) + 2u * t.q;
    let bottom = top + p.out_w / 4u;
    dst4[top] = 0.25 * above[0] + 0.75 * middle[0];
    dst4[top + 1u] = 0.25 * above[1] + 0.75 * middle[1];
    dst4[bottom] = 0.75 * middle[0] + 0.25 * below[0];
    dst4[bottom + 1u] = 0.75 * middle[1] + 0.25 * below[1];
}

// One gradient row (of out_w = 2 in_w) folded onto input columns 4q..4q+3:
// in[k] takes out[2k-1] / 4 + 3 out[2k] / 4 + 3 out[2k+1] / 4 + out[2k+2] / 4,
// the ends clamped as the forward clamps them.
fn folded_row(grad_row: u32, q: u32) -> vec4<f32> {
    let at = grad_row * p.out_w + 8u * q;
    let left = select(at, at - 1u, q > 0u);
    let right = select(at + 7u, at + 8u, 8u * q + 8u < p.out_w);
    let g = array<f32, 10>(src[left], src[at], src[at + 1u], src[at + 2u], src[at + 3u], src[at + 4u], src[at + 5u], src[at + 6u], src[at + 7u], src[right]);
    return vec4<f32>(
        0.25 * (g[0] + g[3]) + 0.75 * (g[1] + g[2]),
        0.25 * (g[2] + g[5]) + 0.75 * (g[3] + g[4]),
        0.25 * (g[4] + g[7]) + 0.75 * (g[5] + g[6]),
        0.25 * (g[6] + g[9]) + 0.75 * (g[7] + g[8]),
    );
}

// src is the output gradient; dst4 the input gradient
@compute @workgroup_size(256)
fn bilinear_double_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let t = quad(linear_id(gid, groups), p.in_w / 4u);
    if t.row >= p.planes * p.in_h {
        return;
    }
    // gradient rows 2 t.row - 1 .. 2 t.row + 2, clamped within the plane
    let y = 2u * t.row;
    let above = select(y, y - 1u, t.y > 0u);
    let below = select(y + 1u, y + 2u, t.y + 1u < p.in_h);
    dst4[t.row * (p.in_w / 4u) + t.q] = 0.25 * (folded_row(above, t.q) + folded_row(below, t.q)) + 0.75 * (folded_row(y, t.q) + folded_row(y + 1u, t.q));
}
