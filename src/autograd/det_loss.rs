//! Differentiable detection losses (gradients to the input only).

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::det_loss::{self as k, Elementwise, Reduction};
use crate::tensor::Tensor;

struct ElementwiseLoss {
    loss: Elementwise,
    targets: Tensor,
    reduction: Reduction,
}

struct CrossEntropy {
    classes: Tensor,
    reduction: Reduction,
}

impl Backward for ElementwiseLoss {
    fn name(&self) -> &'static str {
        match self.loss {
            Elementwise::SmoothL1 { .. } => "smooth_l1",
            Elementwise::BceWithLogits => "bce_with_logits",
        }
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let dx = k::elementwise_loss_backward(
            self.loss,
            parents[0].value(),
            &self.targets,
            self.reduction,
            grad,
        )?;
        Ok(vec![Some(dx)])
    }
}

impl Backward for CrossEntropy {
    fn name(&self) -> &'static str {
        "cross_entropy"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let dx =
            k::cross_entropy_backward(parents[0].value(), &self.classes, self.reduction, grad)?;
        Ok(vec![Some(dx)])
    }
}

impl Var {
    fn elementwise_loss(
        &self,
        loss: Elementwise,
        targets: &Tensor,
        reduction: Reduction,
    ) -> Result<Var> {
        let y = k::elementwise_loss(loss, self.value(), targets, reduction)?;
        let rule = ElementwiseLoss {
            loss,
            targets: targets.clone(),
            reduction,
        };
        Ok(Var::from_op(y, vec![self.clone()], rule))
    }

    /// Smooth-L1 loss against same-shape `targets` (beta 0 is plain L1); [1].
    pub fn smooth_l1(&self, targets: &Tensor, beta: f32, reduction: Reduction) -> Result<Var> {
        self.elementwise_loss(Elementwise::SmoothL1 { beta }, targets, reduction)
    }

    /// Binary cross-entropy of these logits against same-shape `targets`; [1].
    pub fn bce_with_logits(&self, targets: &Tensor, reduction: Reduction) -> Result<Var> {
        self.elementwise_loss(Elementwise::BceWithLogits, targets, reduction)
    }

    /// Softmax cross-entropy of these [M, K] logits with M class indices (u32 or i32); [1].
    pub fn cross_entropy(&self, classes: &Tensor, reduction: Reduction) -> Result<Var> {
        let y = k::cross_entropy(self.value(), classes, reduction)?;
        let rule = CrossEntropy {
            classes: classes.clone(),
            reduction,
        };
        Ok(Var::from_op(y, vec![self.clone()], rule))
    }
}
