//! 2-D batch normalisation (torch semantics: biased variance to normalise,
//! unbiased variance into the running statistic, momentum 0.1 by default).

use crate::error::{shape_err, Result};
use crate::gpu::WORKGROUP;
use crate::ops::channels::slice;
use crate::ops::elementwise::{inv_sqrt, mul};
use crate::ops::reduce::{channel_moments, channel_sum, Term};
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    count: u32,
    channels: u32,
    inner: u32,
    train: u32,
    eps: f32,
    momentum: f32,
    per_channel: f32,
    correction: f32,
}

/// The statistics a normalisation used, kept for its backward pass.
#[derive(Clone)]
pub struct Stats {
    pub mean: Tensor,
    /// Biased variance (batch) or the running variance (evaluation).
    pub variance: Tensor,
    pub train: bool,
    pub eps: f32,
}

fn params(op: &'static str, x: &Tensor, gamma: &Tensor, stats: &Stats) -> Result<Params> {
    x.expect_dtype(op, DType::F32)?;
    let [n, c, h, w] = x.dims4(op)?;
    for t in [gamma, &stats.mean, &stats.variance] {
        if t.shape() != [c] {
            return shape_err(
                op,
                format!(
                    "per-channel tensor {:?} for input {:?}",
                    t.shape(),
                    x.shape()
                ),
            );
        }
    }
    Ok(Params {
        count: dim(op, x.numel())?,
        channels: dim(op, c)?,
        inner: dim(op, h * w)?,
        train: stats.train as u32,
        eps: stats.eps,
        per_channel: (n * h * w) as f32,
        ..Params::default()
    })
}

/// The four-at-a-time entry point over one grid z per (n, c) plane where the
/// planes hold a multiple of 4 elements, else the flat one.
fn entry_and_grid(
    x: &Tensor,
    flat: &'static str,
    vec4: &'static str,
) -> Result<(&'static str, [u32; 3])> {
    let [n, c, h, w] = x.dims4(flat)?;
    if (h * w).is_multiple_of(4) {
        let per_plane = (h * w / 4).div_ceil(WORKGROUP as usize) as u64;
        return Ok((vec4, x.gpu().grid(per_plane, dim(flat, n * c)?)?));
    }
    Ok((flat, per_element(x.gpu(), x.numel())?))
}

/// The two [c] halves of a [2 * c] per-channel result.
fn halves(both: &Tensor, c: usize) -> Result<(Tensor, Tensor)> {
    let rows = both.reshape(&[1, 2 * c])?;
    Ok((
        slice(&rows, 0, c)?.reshape(&[c])?,
        slice(&rows, c, c)?.reshape(&[c])?,
    ))
}

/// Batch statistics of x: mean and biased variance per channel.
pub fn batch_stats(x: &Tensor, eps: f32) -> Result<Stats> {
    let c = x.dims4("batch_norm")?[1];
    let (mean, variance) = halves(&channel_moments(x)?, c)?;
    Ok(Stats {
        mean,
        variance,
        train: true,
        eps,
    })
}

/// (x - mean) / sqrt(var + eps) * gamma + beta with the given statistics.
pub fn normalize(x: &Tensor, gamma: &Tensor, beta: &Tensor, stats: &Stats) -> Result<Tensor> {
    let op = "batch_norm";
    let p = params(op, x, gamma, stats)?;
    if beta.shape() != gamma.shape() {
        return shape_err(
            op,
            format!("beta {:?} vs gamma {:?}", beta.shape(), gamma.shape()),
        );
    }
    let out = Tensor::empty(x.gpu(), op, x.shape(), DType::F32)?;
    let t = [x, &stats.mean, &stats.variance, gamma, beta, &out];
    let (entry, grid) = entry_and_grid(x, "normalize", "normalize4")?;
    launch(x.gpu(), &shaders::BATCH_NORM, entry, &p, &t, grid)?;
    Ok(out)
}

/// Moves the running statistics towards the batch ones, in place.
pub fn update_running(
    running_mean: &Tensor,
    running_var: &Tensor,
    stats: &Stats,
    per_channel: usize,
    momentum: f32,
) -> Result<()> {
    let op = "batch_norm";
    let c = stats.mean.numel();
    let n = per_channel as f32;
    for (running, stat, correction) in [
        (running_mean, &stats.mean, 1.0),
        (running_var, &stats.variance, n / (n - 1.0).max(1.0)),
    ] {
        if running.shape() != [c] {
            return shape_err(
                op,
                format!("running statistic {:?} for {c} channels", running.shape()),
            );
        }
        let p = Params {
            channels: dim(op, c)?,
            momentum,
            correction,
            ..Params::default()
        };
        let t = [stat, stat, stat, stat, stat, running];
        launch(
            running.gpu(),
            &shaders::BATCH_NORM,
            "update_running",
            &p,
            &t,
            per_element(running.gpu(), c)?,
        )?;
    }
    Ok(())
}

/// Gradients of `normalize` for (x, gamma, beta).
pub fn normalize_backward(
    grad: &Tensor,
    x: &Tensor,
    gamma: &Tensor,
    stats: &Stats,
) -> Result<(Tensor, Tensor, Tensor)> {
    let op = "batch_norm_backward";
    let p = params(op, x, gamma, stats)?;
    if grad.shape() != x.shape() {
        return shape_err(
            op,
            format!("gradient {:?} for input {:?}", grad.shape(), x.shape()),
        );
    }
    let sums = channel_sum(grad, Term::ValueAndCenteredProduct(x, &stats.mean), 1.0)?;
    let (grad_beta, centered) = halves(&sums, gamma.numel())?;
    let grad_x = Tensor::empty(x.gpu(), op, x.shape(), DType::F32)?;
    let t = [
        x,
        &stats.mean,
        &stats.variance,
        gamma,
        gamma,
        &grad_x,
        grad,
        &sums,
    ];
    let (entry, grid) = entry_and_grid(x, "normalize_backward", "normalize_backward4")?;
    launch(x.gpu(), &shaders::BATCH_NORM, entry, &p, &t, grid)?;
    // d gamma = sum g * xhat = inv_std * sum g * (x - mean)
    let grad_gamma = mul(&centered, &inv_sqrt(&stats.variance, stats.eps)?)?;
    Ok((grad_x, grad_gamma, grad_beta))
}
