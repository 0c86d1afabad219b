//! Differentiable views and channel concat / slice.

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::channels::{concat, copy_channels, slice};
use crate::tensor::Tensor;

struct Reshape;
struct Concat;
struct Slice {
    start: usize,
}

impl Backward for Reshape {
    fn name(&self) -> &'static str {
        "reshape"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        Ok(vec![Some(grad.reshape(parents[0].shape())?)])
    }
}

impl Backward for Concat {
    fn name(&self) -> &'static str {
        "concat"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let mut start = 0;
        let mut grads = Vec::with_capacity(parents.len());
        for p in parents {
            let count = p.shape()[1];
            grads.push(
                p.requires_grad()
                    .then(|| slice(grad, start, count))
                    .transpose()?,
            );
            start += count;
        }
        Ok(grads)
    }
}

impl Backward for Slice {
    fn name(&self) -> &'static str {
        "slice"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let full = parents[0].value().zeros_like()?;
        copy_channels(grad, 0, &full, self.start, grad.shape()[1])?;
        Ok(vec![Some(full)])
    }
}

impl Var {
    /// A view with another shape of the same element count.
    pub fn reshape(&self, shape: &[usize]) -> Result<Var> {
        Ok(Var::from_op(
            self.value().reshape(shape)?,
            vec![self.clone()],
            Reshape,
        ))
    }

    /// Merges all dims from `start` on.
    pub fn flatten(&self, start: usize) -> Result<Var> {
        Ok(Var::from_op(
            self.value().flatten(start)?,
            vec![self.clone()],
            Reshape,
        ))
    }

    /// Concatenation along the channel dim.
    pub fn concat(parts: &[&Var]) -> Result<Var> {
        let values: Vec<&Tensor> = parts.iter().map(|p| p.value()).collect();
        let y = concat(&values)?;
        Ok(Var::from_op(
            y,
            parts.iter().map(|&p| p.clone()).collect(),
            Concat,
        ))
    }

    /// Channels [start, start + count).
    pub fn slice_channels(&self, start: usize, count: usize) -> Result<Var> {
        let y = slice(self.value(), start, count)?;
        Ok(Var::from_op(y, vec![self.clone()], Slice { start }))
    }
}
