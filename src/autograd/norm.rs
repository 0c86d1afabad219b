//! Differentiable 2-D batch normalisation.

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::batch_norm::{self as k, Stats};
use crate::tensor::Tensor;

/// Running statistics and hyper-parameters of a batch-norm layer.
pub struct BatchNormState {
    pub running_mean: Tensor,
    pub running_var: Tensor,
    pub momentum: f32,
    pub eps: f32,
}

struct BatchNorm {
    stats: Stats,
}

impl Backward for BatchNorm {
    fn name(&self) -> &'static str {
        "batch_norm"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let (x, gamma) = (&parents[0], &parents[1]);
        let (dx, dgamma, dbeta) =
            k::normalize_backward(grad, x.value(), gamma.value(), &self.stats)?;
        Ok(vec![Some(dx), Some(dgamma), Some(dbeta)])
    }
}

impl Var {
    /// Batch norm: with `training`, batch statistics (and the running ones
    /// updated with momentum); without, the running statistics.
    pub fn batch_norm(
        &self,
        gamma: &Var,
        beta: &Var,
        state: &BatchNormState,
        training: bool,
    ) -> Result<Var> {
        let x = self.value();
        let stats = if training {
            let stats = k::batch_stats(x, state.eps)?;
            let [n, _, h, w] = x.dims4("batch_norm")?;
            k::update_running(
                &state.running_mean,
                &state.running_var,
                &stats,
                n * h * w,
                state.momentum,
            )?;
            stats
        } else {
            Stats {
                mean: state.running_mean.clone(),
                variance: state.running_var.clone(),
                train: false,
                eps: state.eps,
            }
        };
        let y = k::normalize(x, gamma.value(), beta.value(), &stats)?;
        Ok(Var::from_op(
            y,
            vec![self.clone(), gamma.clone(), beta.clone()],
            BatchNorm { stats },
        ))
    }
}
