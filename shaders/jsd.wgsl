// Jensen-Shannon divergence between the channel softmax of logits and target
// distributions, per (n, c) map, as ROPE-SPEC section 2 (dsntnn):
//   m = (p + g) / 2, KL(a || b) = sum a * (ln(a + eps) - ln(b + eps)),
//   JSD = 0.5 KL(p || m) + 0.5 KL(g || m), eps = 1e-24,
// averaged over the maps the mask marks valid (map_softmax.wgsl is prepended).
// The backward goes straight to the logits through the softmax.

const EPS: f32 = 1e-24;

struct Params {
    maps: u32,
    size: u32,
    // the mask holds f32 (compared with 0.0) rather than u32
    mask_f32: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> logits: array<f32>;
@group(0) @binding(2) var<storage, read> targets: array<f32>;
@group(0) @binding(3) var<storage, read> mask: array<u32>;
@group(0) @binding(4) var<storage, read_write> per_map: array<f32>;
@group(0) @binding(5) var<storage, read_write> loss: array<f32>;
// 1 / (number of valid maps), 1 when there are none
@group(0) @binding(6) var<storage, read_write> scale: array<f32>;
@group(0) @binding(7) var<storage, read> upstream: array<f32>;
@group(0) @binding(8) var<storage, read_write> dlogits: array<f32>;
@group(0) @binding(1) var<storage, read> logits4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> targets4: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> dlogits4: array<vec4<f32>>;

fn logit(i: u32) -> f32 {
    return logits[i];
}

fn logit4(i: u32) -> vec4<f32> {
    return logits4[i];
}

fn valid(map: u32) -> bool {
    let bits = mask[map];
    return select(bits != 0u, bitcast<f32>(bits) != 0.0, p.mask_f32 != 0u);
}

@compute @workgroup_size(LANES)
fn jsd_maps(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let base = map.index * p.size;
    let s = map_softmax(lane, base, p.size);
    var acc = 0.0;
    for (var i = lane; i < p.size; i += LANES) {
        let pi = prob(s, base + i);
        let gi = targets[base + i];
        let lm = log(0.5 * (pi + gi) + EPS);
        acc += pi * (log(pi + EPS) - lm) + gi * (log(gi + EPS) - lm);
    }
    let jsd = 0.5 * workgroup_sum(lane, acc);
    if map.owner && lane == 0u {
        // select, not a product: an invalid map's NaN must not leak in
        per_map[map.index] = select(0.0, jsd, valid(map.index));
    }
}

// One workgroup: the mean over valid maps, in a fixed order.
@compute @workgroup_size(LANES)
fn jsd_mean(@builtin(local_invocation_index) lane: u32) {
    var sum = 0.0;
    var count = 0.0;
    for (var i = lane; i < p.maps; i += LANES) {
        sum += per_map[i];
        count += select(0.0, 1.0, valid(i));
    }
    let total = workgroup_sum(lane, sum);
    let inv = 1.0 / max(workgroup_sum(lane, count), 1.0);
    if lane == 0u {
        loss[0] = total * inv;
        scale[0] = inv;
    }
}

// dJSD/dp = 0.5 (ln(p + eps) - ln(m + eps) + p / (p + eps) - m / (m + eps)),
// then through the softmax: dz = p (dp - sum p dp), times upstream / valid maps.
@compute @workgroup_size(LANES)
fn jsd_backward(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let base = map.index * p.size;
    let s = map_softmax(lane, base, p.size);
    var acc = 0.0;
    for (var i = lane; i < p.size; i += LANES) {
        let pi = prob(s, base + i);
        let mi = 0.5 * (pi + targets[base + i]);
        let dp = 0.5 * (log(pi + EPS) - log(mi + EPS) + pi / (pi + EPS) - mi / (mi + EPS));
        acc += pi * dp;
        // parked here so the last pass needs no second log
        if map.owner {
            dlogits[base + i] = dp;
        }
    }
    let expected = workgroup_sum(lane, acc);
    let k = upstream[0] * scale[0];
    let keep = valid(map.index);
    if map.owner {
        for (var i = lane; i < p.size; i += LANES) {
            let dz = prob(s, base + i) * (dlogits[base + i] - expected) * k;
            dlogits[base + i] = select(0.0, dz, keep);
        }
    }
}

@compute @workgroup_size(LANES)
fn jsd_maps4(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size4 = p.size / 4u;
    let base4 = map.index * size4;
    let s = map_softmax4(lane, base4, size4);
    var acc = vec4(0.0);
    for (var i = lane; i < size4; i += LANES) {
        let pi = prob4(s, base4 + i);
        let gi = targets4[base4 + i];
        let lm = log(0.5 * (pi + gi) + EPS);
        acc += pi * (log(pi + EPS) - lm) + gi * (log(gi + EPS) - lm);
    }
    let jsd = 0.5 * workgroup_sum(lane, total(acc));
    if map.owner && lane == 0u {
        per_map[map.index] = select(0.0, jsd, valid(map.index));
    }
}

@compute @workgroup_size(LANES)
fn jsd_backward4(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size4 = p.size / 4u;
    let base4 = map.index * size4;
    let s = map_softmax4(lane, base4, size4);
    var acc = vec4(0.0);
    for (var i = lane; i < size4; i += LANES) {
        let pi = prob4(s, base4 + i);
        let mi = 0.5 * (pi + targets4[base4 + i]);
        let dp = 0.5 * (log(pi + EPS) - log(mi + EPS) + pi / (pi + EPS) - mi / (mi + EPS));
        acc += pi * dp;
        if map.owner {
            dlogits4[base4 + i] = dp;
        }
    }
    let expected = workgroup_sum(lane, total(acc));
    let k = upstream[0] * scale[0];
    let keep = valid(map.index);
    if map.owner {
        for (var i = lane; i < size4; i += LANES) {
            let dz = prob4(s, base4 + i) * (dlogits4[base4 + i] - expected) * k;
            dlogits4[base4 + i] = select(vec4(0.0), dz, keep);
        }
    }
}
