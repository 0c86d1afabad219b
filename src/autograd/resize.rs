//! Differentiable nearest up-sampling and bilinear resize.

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::resize as k;
use crate::tensor::Tensor;

struct UpsampleNearest {
    factor: usize,
}

struct Bilinear {
    input: [usize; 2],
}

impl Backward for UpsampleNearest {
    fn name(&self) -> &'static str {
        "upsample_nearest"
    }
    fn backward(&self, grad: &Tensor, _: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        Ok(vec![Some(k::upsample_nearest_backward(grad, self.factor)?)])
    }
}

impl Backward for Bilinear {
    fn name(&self) -> &'static str {
        "bilinear"
    }
    fn backward(&self, grad: &Tensor, _: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        Ok(vec![Some(k::bilinear_backward(grad, self.input)?)])
    }
}

impl Var {
    /// Nearest up-sampling by an integer factor.
    pub fn upsample_nearest(&self, factor: usize) -> Result<Var> {
        let y = k::upsample_nearest(self.value(), factor)?;
        Ok(Var::from_op(
            y,
            vec![self.clone()],
            UpsampleNearest { factor },
        ))
    }

    /// Bilinear resize to (h, w), align_corners = false.
    pub fn bilinear(&self, size: [usize; 2]) -> Result<Var> {
        let [_, _, h, w] = self.value().dims4("bilinear")?;
        let y = k::bilinear(self.value(), size)?;
        Ok(Var::from_op(
            y,
            vec![self.clone()],
            Bilinear { input: [h, w] },
        ))
    }
}
