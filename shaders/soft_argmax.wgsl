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
@group(0) @binding(1) var<storage, read> logits4: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> dlogits4: array<vec4<f32>>;
// soft_argmax_spread: the covariance of each map about its saved coordinates
@group(0) @binding(3) var<storage, read_write> spread: array<f32>;

fn logit(i: u32) -> f32 {
    return logits[i];
}

fn logit4(i: u32) -> vec4<f32> {
    return logits4[i];
}

// Row and column by f32 division: lavapipe has no vector integer division.
// Exact for maps under 2^23 pixels (the op checks): (i + 0.5) / w stays more
// than 0.5 / w away from an integer, well above its rounding error.
fn centre(i: u32) -> vec2<f32> {
    let f = f32(i);
    let row = floor((f + 0.5) / f32(p.w));
    return vec2<f32>(f - row * f32(p.w), row) + 0.5;
}

// The x and y centres of pixels 4 i4 .. 4 i4 + 3.
fn centres4(i4: u32) -> array<vec4<f32>, 2> {
    let f = vec4<f32>(f32(4u * i4)) + vec4<f32>(0.0, 1.0, 2.0, 3.0);
    let row = floor((f + 0.5) / f32(p.w));
    return array(f - row * f32(p.w) + 0.5, row + 0.5);
}

// One pass after the max: the expectation is sum e c / sum e, e = exp(x - max).
@compute @workgroup_size(LANES)
fn soft_argmax(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size = p.h * p.w;
    let base = map.index * size;
    let top = map_max(lane, base, size);
    var acc = vec3<f32>(0.0);
    for (var i = lane; i < size; i += LANES) {
        let e = exp(logit(base + i) - top);
        acc += e * vec3<f32>(centre(i), 1.0);
    }
    store_expectation(lane, map, acc);
}

// Writes (x, y) = (sum e cx, sum e cy) / sum e over the workgroup's lanes.
fn store_expectation(lane: u32, map: MapId, acc: vec3<f32>) {
    let x = workgroup_sum(lane, acc.x);
    let y = workgroup_sum(lane, acc.y);
    let inv = 1.0 / workgroup_sum(lane, acc.z);
    if map.owner && lane == 0u {
        coords[2u * map.index] = x * inv;
        coords[2u * map.index + 1u] = y * inv;
    }
}

// The coordinates the forward wrote for map `index`.
fn saved_mean(index: u32) -> vec2<f32> {
    return vec2<f32>(coords[2u * index], coords[2u * index + 1u]);
}

// dz = p * (g . (c - E[c])), c the cell centre
@compute @workgroup_size(LANES)
fn soft_argmax_backward(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size = p.h * p.w;
    let base = map.index * size;
    let s = map_softmax(lane, base, size);
    let mean = saved_mean(map.index);
    let g = vec2<f32>(grad[2u * map.index], grad[2u * map.index + 1u]);
    if map.owner {
        for (var i = lane; i < size; i += LANES) {
            dlogits[base + i] = prob(s, base + i) * dot(g, centre(i) - mean);
        }
    }
}

// The covariance (xx, xy, yy) of the cell centre under the softmax, about
// the map's soft-argmax in `coords`: how far the test-time landmark can be
// trusted. Centred on the mean (a second pass) rather than E[c^2] - E[c]^2,
// which loses the small variances of sharp maps to f32 cancellation.
@compute @workgroup_size(LANES)
fn soft_argmax_spread(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size = p.h * p.w;
    let base = map.index * size;
    let s = map_softmax(lane, base, size);
    let mean = saved_mean(map.index);
    var acc = vec3<f32>(0.0);
    for (var i = lane; i < size; i += LANES) {
        let d = centre(i) - mean;
        acc += prob(s, base + i) * vec3<f32>(d.x * d.x, d.x * d.y, d.y * d.y);
    }
    let xx = workgroup_sum(lane, acc.x);
    let xy = workgroup_sum(lane, acc.y);
    let yy = workgroup_sum(lane, acc.z);
    if map.owner && lane == 0u {
        spread[3u * map.index] = xx;
        spread[3u * map.index + 1u] = xy;
        spread[3u * map.index + 2u] = yy;
    }
}

@compute @workgroup_size(LANES)
fn soft_argmax4(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size4 = p.h * p.w / 4u;
    let base4 = map.index * size4;
    // One pass (a second read of the map costs as much as everything else):
    // each lane keeps its sums relative to its running max, rescaled when a
    // vec4 raises it, and the lanes meet at the map's max.
    let first = logit4(base4);
    var top = max(max(first.x, first.y), max(first.z, first.w));
    var ax = vec4<f32>(0.0);
    var ay = vec4<f32>(0.0);
    var sum = vec4<f32>(0.0);
    for (var i = lane; i < size4; i += LANES) {
        let v = logit4(base4 + i);
        let raised = max(top, max(max(v.x, v.y), max(v.z, v.w)));
        let rescale = exp(top - raised);
        top = raised;
        let e = exp(v - top);
        let c = centres4(i);
        ax = ax * rescale + e * c[0];
        ay = ay * rescale + e * c[1];
        sum = sum * rescale + e;
    }
    let rescale = exp(top - workgroup_max(lane, top));
    store_expectation(lane, map, rescale * vec3<f32>(total(ax), total(ay), total(sum)));
}

@compute @workgroup_size(LANES)
fn soft_argmax_backward4(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let map = map_id(wg, groups, p.maps);
    let size4 = p.h * p.w / 4u;
    let base4 = map.index * size4;
    let s = map_softmax4(lane, base4, size4);
    let mean = saved_mean(map.index);
    let g = vec2<f32>(grad[2u * map.index], grad[2u * map.index + 1u]);
    if map.owner {
        for (var i = lane; i < size4; i += LANES) {
            let c = centres4(i);
            dlogits4[base4 + i] = prob4(s, base4 + i) * (g.x * (c[0] - mean.x) + g.y * (c[1] - mean.y));
        }
    }
}
