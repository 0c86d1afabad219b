// 3x3 convolutions with stride 1 and padding 1 (most of HRNet and the keypoint
// heads) for adapters with 8-lane subgroups (lavapipe). The general GEMM of
// conv2d_subgroup.wgsl loads one image value per tap; here each lane computes
// 8 adjacent output pixels x 16 output channels and loads, per input channel
// and kernel row, the 10-value row segment that the 3 taps of that row share
// across its 8 pixels. The 3 taps x 16 weights of a (channel, kernel row) are
// loaded once across the 8 lanes (two vec4 each) and shared with
// subgroupShuffle.
//
// The input gradient of such a convolution is one too (weights transposed and
// flipped, see `pack`), so it runs on the same kernel. The weight gradient
// (`weight_grad`) turns the roles around: each lane owns one input channel and
// its 9 taps x 16 output channels, and the output gradient, laid out
// channels-last first (`channels_last`), is what the lanes share.

struct Params {
    src_channels: u32,
    dst_channels: u32,
    height: u32,
    width: u32,
    batch: u32,
    // pixel blocks per row (8 pixels: forward, forward_wide; 4: weight_grad)
    blocks: u32,
    has_bias: u32,
    // pack: 0 forward (weight [dst, src, 3, 3]); 1 input gradient (weight [src, dst, 3, 3], flipped)
    pack_mode: u32,
    // output channels per lane: 16 (forward) or 32 (forward_wide)
    block_cols: u32,
    // weight_grad: 4-pixel blocks per split of the pixels
    split_len: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
// forward: the image; pack: the weight
@group(0) @binding(1) var<storage, read> src: array<f32>;
// packed weights: [dst block][src channel][kernel row][slot] vec4, slot = kx *
// block_cols / 4 + j for the block's columns 4j..4j+3; forward: 16 columns,
// slots 12..15 zero; forward_wide: 32 columns, 24 slots
@group(0) @binding(2) var<storage, read> mat: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
// forward: the output; pack: the packed weights; channels_last: the output
// gradient as [batch, height, width, dst channels rounded up to 16] (zero
// padded); weight_grad: partial sums [split, dst channel, src channel * 9]
@group(0) @binding(4) var<storage, read_write> dst: array<f32>;
// weight_grad: the output of channels_last, four channels at a time
@group(0) @binding(5) var<storage, read> grad4: array<vec4<f32>>;

// a block's row of packed weights: 3 taps x its columns, rounded up to 8 vec4
fn packed_row() -> u32 {
    return (3u * p.block_cols + 31u) / 32u * 32u;
}

@compute @workgroup_size(256)
fn pack(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 256u;
    let row = packed_row();
    let blocks = (p.dst_channels + p.block_cols - 1u) / p.block_cols;
    if i >= blocks * p.src_channels * 3u * row {
        return;
    }
    let e = i % row;
    let ky = (i / row) % 3u;
    let c = (i / (3u * row)) % p.src_channels;
    let kb = i / (3u * row * p.src_channels);
    let kx = e / p.block_cols;
    let col = kb * p.block_cols + e % p.block_cols;
    var v = 0.0;
    if kx < 3u && col < p.dst_channels {
        if p.pack_mode == 0u {
            v = src[((col * p.src_channels + c) * 3u + ky) * 3u + kx];
        } else {
            v = src[((c * p.dst_channels + col) * 3u + 2u - ky) * 3u + 2u - kx];
        }
    }
    dst[i] = v;
}

// src at (row y of image-channel plane `plane`, column x), zero outside the image
fn at(plane: u32, y: i32, x: i32) -> f32 {
    let inside = u32(y) < p.height && u32(x) < p.width;
    let index = (plane * p.height + u32(select(0, y, inside))) * p.width + u32(select(0, x, inside));
    return select(0.0, src[index], inside);
}

struct RowBlock {
    n: u32,
    y: u32,
    x0: u32,
}

// Block b of the batch's rows cut into blocks of `pixels` pixels.
fn row_block(b: u32, pixels: u32) -> RowBlock {
    return RowBlock(b / (p.blocks * p.height), (b / p.blocks) % p.height, (b % p.blocks) * pixels);
}

fn store(n: u32, y: u32, x: u32, col0: u32, acc: array<vec4<f32>, 4>) {
    if x >= p.width {
        return;
    }
    for (var j = 0u; j < 16u; j++) {
        let col = col0 + j;
        if col < p.dst_channels {
            var v = acc[j / 4u][j % 4u];
            if p.has_bias == 1u {
                v += bias[col];
            }
            dst[((n * p.dst_channels + col) * p.height + y) * p.width + x] = v;
        }
    }
}

// The 10 source values of row sy that an 8-pixel block from x0 meets.
fn row_segment(plane: u32, sy: i32, x0: i32) -> array<f32, 10> {
    return array(
        at(plane, sy, x0 - 1), at(plane, sy, x0), at(plane, sy, x0 + 1), at(plane, sy, x0 + 2), at(plane, sy, x0 + 3),
        at(plane, sy, x0 + 4), at(plane, sy, x0 + 5), at(plane, sy, x0 + 6), at(plane, sy, x0 + 7), at(plane, sy, x0 + 8),
    );
}

// acc[j] += the 3 taps of a kernel row at one pixel: r0..r2 its row segment,
// w[kx * 4 + j] the weights of columns 4j..4j+3 at tap kx; added in tap
// order, as the 4-pixel kernel it replaced did
fn row_taps16(acc: ptr<function, array<vec4<f32>, 4>>, r0: f32, r1: f32, r2: f32, w: array<vec4<f32>, 12>) {
    (*acc)[0] = fma(vec4(r2), w[8], fma(vec4(r1), w[4], fma(vec4(r0), w[0], (*acc)[0])));
    (*acc)[1] = fma(vec4(r2), w[9], fma(vec4(r1), w[5], fma(vec4(r0), w[1], (*acc)[1])));
    (*acc)[2] = fma(vec4(r2), w[10], fma(vec4(r1), w[6], fma(vec4(r0), w[2], (*acc)[2])));
    (*acc)[3] = fma(vec4(r2), w[11], fma(vec4(r1), w[7], fma(vec4(r0), w[3], (*acc)[3])));
}

// 8 pixels x 16 channels per lane: the 10-value row segment and the 12
// weight vec4 (two per lane, shuffled) of a (channel, kernel row) feed twice
// the multiply-adds that 4 pixels did, for the same shuffles.
@compute @workgroup_size(64)
fn forward(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>, @builtin(subgroup_invocation_id) lane: u32) {
    let blocks = p.batch * p.height * p.blocks;
    let block = (wg.x + wg.y * groups.x) * 64u + li;
    // lanes past the end compute a copy of the last block: they take part in the shuffles
    let at_block = row_block(min(block, blocks - 1u), 8u);
    let n = at_block.n;
    let y = at_block.y;
    let x0 = i32(at_block.x0);
    let kb = wg.z;
    var a0: array<vec4<f32>, 4>; var a1: array<vec4<f32>, 4>; var a2: array<vec4<f32>, 4>; var a3: array<vec4<f32>, 4>;
    var a4: array<vec4<f32>, 4>; var a5: array<vec4<f32>, 4>; var a6: array<vec4<f32>, 4>; var a7: array<vec4<f32>, 4>;
    for (var c = 0u; c < p.src_channels; c++) {
        let plane = n * p.src_channels + c;
        for (var ky = 0u; ky < 3u; ky++) {
            let slots = ((kb * p.src_channels + c) * 3u + ky) * 16u;
            let lo = mat[slots + lane];
            let hi = mat[slots + 8u + lane];
            let w = array(
                subgroupShuffle(lo, 0u), subgroupShuffle(lo, 1u), subgroupShuffle(lo, 2u), subgroupShuffle(lo, 3u),
                subgroupShuffle(lo, 4u), subgroupShuffle(lo, 5u), subgroupShuffle(lo, 6u), subgroupShuffle(lo, 7u),
                subgroupShuffle(hi, 0u), subgroupShuffle(hi, 1u), subgroupShuffle(hi, 2u), subgroupShuffle(hi, 3u),
            );
            let sy = i32(y + ky) - 1;
            let r = row_segment(plane, sy, x0);
            row_taps16(&a0, r[0], r[1], r[2], w);
            row_taps16(&a1, r[1], r[2], r[3], w);
            row_taps16(&a2, r[2], r[3], r[4], w);
            row_taps16(&a3, r[3], r[4], r[5], w);
            row_taps16(&a4, r[4], r[5], r[6], w);
            row_taps16(&a5, r[5], r[6], r[7], w);
            row_taps16(&a6, r[6], r[7], r[8], w);
            row_taps16(&a7, r[7], r[8], r[9], w);
        }
    }
    if block >= blocks {
        return;
    }
    let col0 = kb * 16u;
    let x = u32(x0);
    store(n, y, x, col0, a0);
    store(n, y, x + 1u, col0, a1);
    store(n, y, x + 2u, col0, a2);
    store(n, y, x + 3u, col0, a3);
    store(n, y, x + 4u, col0, a4);
    store(n, y, x + 5u, col0, a5);
    store(n, y, x + 6u, col0, a6);
    store(n, y, x + 7u, col0, a7);
}

// acc[j] += the 3 taps of a kernel row at one pixel: r0..r2 its row segment,
// w[kx * 8 + j] the weights of columns 4j..4j+3 at tap kx; added last tap
// first (the order steers training runs, so it stays)
fn row_taps(acc: ptr<function, array<vec4<f32>, 8>>, r0: f32, r1: f32, r2: f32, w: array<vec4<f32>, 24>) {
    (*acc)[0] = fma(vec4(r0), w[0], fma(vec4(r1), w[8], fma(vec4(r2), w[16], (*acc)[0])));
    (*acc)[1] = fma(vec4(r0), w[1], fma(vec4(r1), w[9], fma(vec4(r2), w[17], (*acc)[1])));
    (*acc)[2] = fma(vec4(r0), w[2], fma(vec4(r1), w[10], fma(vec4(r2), w[18], (*acc)[2])));
    (*acc)[3] = fma(vec4(r0), w[3], fma(vec4(r1), w[11], fma(vec4(r2), w[19], (*acc)[3])));
    (*acc)[4] = fma(vec4(r0), w[4], fma(vec4(r1), w[12], fma(vec4(r2), w[20], (*acc)[4])));
    (*acc)[5] = fma(vec4(r0), w[5], fma(vec4(r1), w[13], fma(vec4(r2), w[21], (*acc)[5])));
    (*acc)[6] = fma(vec4(r0), w[6], fma(vec4(r1), w[14], fma(vec4(r2), w[22], (*acc)[6])));
    (*acc)[7] = fma(vec4(r0), w[7], fma(vec4(r1), w[15], fma(vec4(r2), w[23], (*acc)[7])));
}

fn store_wide(n: u32, y: u32, x: u32, col0: u32, acc: array<vec4<f32>, 8>) {
    store(n, y, x, col0, array(acc[0], acc[1], acc[2], acc[3]));
    store(n, y, x, col0 + 16u, array(acc[4], acc[5], acc[6], acc[7]));
}

// `forward` with 32 channels per lane, for convolutions with more than 16
// output channels: the same 10-value row segment and 24 weight vec4 (three
// per lane, shuffled) feed twice the multiply-adds.
@compute @workgroup_size(64)
fn forward_wide(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>, @builtin(subgroup_invocation_id) lane: u32) {
    let blocks = p.batch * p.height * p.blocks;
    let block = (wg.x + wg.y * groups.x) * 64u + li;
    // lanes past the end compute a copy of the last block: they take part in the shuffles
    let at_block = row_block(min(block, blocks - 1u), 8u);
    let n = at_block.n;
    let y = at_block.y;
    let x0 = i32(at_block.x0);
    let kb = wg.z;
    var a0: array<vec4<f32>, 8>; var a1: array<vec4<f32>, 8>; var a2: array<vec4<f32>, 8>; var a3: array<vec4<f32>, 8>;
    var a4: array<vec4<f32>, 8>; var a5: array<vec4<f32>, 8>; var a6: array<vec4<f32>, 8>; var a7: array<vec4<f32>, 8>;
    for (var c = 0u; c < p.src_channels; c++) {
        let plane = n * p.src_channels + c;
        for (var ky = 0u; ky < 3u; ky++) {
            let slots = ((kb * p.src_channels + c) * 3u + ky) * 24u;
            let l0 = mat[slots + lane];
            let l1 = mat[slots + 8u + lane];
            let l2 = mat[slots + 16u + lane];
            let w = array(
                subgroupShuffle(l0, 0u), subgroupShuffle(l0, 1u), subgroupShuffle(l0, 2u), subgroupShuffle(l0, 3u),
                subgroupShuffle(l0, 4u), subgroupShuffle(l0, 5u), subgroupShuffle(l0, 6u), subgroupShuffle(l0, 7u),
                subgroupShuffle(l1, 0u), subgroupShuffle(l1, 1u), subgroupShuffle(l1, 2u), subgroupShuffle(l1, 3u),
                subgroupShuffle(l1, 4u), subgroupShuffle(l1, 5u), subgroupShuffle(l1, 6u), subgroupShuffle(l1, 7u),
                subgroupShuffle(l2, 0u), subgroupShuffle(l2, 1u), subgroupShuffle(l2, 2u), subgroupShuffle(l2, 3u),
                subgroupShuffle(l2, 4u), subgroupShuffle(l2, 5u), subgroupShuffle(l2, 6u), subgroupShuffle(l2, 7u),
            );
            let sy = i32(y + ky) - 1;
            let r = row_segment(plane, sy, x0);
            row_taps(&a0, r[0], r[1], r[2], w);
            row_taps(&a1, r[1], r[2], r[3], w);
            row_taps(&a2, r[2], r[3], r[4], w);
            row_taps(&a3, r[3], r[4], r[5], w);
            row_taps(&a4, r[4], r[5], r[6], w);
            row_taps(&a5, r[5], r[6], r[7], w);
            row_taps(&a6, r[6], r[7], r[8], w);
            row_taps(&a7, r[7], r[8], r[9], w);
        }
    }
    if block >= blocks {
        return;
    }
    let col0 = kb * 32u;
    let x = u32(x0);
    store_wide(n, y, x, col0, a0);
    store_wide(n, y, x + 1u, col0, a1);
    store_wide(n, y, x + 2u, col0, a2);
    store_wide(n, y, x + 3u, col0, a3);
    store_wide(n, y, x + 4u, col0, a4);
    store_wide(n, y, x + 5u, col0, a5);
    store_wide(n, y, x + 6u, col0, a6);
    store_wide(n, y, x + 7u, col0, a7);
}

fn padded_dst() -> u32 {
    return (p.dst_channels + 15u) / 16u * 16u;
}

// src is the output gradient [batch, dst channels, height, width]
@compute @workgroup_size(256)
fn channels_last(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 256u;
    let kp = padded_dst();
    let pixels = p.height * p.width;
    if i >= p.batch * pixels * kp {
        return;
    }
    let k = i % kp;
    let pixel = (i / kp) % pixels;
    let n = i / (kp * pixels);
    let source = (n * p.dst_channels + min(k, p.dst_channels - 1u)) * pixels + pixel;
    dst[i] = select(0.0, src[source], k < p.dst_channels);
}

// 4 gradient channels (j) of the column block at pixel x of row (n, y); zero past the row
fn grad_at(n: u32, y: u32, x: u32, kb: u32, j: u32) -> vec4<f32> {
    let at = ((n * p.height + y) * p.width + min(x, p.width - 1u)) * (padded_dst() / 4u) + kb * 4u + j;
    return select(vec4(0.0), grad4[at], x < p.width);
}

fn store_taps(t: u32, kx: u32, col0: u32, split: u32, acc: array<vec4<f32>, 4>) {
    let rows = p.src_channels * 9u;
    for (var j = 0u; j < 16u; j++) {
        let k = col0 + j;
        if k < p.dst_channels {
            dst[(split * p.dst_channels + k) * rows + t * 3u + kx] = acc[j / 4u][j % 4u];
        }
    }
}

// acc[kx * 4 + j] += sum over the block's 4 pixels px of r[px + kx] g[px * 4 + j]:
// one kernel row's 3 taps x 16 output channels, r its 6-value row segment
fn grad_taps(acc: ptr<function, array<vec4<f32>, 12>>, r: array<f32, 6>, g: array<vec4<f32>, 16>) {
    (*acc)[0] = fma(vec4(r[0]), g[0], fma(vec4(r[1]), g[4], fma(vec4(r[2]), g[8], fma(vec4(r[3]), g[12], (*acc)[0]))));
    (*acc)[1] = fma(vec4(r[0]), g[1], fma(vec4(r[1]), g[5], fma(vec4(r[2]), g[9], fma(vec4(r[3]), g[13], (*acc)[1]))));
    (*acc)[2] = fma(vec4(r[0]), g[2], fma(vec4(r[1]), g[6], fma(vec4(r[2]), g[10], fma(vec4(r[3]), g[14], (*acc)[2]))));
    (*acc)[3] = fma(vec4(r[0]), g[3], fma(vec4(r[1]), g[7], fma(vec4(r[2]), g[11], fma(vec4(r[3]), g[15], (*acc)[3]))));
    (*acc)[4] = fma(vec4(r[1]), g[0], fma(vec4(r[2]), g[4], fma(vec4(r[3]), g[8], fma(vec4(r[4]), g[12], (*acc)[4]))));
    (*acc)[5] = fma(vec4(r[1]), g[1], fma(vec4(r[2]), g[5], fma(vec4(r[3]), g[9], fma(vec4(r[4]), g[13], (*acc)[5]))));
    (*acc)[6] = fma(vec4(r[1]), g[2], fma(vec4(r[2]), g[6], fma(vec4(r[3]), g[10], fma(vec4(r[4]), g[14], (*acc)[6]))));
    (*acc)[7] = fma(vec4(r[1]), g[3], fma(vec4(r[2]), g[7], fma(vec4(r[3]), g[11], fma(vec4(r[4]), g[15], (*acc)[7]))));
    (*acc)[8] = fma(vec4(r[2]), g[0], fma(vec4(r[3]), g[4], fma(vec4(r[4]), g[8], fma(vec4(r[5]), g[12], (*acc)[8]))));
    (*acc)[9] = fma(vec4(r[2]), g[1], fma(vec4(r[3]), g[5], fma(vec4(r[4]), g[9], fma(vec4(r[5]), g[13], (*acc)[9]))));
    (*acc)[10] = fma(vec4(r[2]), g[2], fma(vec4(r[3]), g[6], fma(vec4(r[4]), g[10], fma(vec4(r[5]), g[14], (*acc)[10]))));
    (*acc)[11] = fma(vec4(r[2]), g[3], fma(vec4(r[3]), g[7], fma(vec4(r[4]), g[11], fma(vec4(r[5]), g[15], (*acc)[11]))));
}

// The 6 source values of row sy that a 4-pixel block from x0 meets.
fn segment(plane: u32, sy: i32, x0: i32) -> array<f32, 6> {
    return array(at(plane, sy, x0 - 1), at(plane, sy, x0), at(plane, sy, x0 + 1), at(plane, sy, x0 + 2), at(plane, sy, x0 + 3), at(plane, sy, x0 + 4));
}

fn store_row(c: u32, ky: u32, col0: u32, split: u32, acc: array<vec4<f32>, 12>) {
    let t = c * 3u + ky;
    store_taps(t, 0u, col0, split, array(acc[0], acc[1], acc[2], acc[3]));
    store_taps(t, 1u, col0, split, array(acc[4], acc[5], acc[6], acc[7]));
    store_taps(t, 2u, col0, split, array(acc[8], acc[9], acc[10], acc[11]));
}

// Partial dW[k, c, ky, kx] over one split of the 4-pixel blocks: lane c owns
// input channel c's 9 taps x 16 output channels; all lanes of a subgroup walk
// the same blocks and share each block's 4 pixels x 16 gradient channels (two
// vec4 loads a lane, 16 shuffles for 144 vec4 multiply-adds).
@compute @workgroup_size(64)
fn weight_grad(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(subgroup_invocation_id) lane: u32) {
    let t = wg.x * 64u + li;
    // a subgroup with no real channel has nothing to add (subgroupAll keeps the exit uniform)
    if subgroupAll(t >= p.src_channels) {
        return;
    }
    let c = min(t, p.src_channels - 1u);
    let kb = wg.y;
    let split = wg.z;
    let blocks = p.batch * p.height * p.blocks;
    let start = split * p.split_len;
    let end = min(start + p.split_len, blocks);
    var a0: array<vec4<f32>, 12>;
    var a1: array<vec4<f32>, 12>;
    var a2: array<vec4<f32>, 12>;
    for (var b = start; b < end; b++) {
        let at_block = row_block(b, 4u);
        let n = at_block.n;
        let y = at_block.y;
        let x0 = at_block.x0;
        // slot s = pixel * 4 + j: this lane loads slots lane and lane + 8
        let lo = grad_at(n, y, x0 + lane / 4u, kb, lane % 4u);
        let hi = grad_at(n, y, x0 + 2u + lane / 4u, kb, lane % 4u);
        let g = array(
            subgroupShuffle(lo, 0u), subgroupShuffle(lo, 1u), subgroupShuffle(lo, 2u), subgroupShuffle(lo, 3u),
            subgroupShuffle(lo, 4u), subgroupShuffle(lo, 5u), subgroupShuffle(lo, 6u), subgroupShuffle(lo, 7u),
            subgroupShuffle(hi, 0u), subgroupShuffle(hi, 1u), subgroupShuffle(hi, 2u), subgroupShuffle(hi, 3u),
            subgroupShuffle(hi, 4u), subgroupShuffle(hi, 5u), subgroupShuffle(hi, 6u), subgroupShuffle(hi, 7u),
        );
        let plane = n * p.src_channels + c;
        let yi = i32(y);
        let xi = i32(x0);
        grad_taps(&a0, segment(plane, yi - 1, xi), g);
        grad_taps(&a1, segment(plane, yi, xi), g);
        grad_taps(&a2, segment(plane, yi + 1, xi), g);
    }
    if t >= p.src_channels {
        return;
    }
    let col0 = kb * 16u;
    store_row(c, 0u, col0, split, a0);
    store_row(c, 1u, col0, split, a1);
    store_row(c, 2u, col0, split, a2);
}
