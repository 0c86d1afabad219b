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
    let (entry, count) = if widens_safely(w, size[1]) {
        // one invocation per 8 adjacent outputs of a row (OUTPUTS in the shader)
        ("bicubic_up", n * c * size[0] * size[1].div_ceil(8))
    } else {
        ("bicubic", out.numel())
    };
    launch(
        x.gpu(),
        &shaders::BICUBIC,
        entry,
        &p,
        &[x, &out],
        per_element(x.gpu(), count)?,
    )?;
    Ok(out)
}

/// Whether consecutive outputs' taps start at most one column apart in the
/// kernel's f32 arithmetic, as `bicubic_up` needs. The source position
/// `(x + 0.5) * in / out - 0.5` is exact for equal widths; otherwise it errs
/// by up to about `in * 2^-23`, so two positions differ by at most
/// `in / out + in * 2^-22`, below 1 while `in * out < 2^22`.
fn widens_safely(input: usize, output: usize) -> bool {
    input == output || (output > input && input * output < 1 << 22)
}
