// C[M, N] = A[M, K] B[K, N] (+ bias[N]), row-major, register-blocked: each
// invocation computes ROWS x COLS outputs, loading each A and B value once per
// block. Transposed operands are made row-major by `transpose` first.

struct Params {
    m: u32,
    n: u32,
    k: u32,
    has_bias: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> c: array<f32>;

const ROWS: u32 = 4u;
const COLS: u32 = 4u;

@compute @workgroup_size(64)
fn matmul(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let col_blocks = (p.n + COLS - 1u) / COLS;
    let id = gid.x + gid.y * groups.x * 64u;
    let row0 = (id / col_blocks) * ROWS;
    let col0 = (id % col_blocks) * COLS;
    if row0 >= p.m {
        return;
    }
    var acc: array<array<f32, COLS>, ROWS>;
    for (var kk = 0u; kk < p.k; kk++) {
        var av: array<f32, ROWS>;
        for (var i = 0u; i < ROWS; i++) {
            av[i] = a[min(row0 + i, p.m - 1u) * p.k + kk];
        }
        for (var j = 0u; j < COLS; j++) {
            let bv = b[kk * p.n + min(col0 + j, p.n - 1u)];
            for (var i = 0u; i < ROWS; i++) {
                acc[i][j] = fma(av[i], bv, acc[i][j]);
            }
        }
    }
    for (var i = 0u; i < ROWS; i++) {
        for (var j = 0u; j < COLS; j++) {
            let row = row0 + i;
            let col = col0 + j;
            if row < p.m && col < p.n {
                var v = acc[i][j];
                if p.has_bias == 1u {
                    v += bias[col];
                }
                c[row * p.n + col] = v;
            }
        }
    }
}

// c[batch][j][i] = a[batch][i][j] for a of [batch = has_bias, m, n]
@compute @workgroup_size(256)
fn transpose(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 256u;
    let plane = p.m * p.n;
    if i >= plane * p.has_bias {
        return;
    }
    let batch = i / plane;
    let row = (i % plane) / p.n;
    let col = i % p.n;
    c[batch * plane + col * p.m + row] = a[i];
}
