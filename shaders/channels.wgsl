// Copies a channel range between [outer, channels, inner] tensors: channel concat
// (into an offset of the destination) and channel slice (from an offset of the source).

struct Params {
    outer: u32,
    inner: u32,
    count: u32,
    src_channels: u32,
    src_offset: u32,
    dst_channels: u32,
    dst_offset: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(256)
fn copy_channels(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 256u;
    if i >= p.outer * p.count * p.inner {
        return;
    }
    let j = i % p.inner;
    let c = (i / p.inner) % p.count;
    let o = i / (p.inner * p.count);
    dst[(o * p.dst_channels + p.dst_offset + c) * p.inner + j] = src[(o * p.src_channels + p.src_offset + c) * p.inner + j];
}
