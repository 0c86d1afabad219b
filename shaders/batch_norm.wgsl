// Batch normalisation of [N, C, H*W] tensors with per-channel statistics.
// Training normalises with the batch mean and biased variance, and the running
// statistics move towards the batch ones (the variance unbiased, as torch);
// evaluation normalises with the running statistics.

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

fn linear_id(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * 256u;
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
