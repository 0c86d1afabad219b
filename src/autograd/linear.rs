//! Differentiable matrix multiply and linear layer.

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::matmul::matmul;
use crate::ops::reduce::{channel_sum, Term};
use crate::tensor::Tensor;

/// C = op(A) op(B) (+ bias), op a transpose where asked.
struct Matmul {
    transpose_a: bool,
    transpose_b: bool,
}

impl Backward for Matmul {
    fn name(&self) -> &'static str {
        "matmul"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let (a, b) = (&parents[0], &parents[1]);
        let (ta, tb) = (self.transpose_a, self.transpose_b);
        let da = a
            .requires_grad()
            .then(|| match ta {
                false => matmul(grad, b.value(), false, !tb, None),
                true => matmul(b.value(), grad, tb, true, None),
            })
            .transpose()?;
        let db = b
            .requires_grad()
            .then(|| match tb {
                false => matmul(a.value(), grad, !ta, false, None),
                true => matmul(grad, a.value(), true, ta, None),
            })
            .transpose()?;
        let dbias = match parents.get(2) {
            Some(bias) if bias.requires_grad() => Some(channel_sum(grad, Term::Value, 1.0)?),
            _ => None,
        };
        Ok(vec![da, db, dbias])
    }
}

impl Var {
    /// op(self) op(other) + bias for matrices.
    pub fn matmul(
        &self,
        other: &Var,
        transpose_a: bool,
        transpose_b: bool,
        bias: Option<&Var>,
    ) -> Result<Var> {
        let y = matmul(
            self.value(),
            other.value(),
            transpose_a,
            transpose_b,
            bias.map(Var::value),
        )?;
        let mut parents = vec![self.clone(), other.clone()];
        parents.extend(bias.cloned());
        Ok(Var::from_op(
            y,
            parents,
            Matmul {
                transpose_a,
                transpose_b,
            },
        ))
    }

    /// self [rows, in] times weight [out, in] transposed, plus bias [out].
    pub fn linear(&self, weight: &Var, bias: Option<&Var>) -> Result<Var> {
        self.matmul(weight, false, true, bias)
    }
}
