//! The 8-lane-subgroup convolution GEMMs of `conv2d_subgroup.wgsl` (lavapipe).
//!
//! Taps are listed in a table per (geometry, phase), cached on the device. The
//! forward pass and the weight gradient use one phase, with the source at
//! stride x output position + tap offset. The input gradient of a stride-s
//! convolution gathers, for input pixel i, the taps t with
//! (i + pad - t * dilation) divisible by s; grouping input pixels by i mod s
//! (the phase) fixes that set, and within a phase the source is
//! i div s + (phase + pad - t * dilation) / s: a stride-1 correlation. So it runs
//! as s_y * s_x dispatches with no wasted taps.

use crate::error::Result;
use crate::ops::conv2d::{split_len, sum_splits, ConvGeometry, Side};
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Default, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    src_h: u32,
    src_w: u32,
    src_image: u32,
    dst_channels: u32,
    dst_h: u32,
    dst_w: u32,
    batch: u32,
    grid_h: u32,
    grid_w: u32,
    phase_y: u32,
    phase_x: u32,
    step_y: u32,
    step_x: u32,
    mul_y: u32,
    mul_x: u32,
    rows: u32,
    cols4: u32,
    has_bias: u32,
    split_len: u32,
    real_rows: u32,
    taps: u32,
    weight_channels: u32,
    pack_mode: u32,
}

/// Pixels and columns one lane accumulates.
const PIX: usize = 4;
const COLS: usize = 16;
const WORKGROUP: usize = 64;
const LANES: usize = 8;
/// A table row no pixel reaches.
const NOWHERE: [i32; 4] = [i32::MIN / 4, 0, 0, -1];

/// One phase of a gather: the destination sub-grid and its taps.
struct Phase {
    phase: [usize; 2],
    step: [usize; 2],
    grid: [usize; 2],
    mul: [usize; 2],
    /// (dy, dx, offset, weight row)
    taps: Vec<[i32; 4]>,
}

/// Taps of the forward pass: source = stride * output + tap * dilation - pad.
fn forward_phase(g: &ConvGeometry) -> Phase {
    let s = g.spec;
    let mut taps = Vec::with_capacity(g.c * g.kh * g.kw);
    for c in 0..g.c {
        for ty in 0..g.kh {
            for tx in 0..g.kw {
                let dy = (ty * s.dilation[0]) as i32 - s.padding[0] as i32;
                let dx = (tx * s.dilation[1]) as i32 - s.padding[1] as i32;
                let offset = (c * g.h * g.w) as i32 + dy * g.w as i32 + dx;
                taps.push([dy, dx, offset, ((c * g.kh + ty) * g.kw + tx) as i32]);
            }
        }
    }
    Phase {
        phase: [0, 0],
        step: [1, 1],
        grid: [g.oh, g.ow],
        mul: s.stride,
        taps,
    }
}

/// The input-gradient phases (see the module comment).
fn input_grad_phases(g: &ConvGeometry) -> Vec<Phase> {
    let s = g.spec;
    // taps of one axis that reach phase f, with their source offsets
    let axis = |f: usize, a: usize, k: usize| -> Vec<(usize, i32)> {
        (0..k)
            .filter_map(|t| {
                let num = (f + s.padding[a]) as i32 - (t * s.dilation[a]) as i32;
                let st = s.stride[a] as i32;
                (num.rem_euclid(st) == 0).then_some((t, num.div_euclid(st)))
            })
            .collect()
    };
    let mut phases = Vec::new();
    for fy in 0..s.stride[0].min(g.h) {
        for fx in 0..s.stride[1].min(g.w) {
            let (ys, xs) = (axis(fy, 0, g.kh), axis(fx, 1, g.kw));
            let mut taps = Vec::new();
            for k in 0..g.k {
                for &(ty, dy) in &ys {
                    for &(tx, dx) in &xs {
                        let offset = (k * g.oh * g.ow) as i32 + dy * g.ow as i32 + dx;
                        taps.push([dy, dx, offset, ((k * g.kh + ty) * g.kw + tx) as i32]);
                    }
                }
            }
            let grid = [
                (g.h - fy).div_ceil(s.stride[0]),
                (g.w - fx).div_ceil(s.stride[1]),
            ];
            phases.push(Phase {
                phase: [fy, fx],
                step: s.stride,
                grid,
                mul: [1, 1],
                taps,
            });
        }
    }
    phases
}

/// The phase's tap table, padded to whole subgroups, cached by geometry.
fn table(src: &Tensor, g: &ConvGeometry, side: Side, phase: &Phase) -> Result<(Tensor, usize)> {
    let rows = phase.taps.len().next_multiple_of(LANES).max(LANES);
    // the taps do not depend on the batch size
    let key = format!(
        "conv2d taps {side:?} {:?} {:?}",
        ConvGeometry { n: 0, ..*g },
        phase.phase
    );
    let t = Tensor::constant_i32(src.gpu(), key, &[rows, 4], || {
        let mut v: Vec<i32> = phase.taps.iter().flatten().copied().collect();
        v.extend(std::iter::repeat_n(NOWHERE, rows - phase.taps.len()).flatten());
        v
    })?;
    Ok((t, rows))
}

fn base_params(
    op: &'static str,
    src: &Tensor,
    g: &ConvGeometry,
    side: Side,
    phase: &Phase,
) -> Result<Params> {
    let [n, cs, sh, sw] = src.dims4(op)?;
    let (dst_channels, dst) = match side {
        Side::Forward => (g.k, [g.oh, g.ow]),
        Side::InputGrad => (g.c, [g.h, g.w]),
    };
    Ok(Params {
        src_h: dim(op, sh)?,
        src_w: dim(op, sw)?,
        src_image: dim(op, cs * sh * sw)?,
        dst_channels: dim(op, dst_channels)?,
        dst_h: dim(op, dst[0])?,
        dst_w: dim(op, dst[1])?,
        batch: dim(op, n)?,
        grid_h: dim(op, phase.grid[0])?,
        grid_w: dim(op, phase.grid[1])?,
        phase_y: dim(op, phase.phase[0])?,
        phase_x: dim(op, phase.phase[1])?,
        step_y: dim(op, phase.step[0])?,
        step_x: dim(op, phase.step[1])?,
        mul_y: dim(op, phase.mul[0])?,
        mul_x: dim(op, phase.mul[1])?,
        taps: dim(op, g.kh * g.kw)?,
        weight_channels: dim(op, g.c)?,
        pack_mode: (side == Side::InputGrad) as u32,
        real_rows: dim(op, phase.taps.len())?,
        ..Params::default()
    })
}

/// dst[n, col, pixel] = sum over taps of src * weight, for one side of the geometry.
pub(crate) fn gather(
    src: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    g: &ConvGeometry,
    side: Side,
    out_shape: [usize; 4],
) -> Result<Tensor> {
    let op = "conv2d";
    let gpu = src.gpu();
    let out = Tensor::empty(gpu, op, &out_shape, DType::F32)?;
    let phases = match side {
        Side::Forward => vec![forward_phase(g)],
        Side::InputGrad => input_grad_phases(g),
    };
    let width = out_shape[1];
    let cols = width.next_multiple_of(COLS);
    for phase in &phases {
        let (taps, rows) = table(src, g, side, phase)?;
        let params = Params {
            rows: dim(op, rows)?,
            cols4: dim(op, cols / 4)?,
            has_bias: bias.is_some() as u32,
            ..base_params(op, src, g, side, phase)?
        };
        let packed = Tensor::empty(gpu, op, &[rows, cols], DType::F32)?;
        launch(
            gpu,
            &shaders::CONV2D_SUBGROUP,
            "pack",
            &params,
            &[weight, weight, &taps, weight, &packed],
            per_element(gpu, rows * cols)?,
        )?;
        let pixels = out_shape[0] * phase.grid[0] * phase.grid[1];
        if pixels == 0 {
            continue;
        }
        let groups = gpu.grid(
            pixels.div_ceil(PIX * WORKGROUP) as u64,
            dim(op, cols / COLS)?,
        )?;
        let bias = bias.unwrap_or(&packed);
        launch(
            gpu,
            &shaders::CONV2D_SUBGROUP,
            "gemm",
            &params,
            &[src, &packed, &taps, bias, &out],
            groups,
        )?;
    }
    Ok(out)
}

/// dW [k, c, kh, kw] = sum over output pixels of dY x the input at each tap.
pub(crate) fn weight_grad(x: &Tensor, grad_out: &Tensor, g: &ConvGeometry) -> Result<Tensor> {
    let op = "conv2d_weight_grad";
    let gpu = x.gpu();
    let phase = forward_phase(g);
    let (taps, rows) = table(x, g, Side::Forward, &phase)?;
    let pixels = g.n * g.oh * g.ow;
    let row_groups = rows.div_ceil(PIX * WORKGROUP);
    let k_blocks = g.k.div_ceil(COLS);
    // enough busy lanes for the device; splits long enough to amortise the partial sums
    let lanes = g.c * g.kh * g.kw * k_blocks / PIX;
    let split_len = split_len(lanes, pixels, 512, LANES);
    let splits = pixels.div_ceil(split_len);
    let params = Params {
        rows: dim(op, rows)?,
        split_len: dim(op, split_len)?,
        ..base_params(op, x, g, Side::Forward, &phase)?
    };
    let partial = Tensor::empty(gpu, op, &[splits, g.k, phase.taps.len()], DType::F32)?;
    let groups = [dim(op, row_groups)?, dim(op, k_blocks)?, dim(op, splits)?];
    launch(
        gpu,
        &shaders::CONV2D_SUBGROUP,
        "weight_grad",
        &params,
        &[x, x, &taps, x, &partial, grad_out],
        groups,
    )?;
    sum_splits(&partial, g)
}
