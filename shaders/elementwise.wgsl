// Element-wise kernels over flat f32 buffers. `b` is either the same size as `a`
// or one value per channel, broadcast over an NCHW layout: channel = (i / inner) % channels.

struct Params {
    count: u32,
    // 1 when b has one value per channel, 0 when it matches a
    broadcast: u32,
    channels: u32,
    inner: u32,
    alpha: f32,
    beta: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
// The same buffers four elements at a time, for the `4` entry points: same
// shapes only, count a multiple of 4 and p.count counting vec4s (lavapipe's
// cost is per load and per invocation, not per byte).
@group(0) @binding(1) var<storage, read> a4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> b4: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> out4: array<vec4<f32>>;

fn index(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * 256u;
}

fn b_at(i: u32) -> f32 {
    if p.broadcast == 1u {
        return b[(i / p.inner) % p.channels];
    }
    return b[i];
}

@compute @workgroup_size(256)
fn add(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out[i] = a[i] + b_at(i);
    }
}

@compute @workgroup_size(256)
fn mul(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out[i] = a[i] * b_at(i);
    }
}

// out = alpha * a + beta
@compute @workgroup_size(256)
fn scale_shift(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out[i] = fma(p.alpha, a[i], p.beta);
    }
}

@compute @workgroup_size(256)
fn relu(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out[i] = max(a[i], 0.0);
    }
}

// a = relu output, b = output gradient; the gradient passes where the output is positive
@compute @workgroup_size(256)
fn relu_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out[i] = select(0.0, b[i], a[i] > 0.0);
    }
}

// out = 1 / sqrt(a + beta)
@compute @workgroup_size(256)
fn inv_sqrt(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out[i] = inverseSqrt(a[i] + p.beta);
    }
}

// out = alpha * b[0]: a scalar gradient spread over a tensor
@compute @workgroup_size(256)
fn spread(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out[i] = p.alpha * b[0];
    }
}

@compute @workgroup_size(256)
fn add4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out4[i] = a4[i] + b4[i];
    }
}

@compute @workgroup_size(256)
fn mul4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out4[i] = a4[i] * b4[i];
    }
}

@compute @workgroup_size(256)
fn scale_shift4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out4[i] = fma(vec4(p.alpha), a4[i], vec4(p.beta));
    }
}

@compute @workgroup_size(256)
fn relu4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out4[i] = max(a4[i], vec4(0.0));
    }
}

@compute @workgroup_size(256)
fn relu_backward4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if i < p.count {
        out4[i] = select(vec4(0.0), b4[i], a4[i] > vec4(0.0));
    }
}
