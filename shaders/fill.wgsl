// Fills the first `count` 32-bit words of a buffer with one bit pattern
// (zeros, ones, or NaN poison for the tests).

struct Params {
    count: u32,
    value: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> dst: array<u32>;

@compute @workgroup_size(256)
fn fill(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 256u;
    if i < p.count {
        dst[i] = p.value;
    }
}
