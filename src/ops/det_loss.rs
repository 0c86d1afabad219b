//! Detection losses (torch's formulas) and their gradients w.r.t. the input:
//! smooth-L1 (box regression), binary cross-entropy with logits (RPN
//! objectness), softmax cross-entropy over classes (box classifier). Per-element
//! terms are summed by the fixed-order reduction of `reduce`, so the loss is
//! deterministic. A class target out of range gives a NaN loss.
//!
//! The element-wise losses take optional per-element weights (f32, the input's
//! shape): the loss is then `scale * sum_i w_i l_i` (scale 1 / count for a
//! mean, 1 for a sum), so a loss over a subset of the elements (say an RPN's
//! sampled anchors) needs no gather: weights 1 / subset size on the subset and
//! 0 elsewhere, with `Reduction::Sum`, give the subset's mean.

use crate::error::{shape_err, Result};
use crate::ops::reduce::sum_scaled;
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    count: u32,
    classes: u32,
    beta: f32,
    scale: f32,
    targets_i32: u32,
    weighted: u32,
}

/// How the per-element (per-row for cross-entropy) losses are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reduction {
    Mean,
    Sum,
}

impl Reduction {
    fn scale(self, count: usize) -> f32 {
        match self {
            Reduction::Mean => 1.0 / count.max(1) as f32,
            Reduction::Sum => 1.0,
        }
    }
}

/// Which element-wise loss; smooth-L1 carries its beta.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Elementwise {
    SmoothL1 { beta: f32 },
    BceWithLogits,
}

impl Elementwise {
    fn entry(self) -> &'static str {
        match self {
            Elementwise::SmoothL1 { .. } => "smooth_l1",
            Elementwise::BceWithLogits => "bce_logits",
        }
    }
}

fn elementwise_params(
    op: &'static str,
    loss: Elementwise,
    x: &Tensor,
    targets: &Tensor,
    weights: Option<&Tensor>,
    reduction: Reduction,
) -> Result<Params> {
    x.expect_dtype(op, DType::F32)?;
    targets.expect_dtype(op, DType::F32)?;
    if x.shape() != targets.shape() {
        return shape_err(
            op,
            format!("input {:?} vs targets {:?}", x.shape(), targets.shape()),
        );
    }
    if let Some(w) = weights {
        if w.shape() != x.shape() {
            return shape_err(
                op,
                format!("input {:?} vs weights {:?}", x.shape(), w.shape()),
            );
        }
        if w.dtype() != DType::F32 {
            return shape_err(op, format!("weights must be F32, got {:?}", w.dtype()));
        }
    }
    let beta = match loss {
        Elementwise::SmoothL1 { beta } if beta.is_nan() || beta < 0.0 => {
            return shape_err(op, format!("beta {beta} must be >= 0"))
        }
        Elementwise::SmoothL1 { beta } => beta,
        Elementwise::BceWithLogits => 0.0,
    };
    Ok(Params {
        count: dim(op, x.numel())?,
        beta,
        scale: reduction.scale(x.numel()),
        weighted: weights.is_some().into(),
        ..Params::default()
    })
}

/// The reduced loss ([1]) between `x` and same-shape `targets`, each term
/// multiplied by its element of `weights` (the shape of `x`) when given.
pub fn elementwise_loss(
    loss: Elementwise,
    x: &Tensor,
    targets: &Tensor,
    weights: Option<&Tensor>,
    reduction: Reduction,
) -> Result<Tensor> {
    let op = loss.entry();
    let params = elementwise_params(op, loss, x, targets, weights, reduction)?;
    let terms = Tensor::empty(x.gpu(), op, x.shape(), DType::F32)?;
    launch(
        x.gpu(),
        &shaders::DET_LOSS,
        op,
        &params,
        &[x, targets, weights.unwrap_or(x), x, x, &terms],
        per_element(x.gpu(), x.numel())?,
    )?;
    sum_scaled(&terms, params.scale)
}

/// Gradient of `elementwise_loss` w.r.t. `x` for the loss gradient `grad` ([1]).
pub fn elementwise_loss_backward(
    loss: Elementwise,
    x: &Tensor,
    targets: &Tensor,
    weights: Option<&Tensor>,
    reduction: Reduction,
    grad: &Tensor,
) -> Result<Tensor> {
    let op = match loss {
        Elementwise::SmoothL1 { .. } => "smooth_l1_backward",
        Elementwise::BceWithLogits => "bce_logits_backward",
    };
    let params = elementwise_params(op, loss, x, targets, weights, reduction)?;
    single_value(op, grad)?;
    let out = Tensor::empty(x.gpu(), op, x.shape(), DType::F32)?;
    launch(
        x.gpu(),
        &shaders::DET_LOSS,
        op,
        &params,
        &[x, targets, weights.unwrap_or(x), x, grad, &out],
        per_element(x.gpu(), x.numel())?,
    )?;
    Ok(out)
}

fn single_value(op: &'static str, grad: &Tensor) -> Result<()> {
    if grad.numel() != 1 {
        return shape_err(
            op,
            format!("loss gradient {:?} is not one value", grad.shape()),
        );
    }
    Ok(())
}

/// Checks [M, K] logits against M class indices (u32 or i32).
fn cross_entropy_params(
    op: &'static str,
    logits: &Tensor,
    classes: &Tensor,
    reduction: Reduction,
) -> Result<Params> {
    logits.expect_dtype(op, DType::F32)?;
    let [rows, k] = match logits.shape() {
        &[rows, k] if k > 0 => [rows, k],
        s => return shape_err(op, format!("logits must be [rows, classes], got {s:?}")),
    };
    if classes.shape() != [rows] {
        return shape_err(
            op,
            format!(
                "classes {:?} for logits {:?}",
                classes.shape(),
                logits.shape()
            ),
        );
    }
    let targets_i32 = match classes.dtype() {
        DType::U32 => 0,
        DType::I32 => 1,
        d => return shape_err(op, format!("classes must be u32 or i32, got {d:?}")),
    };
    Ok(Params {
        count: dim(op, rows)?,
        classes: dim(op, k)?,
        scale: reduction.scale(rows),
        targets_i32,
        ..Params::default()
    })
}

/// Softmax cross-entropy of [M, K] logits with M class indices; [1].
pub fn cross_entropy(logits: &Tensor, classes: &Tensor, reduction: Reduction) -> Result<Tensor> {
    let op = "cross_entropy";
    let params = cross_entropy_params(op, logits, classes, reduction)?;
    let rows = logits.shape()[0];
    let terms = Tensor::empty(logits.gpu(), op, &[rows], DType::F32)?;
    launch(
        logits.gpu(),
        &shaders::DET_LOSS,
        op,
        &params,
        &[logits, logits, logits, classes, logits, &terms],
        per_element(logits.gpu(), rows)?,
    )?;
    sum_scaled(&terms, params.scale)
}

/// Gradient of `cross_entropy` w.r.t. the logits for the loss gradient `grad` ([1]).
pub fn cross_entropy_backward(
    logits: &Tensor,
    classes: &Tensor,
    reduction: Reduction,
    grad: &Tensor,
) -> Result<Tensor> {
    let op = "cross_entropy_backward";
    let params = cross_entropy_params(op, logits, classes, reduction)?;
    single_value(op, grad)?;
    let out = Tensor::empty(logits.gpu(), op, logits.shape(), DType::F32)?;
    launch(
        logits.gpu(),
        &shaders::DET_LOSS,
        op,
        &params,
        &[logits, logits, logits, classes, grad, &out],
        per_element(logits.gpu(), logits.shape()[0])?,
    )?;
    Ok(out)
}
