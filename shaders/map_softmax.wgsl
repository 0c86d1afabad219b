// Prepended to the per-map softmax families (softmax, jsd, soft_argmax): one
// workgroup per (n, c) map, fixed-order tree reductions (so results
// are deterministic, no atomics) and the stable softmax of a map's logits.
// Each including file defines `fn logit(i: u32) -> f32` and, for the `...4`
// entry points of maps whose size is a multiple of 4 (a vec4 per load: lavapipe
// pays per load, not per byte), `fn logit4(i: u32) -> vec4<f32>` over vec4
// index i. An entry point uses one of the two views of a binding, never both.

// Lanes per map: few, because lavapipe runs a workgroup's barriers by
// switching between its 8-lane slices, and each halving of the tree is one.
const LANES: u32 = 16u;

var<workgroup> lanes: array<f32, LANES>;

// Call from uniform control flow; every lane gets the sum.
fn workgroup_sum(lane: u32, value: f32) -> f32 {
    lanes[lane] = value;
    workgroupBarrier();
    for (var stride = LANES / 2u; stride > 0u; stride >>= 1u) {
        if lane < stride {
            lanes[lane] += lanes[lane + stride];
        }
        workgroupBarrier();
    }
    let total = lanes[0];
    // `lanes` is reused by the next reduction
    workgroupBarrier();
    return total;
}

fn workgroup_max(lane: u32, value: f32) -> f32 {
    lanes[lane] = value;
    workgroupBarrier();
    for (var stride = LANES / 2u; stride > 0u; stride >>= 1u) {
        if lane < stride {
            lanes[lane] = max(lanes[lane], lanes[lane + stride]);
        }
        workgroupBarrier();
    }
    let top = lanes[0];
    workgroupBarrier();
    return top;
}

struct MapId {
    index: u32,
    // false for the spare workgroups of a folded 2-D grid: they compute a real
    // map (so barriers stay uniform) but must not write
    owner: bool,
}

fn map_id(wg: vec3<u32>, groups: vec3<u32>, maps: u32) -> MapId {
    let linear = wg.x + wg.y * groups.x;
    return MapId(min(linear, maps - 1u), linear < maps);
}

struct Softmax {
    top: f32,
    inv_sum: f32,
}

// The max of the `size` logits from `base`.
fn map_max(lane: u32, base: u32, size: u32) -> f32 {
    var top = logit(base);
    for (var i = lane; i < size; i += LANES) {
        top = max(top, logit(base + i));
    }
    return workgroup_max(lane, top);
}

// Max and 1 / sum exp(x - max) of the `size` logits from `base`.
fn map_softmax(lane: u32, base: u32, size: u32) -> Softmax {
    let top = map_max(lane, base, size);
    var sum = 0.0;
    for (var i = lane; i < size; i += LANES) {
        sum += exp(logit(base + i) - top);
    }
    return Softmax(top, 1.0 / workgroup_sum(lane, sum));
}

fn prob(s: Softmax, i: u32) -> f32 {
    return exp(logit(i) - s.top) * s.inv_sum;
}

// The sum of a vec4's lanes, pairwise (the vec4 kernels' per-lane partial sums).
fn total(v: vec4<f32>) -> f32 {
    return (v.x + v.y) + (v.z + v.w);
}

// map_max and map_softmax over the `size4` vec4 of logits from vec4 index `base4`.
fn map_max4(lane: u32, base4: u32, size4: u32) -> f32 {
    var top4 = logit4(base4);
    for (var i = lane; i < size4; i += LANES) {
        top4 = max(top4, logit4(base4 + i));
    }
    return workgroup_max(lane, max(max(top4.x, top4.y), max(top4.z, top4.w)));
}

fn map_softmax4(lane: u32, base4: u32, size4: u32) -> Softmax {
    let top = map_max4(lane, base4, size4);
    var sum = vec4(0.0);
    for (var i = lane; i < size4; i += LANES) {
        sum += exp(logit4(base4 + i) - top);
    }
    return Softmax(top, 1.0 / workgroup_sum(lane, total(sum)));
}

fn prob4(s: Softmax, i: u32) -> vec4<f32> {
    return exp(logit4(i) - s.top) * s.inv_sum;
}
