//! Differentiable element-wise ops.

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::elementwise as k;
use crate::ops::reduce::{channel_sum, Term};
use crate::tensor::Tensor;

struct Add;
struct Mul;
struct ScaleShift {
    alpha: f32,
}
struct Relu;

/// The gradient for `b` of a binary op whose `b` may be broadcast per channel.
fn reduce_to(b: &Var, full: Tensor) -> Result<Tensor> {
    if full.shape() == b.shape() {
        Ok(full)
    } else {
        channel_sum(&full, Term::Value, 1.0)
    }
}

impl Backward for Add {
    fn name(&self) -> &'static str {
        "add"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let b = &parents[1];
        let db = b
            .requires_grad()
            .then(|| reduce_to(b, grad.clone()))
            .transpose()?;
        Ok(vec![Some(grad.clone()), db])
    }
}

impl Backward for Mul {
    fn name(&self) -> &'static str {
        "mul"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let (a, b) = (&parents[0], &parents[1]);
        let da = a
            .requires_grad()
            .then(|| k::mul(grad, b.value()))
            .transpose()?;
        let db = match (b.requires_grad(), grad.shape() == b.shape()) {
            (false, _) => None,
            (true, true) => Some(k::mul(grad, a.value())?),
            (true, false) => Some(channel_sum(grad, Term::Product(a.value()), 1.0)?),
        };
        Ok(vec![da, db])
    }
}

impl Backward for ScaleShift {
    fn name(&self) -> &'static str {
        "scale_shift"
    }
    fn backward(&self, grad: &Tensor, _: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        Ok(vec![Some(k::scale_shift(grad, self.alpha, 0.0)?)])
    }
}

impl Backward for Relu {
    fn name(&self) -> &'static str {
        "relu"
    }
    fn backward(&self, grad: &Tensor, _: &[Var], output: &Tensor) -> Result<Vec<Option<Tensor>>> {
        Ok(vec![Some(k::relu_backward(output, grad)?)])
    }
}

impl Var {
    /// self + other, other of self's shape or one value per channel.
    pub fn add(&self, other: &Var) -> Result<Var> {
        let y = k::add(self.value(), other.value())?;
        Ok(Var::from_op(y, vec![self.clone(), other.clone()], Add))
    }

    /// self * other, other of self's shape or one value per channel.
    pub fn mul(&self, other: &Var) -> Result<Var> {
        let y = k::mul(self.value(), other.value())?;
        Ok(Var::from_op(y, vec![self.clone(), other.clone()], Mul))
    }

    /// alpha * self + beta.
    pub fn scale_shift(&self, alpha: f32, beta: f32) -> Result<Var> {
        let y = k::scale_shift(self.value(), alpha, beta)?;
        Ok(Var::from_op(y, vec![self.clone()], ScaleShift { alpha }))
    }

    pub fn relu(&self) -> Result<Var> {
        let y = k::relu(self.value())?;
        Ok(Var::from_op(y, vec![self.clone()], Relu))
    }
}
