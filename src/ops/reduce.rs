//! Reductions: per-channel sums (bias gradients, batch-norm statistics) and
//! whole-tensor sum / mean, all in a fixed order so results are deterministic.

use crate::error::{shape_err, Result};
use crate::ops::{dim, launch_specialized};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    outer: u32,
    channels: u32,
    inner: u32,
    scale: f32,
    count: u32,
}

/// What is summed per channel.
pub enum Term<'a> {
    Value,
    /// x * y
    Product(&'a Tensor),
    /// x * (y - mean[c])
    CenteredProduct(&'a Tensor, &'a Tensor),
    /// Both x and x * (y - mean[c]) in one pass: the result is [2 * C], the
    /// sums of x first (batch norm's backward needs the pair).
    ValueAndCenteredProduct(&'a Tensor, &'a Tensor),
}

/// The shader's `mode` override: the `Term`s, and the moments (sums of x and
/// x^2), which only `channel_moments` can scale right.
#[derive(Clone, Copy)]
enum Mode {
    Value,
    Moments,
    Product,
    CenteredProduct,
    ValueAndCenteredProduct,
}

impl Mode {
    fn constants(self) -> crate::gpu::Constants {
        const MODES: [crate::gpu::Constants; 5] = [
            &[("mode", 0.0)],
            &[("mode", 1.0)],
            &[("mode", 2.0)],
            &[("mode", 3.0)],
            &[("mode", 4.0)],
        ];
        MODES[self as usize]
    }

    /// Sums per channel: the moments and the value-and-product pair give two.
    fn outputs(self) -> usize {
        match self {
            Mode::Moments | Mode::ValueAndCenteredProduct => 2,
            _ => 1,
        }
    }
}

/// [outer, channels, inner] view of an [N, C, ...] tensor (a 2-D [M, C] has inner 1).
fn channel_view(op: &'static str, x: &Tensor) -> Result<[usize; 3]> {
    match x.shape() {
        [n, c, rest @ ..] => Ok([*n, *c, rest.iter().product()]),
        s => shape_err(op, format!("needs at least 2 dims, got {s:?}")),
    }
}

fn same_shape<'a>(op: &'static str, x: &Tensor, y: &'a Tensor) -> Result<&'a Tensor> {
    if y.shape() != x.shape() {
        return shape_err(op, format!("{:?} * {:?}", x.shape(), y.shape()));
    }
    Ok(y)
}

/// `mean` when it has one value per channel of the view.
fn per_channel<'a>(op: &'static str, mean: &'a Tensor, view: [usize; 3]) -> Result<&'a Tensor> {
    if mean.shape() != [view[1]] {
        return shape_err(op, format!("mean {:?} for {view:?}", mean.shape()));
    }
    Ok(mean)
}

/// `term`'s mode and its operands y and m (m: the per-channel mean where the
/// mode reads one), shapes checked.
fn operands<'a>(
    op: &'static str,
    x: &'a Tensor,
    view: [usize; 3],
    term: Term<'a>,
) -> Result<(Mode, &'a Tensor, &'a Tensor)> {
    Ok(match term {
        Term::Value => (Mode::Value, x, x),
        Term::Product(y) => (Mode::Product, same_shape(op, x, y)?, x),
        Term::CenteredProduct(y, mean) => (
            Mode::CenteredProduct,
            same_shape(op, x, y)?,
            per_channel(op, mean, view)?,
        ),
        Term::ValueAndCenteredProduct(y, mean) => (
            Mode::ValueAndCenteredProduct,
            same_shape(op, x, y)?,
            per_channel(op, mean, view)?,
        ),
    })
}

fn reduce(
    op: &'static str,
    [x, y, m]: [&Tensor; 3],
    view: [usize; 3],
    mode: Mode,
    scale: f32,
) -> Result<Tensor> {
    x.expect_dtype(op, DType::F32)?;
    let gpu = x.gpu();
    let params = Params {
        outer: dim(op, view[0])?,
        channels: dim(op, view[1])?,
        inner: dim(op, view[2])?,
        scale,
        count: dim(op, x.numel())?,
    };
    let out = Tensor::empty(gpu, op, &[mode.outputs() * view[1]], DType::F32)?;
    let entry = if view[2].is_multiple_of(4) && x.numel().is_multiple_of(4) {
        "channel_reduce4"
    } else {
        "channel_reduce"
    };
    launch_specialized(
        gpu,
        &shaders::REDUCE,
        entry,
        mode.constants(),
        &params,
        &[x, y, m, &out],
        gpu.grid(view[1] as u64, 1)?,
    )?;
    Ok(out)
}

/// Per-channel sum over every dim but the second, times `scale`: [N, C, ...] -> [C].
pub fn channel_sum(x: &Tensor, term: Term, scale: f32) -> Result<Tensor> {
    let op = "channel_sum";
    let view = channel_view(op, x)?;
    let (mode, y, m) = operands(op, x, view, term)?;
    reduce(op, [x, y, m], view, mode, scale)
}

/// Mean and biased variance per channel in one pass: [N, C, ...] -> [2 * C],
/// the means first.
pub fn channel_moments(x: &Tensor) -> Result<Tensor> {
    let view = channel_view("channel_moments", x)?;
    let scale = 1.0 / (view[0] * view[2]) as f32;
    reduce("channel_moments", [x; 3], view, Mode::Moments, scale)
}

/// Elements one workgroup adds in the first pass of a whole-tensor sum.
const CHUNK: usize = 4096;

/// Sum of all elements times `scale`, as a one-element tensor.
pub fn sum_scaled(x: &Tensor, scale: f32) -> Result<Tensor> {
    let n = x.numel();
    if n <= CHUNK {
        return reduce("sum", [x; 3], [1, 1, n], Mode::Value, scale);
    }
    let chunks = n.div_ceil(CHUNK);
    let partial = reduce("sum", [x; 3], [1, chunks, CHUNK], Mode::Value, 1.0)?;
    reduce("sum", [&partial; 3], [1, 1, chunks], Mode::Value, scale)
}

/// Sum of all elements.
pub fn sum(x: &Tensor) -> Result<Tensor> {
    sum_scaled(x, 1.0)
}

/// Mean of all elements.
pub fn mean(x: &Tensor) -> Result<Tensor> {
    sum_scaled(x, 1.0 / x.numel() as f32)
}
