// Per-channel reductions over an [outer, channels, inner] view (NCHW: outer = N,
// inner = H*W), one workgroup per channel with a fixed-order tree, so results are
// deterministic. They serve bias gradients, batch-norm statistics and sum / mean.
// `channel_reduce4` reads four elements per load where inner and count are
// multiples of 4: lavapipe's cost is per load, not per byte. What is summed is
// an override constant, so each pipeline carries only its own term.

// 0: sum x; 1: mean and biased variance (scale = 1 / count per channel) in one
// pass, from the sums of x - k and (x - k)^2 with k the channel's first
// element, which keeps the variance's subtraction from cancelling where
// |mean| >> std; 2: sum x * y; 3: sum x * (y - m[c]); 4: both sum x and
// sum x * (y - m[c]). Modes 1 and 4 write their second result after all channels.
override mode: u32;

struct Params {
    outer: u32,
    channels: u32,
    inner: u32,
    scale: f32,
    // elements at flat index >= count are skipped (a ragged last chunk of a flat sum)
    count: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> y: array<f32>;
@group(0) @binding(3) var<storage, read> m: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;
// the same buffers seen four elements at a time
@group(0) @binding(1) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> y4: array<vec4<f32>>;

var<workgroup> partial: array<vec2<f32>, 256>;

// (term, second term of modes 1 and 4) summed over the elements of xv that
// `w` marks with 1 (one element or four; unmarked elements of xv and yv are 0)
fn term(xv: vec4<f32>, yv: vec4<f32>, mc: f32, w: vec4<f32>) -> vec2<f32> {
    switch mode {
        case 1u: {
            let d = (xv - mc) * w;
            return vec2(dot(d, vec4(1.0)), dot(d, d));
        }
        case 2u: {
            return vec2(dot(xv, yv), 0.0);
        }
        case 3u: {
            return vec2(dot(xv, yv - mc), 0.0);
        }
        case 4u: {
            return vec2(dot(xv, w), dot(xv, yv - mc));
        }
        default: {
            return vec2(dot(xv, w), 0.0);
        }
    }
}

fn channel_of(wg: vec3<u32>, groups: vec3<u32>) -> u32 {
    return wg.x + wg.y * groups.x;
}

// What the mode subtracts from x: the channel's first element, or m[c] (m
// may be a one-element dummy where the mode does not read it)
fn center(c: u32, first: f32) -> f32 {
    switch mode {
        case 1u: {
            return first;
        }
        case 3u, 4u: {
            return m[c];
        }
        default: {
            return 0.0;
        }
    }
}

// Adds the lanes' partial sums in a fixed tree and writes channel c's result(s).
fn finish(lane: u32, c: u32, mc: f32, acc: vec2<f32>) {
    partial[lane] = acc;
    workgroupBarrier();
    for (var stride = 128u; stride > 0u; stride >>= 1u) {
        if lane < stride {
            partial[lane] += partial[lane + stride];
        }
        workgroupBarrier();
    }
    if lane == 0u && c < p.channels {
        let sums = partial[0] * p.scale;
        switch mode {
            case 1u: {
                out[c] = mc + sums.x;
                out[p.channels + c] = max(sums.y - sums.x * sums.x, 0.0);
            }
            case 4u: {
                out[c] = sums.x;
                out[p.channels + c] = sums.y;
            }
            default: {
                out[c] = sums.x;
            }
        }
    }
}

@compute @workgroup_size(256)
fn channel_reduce(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = channel_of(wg, groups);
    var acc = vec2(0.0);
    var mc = 0.0;
    if c < p.channels {
        mc = center(c, x[c * p.inner]);
        // lanes stride over the whole (outer, inner) plane of the channel, so
        // that a short inner extent (1 for an [M, C] matrix) keeps them busy
        for (var j = lane; j < p.outer * p.inner; j += 256u) {
            let i = ((j / p.inner) * p.channels + c) * p.inner + j % p.inner;
            if i < p.count {
                var yv = 0.0;
                if mode >= 2u {
                    yv = y[i];
                }
                acc += term(vec4(x[i], 0.0, 0.0, 0.0), vec4(yv, 0.0, 0.0, 0.0), mc, vec4(1.0, 0.0, 0.0, 0.0));
            }
        }
    }
    finish(lane, c, mc, acc);
}

@compute @workgroup_size(256)
fn channel_reduce4(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = channel_of(wg, groups);
    var acc = vec2(0.0);
    var mc = 0.0;
    if c < p.channels {
        let inner = p.inner / 4u;
        mc = center(c, x4[c * inner].x);
        for (var o = 0u; o < p.outer; o++) {
            let base = (o * p.channels + c) * inner;
            let end = min(base + inner, p.count / 4u);
            // each lane adds a contiguous run of the channel's vec4s: on
            // lavapipe that outruns lanes interleaved vec4 by vec4
            let run = (inner + 255u) / 256u;
            let start = base + lane * run;
            for (var i = start; i < min(start + run, end); i++) {
                var yv = vec4(0.0);
                if mode >= 2u {
                    yv = y4[i];
                }
                acc += term(x4[i], yv, mc, vec4(1.0));
            }
        }
    }
    finish(lane, c, mc, acc);
}
