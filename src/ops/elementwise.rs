//! Element-wise ops: add / mul (same shape or one value per channel of NCHW),
//! scalar scale-and-shift, relu and its gradient, in-place accumulation.

use crate::error::{shape_err, Result};
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    count: u32,
    broadcast: u32,
    channels: u32,
    inner: u32,
    alpha: f32,
    beta: f32,
}

/// How `b` lines up with `a`.
fn broadcast_params(op: &'static str, a: &Tensor, b: &Tensor) -> Result<Params> {
    a.expect_dtype(op, DType::F32)?;
    b.expect_dtype(op, DType::F32)?;
    let count = dim(op, a.numel())?;
    if a.shape() == b.shape() {
        return Ok(Params {
            count,
            ..Params::default()
        });
    }
    match (a.shape(), b.shape()) {
        (&[_, c, ..], &[bc]) if bc == c => Ok(Params {
            count,
            broadcast: 1,
            channels: dim(op, c)?,
            inner: dim(op, a.shape()[2..].iter().product())?,
            ..Params::default()
        }),
        _ => shape_err(
            op,
            format!(
                "cannot combine {:?} with {:?} (same shape or one value per channel)",
                a.shape(),
                b.shape()
            ),
        ),
    }
}

/// The entry point that takes four elements per invocation, where there is one.
fn four_at_a_time(entry: &str) -> Option<&'static str> {
    Some(match entry {
        "add" => "add4",
        "mul" => "mul4",
        "scale_shift" => "scale_shift4",
        "relu" => "relu4",
        "relu_backward" => "relu_backward4",
        _ => return None,
    })
}

/// Runs `entry` over a new tensor of `shape`, one invocation per element (or
/// per four, where the shapes allow).
fn run(
    entry: &'static str,
    params: &Params,
    a: &Tensor,
    b: &Tensor,
    shape: &[usize],
) -> Result<Tensor> {
    let out = Tensor::empty(a.gpu(), entry, shape, DType::F32)?;
    let (mut entry, mut params, mut invocations) = (entry, *params, out.numel());
    if let Some(entry4) = four_at_a_time(entry) {
        if params.broadcast == 0 && invocations.is_multiple_of(4) {
            (entry, params.count, invocations) = (entry4, params.count / 4, invocations / 4);
        }
    }
    let groups = per_element(a.gpu(), invocations)?;
    launch(
        a.gpu(),
        &shaders::ELEMENTWISE,
        entry,
        &params,
        &[a, b, &out],
        groups,
    )?;
    Ok(out)
}

fn binary(entry: &'static str, a: &Tensor, b: &Tensor) -> Result<Tensor> {
    run(entry, &broadcast_params(entry, a, b)?, a, b, a.shape())
}

/// a + b, b of a's shape or [C] for an [N, C, ...] a.
pub fn add(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    binary("add", a, b)
}

/// a * b, b of a's shape or [C] for an [N, C, ...] a.
pub fn mul(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    binary("mul", a, b)
}

fn unary(entry: &'static str, a: &Tensor, alpha: f32, beta: f32) -> Result<Tensor> {
    a.expect_dtype(entry, DType::F32)?;
    let params = Params {
        count: dim(entry, a.numel())?,
        alpha,
        beta,
        ..Params::default()
    };
    run(entry, &params, a, a, a.shape())
}

/// alpha * a + beta.
pub fn scale_shift(a: &Tensor, alpha: f32, beta: f32) -> Result<Tensor> {
    unary("scale_shift", a, alpha, beta)
}

/// max(a, 0).
pub fn relu(a: &Tensor) -> Result<Tensor> {
    unary("relu", a, 0.0, 0.0)
}

/// Gradient of relu from its output and the output gradient.
pub fn relu_backward(out: &Tensor, grad: &Tensor) -> Result<Tensor> {
    if out.shape() != grad.shape() {
        return shape_err(
            "relu_backward",
            format!("{:?} vs {:?}", out.shape(), grad.shape()),
        );
    }
    binary("relu_backward", out, grad)
}

/// 1 / sqrt(a + shift).
pub fn inv_sqrt(a: &Tensor, shift: f32) -> Result<Tensor> {
    unary("inv_sqrt", a, 1.0, shift)
}

/// A tensor of `shape` filled with alpha * scalar[0], scalar a one-element tensor.
pub fn spread(scalar: &Tensor, shape: &[usize], alpha: f32) -> Result<Tensor> {
    let op = "spread";
    if scalar.numel() != 1 {
        return shape_err(
            op,
            format!("expected one element, got {:?}", scalar.shape()),
        );
    }
    let count: usize = shape.iter().product();
    let params = Params {
        count: dim(op, count)?,
        alpha,
        ..Params::default()
    };
    run(op, &params, scalar, scalar, shape)
}
