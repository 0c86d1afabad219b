//! Conv2d, ConvTranspose2d, BatchNorm2d and Linear with torch's parameter names.

use crate::autograd::{BatchNormState, Var};
use crate::error::Result;
use crate::gpu::Gpu;
use crate::nn::{join, Entry, Init, InitRng, Module};
use crate::ops::conv2d::{ConvSpec, ConvTransposeSpec};
use crate::tensor::Tensor;

fn param(gpu: &Gpu, shape: &[usize], init: Init, rng: &mut InitRng) -> Result<Var> {
    Ok(Var::param(Tensor::from_f32(
        gpu,
        &init.sample(shape, rng),
        shape,
    )?))
}

fn visit_weight_bias<'a>(
    weight: &'a Var,
    bias: &'a Option<Var>,
    prefix: &str,
    f: &mut dyn FnMut(String, Entry<'a>),
) {
    f(join(prefix, "weight"), Entry::Param(weight));
    if let Some(b) = bias {
        f(join(prefix, "bias"), Entry::Param(b));
    }
}

/// 2-D convolution, weight [out, in, k, k].
pub struct Conv2d {
    pub weight: Var,
    pub bias: Option<Var>,
    pub spec: ConvSpec,
}

impl Conv2d {
    /// `bias`: the initialisation of a bias, or None for none.
    pub fn new(
        gpu: &Gpu,
        channels: [usize; 2],
        kernel: usize,
        spec: ConvSpec,
        weight: Init,
        bias: Option<Init>,
        rng: &mut InitRng,
    ) -> Result<Self> {
        let [cin, cout] = channels;
        Ok(Conv2d {
            weight: param(gpu, &[cout, cin, kernel, kernel], weight, rng)?,
            bias: bias.map(|b| param(gpu, &[cout], b, rng)).transpose()?,
            spec,
        })
    }

    pub fn forward(&self, x: &Var) -> Result<Var> {
        x.conv2d(&self.weight, self.bias.as_ref(), self.spec)
    }
}

impl Module for Conv2d {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        visit_weight_bias(&self.weight, &self.bias, prefix, f);
    }
}

/// Transposed 2-D convolution, weight [in, out, k, k].
pub struct ConvTranspose2d {
    pub weight: Var,
    pub bias: Option<Var>,
    pub spec: ConvTransposeSpec,
}

impl ConvTranspose2d {
    pub fn new(
        gpu: &Gpu,
        channels: [usize; 2],
        kernel: usize,
        spec: ConvTransposeSpec,
        weight: Init,
        bias: Option<Init>,
        rng: &mut InitRng,
    ) -> Result<Self> {
        let [cin, cout] = channels;
        Ok(ConvTranspose2d {
            weight: param(gpu, &[cin, cout, kernel, kernel], weight, rng)?,
            bias: bias.map(|b| param(gpu, &[cout], b, rng)).transpose()?,
            spec,
        })
    }

    pub fn forward(&self, x: &Var) -> Result<Var> {
        x.conv_transpose2d(&self.weight, self.bias.as_ref(), self.spec)
    }
}

impl Module for ConvTranspose2d {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        visit_weight_bias(&self.weight, &self.bias, prefix, f);
    }
}

/// Fully connected layer, weight [out, in] (torch's default initialisation).
pub struct Linear {
    pub weight: Var,
    pub bias: Option<Var>,
}

impl Linear {
    pub fn new(
        gpu: &Gpu,
        inputs: usize,
        outputs: usize,
        bias: bool,
        rng: &mut InitRng,
    ) -> Result<Self> {
        let init = Init::TorchDefault { fan_in: inputs };
        Ok(Linear {
            weight: param(gpu, &[outputs, inputs], init, rng)?,
            bias: bias
                .then(|| param(gpu, &[outputs], init, rng))
                .transpose()?,
        })
    }

    /// x [rows, in] -> [rows, out].
    pub fn forward(&self, x: &Var) -> Result<Var> {
        x.linear(&self.weight, self.bias.as_ref())
    }
}

impl Module for Linear {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        visit_weight_bias(&self.weight, &self.bias, prefix, f);
    }
}

/// Batch normalisation (torch: gamma 1, beta 0, eps 1e-5, momentum 0.1).
pub struct BatchNorm2d {
    pub weight: Var,
    pub bias: Var,
    pub state: BatchNormState,
}

impl BatchNorm2d {
    pub fn new(gpu: &Gpu, channels: usize) -> Result<Self> {
        Ok(BatchNorm2d {
            weight: Var::param(Tensor::full(gpu, &[channels], 1.0)?),
            bias: Var::param(Tensor::zeros(gpu, &[channels])?),
            state: BatchNormState {
                running_mean: Tensor::zeros(gpu, &[channels])?,
                running_var: Tensor::full(gpu, &[channels], 1.0)?,
                momentum: 0.1,
                eps: 1e-5,
            },
        })
    }

    /// Batch statistics (and a running-statistics update) when `training`.
    pub fn forward(&self, x: &Var, training: bool) -> Result<Var> {
        x.batch_norm(&self.weight, &self.bias, &self.state, training)
    }
}

impl Module for BatchNorm2d {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        f(join(prefix, "weight"), Entry::Param(&self.weight));
        f(join(prefix, "bias"), Entry::Param(&self.bias));
        f(
            join(prefix, "running_mean"),
            Entry::Buffer(&self.state.running_mean),
        );
        f(
            join(prefix, "running_var"),
            Entry::Buffer(&self.state.running_var),
        );
    }
}
