// Convolution GEMMs for adapters with 8-lane subgroups (lavapipe: every lane is
// one SIMD lane of the CPU, and per-lane loads are scalarised, so loads are the
// cost). Each lane accumulates 4 output pixels x 16 columns in registers. The
// operand every lane of a subgroup needs (weights; output gradients in
// `weight_grad`) is loaded once, spread over the 8 lanes, and shared with
// subgroupShuffle; only the image values are loaded per lane.
//
// Taps come from a table, one row per reduction index r: (dy, dx, offset,
// weight row) with the source pixel (base_y + dy, base_x + dx) and its flat
// index base + offset. Padded rows have dy far out of range. A strided input
// gradient is computed per output phase, each with its own table: within a
// phase it is a plain correlation (see src/ops/conv2d.rs).

struct Params {
    src_h: u32,
    src_w: u32,
    src_image: u32,
    dst_channels: u32,
    dst_h: u32,
    dst_w: u32,
    batch: u32,
    // destination pixels are phase + step * (grid position)
    grid_h: u32,
    grid_w: u32,
    phase_y: u32,
    phase_x: u32,
    step_y: u32,
    step_x: u32,
    // source base = grid position * mul
    mul_y: u32,
    mul_x: u32,
    // table rows (a multiple of 8) and B row length in vec4 (a multiple of 4)
    rows: u32,
    cols4: u32,
    has_bias: u32,
    split_len: u32,
    real_rows: u32,
    // pack: taps per channel, dim 1 of the weight, and the layout (0: forward, 1: transposed)
    taps: u32,
    weight_channels: u32,
    pack_mode: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> mat: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> table: array<vec4<i32>>;
@group(0) @binding(4) var<storage, read> bias: array<f32>;
@group(0) @binding(5) var<storage, read_write> dst: array<f32>;
// weight_grad: the output gradient, [batch, dst_channels, grid_h * grid_w]
@group(0) @binding(6) var<storage, read> grad: array<f32>;

// B[r, col] of the weight [K, C, kh, kw] for table row r; the table's weight row
// is c * taps + t (forward: col = k) or k * taps + t (transposed: col = c).
@compute @workgroup_size(256)
fn pack(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 256u;
    let cols = p.cols4 * 4u;
    if i >= p.rows * cols {
        return;
    }
    let wrow = table[i / cols].w;
    let col = i % cols;
    var v = 0.0;
    if wrow >= 0 && col < p.dst_channels {
        let w = u32(wrow);
        var index = col * p.weight_channels * p.taps + w;
        if p.pack_mode == 1u {
            index = ((w / p.taps) * p.weight_channels + col) * p.taps + w % p.taps;
        }
        v = src[index];
    }
    dst[i] = v;
}

// (source base y, base x, flat base, destination pixel within the image) of grid pixel q
fn locate(q: u32) -> vec4<i32> {
    let plane = p.grid_h * p.grid_w;
    let n = q / plane;
    let gy = (q % plane) / p.grid_w;
    let gx = q % p.grid_w;
    let by = i32(gy * p.mul_y);
    let bx = i32(gx * p.mul_x);
    let dst_pixel = (p.phase_y + gy * p.step_y) * p.dst_w + p.phase_x + gx * p.step_x;
    return vec4<i32>(by, bx, i32(n * p.src_image) + by * i32(p.src_w) + bx, i32(n * p.dst_h * p.dst_w + dst_pixel));
}

fn tap(px: vec4<i32>, t: vec4<i32>) -> f32 {
    let sy = px.x + t.x;
    let sx = px.y + t.y;
    let inside = u32(sy) < p.src_h && u32(sx) < p.src_w;
    return select(0.0, src[u32(select(0, px.z + t.z, inside))], inside);
}

fn store(px: vec4<i32>, valid: bool, col0: u32, acc: array<vec4<f32>, 4>) {
    if !valid {
        return;
    }
    let plane = p.dst_h * p.dst_w;
    let image = u32(px.w) / plane;
    let pixel = u32(px.w) % plane;
    for (var j = 0u; j < 16u; j++) {
        let col = col0 + j;
        if col < p.dst_channels {
            var v = acc[j / 4u][j % 4u];
            if p.has_bias == 1u {
                v += bias[col];
            }
            dst[(image * p.dst_channels + col) * plane + pixel] = v;
        }
    }
}

@compute @workgroup_size(64)
fn gemm(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>, @builtin(subgroup_invocation_id) lane: u32) {
    let pixels = p.batch * p.grid_h * p.grid_w;
    let q0 = ((wg.x + wg.y * groups.x) * 64u + li) * 4u;
    let kb = wg.z;
    // lanes past the end still take part in the shuffles
    let last = pixels - 1u;
    let px0 = locate(min(q0, last));
    let px1 = locate(min(q0 + 1u, last));
    let px2 = locate(min(q0 + 2u, last));
    let px3 = locate(min(q0 + 3u, last));
    var a00 = vec4<f32>(0.0); var a01 = vec4<f32>(0.0); var a02 = vec4<f32>(0.0); var a03 = vec4<f32>(0.0);
    var a10 = vec4<f32>(0.0); var a11 = vec4<f32>(0.0); var a12 = vec4<f32>(0.0); var a13 = vec4<f32>(0.0);
    var a20 = vec4<f32>(0.0); var a21 = vec4<f32>(0.0); var a22 = vec4<f32>(0.0); var a23 = vec4<f32>(0.0);
    var a30 = vec4<f32>(0.0); var a31 = vec4<f32>(0.0); var a32 = vec4<f32>(0.0); var a33 = vec4<f32>(0.0);
    for (var r0 = 0u; r0 < p.rows; r0 += 8u) {
        let my_tap = table[r0 + lane];
        let row = (r0 + lane) * p.cols4 + kb * 4u;
        let b0 = mat[row];
        let b1 = mat[row + 1u];
        let b2 = mat[row + 2u];
        let b3 = mat[row + 3u];
        for (var q = 0u; q < 8u; q++) {
            let t = subgroupShuffle(my_tap, q);
            let w0 = subgroupShuffle(b0, q);
            let w1 = subgroupShuffle(b1, q);
            let w2 = subgroupShuffle(b2, q);
            let w3 = subgroupShuffle(b3, q);
            let x0 = vec4<f32>(tap(px0, t));
            let x1 = vec4<f32>(tap(px1, t));
            let x2 = vec4<f32>(tap(px2, t));
            let x3 = vec4<f32>(tap(px3, t));
            a00 = fma(x0, w0, a00); a01 = fma(x0, w1, a01); a02 = fma(x0, w2, a02); a03 = fma(x0, w3, a03);
            a10 = fma(x1, w0, a10); a11 = fma(x1, w1, a11); a12 = fma(x1, w2, a12); a13 = fma(x1, w3, a13);
            a20 = fma(x2, w0, a20); a21 = fma(x2, w1, a21); a22 = fma(x2, w2, a22); a23 = fma(x2, w3, a23);
            a30 = fma(x3, w0, a30); a31 = fma(x3, w1, a31); a32 = fma(x3, w2, a32); a33 = fma(x3, w3, a33);
        }
    }
    let col0 = kb * 16u;
    store(px0, q0 < pixels, col0, array(a00, a01, a02, a03));
    store(px1, q0 + 1u < pixels, col0, array(a10, a11, a12, a13));
    store(px2, q0 + 2u < pixels, col0, array(a20, a21, a22, a23));
    store(px3, q0 + 3u < pixels, col0, array(a30, a31, a32, a33));
}

// 16 output-gradient channels k0.. of grid pixel q (zero past the split's end)
fn grad_at(q: u32, end: u32, k0: u32, j: u32) -> vec4<f32> {
    let plane = p.grid_h * p.grid_w;
    let n = q / plane;
    var v = vec4<f32>(0.0);
    for (var e = 0u; e < 4u; e++) {
        let k = k0 + j * 4u + e;
        if q < end && k < p.dst_channels {
            v[e] = grad[(n * p.dst_channels + k) * plane + q % plane];
        }
    }
    return v;
}

fn store_rows(r: u32, k0: u32, split: u32, acc: array<vec4<f32>, 4>) {
    if r >= p.real_rows {
        return;
    }
    for (var j = 0u; j < 16u; j++) {
        let k = k0 + j;
        if k < p.dst_channels {
            dst[(split * p.dst_channels + k) * p.real_rows + r] = acc[j / 4u][j % 4u];
        }
    }
}

// Partial dW[k, r] = sum over this split's grid pixels of grad[k, q] * X_r[q];
// each lane owns 4 table rows, the 16 gradient channels are shared.
@compute @workgroup_size(64)
fn weight_grad(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(subgroup_invocation_id) lane: u32) {
    let r0 = (wg.x * 64u + li) * 4u;
    let k0 = wg.y * 16u;
    let split = wg.z;
    let pixels = p.batch * p.grid_h * p.grid_w;
    let start = split * p.split_len;
    let end = min(start + p.split_len, pixels);
    // a subgroup with no real rows has nothing to add (subgroupAll keeps the exit uniform)
    if subgroupAll(r0 >= p.real_rows) {
        return;
    }
    let t0 = table[min(r0, p.rows - 1u)];
    let t1 = table[min(r0 + 1u, p.rows - 1u)];
    let t2 = table[min(r0 + 2u, p.rows - 1u)];
    let t3 = table[min(r0 + 3u, p.rows - 1u)];
    var a00 = vec4<f32>(0.0); var a01 = vec4<f32>(0.0); var a02 = vec4<f32>(0.0); var a03 = vec4<f32>(0.0);
    var a10 = vec4<f32>(0.0); var a11 = vec4<f32>(0.0); var a12 = vec4<f32>(0.0); var a13 = vec4<f32>(0.0);
    var a20 = vec4<f32>(0.0); var a21 = vec4<f32>(0.0); var a22 = vec4<f32>(0.0); var a23 = vec4<f32>(0.0);
    var a30 = vec4<f32>(0.0); var a31 = vec4<f32>(0.0); var a32 = vec4<f32>(0.0); var a33 = vec4<f32>(0.0);
    for (var c0 = start; c0 < end; c0 += 8u) {
        let mine = c0 + lane;
        let my_px = locate(min(mine, pixels - 1u));
        let g0 = grad_at(mine, end, k0, 0u);
        let g1 = grad_at(mine, end, k0, 1u);
        let g2 = grad_at(mine, end, k0, 2u);
        let g3 = grad_at(mine, end, k0, 3u);
        for (var q = 0u; q < 8u; q++) {
            let px = subgroupShuffle(my_px, q);
            let d0 = subgroupShuffle(g0, q);
            let d1 = subgroupShuffle(g1, q);
            let d2 = subgroupShuffle(g2, q);
            let d3 = subgroupShuffle(g3, q);
            let x0 = vec4<f32>(tap(px, t0));
            let x1 = vec4<f32>(tap(px, t1));
            let x2 = vec4<f32>(tap(px, t2));
            let x3 = vec4<f32>(tap(px, t3));
            a00 = fma(x0, d0, a00); a01 = fma(x0, d1, a01); a02 = fma(x0, d2, a02); a03 = fma(x0, d3, a03);
            a10 = fma(x1, d0, a10); a11 = fma(x1, d1, a11); a12 = fma(x1, d2, a12); a13 = fma(x1, d3, a13);
            a20 = fma(x2, d0, a20); a21 = fma(x2, d1, a21); a22 = fma(x2, d2, a22); a23 = fma(x2, d3, a23);
            a30 = fma(x3, d0, a30); a31 = fma(x3, d1, a31); a32 = fma(x3, d2, a32); a33 = fma(x3, d3, a33);
        }
    }
    store_rows(r0, k0, split, array(a00, a01, a02, a03));
    store_rows(r0 + 1u, k0, split, array(a10, a11, a12, a13));
    store_rows(r0 + 2u, k0, split, array(a20, a21, a22, a23));
    store_rows(r0 + 3u, k0, split, array(a30, a31, a32, a33));
}
