//! Differentiable sum and mean of all elements.

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::elementwise::spread;
use crate::ops::reduce::sum_scaled;
use crate::tensor::Tensor;

struct Sum {
    scale: f32,
}

impl Backward for Sum {
    fn name(&self) -> &'static str {
        "sum"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        Ok(vec![Some(spread(grad, parents[0].shape(), self.scale)?)])
    }
}

impl Var {
    fn sum_scaled(&self, scale: f32) -> Result<Var> {
        let y = sum_scaled(self.value(), scale)?;
        Ok(Var::from_op(y, vec![self.clone()], Sum { scale }))
    }

    /// Sum of all elements, shape [1].
    pub fn sum(&self) -> Result<Var> {
        self.sum_scaled(1.0)
    }

    /// Mean of all elements, shape [1].
    pub fn mean(&self) -> Result<Var> {
        self.sum_scaled(1.0 / self.value().numel() as f32)
    }
}
