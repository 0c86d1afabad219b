// Convolution as GEMM-shaped kernels, shared by conv2d and conv_transpose2d.
//
// `gemm` computes dst[n, col, dy, dx] = sum_r src[n, cs, sy, sx] * B[r, col] over
// r = (cs, ty, tx), where along each axis the source coordinate is
// s = (d * mul + off + t * tap) / div, valid when the numerator is >= 0, divisible
// by div and s < extent. The forward pass is (mul, off, tap, div) =
// (stride, -pad, dilation, 1); the input gradient is (1, pad, -dilation, stride):
// a gather over the taps that reached each input pixel, not a scatter.
// `pack` lays the torch-layout weight [K, C, kh, kw] out as that B matrix.
// `weight_grad` reduces over output pixels, split into chunks for parallelism;
// `sum_splits` adds the chunks.

struct Params {
    batch: u32,
    src_channels: u32,
    src_h: u32,
    src_w: u32,
    dst_channels: u32,
    dst_h: u32,
    dst_w: u32,
    kh: u32,
    kw: u32,
    mul_y: i32,
    mul_x: i32,
    off_y: i32,
    off_x: i32,
    tap_y: i32,
    tap_x: i32,
    div_y: i32,
    div_x: i32,
    // row length of the packed B matrix (dst_channels rounded up)
    cols: u32,
    has_bias: u32,
    // pack: 0 -> rows (c, ty, tx), cols k (forward); 1 -> rows (k, ty, tx), cols c (input gradient)
    pack_mode: u32,
    // weight_grad: output pixels per split
    split_len: u32,
    splits: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> mat: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> dst: array<f32>;

const PIX: u32 = 4u;
const COLS: u32 = 4u;

fn linear_id(gid: vec3<u32>, groups: vec3<u32>, size: u32) -> u32 {
    return gid.x + gid.y * groups.x * size;
}

// Source coordinate along one axis, or -1 when the tap does not land on the grid.
fn source_coord(d: i32, t: i32, mul: i32, off: i32, tap: i32, div: i32, extent: u32) -> i32 {
    let num = d * mul + off + t * tap;
    let s = num / max(div, 1);
    if num < 0 || s * div != num || s >= i32(extent) {
        return -1;
    }
    return s;
}

@compute @workgroup_size(256)
fn pack(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    // weight is [K, C, kh, kw]; here src = weight, dst = B
    let taps = p.kh * p.kw;
    let k_count = select(p.dst_channels, p.src_channels, p.pack_mode == 1u);
    let c_count = select(p.src_channels, p.dst_channels, p.pack_mode == 1u);
    let rows = select(c_count, k_count, p.pack_mode == 1u) * taps;
    let i = linear_id(gid, groups, 256u);
    if i >= rows * p.cols {
        return;
    }
    let row = i / p.cols;
    let col = i % p.cols;
    let t = row % taps;
    let outer = row / taps;
    var k = col;
    var c = outer;
    var width = k_count;
    if p.pack_mode == 1u {
        k = outer;
        c = col;
        width = c_count;
    }
    if col >= width {
        dst[i] = 0.0;
        return;
    }
    dst[i] = src[(k * c_count + c) * taps + t];
}

@compute @workgroup_size(64)
fn gemm(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let dst_hw = p.dst_h * p.dst_w;
    let pixels = p.batch * dst_hw;
    let block = linear_id(gid, groups, 64u);
    let col0 = gid.z * COLS;
    if block * PIX >= pixels {
        return;
    }
    // per block pixel: image, coordinates, and the image's source base
    var img: array<u32, PIX>;
    var py: array<i32, PIX>;
    var px: array<i32, PIX>;
    for (var i = 0u; i < PIX; i++) {
        let q = min(block * PIX + i, pixels - 1u);
        img[i] = q / dst_hw;
        py[i] = i32((q % dst_hw) / p.dst_w);
        px[i] = i32(q % p.dst_w);
    }
    var acc: array<array<f32, COLS>, PIX>;
    let taps = p.kh * p.kw;
    for (var cs = 0u; cs < p.src_channels; cs++) {
        for (var ty = 0u; ty < p.kh; ty++) {
            for (var tx = 0u; tx < p.kw; tx++) {
                let r = (cs * p.kh + ty) * p.kw + tx;
                var b: array<f32, COLS>;
                for (var j = 0u; j < COLS; j++) {
                    b[j] = mat[r * p.cols + col0 + j];
                }
                for (var i = 0u; i < PIX; i++) {
                    let sy = source_coord(py[i], i32(ty), p.mul_y, p.off_y, p.tap_y, p.div_y, p.src_h);
                    let sx = source_coord(px[i], i32(tx), p.mul_x, p.off_x, p.tap_x, p.div_x, p.src_w);
                    var v = 0.0;
                    if sy >= 0 && sx >= 0 {
                        v = src[((img[i] * p.src_channels + cs) * p.src_h + u32(sy)) * p.src_w + u32(sx)];
                    }
                    for (var j = 0u; j < COLS; j++) {
                        acc[i][j] = fma(v, b[j], acc[i][j]);
                    }
                }
            }
        }
    }
    for (var i = 0u; i < PIX; i++) {
        let q = block * PIX + i;
        for (var j = 0u; j < COLS; j++) {
            let col = col0 + j;
            if q < pixels && col < p.dst_channels {
                var v = acc[i][j];
                if p.has_bias == 1u {
                    v += bias[col];
                }
                dst[(img[i] * p.dst_channels + col) * dst_hw + q % dst_hw] = v;
            }
        }
    }
}

// dW[k, c, ty, tx] = sum over output pixels of dY[n, k, oy, ox] * X[n, c, iy, ix]
// with src = X (conv input), mat = dY; dst holds `splits` partial sums.
@compute @workgroup_size(64)
fn weight_grad(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let taps = p.kh * p.kw;
    let rows = p.src_channels * taps;
    let row_blocks = (rows + COLS - 1u) / COLS;
    let id = linear_id(gid, groups, 64u);
    let k0 = (id / row_blocks) * PIX;
    let r0 = (id % row_blocks) * COLS;
    let split = gid.z;
    if k0 >= p.dst_channels {
        return;
    }
    let out_hw = p.dst_h * p.dst_w;
    let pixels = p.batch * out_hw;
    let start = split * p.split_len;
    let end = min(start + p.split_len, pixels);
    var cs: array<u32, COLS>;
    var ty: array<i32, COLS>;
    var tx: array<i32, COLS>;
    for (var j = 0u; j < COLS; j++) {
        let r = min(r0 + j, rows - 1u);
        cs[j] = r / taps;
        ty[j] = i32((r % taps) / p.kw);
        tx[j] = i32(r % p.kw);
    }
    var acc: array<array<f32, COLS>, PIX>;
    for (var q = start; q < end; q++) {
        let n = q / out_hw;
        let oy = i32((q % out_hw) / p.dst_w);
        let ox = i32(q % p.dst_w);
        var g: array<f32, PIX>;
        for (var i = 0u; i < PIX; i++) {
            let k = min(k0 + i, p.dst_channels - 1u);
            g[i] = mat[(n * p.dst_channels + k) * out_hw + q % out_hw];
        }
        for (var j = 0u; j < COLS; j++) {
            let sy = source_coord(oy, ty[j], p.mul_y, p.off_y, p.tap_y, p.div_y, p.src_h);
            let sx = source_coord(ox, tx[j], p.mul_x, p.off_x, p.tap_x, p.div_x, p.src_w);
            var v = 0.0;
            if sy >= 0 && sx >= 0 {
                v = src[((n * p.src_channels + cs[j]) * p.src_h + u32(sy)) * p.src_w + u32(sx)];
            }
            for (var i = 0u; i < PIX; i++) {
                acc[i][j] = fma(g[i], v, acc[i][j]);
            }
        }
    }
    for (var i = 0u; i < PIX; i++) {
        for (var j = 0u; j < COLS; j++) {
            let k = k0 + i;
            let r = r0 + j;
            if k < p.dst_channels && r < rows {
                dst[(split * p.dst_channels + k) * rows + r] = acc[i][j];
            }
        }
    }
}

// dst[i] = sum over splits of src[split, i]
@compute @workgroup_size(256)
fn sum_splits(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let count = p.dst_channels * p.src_channels * p.kh * p.kw;
    let i = linear_id(gid, groups, 256u);
    if i >= count {
        return;
    }
    var acc = 0.0;
    for (var s = 0u; s < p.splits; s++) {
        acc += src[s * count + i];
    }
    dst[i] = acc;
}
