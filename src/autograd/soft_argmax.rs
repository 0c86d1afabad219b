//! Differentiable soft-argmax of logit maps.

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::soft_argmax as k;
use crate::tensor::Tensor;

struct SoftArgmax;

impl Backward for SoftArgmax {
    fn name(&self) -> &'static str {
        "soft_argmax"
    }
    fn backward(
        &self,
        grad: &Tensor,
        parents: &[Var],
        output: &Tensor,
    ) -> Result<Vec<Option<Tensor>>> {
        Ok(vec![Some(k::soft_argmax_backward(
            parents[0].value(),
            output,
            grad,
        )?)])
    }
}

impl Var {
    /// [N, C, H, W] logits -> [N, C, 2] expected cell centres (x, y) under the
    /// channel softmax, in cell units.
    pub fn soft_argmax(&self) -> Result<Var> {
        let y = k::soft_argmax(self.value())?;
        Ok(Var::from_op(y, vec![self.clone()], SoftArgmax))
    }
}
