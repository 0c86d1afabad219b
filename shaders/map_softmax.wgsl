// Prepended to the per-map softmax families (softmax, jsd, soft_argmax): one
// 256-lane workgroup per (n, c) map, fixed-order tree reductions (so results
// are deterministic, no atomics) and the stable softmax of a map's logits.
// Each including file defines `fn logit(i: u32) -> f32`.

var<workgroup> lanes: array<f32, 256>;

// Call from uniform control flow; every lane gets the sum.
fn workgroup_sum(lane: u32, value: f32) -> f32 {
    lanes[lane] = value;
    workgroupBarrier();
    for (var stride = 128u; stride > 0u; stride >>= 1u) {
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
    for (var stride = 128u; stride > 0u; stride >>= 1u) {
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

// Max and 1 / sum exp(x - max) of the `size` logits from `base`.
fn map_softmax(lane: u32, base: u32, size: u32) -> Softmax {
    var top = logit(base);
    for (var i = lane; i < size; i += 256u) {
        top = max(top, logit(base + i));
    }
    top = workgroup_max(lane, top);
    var sum = 0.0;
    for (var i = lane; i < size; i += 256u) {
        sum += exp(logit(base + i) - top);
    }
    return Softmax(top, 1.0 / workgroup_sum(lane, sum));
}

fn prob(s: Softmax, i: u32) -> f32 {
    return exp(logit(i) - s.top) * s.inv_sum;
}
