//! Channel softmax: each (n, c) map of an NCHW tensor becomes a distribution
//! over its H x W pixels (ROPE's heatmap prediction), and its gradient.

use crate::error::{shape_err, Result};
use crate::ops::{dim, launch};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    maps: u32,
    size: u32,
}

/// (maps, H, W) of the NCHW f32 tensor a per-map kernel reduces over.
pub(crate) fn map_dims(op: &'static str, x: &Tensor) -> Result<[u32; 3]> {
    x.expect_dtype(op, DType::F32)?;
    let [n, c, h, w] = x.dims4(op)?;
    if x.numel() == 0 {
        return shape_err(op, format!("empty maps {:?}", x.shape()));
    }
    Ok([dim(op, n * c)?, dim(op, h)?, dim(op, w)?])
}

/// The vec4 twin of a per-map entry point where the maps' `size` (elements)
/// is a multiple of 4, else the scalar one.
pub(crate) fn map_entry(size: u32, scalar: &'static str, vec4: &'static str) -> &'static str {
    match size % 4 {
        0 => vec4,
        _ => scalar,
    }
}

/// Grid of one workgroup per map.
pub(crate) fn per_map(x: &Tensor, maps: u32) -> Result<[u32; 3]> {
    x.gpu().grid(maps as u64, 1)
}

/// Softmax over the H x W pixels of every (n, c) map.
pub fn channel_softmax(x: &Tensor) -> Result<Tensor> {
    let op = "channel_softmax";
    let [maps, h, w] = map_dims(op, x)?;
    let out = Tensor::empty(x.gpu(), op, x.shape(), DType::F32)?;
    let params = Params { maps, size: h * w };
    launch(
        x.gpu(),
        &shaders::SOFTMAX,
        map_entry(params.size, "softmax", "softmax4"),
        &params,
        &[x, x, &out],
        per_map(x, maps)?,
    )?;
    Ok(out)
}

/// Gradient of `channel_softmax` from its output `probs` and the output gradient.
pub fn channel_softmax_backward(probs: &Tensor, grad: &Tensor) -> Result<Tensor> {
    let op = "channel_softmax_backward";
    let [maps, h, w] = map_dims(op, probs)?;
    if grad.shape() != probs.shape() {
        return shape_err(
            op,
            format!("gradient {:?} for output {:?}", grad.shape(), probs.shape()),
        );
    }
    grad.expect_dtype(op, DType::F32)?;
    let out = Tensor::empty(probs.gpu(), op, probs.shape(), DType::F32)?;
    let params = Params { maps, size: h * w };
    launch(
        probs.gpu(),
        &shaders::SOFTMAX,
        map_entry(params.size, "softmax_backward", "softmax_backward4"),
        &params,
        &[probs, grad, &out],
        per_map(probs, maps)?,
    )?;
    Ok(out)
}
