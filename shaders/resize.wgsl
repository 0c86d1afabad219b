// Spatial resizing of [planes, h, w] maps (planes = N * C):
// - nearest up-sampling by an integer factor (HRNet's fusion), torch's `nearest`;
// - bilinear with align_corners = false to any size, torch's source-index rule
//   (src = (dst + 0.5) * in / out - 0.5, clamped at 0).
// Backward passes gather, per input pixel, the output pixels that sampled it.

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
