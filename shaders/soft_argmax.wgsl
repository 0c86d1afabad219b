// Soft-argmax of logit maps: the expectation of the cell centres under the
// channel softmax, x = sum p * (j + 0.5), y = sum p * (i + 0.5) in cell units
// (map_softmax.wgsl is prepended). Output [maps, 2] as (x, y).

struct Params {
    maps: u32,
    h: u32,
    w: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> logits: array<f32>;
// forward: the coordinates; backward: their saved values
@group(0) @binding(2) var<storage, read_write> coords: array<f32>;
@group(0) @binding(3) var<storage, read> grad: array<f32>;
@group(0) @binding(4) var<storage, read_write> dlogits: array<f32>;

fn logit(i: u32) -> f32 {
    return logits[i];
}

fn centre(i: u32) -> vec2<f32> {
    return vec2<f32>(f32(i % p.w), f32(i / p.w)) + 0.5;
}

@compute @workgroup_size(256)
fn soft_argmax(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size = p.h * p.w;
    let base = map.index * size;
    let s = map_softmax(lane, base, size);
    var acc = vec2<f32>(0.0);
    for (var i = lane; i < size; i += 256u) {
        acc += prob(s, base + i) * centre(i);
    }
    let x = workgroup_sum(lane, acc.x);
    let y = workgroup_sum(lane, acc.y);
    if map.owner && lane == 0u {
        coords[2u * map.index] = x;
        coords[2u * map.index + 1u] = y;
    }
}

// dz = p * (g . (c - E[c])), c the cell centre
@compute @workgroup_size(256)
fn soft_argmax_backward(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size = p.h * p.w;
    let base = map.index * size;
    let s = map_softmax(lane, base, size);
    let mean = vec2<f32>(coords[2u * map.index], coords[2u * map.index + 1u]);
    let g = vec2<f32>(grad[2u * map.index], grad[2u * map.index + 1u]);
    if map.owner {
        for (var i = lane; i < size; i += 256u) {
            dlogits[base + i] = prob(s, base + i) * dot(g, centre(i) - mean);
        }
    }
}
