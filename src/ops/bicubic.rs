//! Bicubic resize of NCHW tensors to any size, torch's
//! `interpolate(mode="bicubic", align_corners=False)`; forward only (inference).

use crate::error::{shape_err, Result};
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    planes: u32,
    in_h: u32,
    in_w: u32,
    out_h: u32,
    out_w: u32,
    scale_y: f32,
    scale_x: f32,
}

/// Bicubic resize to `size` = (h, w).
pub fn bicubic(x: &Tensor, size: [usize; 2]) -> Result<Tensor> {
    let op = "bicubic";
    x.expect_dtype(op, DType::F32)?;
    let [n, c, h, w] = x.dims4(op)?;
    if size.contains(&0) {
        return shape_err(
            op,
            format!("output size {size:?} for input {:?}", x.shape()),
        );
    }
    let p = Params {
        planes: dim(op, n * c)?,
        in_h: dim(op, h)?,
        in_w: dim(op, w)?,
        out_h: dim(op, size[0])?,
        out_w: dim(op, size[1])?,
        scale_y: h as f32 / size[0] as f32,
        scale_x: w as f32 / size[1] as f32,
    };
    let out = Tensor::empty(x.gpu(), op, &[n, c, size[0], size[1]], DType::F32)?;
    let count = out.numel();
    launch(
        x.gpu(),
        &shaders::BICUBIC,
        "bicubic",
        &p,
        &[x, &out],
        per_element(x.gpu(), count)?,
    )?;
    Ok(out)
}
