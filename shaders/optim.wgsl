// In-place optimiser updates over one parameter tensor, torch's formulas
// (weight decay is L2 added to the gradient, as torch.optim.Adam / SGD):
//   Adam: m = lerp(m, g, 1 - b1); v = b2 v + (1 - b2) g^2;
//         param -= step_size * m / (sqrt(v) / sqrt_bias2 + eps),
//         step_size = lr / (1 - b1^t), sqrt_bias2 = sqrt(1 - b2^t)
//   SGD:  param -= lr * g

struct Params {
    count: u32,
    lr: f32,
    beta2: f32,
    one_minus_beta1: f32,
    one_minus_beta2: f32,
    eps: f32,
    weight_decay: f32,
    step_size: f32,
    sqrt_bias2: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> param: array<f32>;
@group(0) @binding(2) var<storage, read> grad: array<f32>;
@group(0) @binding(3) var<storage, read_write> m: array<f32>;
@group(0) @binding(4) var<storage, read_write> v: array<f32>;

fn linear_id(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * 256u;
}

fn decayed_grad(i: u32) -> f32 {
    return grad[i] + p.weight_decay * param[i];
}

@compute @workgroup_size(256)
fn adam(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.count {
        return;
    }
    let g = decayed_grad(i);
    let mi = m[i] + p.one_minus_beta1 * (g - m[i]);
    let vi = p.beta2 * v[i] + p.one_minus_beta2 * g * g;
    m[i] = mi;
    v[i] = vi;
    param[i] -= p.step_size * mi / (sqrt(vi) / p.sqrt_bias2 + p.eps);
}

@compute @workgroup_size(256)
fn sgd(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    if i >= p.count {
        return;
    }
    param[i] -= p.lr * decayed_grad(i);
}
