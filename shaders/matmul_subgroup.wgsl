// C[M, N] = A[M, K] B[K, N] (+ bias[N]) for adapters with 8-lane subgroups
// (lavapipe), where every per-lane load is scalarised and loads are the cost.
// Each lane computes 32 rows x 8 columns; the 8 lanes of a subgroup share the
// rows and take 8 adjacent 8-column blocks. Per 32-deep slice of K, lane l
// loads k = 4l..4l+3 of each of the 32 rows once and the other lanes get it by
// subgroupShuffle, so an A value is loaded once per subgroup and each B vec4
// feeds 32 rows of multiply-adds.
//
// The operands must be row-major with K a multiple of 32 and B's rows a
// multiple of 8 long; `pack` makes them so (transposing where asked, zero
// padding), and is skipped for operands that already are.

struct Params {
    m: u32,
    n: u32,
    // K rounded up to 32 (A's row length and B's row count)
    depth: u32,
    // N rounded up to 8 (B's row length)
    stride: u32,
    has_bias: u32,
}

// pack: dst[r, c] = op(src)[r, c] inside op(src)'s rows x cols, 0 in the padding
struct PackParams {
    rows: u32,
    cols: u32,
    dst_rows: u32,
    dst_cols: u32,
    // src is stored as [cols, rows]
    transposed: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(0) var<uniform> pp: PackParams;
@group(0) @binding(1) var<storage, read> a: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> c: array<f32>;

@compute @workgroup_size(256)
fn pack(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 256u;
    if i >= pp.dst_rows * pp.dst_cols {
        return;
    }
    let r = i / pp.dst_cols;
    let col = i % pp.dst_cols;
    var v = 0.0;
    if r < pp.rows && col < pp.cols {
        v = src[select(r * pp.cols + col, col * pp.rows + r, pp.transposed == 1u)];
    }
    c[i] = v;
}

// lo, hi += a[kk] * (b[2 kk], b[2 kk + 1]) over the 4 depths kk of `a`.
fn multiply_add(lo: ptr<function, vec4<f32>>, hi: ptr<function, vec4<f32>>, a: vec4<f32>, b: array<vec4<f32>, 8>) {
    *lo = fma(vec4(a.x), b[0], *lo); *hi = fma(vec4(a.x), b[1], *hi);
    *lo = fma(vec4(a.y), b[2], *lo); *hi = fma(vec4(a.y), b[3], *hi);
    *lo = fma(vec4(a.z), b[4], *lo); *hi = fma(vec4(a.z), b[5], *hi);
    *lo = fma(vec4(a.w), b[6], *lo); *hi = fma(vec4(a.w), b[7], *hi);
}

fn store(row: u32, col4: u32, lo: vec4<f32>, hi: vec4<f32>) {
    if row >= p.m {
        return;
    }
    for (var j = 0u; j < 8u; j++) {
        let col = col4 * 4u + j;
        if col < p.n {
            var v = select(hi, lo, j < 4u)[j % 4u];
            if p.has_bias == 1u {
                v += bias[col];
            }
            c[row * p.n + col] = v;
        }
    }
}

// The 32 rows are spelt out: the accumulators stay registers (and spills) only
// when no loop indexes them.
@compute @workgroup_size(16)
fn matmul(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>, @builtin(subgroup_invocation_id) lane: u32) {
    // a workgroup: 2 subgroups of 32 rows x 64 columns
    let blocks = p.stride / 8u;
    let column_groups = (blocks + 7u) / 8u;
    let group = wg.x + wg.y * groups.x;
    let block = (group % column_groups) * 8u + li % 8u;
    // lanes past the last block compute a copy of it: they take part in the shuffles
    let col4 = min(block, blocks - 1u) * 2u;
    let row0 = ((group / column_groups) * 2u + li / 8u) * 32u;
    let a_row = p.depth / 4u;
    let b_row = p.stride / 4u;
    // rows past the end read the last one
    let last = p.m - 1u;
    let s0 = min(row0 + 0u, last) * a_row + lane; let s1 = min(row0 + 1u, last) * a_row + lane; let s2 = min(row0 + 2u, last) * a_row + lane; let s3 = min(row0 + 3u, last) * a_row + lane;
    let s4 = min(row0 + 4u, last) * a_row + lane; let s5 = min(row0 + 5u, last) * a_row + lane; let s6 = min(row0 + 6u, last) * a_row + lane; let s7 = min(row0 + 7u, last) * a_row + lane;
    let s8 = min(row0 + 8u, last) * a_row + lane; let s9 = min(row0 + 9u, last) * a_row + lane; let s10 = min(row0 + 10u, last) * a_row + lane; let s11 = min(row0 + 11u, last) * a_row + lane;
    let s12 = min(row0 + 12u, last) * a_row + lane; let s13 = min(row0 + 13u, last) * a_row + lane; let s14 = min(row0 + 14u, last) * a_row + lane; let s15 = min(row0 + 15u, last) * a_row + lane;
    let s16 = min(row0 + 16u, last) * a_row + lane; let s17 = min(row0 + 17u, last) * a_row + lane; let s18 = min(row0 + 18u, last) * a_row + lane; let s19 = min(row0 + 19u, last) * a_row + lane;
    let s20 = min(row0 + 20u, last) * a_row + lane; let s21 = min(row0 + 21u, last) * a_row + lane; let s22 = min(row0 + 22u, last) * a_row + lane; let s23 = min(row0 + 23u, last) * a_row + lane;
    let s24 = min(row0 + 24u, last) * a_row + lane; let s25 = min(row0 + 25u, last) * a_row + lane; let s26 = min(row0 + 26u, last) * a_row + lane; let s27 = min(row0 + 27u, last) * a_row + lane;
    let s28 = min(row0 + 28u, last) * a_row + lane; let s29 = min(row0 + 29u, last) * a_row + lane; let s30 = min(row0 + 30u, last) * a_row + lane; let s31 = min(row0 + 31u, last) * a_row + lane;
    var lo0 = vec4(0.0); var hi0 = vec4(0.0); var lo1 = vec4(0.0); var hi1 = vec4(0.0);
    var lo2 = vec4(0.0); var hi2 = vec4(0.0); var lo3 = vec4(0.0); var hi3 = vec4(0.0);
    var lo4 = vec4(0.0); var hi4 = vec4(0.0); var lo5 = vec4(0.0); var hi5 = vec4(0.0);
    var lo6 = vec4(0.0); var hi6 = vec4(0.0); var lo7 = vec4(0.0); var hi7 = vec4(0.0);
    var lo8 = vec4(0.0); var hi8 = vec4(0.0); var lo9 = vec4(0.0); var hi9 = vec4(0.0);
    var lo10 = vec4(0.0); var hi10 = vec4(0.0); var lo11 = vec4(0.0); var hi11 = vec4(0.0);
    var lo12 = vec4(0.0); var hi12 = vec4(0.0); var lo13 = vec4(0.0); var hi13 = vec4(0.0);
    var lo14 = vec4(0.0); var hi14 = vec4(0.0); var lo15 = vec4(0.0); var hi15 = vec4(0.0);
    var lo16 = vec4(0.0); var hi16 = vec4(0.0); var lo17 = vec4(0.0); var hi17 = vec4(0.0);
    var lo18 = vec4(0.0); var hi18 = vec4(0.0); var lo19 = vec4(0.0); var hi19 = vec4(0.0);
    var lo20 = vec4(0.0); var hi20 = vec4(0.0); var lo21 = vec4(0.0); var hi21 = vec4(0.0);
    var lo22 = vec4(0.0); var hi22 = vec4(0.0); var lo23 = vec4(0.0); var hi23 = vec4(0.0);
    var lo24 = vec4(0.0); var hi24 = vec4(0.0); var lo25 = vec4(0.0); var hi25 = vec4(0.0);
    var lo26 = vec4(0.0); var hi26 = vec4(0.0); var lo27 = vec4(0.0); var hi27 = vec4(0.0);
    var lo28 = vec4(0.0); var hi28 = vec4(0.0); var lo29 = vec4(0.0); var hi29 = vec4(0.0);
    var lo30 = vec4(0.0); var hi30 = vec4(0.0); var lo31 = vec4(0.0); var hi31 = vec4(0.0);
    for (var k4 = 0u; k4 < a_row; k4 += 8u) {
        let m0 = a[s0 + k4]; let m1 = a[s1 + k4]; let m2 = a[s2 + k4]; let m3 = a[s3 + k4];
        let m4 = a[s4 + k4]; let m5 = a[s5 + k4]; let m6 = a[s6 + k4]; let m7 = a[s7 + k4];
        let m8 = a[s8 + k4]; let m9 = a[s9 + k4]; let m10 = a[s10 + k4]; let m11 = a[s11 + k4];
        let m12 = a[s12 + k4]; let m13 = a[s13 + k4]; let m14 = a[s14 + k4]; let m15 = a[s15 + k4];
        let m16 = a[s16 + k4]; let m17 = a[s17 + k4]; let m18 = a[s18 + k4]; let m19 = a[s19 + k4];
        let m20 = a[s20 + k4]; let m21 = a[s21 + k4]; let m22 = a[s22 + k4]; let m23 = a[s23 + k4];
        let m24 = a[s24 + k4]; let m25 = a[s25 + k4]; let m26 = a[s26 + k4]; let m27 = a[s27 + k4];
        let m28 = a[s28 + k4]; let m29 = a[s29 + k4]; let m30 = a[s30 + k4]; let m31 = a[s31 + k4];
        for (var q = 0u; q < 8u; q++) {
            let at = (k4 + q) * 4u * b_row + col4;
            let bq = array(b[at], b[at + 1u], b[at + b_row], b[at + b_row + 1u],
                           b[at + 2u * b_row], b[at + 2u * b_row + 1u], b[at + 3u * b_row], b[at + 3u * b_row + 1u]);
            multiply_add(&lo0, &hi0, subgroupShuffle(m0, q), bq);
            multiply_add(&lo1, &hi1, subgroupShuffle(m1, q), bq);
            multiply_add(&lo2, &hi2, subgroupShuffle(m2, q), bq);
            multiply_add(&lo3, &hi3, subgroupShuffle(m3, q), bq);
            multiply_add(&lo4, &hi4, subgroupShuffle(m4, q), bq);
            multiply_add(&lo5, &hi5, subgroupShuffle(m5, q), bq);
            multiply_add(&lo6, &hi6, subgroupShuffle(m6, q), bq);
            multiply_add(&lo7, &hi7, subgroupShuffle(m7, q), bq);
            multiply_add(&lo8, &hi8, subgroupShuffle(m8, q), bq);
            multiply_add(&lo9, &hi9, subgroupShuffle(m9, q), bq);
            multiply_add(&lo10, &hi10, subgroupShuffle(m10, q), bq);
            multiply_add(&lo11, &hi11, subgroupShuffle(m11, q), bq);
            multiply_add(&lo12, &hi12, subgroupShuffle(m12, q), bq);
            multiply_add(&lo13, &hi13, subgroupShuffle(m13, q), bq);
            multiply_add(&lo14, &hi14, subgroupShuffle(m14, q), bq);
            multiply_add(&lo15, &hi15, subgroupShuffle(m15, q), bq);
            multiply_add(&lo16, &hi16, subgroupShuffle(m16, q), bq);
            multiply_add(&lo17, &hi17, subgroupShuffle(m17, q), bq);
            multiply_add(&lo18, &hi18, subgroupShuffle(m18, q), bq);
            multiply_add(&lo19, &hi19, subgroupShuffle(m19, q), bq);
            multiply_add(&lo20, &hi20, subgroupShuffle(m20, q), bq);
            multiply_add(&lo21, &hi21, subgroupShuffle(m21, q), bq);
            multiply_add(&lo22, &hi22, subgroupShuffle(m22, q), bq);
            multiply_add(&lo23, &hi23, subgroupShuffle(m23, q), bq);
            multiply_add(&lo24, &hi24, subgroupShuffle(m24, q), bq);
            multiply_add(&lo25, &hi25, subgroupShuffle(m25, q), bq);
            multiply_add(&lo26, &hi26, subgroupShuffle(m26, q), bq);
            multiply_add(&lo27, &hi27, subgroupShuffle(m27, q), bq);
            multiply_add(&lo28, &hi28, subgroupShuffle(m28, q), bq);
            multiply_add(&lo29, &hi29, subgroupShuffle(m29, q), bq);
            multiply_add(&lo30, &hi30, subgroupShuffle(m30, q), bq);
            multiply_add(&lo31, &hi31, subgroupShuffle(m31, q), bq);
        }
    }
    if block >= blocks {
        return;
    }
    store(row0 + 0u, col4, lo0, hi0); store(row0 + 1u, col4, lo1, hi1);
    store(row0 + 2u, col4, lo2, hi2); store(row0 + 3u, col4, lo3, hi3);
    store(row0 + 4u, col4, lo4, hi4); store(row0 + 5u, col4, lo5, hi5);
    store(row0 + 6u, col4, lo6, hi6); store(row0 + 7u, col4, lo7, hi7);
    store(row0 + 8u, col4, lo8, hi8); store(row0 + 9u, col4, lo9, hi9);
    store(row0 + 10u, col4, lo10, hi10); store(row0 + 11u, col4, lo11, hi11);
    store(row0 + 12u, col4, lo12, hi12); store(row0 + 13u, col4, lo13, hi13);
    store(row0 + 14u, col4, lo14, hi14); store(row0 + 15u, col4, lo15, hi15);
    store(row0 + 16u, col4, lo16, hi16); store(row0 + 17u, col4, lo17, hi17);
    store(row0 + 18u, col4, lo18, hi18); store(row0 + 19u, col4, lo19, hi19);
    store(row0 + 20u, col4, lo20, hi20); store(row0 + 21u, col4, lo21, hi21);
    store(row0 + 22u, col4, lo22, hi22); store(row0 + 23u, col4, lo23, hi23);
    store(row0 + 24u, col4, lo24, hi24); store(row0 + 25u, col4, lo25, hi25);
    store(row0 + 26u, col4, lo26, hi26); store(row0 + 27u, col4, lo27, hi27);
    store(row0 + 28u, col4, lo28, hi28); store(row0 + 29u, col4, lo29, hi29);
    store(row0 + 30u, col4, lo30, hi30); store(row0 + 31u, col4, lo31, hi31);
}
