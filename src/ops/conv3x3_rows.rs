//! 3x3, stride-1, padding-1 convolutions on the row-segment kernels of
//! `conv3x3_rows.wgsl` (8-lane subgroups): forward, input gradient and weight
//! gradient.

use crate::error::Result;
use crate::ops::conv2d::{split_len, sum_splits, ConvGeometry, ConvSpec, Side};
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    src_channels: u32,
    dst_channels: u32,
    height: u32,
    width: u32,
    batch: u32,
    blocks: u32,
    has_bias: u32,
    pack_mode: u32,
    block_cols: u32,
    split_len: u32,
}

/// Output pixels per lane along a row, of `forward` and `forward_wide`.
const PIX: usize = 8;
/// Output channels per lane of `forward` and `weight_grad`.
const COLS: usize = 16;
/// The same of `forward_wide`, for more than `COLS` output channels.
const WIDE_COLS: usize = 32;
/// Output pixels per lane of `weight_grad`.
const WEIGHT_GRAD_PIX: usize = 4;
const WORKGROUP: usize = 64;

/// Whether the geometry is one this kernel runs (both of its sides are).
pub(crate) fn applies(g: &ConvGeometry) -> bool {
    (g.kh, g.kw) == (3, 3) && g.spec == ConvSpec::new(1, 1)
}

/// dst = the `side` of the 3x3 convolution `g` applied to src.
pub(crate) fn gather(
    src: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    g: &ConvGeometry,
    side: Side,
) -> Result<Tensor> {
    let op = "conv2d";
    let gpu = src.gpu();
    let (src_channels, dst_channels) = match side {
        Side::Forward => (g.c, g.k),
        Side::InputGrad => (g.k, g.c),
    };
    let (entry, cols) = match dst_channels > COLS {
        false => ("forward", COLS),
        true => ("forward_wide", WIDE_COLS),
    };
    let blocks = g.w.div_ceil(PIX);
    let params = Params {
        src_channels: dim(op, src_channels)?,
        dst_channels: dim(op, dst_channels)?,
        height: dim(op, g.h)?,
        width: dim(op, g.w)?,
        batch: dim(op, g.n)?,
        blocks: dim(op, blocks)?,
        has_bias: bias.is_some() as u32,
        pack_mode: (side == Side::InputGrad) as u32,
        block_cols: dim(op, cols)?,
        split_len: 0,
    };
    let col_blocks = dst_channels.div_ceil(cols);
    // each (block, channel, kernel row): 3 taps x `cols`, rounded up to 8 vec4
    let packed_len = col_blocks * src_channels * 3 * (3 * cols).next_multiple_of(32);
    let packed = Tensor::empty(gpu, op, &[packed_len], DType::F32)?;
    let t = [weight, weight, weight, &packed];
    launch(
        gpu,
        &shaders::CONV3X3_ROWS,
        "pack",
        &params,
        &t,
        per_element(gpu, packed_len)?,
    )?;
    let out = Tensor::empty(gpu, op, &[g.n, dst_channels, g.h, g.w], DType::F32)?;
    let lanes = g.n * g.h * blocks;
    let groups = gpu.grid(lanes.div_ceil(WORKGROUP) as u64, dim(op, col_blocks)?)?;
    let bias = bias.unwrap_or(&packed);
    launch(
        gpu,
        &shaders::CONV3X3_ROWS,
        entry,
        &params,
        &[src, &packed, bias, &out],
        groups,
    )?;
    Ok(out)
}

/// dW [k, c, 3, 3] = sum over output pixels of dY x the input at each tap.
pub(crate) fn weight_grad(x: &Tensor, grad_out: &Tensor, g: &ConvGeometry) -> Result<Tensor> {
    let op = "conv2d_weight_grad";
    let gpu = x.gpu();
    let blocks_per_row = g.w.div_ceil(WEIGHT_GRAD_PIX);
    let blocks = g.n * g.h * blocks_per_row;
    let col_blocks = g.k.div_ceil(COLS);
    let split_len = split_len(g.c * col_blocks, blocks, 64, 1);
    let splits = blocks.div_ceil(split_len);
    let params = Params {
        src_channels: dim(op, g.c)?,
        dst_channels: dim(op, g.k)?,
        height: dim(op, g.h)?,
        width: dim(op, g.w)?,
        batch: dim(op, g.n)?,
        blocks: dim(op, blocks_per_row)?,
        split_len: dim(op, split_len)?,
        ..Params::default()
    };
    let padded = g.n * g.h * g.w * col_blocks * COLS;
    let channels_last = Tensor::empty(gpu, op, &[padded], DType::F32)?;
    launch(
        gpu,
        &shaders::CONV3X3_ROWS,
        "channels_last",
        &params,
        &[grad_out, grad_out, grad_out, &channels_last],
        per_element(gpu, padded)?,
    )?;
    let partial = Tensor::empty(gpu, op, &[splits, g.k, g.c * 9], DType::F32)?;
    let groups = [
        dim(op, g.c.div_ceil(WORKGROUP))?,
        dim(op, col_blocks)?,
        dim(op, splits)?,
    ];
    launch(
        gpu,
        &shaders::CONV3X3_ROWS,
        "weight_grad",
        &params,
        &[x, x, x, &partial, &channels_last],
        groups,
    )?;
    sum_splits(&partial, g)
}
