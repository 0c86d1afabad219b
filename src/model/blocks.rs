//! HRNet's residual blocks and the conv + batch-norm unit they are made of.

use crate::autograd::Var;
use crate::error::Result;
use crate::gpu::Gpu;
use crate::nn::{join, BatchNorm2d, Conv2d, Entry, Init, InitRng, Module};
use crate::ops::conv2d::ConvSpec;

/// HRNet initialises every convolution with normal(0, 0.001) and no bias.
const CONV_INIT: Init = Init::Normal { std: 0.001 };

/// A bias-free convolution followed by batch norm, named `conv`/`bn` by the caller.
pub struct ConvBn {
    pub conv: Conv2d,
    pub bn: BatchNorm2d,
}

impl ConvBn {
    pub fn new(
        gpu: &Gpu,
        channels: [usize; 2],
        kernel: usize,
        stride: usize,
        rng: &mut InitRng,
    ) -> Result<Self> {
        Ok(ConvBn {
            conv: Conv2d::new(
                gpu,
                channels,
                kernel,
                ConvSpec::new(stride, kernel / 2),
                CONV_INIT,
                None,
                rng,
            )?,
            bn: BatchNorm2d::new(gpu, channels[1])?,
        })
    }

    pub fn forward(&self, x: &Var, training: bool) -> Result<Var> {
        self.bn.forward(&self.conv.forward(x)?, training)
    }

    /// Visits as torch's `nn.Sequential(conv, bn)`: `prefix.0`, `prefix.1`.
    pub fn visit_sequential<'a>(
        &'a self,
        prefix: &str,
        first: usize,
        f: &mut dyn FnMut(String, Entry<'a>),
    ) {
        self.conv.visit(&join(prefix, &first.to_string()), f);
        self.bn.visit(&join(prefix, &(first + 1).to_string()), f);
    }

    /// Visits as a block's numbered pair: `prefix.conv{i}`, `prefix.bn{i}`.
    fn visit_numbered<'a>(&'a self, prefix: &str, i: usize, f: &mut dyn FnMut(String, Entry<'a>)) {
        self.conv.visit(&join(prefix, &format!("conv{i}")), f);
        self.bn.visit(&join(prefix, &format!("bn{i}")), f);
    }
}

/// A residual block: BasicBlock (two 3x3) or Bottleneck (1x1, 3x3, 1x1 x4).
pub struct Block {
    layers: Vec<ConvBn>,
    downsample: Option<ConvBn>,
}

impl Block {
    /// Two 3x3 convolutions of `width` channels.
    pub fn basic(gpu: &Gpu, inputs: usize, width: usize, rng: &mut InitRng) -> Result<Self> {
        Ok(Block {
            layers: vec![
                ConvBn::new(gpu, [inputs, width], 3, 1, rng)?,
                ConvBn::new(gpu, [width, width], 3, 1, rng)?,
            ],
            downsample: (inputs != width)
                .then(|| ConvBn::new(gpu, [inputs, width], 1, 1, rng))
                .transpose()?,
        })
    }

    /// 1x1 to `planes`, 3x3, 1x1 to 4 x `planes`.
    pub fn bottleneck(gpu: &Gpu, inputs: usize, planes: usize, rng: &mut InitRng) -> Result<Self> {
        let out = planes * 4;
        Ok(Block {
            layers: vec![
                ConvBn::new(gpu, [inputs, planes], 1, 1, rng)?,
                ConvBn::new(gpu, [planes, planes], 3, 1, rng)?,
                ConvBn::new(gpu, [planes, out], 1, 1, rng)?,
            ],
            downsample: (inputs != out)
                .then(|| ConvBn::new(gpu, [inputs, out], 1, 1, rng))
                .transpose()?,
        })
    }

    pub fn forward(&self, x: &Var, training: bool) -> Result<Var> {
        let mut y = x.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            y = layer.forward(&y, training)?;
            if i + 1 < self.layers.len() {
                y = y.relu()?;
            }
        }
        let shortcut = match &self.downsample {
            Some(d) => d.forward(x, training)?,
            None => x.clone(),
        };
        y.add(&shortcut)?.relu()
    }
}

impl Module for Block {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        for (i, layer) in self.layers.iter().enumerate() {
            layer.visit_numbered(prefix, i + 1, f);
        }
        if let Some(d) = &self.downsample {
            d.visit_sequential(&join(prefix, "downsample"), 0, f);
        }
    }
}
