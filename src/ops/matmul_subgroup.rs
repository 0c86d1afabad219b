//! Matrix multiply on the register-blocked subgroup kernel of
//! `matmul_subgroup.wgsl` (8-lane subgroups): operands packed to its layout
//! where they are not in it already.

use crate::error::Result;
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    m: u32,
    n: u32,
    depth: u32,
    stride: u32,
    has_bias: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct PackParams {
    rows: u32,
    cols: u32,
    dst_rows: u32,
    dst_cols: u32,
    transposed: u32,
}

/// K is consumed 32 deep (8 lanes x vec4); a lane's columns come 8 at a time.
const DEPTH: usize = 32;
const LANE_COLS: usize = 8;
/// Rows and columns of one workgroup's output tile.
const TILE_ROWS: usize = 64;
const TILE_COLS: usize = 64;

/// op(x), of `rows` x `cols`, row-major in a [dst_rows, dst_cols] matrix
/// zero padded beyond them (x itself where that is already its layout).
fn packed(
    x: &Tensor,
    transposed: bool,
    [rows, cols]: [usize; 2],
    [dst_rows, dst_cols]: [usize; 2],
) -> Result<Tensor> {
    if !transposed && [rows, cols] == [dst_rows, dst_cols] {
        return Ok(x.clone());
    }
    let op = "matmul";
    let gpu = x.gpu();
    let out = Tensor::empty(gpu, op, &[dst_rows, dst_cols], DType::F32)?;
    let params = PackParams {
        rows: dim(op, rows)?,
        cols: dim(op, cols)?,
        dst_rows: dim(op, dst_rows)?,
        dst_cols: dim(op, dst_cols)?,
        transposed: transposed as u32,
    };
    launch(
        gpu,
        &shaders::MATMUL_SUBGROUP,
        "pack",
        &params,
        &[x, x, x, &out],
        per_element(gpu, dst_rows * dst_cols)?,
    )?;
    Ok(out)
}

/// op(a) op(b) + bias for op(a) of [m, k] and op(b) of [k, n] (shapes checked
/// by the caller).
pub(crate) fn matmul(
    a: &Tensor,
    b: &Tensor,
    [transpose_a, transpose_b]: [bool; 2],
    [m, k, n]: [usize; 3],
    bias: Option<&Tensor>,
) -> Result<Tensor> {
    let op = "matmul";
    let gpu = a.gpu();
    let depth = k.next_multiple_of(DEPTH);
    let stride = n.next_multiple_of(LANE_COLS);
    let a = packed(a, transpose_a, [m, k], [m, depth])?;
    let b = packed(b, transpose_b, [k, n], [depth, stride])?;
    gpu.count_flops(2 * (m * n * k) as u64);
    let out = Tensor::empty(gpu, op, &[m, n], DType::F32)?;
    let params = Params {
        m: dim(op, m)?,
        n: dim(op, n)?,
        depth: dim(op, depth)?,
        stride: dim(op, stride)?,
        has_bias: bias.is_some() as u32,
    };
    let tiles = m.div_ceil(TILE_ROWS) * stride.div_ceil(TILE_COLS);
    launch(
        gpu,
        &shaders::MATMUL_SUBGROUP,
        "matmul",
        &params,
        &[&a, &b, bias.unwrap_or(&b), &out],
        gpu.grid(tiles as u64, 1)?,
    )?;
    Ok(out)
}
