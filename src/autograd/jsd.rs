//! Differentiable JSD heatmap loss (gradient to the logits only).

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::jsd as k;
use crate::tensor::Tensor;

struct JsdLoss {
    targets: Tensor,
    mask: Tensor,
    scale: Tensor,
}

impl Backward for JsdLoss {
    fn name(&self) -> &'static str {
        "jsd_loss"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let dx = k::jsd_loss_backward(
            parents[0].value(),
            &self.targets,
            &self.mask,
            &self.scale,
            grad,
        )?;
        Ok(vec![Some(dx)])
    }
}

impl Var {
    /// Mean JSD between the channel softmax of these [N, C, H, W] logits and
    /// `targets` (distributions of the same shape) over the maps `mask`
    /// (N * C elements, u32 or f32, nonzero = valid) marks; shape [1].
    pub fn jsd_loss(&self, targets: &Tensor, mask: &Tensor) -> Result<Var> {
        let out = k::jsd_loss(self.value(), targets, mask)?;
        let rule = JsdLoss {
            targets: targets.clone(),
            mask: mask.clone(),
            scale: out.scale,
        };
        Ok(Var::from_op(out.loss, vec![self.clone()], rule))
    }
}
