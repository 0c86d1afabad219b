//! Differentiable detection losses (gradients to the input only).

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::det_loss::{self as k, Elementwise, Reduction};
use crate::tensor::Tensor;

struct ElementwiseLoss {
    loss: Elementwise,
    targets: Tensor,
    weights: Option<Tensor>,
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
            self.weights.as_ref(),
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
        weights: Option<&Tensor>,
        reduction: Reduction,
    ) -> Result<Var> {
        let y = k::elementwise_loss(loss, self.value(), targets, weights, reduction)?;
        let rule = ElementwiseLoss {
            loss,
            targets: targets.clone(),
            weights: weights.cloned(),
            reduction,
        };
        Ok(Var::from_op(y, vec![self.clone()], rule))
    }

    /// Smooth-L1 loss against same-shape `targets` (beta 0 is plain L1); [1].
    pub fn smooth_l1(&self, targets: &Tensor, beta: f32, reduction: Reduction) -> Result<Var> {
        self.elementwise_loss(Elementwise::SmoothL1 { beta }, targets, None, reduction)
    }

    /// `smooth_l1` with each element's term multiplied by its element of
    /// `weights` (f32, this input's shape): `scale * sum_i w_i l_i`, scale 1 for
    /// `Sum` and 1 / numel for `Mean`. Weights 1 / k on k chosen elements and 0
    /// elsewhere with `Sum` give the mean over those k (no gather). The weights
    /// are constants: the gradient goes to the input only.
    pub fn weighted_smooth_l1(
        &self,
        targets: &Tensor,
        weights: &Tensor,
        beta: f32,
        reduction: Reduction,
    ) -> Result<Var> {
        let loss = Elementwise::SmoothL1 { beta };
        self.elementwise_loss(loss, targets, Some(weights), reduction)
    }

    /// Binary cross-entropy of these logits against same-shape `targets`; [1].
    pub fn bce_with_logits(&self, targets: &Tensor, reduction: Reduction) -> Result<Var> {
        self.elementwise_loss(Elementwise::BceWithLogits, targets, None, reduction)
    }

    /// `bce_with_logits` with each element's term multiplied by its element of
    /// `weights` (f32, these logits' shape), with the reductions and gradient of
    /// `weighted_smooth_l1` (torch's `weight` argument, a full-shape tensor).
    pub fn weighted_bce_with_logits(
        &self,
        targets: &Tensor,
        weights: &Tensor,
        reduction: Reduction,
    ) -> Result<Var> {
        self.elementwise_loss(
            Elementwise::BceWithLogits,
            targets,
            Some(weights),
            reduction,
        )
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
