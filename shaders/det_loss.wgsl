// Detection losses as per-element (or per-row) terms, summed afterwards by the
// fixed-order reduction of reduce.wgsl, and their gradients (torch's formulas):
//   smooth-L1: 0.5 d^2 / beta if |d| < beta, else |d| - 0.5 beta (d = x - t);
//   BCE with logits: max(x, 0) - x t + ln(1 + exp(-|x|));
//   softmax cross-entropy over the K classes of a row: logsumexp(x) - x[class].
// Backward: upstream[0] * scale (1 / count for a mean, 1 for a sum) times the
// derivative w.r.t. x.
// The element-wise losses optionally weigh each term (forward and backward)
// by weights[i]: loss = scale * sum_i w_i l_i.

struct Params {
    count: u32,
    classes: u32,
    beta: f32,
    scale: f32,
    // the class targets hold i32 rather than u32
    targets_i32: u32,
    // weights[i] multiplies element i (smooth-L1, BCE); else no weights
    weighted: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> targets: array<f32>;
@group(0) @binding(3) var<storage, read> weights: array<f32>;
@group(0) @binding(4) var<storage, read> class_of: array<u32>;
@group(0) @binding(5) var<storage, read> upstream: array<f32>;
@group(0) @binding(6) var<storage, read_write> dst: array<f32>;

fn linear_id(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * 256u;
}

fn factor() -> f32 {
    return upstream[0] * p.scale;
}

// 1 without weights (an exact no-op on the unweighted terms)
fn weight(i: u32) -> f32 {
    if p.weighted == 0u {
        return 1.0;
    }
    return weights[i];
}

@compute @workgroup_size(256)
fn smooth_l1(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.count {
        return;
    }
    let d = abs(x[i] - targets[i]);
    dst[i] = select(d - 0.5 * p.beta, 0.5 * d * d / p.beta, d < p.beta) * weight(i);
}

@compute @workgroup_size(256)
fn smooth_l1_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.count {
        return;
    }
    let d = x[i] - targets[i];
    dst[i] = select(sign(d), d / p.beta, abs(d) < p.beta) * factor() * weight(i);
}

@compute @workgroup_size(256)
fn bce_logits(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.count {
        return;
    }
    let v = x[i];
    dst[i] = (max(v, 0.0) - v * targets[i] + log(1.0 + exp(-abs(v)))) * weight(i);
}

@compute @workgroup_size(256)
fn bce_logits_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.count {
        return;
    }
    dst[i] = (1.0 / (1.0 + exp(-x[i])) - targets[i]) * factor() * weight(i);
}

// The target class of a row; a negative i32 maps past the last class.
fn class_index(row: u32) -> u32 {
    let raw = class_of[row];
    return select(raw, p.classes, p.targets_i32 != 0u && bitcast<i32>(raw) < 0);
}

struct RowSoftmax {
    top: f32,
    log_sum: f32,
}

fn row_softmax(row: u32) -> RowSoftmax {
    let base = row * p.classes;
    var top = x[base];
    for (var k = 1u; k < p.classes; k++) {
        top = max(top, x[base + k]);
    }
    var sum = 0.0;
    for (var k = 0u; k < p.classes; k++) {
        sum += exp(x[base + k] - top);
    }
    return RowSoftmax(top, log(sum));
}

// one invocation per row (count = rows)
@compute @workgroup_size(256)
fn cross_entropy(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let row = linear_id(gid, groups);
    if row >= p.count {
        return;
    }
    let s = row_softmax(row);
    let c = class_index(row);
    // a class out of range must not pass silently: NaN (made at run time, as
    // WGSL rejects a constant NaN)
    let nan = bitcast<f32>(0x7fc00000u | (c & 0u));
    let picked = select(nan, x[row * p.classes + min(c, p.classes - 1u)], c < p.classes);
    dst[row] = s.top + s.log_sum - picked;
}

@compute @workgroup_size(256)
fn cross_entropy_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let row = linear_id(gid, groups);
    if row >= p.count {
        return;
    }
    let s = row_softmax(row);
    let c = class_index(row);
    let base = row * p.classes;
    for (var k = 0u; k < p.classes; k++) {
        let prob = exp(x[base + k] - s.top - s.log_sum);
        dst[base + k] = (prob - select(0.0, 1.0, k == c)) * factor();
    }
}
