// Channel softmax: each (n, c) map of `size` = H * W logits becomes a
// distribution over its pixels (map_softmax.wgsl is prepended).

struct Params {
    maps: u32,
    size: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
// logits (forward) or the saved probabilities (backward)
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> grad: array<f32>;
@group(0) @binding(3) var<storage, read_write> dst: array<f32>;
@group(0) @binding(1) var<storage, read> src4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> grad4: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> dst4: array<vec4<f32>>;

fn logit(i: u32) -> f32 {
    return src[i];
}

fn logit4(i: u32) -> vec4<f32> {
    return src4[i];
}

@compute @workgroup_size(LANES)
fn softmax(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let base = map.index * p.size;
    let s = map_softmax(lane, base, p.size);
    if map.owner {
        for (var i = lane; i < p.size; i += LANES) {
            dst[base + i] = prob(s, base + i);
        }
    }
}

// dx = y * (g - sum(y * g)), y the probabilities
@compute @workgroup_size(LANES)
fn softmax_backward(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let base = map.index * p.size;
    var acc = 0.0;
    for (var i = lane; i < p.size; i += LANES) {
        acc += src[base + i] * grad[base + i];
    }
    let expected = workgroup_sum(lane, acc);
    if map.owner {
        for (var i = lane; i < p.size; i += LANES) {
            dst[base + i] = src[base + i] * (grad[base + i] - expected);
        }
    }
}

@compute @workgroup_size(LANES)
fn softmax4(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size4 = p.size / 4u;
    let base4 = map.index * size4;
    let s = map_softmax4(lane, base4, size4);
    if map.owner {
        for (var i = lane; i < size4; i += LANES) {
            dst4[base4 + i] = prob4(s, base4 + i);
        }
    }
}

@compute @workgroup_size(LANES)
fn softmax_backward4(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size4 = p.size / 4u;
    let base4 = map.index * size4;
    var acc = vec4(0.0);
    for (var i = lane; i < size4; i += LANES) {
        acc += src4[base4 + i] * grad4[base4 + i];
    }
    let expected = workgroup_sum(lane, total(acc));
    if map.owner {
        for (var i = lane; i < size4; i += LANES) {
            dst4[base4 + i] = src4[base4 + i] * (grad4[base4 + i] - expected);
        }
    }
}
