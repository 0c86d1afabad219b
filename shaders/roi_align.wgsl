// RoIAlign with torchvision (0.7+) semantics over [N, C, H, W] features and
// [R, 5] boxes (batch_index, x1, y1, x2, y2) to [R, C, ph, pw].
//
// lavapipe scalarises every per-lane load, so the forward counts loads: it
// first lays the features out channels-last, so that one vec4 load fetches 4
// channels of a pixel; then an invocation pools 4 adjacent bins of one bin
// row for 4 channels, and walks each sample row's samples left to right with
// a window on the two feature columns the last sample read, loading a column
// only when the samples move past it (once per sample row, where bins are
// narrower than a cell, instead of once per sample).
//
// The backward pass is a deterministic gather, not a scatter with float
// atomics. RoIAlign is separable: a bin's value is sum_y sum_x wy(bin_y, y)
// wx(bin_x, x) f(y, x) / count, where wy sums the bilinear weights that the
// bin's samples along y give row y (likewise wx). A first pass bounds each
// RoI's footprint on the map, a second tabulates wy and wx per RoI, a third
// lays the output gradient out channels-last; then one invocation per feature
// pixel (and 8 channels, two vec4 loads) walks the RoIs whose footprint holds
// it and the bins that reach it, multiplying table entries. The sum order is
// fixed, so gradients are bit-for-bit reproducible.
//
// Garbage boxes never read out of bounds: a non-finite box or a batch index
// outside [0, N) gives a RoI with no samples (zeros), adaptive grids are capped
// at MAX_GRID samples per bin axis, and every tap index is clamped as an integer.

struct Params {
    rois: u32,
    channels: u32,
    height: u32,
    width: u32,
    pooled_h: u32,
    pooled_w: u32,
    batch: u32,
    // > 0: fixed samples per bin axis; 0: adaptive, ceil(roi size / pooled size)
    sampling_ratio: u32,
    aligned: u32,
    spatial_scale: f32,
    // the channels_last pass: [outer, channels, plane] -> [outer, plane, padded channels]
    outer: u32,
    plane: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
// forward: the features; backward: the output gradient
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> boxes: array<f32>;
@group(0) @binding(3) var<storage, read_write> dst: array<f32>;
@group(0) @binding(3) var<storage, read_write> dst4: array<vec4<f32>>;
// forward: the features channels-last, [N, H * W, channels rounded up to 8]
// (zero padded); backward: the output gradient, [rois, pooled_h * pooled_w,
// padded channels]; so that 4 channels come with one vec4 load
@group(0) @binding(4) var<storage, read_write> last: array<vec4<f32>>;
// backward: per RoI, the feature pixels its samples can reach (y0, y1, x0, x1),
// inclusive; y0 > y1 for none; then per image, the RoI indices that can
// belong to it (first, last + 1, -, -)
@group(0) @binding(5) var<storage, read_write> footprints: array<vec4<u32>>;
// backward: per RoI, wy as [pooled_h, height] and then, after all RoIs' wy
// (rois * pooled_h * height entries), wx as [pooled_w, width]
@group(0) @binding(6) var<storage, read_write> weights: array<f32>;

const MAX_GRID: u32 = 256u;

fn linear_id(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * 256u;
}

struct Roi {
    valid: bool,
    image: u32,
    start_y: f32,
    start_x: f32,
    bin_h: f32,
    bin_w: f32,
    grid_h: u32,
    grid_w: u32,
    count: f32,
}

// Checks the bit pattern: WGSL may assume NaN and infinity never occur, so a
// float comparison cannot be trusted to catch them.
fn finite(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7f800000u) != 0x7f800000u;
}

fn grid_size(extent: f32, pooled: u32) -> u32 {
    if p.sampling_ratio > 0u {
        return p.sampling_ratio;
    }
    let g = ceil(extent / f32(pooled));
    return select(0u, min(u32(min(g, f32(MAX_GRID))), MAX_GRID), g >= 1.0);
}

fn roi(r: u32) -> Roi {
    let b = boxes[r * 5u];
    let x1 = boxes[r * 5u + 1u];
    let y1 = boxes[r * 5u + 2u];
    let x2 = boxes[r * 5u + 3u];
    let y2 = boxes[r * 5u + 4u];
    // torchvision truncates the batch index toward zero
    let valid = finite(b) && finite(x1) && finite(y1) && finite(x2) && finite(y2) && b > -1.0 && b < f32(p.batch);
    let offset = select(0.0, 0.5, p.aligned != 0u);
    let start_x = x1 * p.spatial_scale - offset;
    let start_y = y1 * p.spatial_scale - offset;
    var w = x2 * p.spatial_scale - offset - start_x;
    var h = y2 * p.spatial_scale - offset - start_y;
    if p.aligned == 0u {
        w = max(w, 1.0);
        h = max(h, 1.0);
    }
    let grid_h = grid_size(h, p.pooled_h);
    let grid_w = grid_size(w, p.pooled_w);
    return Roi(valid, min(u32(max(b, 0.0)), p.batch - 1u), start_y, start_x, h / f32(p.pooled_h), w / f32(p.pooled_w), grid_h, grid_w, f32(max(grid_h * grid_w, 1u)));
}

// Position of sample `i` of bin `bin` along one axis, in torchvision's order of operations.
fn sample_at(start: f32, bin_size: f32, grid: u32, bin: u32, i: u32) -> f32 {
    return start + f32(bin) * bin_size + (f32(i) + 0.5) * bin_size / f32(grid);
}

struct Taps {
    lo: u32,
    hi: u32,
    w_lo: f32,
    w_hi: f32,
}

// torchvision's bilinear_interpolate along one axis: no weight outside
// [-1, extent], clamped to the edge cells inside it.
fn taps(v: f32, extent: u32) -> Taps {
    if !finite(v) || v < -1.0 || v > f32(extent) {
        return Taps(0u, 0u, 0.0, 0.0);
    }
    var c = max(v, 0.0);
    var lo = min(u32(c), extent - 1u);
    var hi = lo + 1u;
    if lo >= extent - 1u {
        hi = lo;
        c = f32(lo);
    }
    let l = c - f32(lo);
    return Taps(lo, hi, 1.0 - l, l);
}

fn weight_at(t: Taps, cell: u32) -> f32 {
    return select(0.0, t.w_lo, t.lo == cell) + select(0.0, t.w_hi, t.hi == cell);
}

fn store(base: u32, first: u32, stride: u32, v: vec4<f32>) {
    for (var k = 0u; k < 4u; k++) {
        if first + k < p.channels {
            dst[base + (first + k) * stride] = v[k];
        }
    }
}

// vec4s per pixel (or bin) in the channels-last layout.
fn quads_padded() -> u32 {
    return padded_channels() / 4u;
}

const NO_COLUMN: u32 = 0xffffffffu;

// 4 channels of one feature column on the two rows of a sample row's taps.
struct Column {
    x: u32,
    top: vec4<f32>,
    bottom: vec4<f32>,
}

// The columns of the last sample's left and right taps.
struct Window {
    lo: Column,
    hi: Column,
}

// The two feature rows (as channels-last vec4 indices of their first pixel
// and this invocation's quad) and weights of one sample row.
struct Rows {
    top: u32,
    bottom: u32,
    w_top: f32,
    w_bottom: f32,
}

fn column(rows: Rows, x: u32) -> Column {
    let at = x * quads_padded();
    return Column(x, last[rows.top + at], last[rows.bottom + at]);
}

// Moves the window onto the columns of taps `t`, loading only new columns.
fn slide(w: ptr<function, Window>, rows: Rows, t: Taps) {
    if (*w).lo.x != t.lo {
        if (*w).hi.x == t.lo {
            (*w).lo = (*w).hi;
        } else {
            (*w).lo = column(rows, t.lo);
        }
    }
    if (*w).hi.x != t.hi {
        if (*w).lo.x == t.hi {
            (*w).hi = (*w).lo;
        } else {
            (*w).hi = column(rows, t.hi);
        }
    }
}

// The sum over one sample row of bin `bx`'s samples, each weighted as
// torchvision's bilinear_interpolate weights its 4 taps.
fn bin_row(q: Roi, bx: u32, rows: Rows, w: ptr<function, Window>) -> vec4<f32> {
    var sum = vec4<f32>(0.0);
    for (var ix = 0u; ix < q.grid_w; ix++) {
        let tx = taps(sample_at(q.start_x, q.bin_w, q.grid_w, bx, ix), p.width);
        slide(w, rows, tx);
        sum += rows.w_top * tx.w_lo * (*w).lo.top + rows.w_top * tx.w_hi * (*w).hi.top
            + rows.w_bottom * tx.w_lo * (*w).lo.bottom + rows.w_bottom * tx.w_hi * (*w).hi.bottom;
    }
    return sum;
}

// Bins past pooled_w (the last group of a row) are pooled but not stored.
// Rows of a multiple of 4 bins are stored a vec4 per channel.
fn store_bins(r: u32, by: u32, bx: u32, c: u32, v: vec4<f32>) {
    if c >= p.channels {
        return;
    }
    let at = ((r * p.channels + c) * p.pooled_h + by) * p.pooled_w + bx;
    if p.pooled_w % 4u == 0u {
        dst4[at / 4u] = v;
    } else {
        for (var j = 0u; j < 4u && bx + j < p.pooled_w; j++) {
            dst4[(at + j) / 4u][(at + j) % 4u] = v[j];
        }
    }
}

// One invocation per 4 bins of a bin row and 4 channels; the quads of one
// group of bins are adjacent invocations, so a subgroup mostly shares the
// RoI and walks the same columns.
@compute @workgroup_size(256)
fn forward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    let quads = (p.channels + 3u) / 4u;
    let bin_groups = (p.pooled_w + 3u) / 4u;
    if i >= p.rois * p.pooled_h * bin_groups * quads {
        return;
    }
    let quad = i % quads;
    let bx = (i / quads) % bin_groups * 4u;
    let by = (i / (quads * bin_groups)) % p.pooled_h;
    let r = i / (quads * bin_groups * p.pooled_h);
    let q = roi(r);
    var b0 = vec4<f32>(0.0);
    var b1 = vec4<f32>(0.0);
    var b2 = vec4<f32>(0.0);
    var b3 = vec4<f32>(0.0);
    if q.valid {
        let image = q.image * p.height;
        let row = p.width * quads_padded();
        let none = Column(NO_COLUMN, vec4<f32>(0.0), vec4<f32>(0.0));
        for (var iy = 0u; iy < q.grid_h; iy++) {
            let ty = taps(sample_at(q.start_y, q.bin_h, q.grid_h, by, iy), p.height);
            let rows = Rows((image + ty.lo) * row + quad, (image + ty.hi) * row + quad, ty.w_lo, ty.w_hi);
            var w = Window(none, none);
            b0 += bin_row(q, bx, rows, &w);
            b1 += bin_row(q, bx + 1u, rows, &w);
            b2 += bin_row(q, bx + 2u, rows, &w);
            b3 += bin_row(q, bx + 3u, rows, &w);
        }
    }
    // Channel k of the quad is component k of each bin's sum. Written out, not
    // as a loop over k: lavapipe dropped such a loop's later stores in
    // subgroups whose invocations had diverged in the sampling loops.
    let sums = transpose(mat4x4<f32>(b0, b1, b2, b3)) * (1.0 / q.count);
    store_bins(r, by, bx, quad * 4u, sums[0]);
    store_bins(r, by, bx, quad * 4u + 1u, sums[1]);
    store_bins(r, by, bx, quad * 4u + 2u, sums[2]);
    store_bins(r, by, bx, quad * 4u + 3u, sums[3]);
}

// The samples (bin * grid + i, over all bins of one axis) that can reach
// `cell`: those at positions within [cell - 1, cell + 1] (floor and ceil
// include the boundary samples against rounding, which matters where a sample
// at exactly -1 or `extent` clamps to the edge cell with full weight);
// everything when the step is zero or not finite.
fn reach(cell: u32, start: f32, bin_size: f32, grid: u32, pooled: u32) -> vec2<u32> {
    let total = pooled * grid;
    let step = bin_size / f32(grid);
    if total == 0u || !(abs(step) > 0.0) || !finite(step) {
        return vec2<u32>(0u, total);
    }
    let a = (f32(cell) - 1.0 - start) / step - 0.5;
    let b = (f32(cell) + 1.0 - start) / step - 0.5;
    let lo = clamp(floor(min(a, b)), 0.0, f32(total));
    let hi = clamp(ceil(max(a, b)) + 1.0, 0.0, f32(total));
    return vec2<u32>(min(u32(lo), total), min(u32(hi), total));
}

// A superset of the cells an axis' samples reach: one more on each side
// against rounding, every cell when the positions are not finite.
fn cells(start: f32, bin_size: f32, grid: u32, pooled: u32, extent: u32) -> vec2<u32> {
    let a = sample_at(start, bin_size, grid, 0u, 0u);
    let b = sample_at(start, bin_size, grid, pooled - 1u, grid - 1u);
    if !finite(a) || !finite(b) {
        return vec2<u32>(0u, extent - 1u);
    }
    let lo = floor(min(a, b)) - 1.0;
    let hi = floor(max(a, b)) + 2.0;
    if hi < 0.0 || lo > f32(extent - 1u) {
        return vec2<u32>(1u, 0u);
    }
    return vec2<u32>(min(u32(max(lo, 0.0)), extent - 1u), min(u32(min(hi, f32(extent - 1u))), extent - 1u));
}

// Pass 1 of the backward: one invocation per RoI, so that the gather only
// evaluates the geometry of the RoIs that reach its pixel, then one per image,
// so that it only walks the span of RoIs that holds the image's (a batch's
// RoIs come grouped by image).
@compute @workgroup_size(256)
fn footprint(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let r = linear_id(gid, groups);
    if r >= p.rois + p.batch {
        return;
    }
    if r >= p.rois {
        var span = vec2<u32>(p.rois, 0u);
        for (var k = 0u; k < p.rois; k++) {
            let q = roi(k);
            if q.valid && q.image == r - p.rois {
                span = vec2<u32>(min(span.x, k), k + 1u);
            }
        }
        footprints[r] = vec4<u32>(span, 0u, 0u);
        return;
    }
    let q = roi(r);
    if !q.valid || q.grid_h == 0u || q.grid_w == 0u {
        footprints[r] = vec4<u32>(1u, 0u, 1u, 0u);
        return;
    }
    let y = cells(q.start_y, q.bin_h, q.grid_h, p.pooled_h, p.height);
    let x = cells(q.start_x, q.bin_w, q.grid_w, p.pooled_w, p.width);
    footprints[r] = vec4<u32>(y, x);
}

// Pass 2 of the backward: one invocation per table entry (RoI, bin, cell) of
// wy, then of wx, summing what the bin's samples give the cell, in the
// forward's order of operations.
@compute @workgroup_size(256)
fn axis_weights(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    let rows = p.rois * p.pooled_h * p.height;
    if i >= rows + p.rois * p.pooled_w * p.width {
        return;
    }
    var j = i;
    var pooled = p.pooled_h;
    var extent = p.height;
    if i >= rows {
        j = i - rows;
        pooled = p.pooled_w;
        extent = p.width;
    }
    let cell = j % extent;
    let bin = (j / extent) % pooled;
    let q = roi(j / (extent * pooled));
    var start = q.start_y;
    var bin_size = q.bin_h;
    var grid = q.grid_h;
    if i >= rows {
        start = q.start_x;
        bin_size = q.bin_w;
        grid = q.grid_w;
    }
    var w = 0.0;
    if q.valid {
        for (var k = 0u; k < grid; k++) {
            w += weight_at(taps(sample_at(start, bin_size, grid, bin, k), extent), cell);
        }
    }
    weights[i] = w;
}

// The bins of one axis whose samples can reach `cell`.
fn bins_reaching(cell: u32, start: f32, bin_size: f32, grid: u32, pooled: u32) -> vec2<u32> {
    let samples = reach(cell, start, bin_size, grid, pooled);
    if samples.x >= samples.y {
        return vec2<u32>(0u, 0u);
    }
    return vec2<u32>(samples.x / grid, (samples.y - 1u) / grid + 1u);
}

fn padded_channels() -> u32 {
    return (p.channels + 7u) / 8u * 8u;
}

// [outer, channels, plane] to [outer, plane, padded channels]: the features
// before the forward (outer = N, plane = H * W), pass 3 of the backward the
// output gradient (outer = rois, plane = bins). One invocation per vec4.
@compute @workgroup_size(256)
fn channels_last(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    let qp = quads_padded();
    if i >= p.outer * p.plane * qp {
        return;
    }
    let c = (i % qp) * 4u;
    let s = (i / qp) % p.plane;
    let base = i / (qp * p.plane) * p.channels;
    var v = vec4<f32>(0.0);
    for (var k = 0u; k < 4u; k++) {
        if c + k < p.channels {
            v[k] = src[(base + c + k) * p.plane + s];
        }
    }
    last[i] = v;
}

// Pass 4 of the backward, the gather. One invocation per feature pixel and 8
// channels, which share the RoI geometry and the table entries.
@compute @workgroup_size(256)
fn backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear_id(gid, groups);
    let octs = padded_channels() / 8u;
    if i >= p.batch * octs * p.height * p.width {
        return;
    }
    let cx = i % p.width;
    let cy = (i / p.width) % p.height;
    let oct = (i / (p.width * p.height)) % octs;
    let image = i / (p.width * p.height * octs);
    let wx_base = p.rois * p.pooled_h * p.height;
    var acc0 = vec4<f32>(0.0);
    var acc1 = vec4<f32>(0.0);
    let span = footprints[p.rois + image];
    for (var r = span.x; r < span.y; r++) {
        let f = footprints[r];
        if cy < f.x || cy > f.y || cx < f.z || cx > f.w {
            continue;
        }
        let q = roi(r);
        if q.image != image {
            continue;
        }
        let by_range = bins_reaching(cy, q.start_y, q.bin_h, q.grid_h, p.pooled_h);
        let bx_range = bins_reaching(cx, q.start_x, q.bin_w, q.grid_w, p.pooled_w);
        var sum0 = vec4<f32>(0.0);
        var sum1 = vec4<f32>(0.0);
        for (var by = by_range.x; by < by_range.y; by++) {
            let wy = weights[(r * p.pooled_h + by) * p.height + cy];
            if wy == 0.0 {
                continue;
            }
            let row = ((r * p.pooled_h + by) * p.pooled_w) * octs + oct;
            for (var bx = bx_range.x; bx < bx_range.y; bx++) {
                let w = wy * weights[wx_base + (r * p.pooled_w + bx) * p.width + cx];
                let o = (row + bx * octs) * 2u;
                sum0 += w * last[o];
                sum1 += w * last[o + 1u];
            }
        }
        acc0 += sum0 / q.count;
        acc1 += sum1 / q.count;
    }
    let pixels = p.height * p.width;
    let base = image * p.channels * pixels + cy * p.width + cx;
    store(base, oct * 8u, pixels, acc0);
    store(base, oct * 8u + 4u, pixels, acc1);
}
