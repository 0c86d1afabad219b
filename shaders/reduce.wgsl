// Per-channel reductions over an [outer, channels, inner] view (NCHW: outer = N,
// inner = H*W), one workgroup per channel with a fixed-order tree, so results are
// deterministic. They serve bias gradients, batch-norm statistics and sum / mean.

struct Params {
    outer: u32,
    channels: u32,
    inner: u32,
    // 0: sum x; 1: sum (x - m[c])^2; 2: sum x * y; 3: sum x * (y - m[c])
    mode: u32,
    scale: f32,
    // elements at flat index >= count are skipped (a ragged last chunk of a flat sum)
    count: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> y: array<f32>;
@group(0) @binding(3) var<storage, read> m: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;

var<workgroup> partial: array<f32, 256>;

fn term(i: u32, c: u32) -> f32 {
    switch p.mode {
        case 1u: {
            let d = x[i] - m[c];
            return d * d;
        }
        case 2u: {
            return x[i] * y[i];
        }
        case 3u: {
            return x[i] * (y[i] - m[c]);
        }
        default: {
            return x[i];
        }
    }
}

@compute @workgroup_size(256)
fn channel_reduce(@builtin(local_invocation_index) lane: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = wg.x + wg.y * groups.x;
    var acc = 0.0;
    if c < p.channels {
        for (var o = 0u; o < p.outer; o++) {
            let base = (o * p.channels + c) * p.inner;
            let end = min(base + p.inner, p.count);
            for (var i = base + lane; i < end; i += 256u) {
                acc += term(i, c);
            }
        }
    }
    partial[lane] = acc;
    workgroupBarrier();
    for (var stride = 128u; stride > 0u; stride >>= 1u) {
        if lane < stride {
            partial[lane] += partial[lane + stride];
        }
        workgroupBarrier();
    }
    if lane == 0u && c < p.channels {
        out[c] = partial[0] * p.scale;
    }
}
