//! Channel concat and slice of [N, C, ...] tensors.

use crate::error::{shape_err, Result};
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    outer: u32,
    inner: u32,
    count: u32,
    src_channels: u32,
    src_offset: u32,
    dst_channels: u32,
    dst_offset: u32,
}

fn split_dims(op: &'static str, t: &Tensor) -> Result<(usize, usize, usize)> {
    t.expect_dtype(op, DType::F32)?;
    match t.shape() {
        [n, c, rest @ ..] => Ok((*n, *c, rest.iter().product())),
        s => shape_err(op, format!("needs at least 2 dims, got {s:?}")),
    }
}

/// Copies channels [src_offset, src_offset + count) of `src` to `dst` from `dst_offset` on.
pub fn copy_channels(
    src: &Tensor,
    src_offset: usize,
    dst: &Tensor,
    dst_offset: usize,
    count: usize,
) -> Result<()> {
    let op = "copy_channels";
    let (n, sc, inner) = split_dims(op, src)?;
    let (dn, dc, dinner) = split_dims(op, dst)?;
    if n != dn
        || inner != dinner
        || src_offset + count > sc
        || dst_offset + count > dc
        || count == 0
    {
        return shape_err(
            op,
            format!(
                "channels {src_offset}..{} of {:?} into {dst_offset}.. of {:?}",
                src_offset + count,
                src.shape(),
                dst.shape()
            ),
        );
    }
    let params = Params {
        outer: dim(op, n)?,
        inner: dim(op, inner)?,
        count: dim(op, count)?,
        src_channels: dim(op, sc)?,
        src_offset: dim(op, src_offset)?,
        dst_channels: dim(op, dc)?,
        dst_offset: dim(op, dst_offset)?,
    };
    launch(
        src.gpu(),
        &shaders::CHANNELS,
        op,
        &params,
        &[src, dst],
        per_element(src.gpu(), n * count * inner)?,
    )
}

/// Concatenates along the channel dim.
pub fn concat(parts: &[&Tensor]) -> Result<Tensor> {
    let first = parts.first().ok_or(crate::error::Error::Shape {
        op: "concat",
        msg: "no tensors given".into(),
    })?;
    let mut shape = first.shape().to_vec();
    for p in &parts[1..] {
        if p.shape().len() != shape.len()
            || p.shape()[0] != shape[0]
            || p.shape()[2..] != shape[2..]
        {
            return shape_err(
                "concat",
                format!("{:?} with {:?}", first.shape(), p.shape()),
            );
        }
    }
    shape[1] = parts.iter().map(|p| p.shape()[1]).sum();
    let out = Tensor::empty(first.gpu(), "concat", &shape, DType::F32)?;
    let mut offset = 0;
    for p in parts {
        copy_channels(p, 0, &out, offset, p.shape()[1])?;
        offset += p.shape()[1];
    }
    Ok(out)
}

/// Channels [start, start + count) as a new tensor.
pub fn slice(x: &Tensor, start: usize, count: usize) -> Result<Tensor> {
    let mut shape = x.shape().to_vec();
    if shape.len() < 2 {
        return shape_err("slice", format!("needs at least 2 dims, got {shape:?}"));
    }
    shape[1] = count;
    let out = Tensor::empty(x.gpu(), "slice", &shape, DType::F32)?;
    copy_channels(x, start, &out, 0, count)?;
    Ok(out)
}
