//! Differentiable channel softmax.

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::softmax as k;
use crate::tensor::Tensor;

struct ChannelSoftmax;

impl Backward for ChannelSoftmax {
    fn name(&self) -> &'static str {
        "channel_softmax"
    }
    fn backward(&self, grad: &Tensor, _: &[Var], output: &Tensor) -> Result<Vec<Option<Tensor>>> {
        Ok(vec![Some(k::channel_softmax_backward(output, grad)?)])
    }
}

impl Var {
    /// Softmax over the H x W pixels of every (n, c) map of an NCHW value.
    pub fn channel_softmax(&self) -> Result<Var> {
        let y = k::channel_softmax(self.value())?;
        Ok(Var::from_op(y, vec![self.clone()], ChannelSoftmax))
    }
}
