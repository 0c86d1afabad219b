//! Differentiable conv2d and conv_transpose2d.

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::conv2d::{self as k, ConvGeometry, ConvSpec, ConvTransposeSpec};
use crate::ops::reduce::{channel_sum, Term};
use crate::tensor::Tensor;

struct Conv2d {
    geometry: ConvGeometry,
}

struct ConvTranspose2d {
    geometry: ConvGeometry,
}

fn bias_grad(grad: &Tensor, parents: &[Var]) -> Result<Option<Tensor>> {
    match parents.get(2) {
        Some(b) if b.requires_grad() => Ok(Some(channel_sum(grad, Term::Value, 1.0)?)),
        _ => Ok(None),
    }
}

impl Backward for Conv2d {
    fn name(&self) -> &'static str {
        "conv2d"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let (x, w) = (&parents[0], &parents[1]);
        let g = &self.geometry;
        let dx = x
            .requires_grad()
            .then(|| k::conv2d_input_grad(grad, w.value(), g))
            .transpose()?;
        let dw = w
            .requires_grad()
            .then(|| k::conv2d_weight_grad(x.value(), grad, g))
            .transpose()?;
        Ok(vec![dx, dw, bias_grad(grad, parents)?])
    }
}

impl Backward for ConvTranspose2d {
    fn name(&self) -> &'static str {
        "conv_transpose2d"
    }
    fn backward(&self, grad: &Tensor, parents: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        let (x, w) = (&parents[0], &parents[1]);
        let g = &self.geometry;
        let dx = x
            .requires_grad()
            .then(|| k::conv_transpose2d_input_grad(grad, w.value(), g))
            .transpose()?;
        let dw = w
            .requires_grad()
            .then(|| k::conv_transpose2d_weight_grad(x.value(), grad, g))
            .transpose()?;
        Ok(vec![dx, dw, bias_grad(grad, parents)?])
    }
}

fn parents(x: &Var, weight: &Var, bias: Option<&Var>) -> Vec<Var> {
    let mut p = vec![x.clone(), weight.clone()];
    p.extend(bias.cloned());
    p
}

impl Var {
    /// conv2d(self, weight) + bias; weight [out, in, kh, kw].
    pub fn conv2d(&self, weight: &Var, bias: Option<&Var>, spec: ConvSpec) -> Result<Var> {
        let geometry = ConvGeometry::conv2d("conv2d", self.value(), weight.value(), spec)?;
        let y = k::conv2d(self.value(), weight.value(), bias.map(Var::value), spec)?;
        Ok(Var::from_op(
            y,
            parents(self, weight, bias),
            Conv2d { geometry },
        ))
    }

    /// conv_transpose2d(self, weight) + bias; weight [in, out, kh, kw].
    pub fn conv_transpose2d(
        &self,
        weight: &Var,
        bias: Option<&Var>,
        spec: ConvTransposeSpec,
    ) -> Result<Var> {
        let geometry = k::conv_transpose_geometry(self.value(), weight.value(), spec)?;
        let y = k::conv_transpose2d(self.value(), weight.value(), bias.map(Var::value), spec)?;
        Ok(Var::from_op(
            y,
            parents(self, weight, bias),
            ConvTranspose2d { geometry },
        ))
    }
}
