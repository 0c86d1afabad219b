// Batch normalisation of [N, C, H*W] tensors with per-channel statistics.
// Training normalises with the batch mean and biased variance, and the running
// statistics move towards the batch ones (the variance unbiased, as torch);
// evaluation normalises with the running statistics.
// The `4` entry points take four elements per invocation, one channel plane per
// grid z, where H*W is a multiple of 4 (lavapipe's cost is per load and per
// invocation, and the channel comes from the grid instead of a division).

struct Params {
    count: u32,
    channels: u32,
    inner: u32,
    // 1: statistics came from this batch, so the gradient flows through them
    train: u32,
    eps: f32,
    momentum: f32,
    // elements per channel, N * H * W
    per_channel: f32,
    // update_running: factor applied to the batch statistic
    correction: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> mean: array<f32>;
@group(0) @binding(3) var<storage, read> variance: array<f32>;
@group(0) @binding(4) var<storage, read> gamma: array<f32>;
@group(0) @binding(5) var<storage, read> beta: array<f32>;
@group(0) @binding(6) var<storage, read_write> out: array<f32>;
@group(0) @binding(7) var<storage, read> grad: array<f32>;
// [sum g, sum g * (x - mean)] per channel
@group(0) @binding(8) var<storage, read> sums: array<f32>;
// the same buffers seen four elements at a time
@group(0) @binding(1) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> out4: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> grad4: array<vec4<f32>>;

fn linear_id(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * 256u;
}

// index of four elements in plane wg.z, or none past the plane's end
fn plane_index(lane: u32, wg: vec3<u32>, groups: vec3<u32>) -> vec2<u32> {
    let j = (wg.x + wg.y * groups.x) * 256u + lane;
    let inner = p.inner / 4u;
    return vec2(wg.z * inner + j, u32(j < inner));
}

@compute @workgroup_size(256)
fn normalize4(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let at = plane_index(lane, wg, groups);
    if at.y == 0u {
        return;
    }
    let c = wg.z % p.channels;
    let inv_std = inverseSqrt(variance[c] + p.eps);
    out4[at.x] = fma((x4[at.x] - mean[c]) * inv_std, vec4(gamma[c]), vec4(beta[c]));
}

@compute @workgroup_size(256)
fn normalize_backward4(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let at = plane_index(lane, wg, groups);
    if at.y == 0u {
        return;
    }
    let c = wg.z % p.channels;
    let inv_std = inverseSqrt(variance[c] + p.eps);
    var g = grad4[at.x];
    if p.train == 1u {
        let xhat = (x4[at.x] - mean[c]) * inv_std;
        let sum_g_xhat = sums[p.channels + c] * inv_std;
        g -= (sums[c] + xhat * sum_g_xhat) / p.per_channel;
    }
    out4[at.x] = g * (gamma[c] * inv_std);
}

@compute @workgroup_size(256)
fn normalize(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.count {
        return;
    }
    let c = (i / p.inner) % p.channels;
    let inv_std = inverseSqrt(variance[c] + p.eps);
    out[i] = fma((x[i] - mean[c]) * inv_std, gamma[c], beta[c]);
}

@compute @workgroup_size(256)
fn normalize_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.count {
        return;
    }
    let c = (i / p.inner) % p.channels;
    let inv_std = inverseSqrt(variance[c] + p.eps);
    var g = grad[i];
    if p.train == 1u {
        let xhat = (x[i] - mean[c]) * inv_std;
        let sum_g_xhat = sums[p.channels + c] * inv_std;
        g -= (sums[c] + xhat * sum_g_xhat) / p.per_channel;
    }
    out[i] = g * gamma[c] * inv_std;
}

// out (a running statistic) moves towards correction * mean (the batch statistic)
@compute @workgroup_size(256)
fn update_running(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = linear_id(gid, groups);
    if c < p.channels {
        out[c] = mix(out[c], mean[c] * p.correction, p.momentum);
    }
}
