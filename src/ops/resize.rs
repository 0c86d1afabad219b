//! Nearest integer up-sampling and bilinear resize (align_corners = false), with
//! their gradients, on NCHW tensors. Where the widths are multiples of 4, the
//! kernels work on 4 adjacent columns per invocation; bilinear doubling has
//! kernels of its own.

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
    factor: u32,
    scale_y: f32,
    scale_x: f32,
}

fn params(
    op: &'static str,
    n: usize,
    c: usize,
    input: [usize; 2],
    output: [usize; 2],
    factor: usize,
) -> Result<Params> {
    Ok(Params {
        planes: dim(op, n * c)?,
        in_h: dim(op, input[0])?,
        in_w: dim(op, input[1])?,
        out_h: dim(op, output[0])?,
        out_w: dim(op, output[1])?,
        factor: dim(op, factor)?,
        scale_y: input[0] as f32 / output[0] as f32,
        scale_x: input[1] as f32 / output[1] as f32,
    })
}

/// Whether `small` -> `large` is a doubling the doubling kernels take.
fn doubles(small: [usize; 2], large: [usize; 2]) -> bool {
    large == [2 * small[0], 2 * small[1]] && small[1].is_multiple_of(4)
}

/// Runs `entry` with one invocation per output element, or per `per`
/// output elements.
fn run(
    entry: &'static str,
    x: &Tensor,
    p: Params,
    out_shape: [usize; 4],
    per: usize,
) -> Result<Tensor> {
    x.expect_dtype(entry, DType::F32)?;
    let out = Tensor::empty(x.gpu(), entry, &out_shape, DType::F32)?;
    let count = out.numel() / per;
    launch(
        x.gpu(),
        &shaders::RESIZE,
        entry,
        &p,
        &[x, &out],
        per_element(x.gpu(), count)?,
    )?;
    Ok(out)
}

/// Nearest up-sampling by an integer factor.
pub fn upsample_nearest(x: &Tensor, factor: usize) -> Result<Tensor> {
    let op = "upsample_nearest";
    let [n, c, h, w] = x.dims4(op)?;
    if factor == 0 {
        return shape_err(op, "factor must be positive");
    }
    let p = params(op, n, c, [h, w], [h * factor, w * factor], factor)?;
    let (entry, per) =
        if (w * factor).is_multiple_of(4) && (factor == 2 || factor.is_multiple_of(4)) {
            ("nearest4", 4 * factor)
        } else {
            ("nearest", 1)
        };
    run(entry, x, p, [n, c, h * factor, w * factor], per)
}

/// Gradient of `upsample_nearest`: sums each factor x factor block.
pub fn upsample_nearest_backward(grad: &Tensor, factor: usize) -> Result<Tensor> {
    let op = "upsample_nearest_backward";
    let [n, c, oh, ow] = grad.dims4(op)?;
    if factor == 0 || oh % factor != 0 || ow % factor != 0 {
        return shape_err(
            op,
            format!("gradient {:?} is not a x{factor} up-sampling", grad.shape()),
        );
    }
    let (h, w) = (oh / factor, ow / factor);
    let (entry, per) = if w.is_multiple_of(4) {
        ("nearest_backward4", 4)
    } else {
        ("nearest_backward", 1)
    };
    run(
        entry,
        grad,
        params(op, n, c, [h, w], [oh, ow], factor)?,
        [n, c, h, w],
        per,
    )
}

/// Bilinear resize to `size` = (h, w), align_corners = false.
pub fn bilinear(x: &Tensor, size: [usize; 2]) -> Result<Tensor> {
    let op = "bilinear";
    let [n, c, h, w] = x.dims4(op)?;
    if size.contains(&0) {
        return shape_err(op, format!("output size {size:?}"));
    }
    let (entry, per) = if doubles([h, w], size) {
        ("bilinear_double", 16)
    } else {
        ("bilinear", 1)
    };
    run(
        entry,
        x,
        params(op, n, c, [h, w], size, 1)?,
        [n, c, size[0], size[1]],
        per,
    )
}

/// Gradient of `bilinear` back to an input of spatial size `input`.
pub fn bilinear_backward(grad: &Tensor, input: [usize; 2]) -> Result<Tensor> {
    let op = "bilinear_backward";
    let [n, c, oh, ow] = grad.dims4(op)?;
    if input.contains(&0) {
        return shape_err(op, format!("input size {input:?}"));
    }
    let (entry, per) = if doubles(input, [oh, ow]) {
        ("bilinear_double_backward", 4)
    } else {
        ("bilinear_backward", 1)
    };
    run(
        entry,
        grad,
        params(op, n, c, input, [oh, ow], 1)?,
        [n, c, input[0], input[1]],
        per,
    )
}
