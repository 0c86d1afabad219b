//! Optimisers over the parameters of a graph: their state and the loop over
//! parameters; the updates themselves are `ops::optim`'s kernels.

use crate::autograd::Var;
use crate::error::{shape_err, Result};
use crate::ops::optim::{adam_update, sgd_update, AdamConfig};
use crate::tensor::Tensor;

struct Moments {
    m: Tensor,
    v: Tensor,
    steps: u32,
}

/// Adam over a fixed list of parameters (the same `Var`s, in the same order,
/// at every step). A parameter without a gradient is skipped and its step
/// count does not advance, as in torch.
pub struct Adam {
    pub config: AdamConfig,
    moments: Vec<Moments>,
}

impl Adam {
    pub fn new(config: AdamConfig) -> Adam {
        Adam {
            config,
            moments: Vec::new(),
        }
    }

    /// Creates the zero moments of `params` unless they exist.
    pub fn init_state(&mut self, params: &[Var]) -> Result<()> {
        if self.moments.is_empty() {
            self.moments = params
                .iter()
                .map(|p| {
                    let gpu = p.value().gpu();
                    Ok(Moments {
                        m: Tensor::zeros(gpu, p.shape())?,
                        v: Tensor::zeros(gpu, p.shape())?,
                        steps: 0,
                    })
                })
                .collect::<Result<_>>()?;
        }
        Ok(())
    }

    /// Per parameter: first and second moments and the update count (for
    /// checkpoints; writing into the tensors restores them).
    pub fn state(&self) -> Vec<(&Tensor, &Tensor, u32)> {
        self.moments.iter().map(|s| (&s.m, &s.v, s.steps)).collect()
    }

    /// Restores the update counts saved from `state`.
    pub fn set_steps(&mut self, steps: &[u32]) -> Result<()> {
        if steps.len() != self.moments.len() {
            return shape_err(
                "adam",
                format!(
                    "{} step counts for {} parameters",
                    steps.len(),
                    self.moments.len()
                ),
            );
        }
        for (s, &n) in self.moments.iter_mut().zip(steps) {
            s.steps = n;
        }
        Ok(())
    }

    /// One update of every parameter that has a gradient, with learning rate `lr`.
    pub fn step(&mut self, params: &[Var], lr: f32) -> Result<()> {
        self.init_state(params)?;
        if params.len() != self.moments.len() {
            return shape_err(
                "adam",
                format!(
                    "{} parameters given, {} at the first step",
                    params.len(),
                    self.moments.len()
                ),
            );
        }
        for (param, state) in params.iter().zip(&mut self.moments) {
            if let Some(grad) = param.grad().as_ref() {
                let c = &self.config;
                adam_update(
                    param.value(),
                    grad,
                    &state.m,
                    &state.v,
                    c,
                    lr,
                    state.steps + 1,
                )?;
                state.steps += 1;
            }
        }
        Ok(())
    }
}

/// One plain SGD update of every parameter that has a gradient.
pub fn sgd_step(params: &[Var], lr: f32, weight_decay: f32) -> Result<()> {
    for param in params {
        if let Some(grad) = param.grad().as_ref() {
            sgd_update(param.value(), grad, lr, weight_decay)?;
        }
    }
    Ok(())
}
