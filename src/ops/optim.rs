//! Optimiser updates as in-place GPU kernels over parameter tensors (torch.optim's
//! Adam and plain SGD formulas, weight decay as L2 on the gradient) and the
//! learning-rate schedule of ROPE-SPEC section 6. `autograd::Adam` keeps the
//! per-parameter state.

use crate::error::{shape_err, Result};
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    count: u32,
    lr: f32,
    beta2: f32,
    one_minus_beta1: f32,
    one_minus_beta2: f32,
    eps: f32,
    weight_decay: f32,
    step_size: f32,
    sqrt_bias2: f32,
}

/// Adam's hyper-parameters; `Default` is torch's (and ROPE's: no weight decay).
/// f64 like torch's Python floats: 1 - beta is formed before rounding to f32
/// (f32(0.001), not 1 - f32(0.999), which differ by 1e-5 relative).
#[derive(Clone, Copy, Debug)]
pub struct AdamConfig {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

fn check_same(op: &'static str, param: &Tensor, others: &[&Tensor]) -> Result<u32> {
    param.expect_dtype(op, DType::F32)?;
    for t in others {
        t.expect_dtype(op, DType::F32)?;
        if t.shape() != param.shape() {
            return shape_err(
                op,
                format!(
                    "{:?} does not match parameter {:?}",
                    t.shape(),
                    param.shape()
                ),
            );
        }
    }
    dim(op, param.numel())
}

/// One in-place Adam update of `param` and its moments `m`, `v`; `step` counts
/// from 1 (bias correction).
pub fn adam_update(
    param: &Tensor,
    grad: &Tensor,
    m: &Tensor,
    v: &Tensor,
    config: &AdamConfig,
    lr: f32,
    step: u32,
) -> Result<()> {
    let op = "adam";
    let count = check_same(op, param, &[grad, m, v])?;
    if step == 0 {
        return shape_err(op, "steps count from 1");
    }
    let t = step as i32;
    let bias1 = 1.0 - config.beta1.powi(t);
    let bias2 = 1.0 - config.beta2.powi(t);
    let params = Params {
        count,
        lr,
        beta2: config.beta2 as f32,
        one_minus_beta1: (1.0 - config.beta1) as f32,
        one_minus_beta2: (1.0 - config.beta2) as f32,
        eps: config.eps as f32,
        weight_decay: config.weight_decay as f32,
        step_size: (lr as f64 / bias1) as f32,
        sqrt_bias2: bias2.sqrt() as f32,
    };
    let gpu = param.gpu();
    launch(
        gpu,
        &shaders::OPTIM,
        "adam",
        &params,
        &[param, grad, m, v],
        per_element(gpu, param.numel())?,
    )
}

/// One in-place SGD update, param -= lr * (grad + weight_decay * param).
pub fn sgd_update(param: &Tensor, grad: &Tensor, lr: f32, weight_decay: f32) -> Result<()> {
    let op = "sgd";
    let params = Params {
        count: check_same(op, param, &[grad])?,
        lr,
        weight_decay,
        ..Params::default()
    };
    let gpu = param.gpu();
    launch(
        gpu,
        &shaders::OPTIM,
        "sgd",
        &params,
        &[param, grad],
        per_element(gpu, param.numel())?,
    )
}

/// Learning rate per iteration: a linear warm-up during the first epoch
/// (torchvision's `warmup_lr_scheduler`: the factor goes from `warmup_factor`
/// to 1 over `warmup_iters` iterations), then x`gamma` at each milestone epoch
/// (torch's MultiStepLR).
#[derive(Clone, Debug, PartialEq)]
pub struct LrSchedule {
    pub base_lr: f32,
    pub warmup_factor: f32,
    pub warmup_iters: usize,
    /// Epochs at whose start the rate is multiplied by `gamma`.
    pub milestones: Vec<usize>,
    pub gamma: f32,
}

impl LrSchedule {
    /// ROPE's: lr 2e-4, warm-up from 1e-3 over min(1000, iters_per_epoch - 1)
    /// iterations, x0.2 at `milestones` (60, 120, 170 of 200 epochs).
    pub fn rope(iters_per_epoch: usize, milestones: &[usize]) -> LrSchedule {
        LrSchedule {
            base_lr: 2e-4,
            warmup_factor: 1e-3,
            warmup_iters: 1000.min(iters_per_epoch.saturating_sub(1)),
            milestones: milestones.to_vec(),
            gamma: 0.2,
        }
    }

    /// The rate at iteration `iter` (from 0) of epoch `epoch` (from 0).
    pub fn lr(&self, epoch: usize, iter: usize) -> f32 {
        let decays = self.milestones.iter().filter(|&&m| m <= epoch).count();
        let mut factor = (self.gamma as f64).powi(decays as i32);
        if epoch == 0 && iter < self.warmup_iters {
            let alpha = iter as f64 / self.warmup_iters as f64;
            factor *= self.warmup_factor as f64 * (1.0 - alpha) + alpha;
        }
        (self.base_lr as f64 * factor) as f32
    }

    /// The rates a run of `steps` steps of `per_epoch` iterations an epoch
    /// takes, in steps: a plan reads its schedule here, since milestones in
    /// whole epochs move with the size of the training set.
    pub fn describe(&self, per_epoch: usize, steps: usize) -> String {
        let rate = |step: usize| format!("{:.1e}", self.lr(step / per_epoch, step % per_epoch));
        let mut parts = vec![if self.warmup_iters == 0 {
            format!("{} from step 0 (no warm-up)", rate(0))
        } else {
            let end = self.warmup_iters;
            format!("warm-up from {} to {} at step {end}", rate(0), rate(end))
        }];
        let mut epochs: Vec<usize> = self.milestones.clone();
        epochs.sort_unstable();
        epochs.dedup();
        parts.extend(
            epochs
                .iter()
                .map(|epoch| epoch * per_epoch)
                .filter(|&step| step < steps)
                .map(|step| format!("{} from step {step}", rate(step))),
        );
        format!(
            "learning rate: {} (an epoch is {per_epoch} steps, the run {steps})",
            parts.join(", ")
        )
    }
}
