//! 2-D convolution and transposed convolution (torch semantics, NCHW, weight
//! [out, in, kh, kw] for conv2d and [in, out, kh, kw] for conv_transpose2d).
//!
//! Both are built from the same three GEMM-shaped kernels of `conv2d.wgsl`: a
//! gather GEMM (the forward of one is the input gradient of the other) and a
//! weight-gradient GEMM over output pixels, split for parallelism.

use crate::error::{shape_err, Result};
use crate::ops::{conv2d_subgroup, conv3x3_rows, dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};

/// Stride, padding and dilation per axis (y, x).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvSpec {
    pub stride: [usize; 2],
    pub padding: [usize; 2],
    pub dilation: [usize; 2],
}

impl ConvSpec {
    /// Same stride and padding on both axes, no dilation.
    pub fn new(stride: usize, padding: usize) -> Self {
        ConvSpec {
            stride: [stride; 2],
            padding: [padding; 2],
            dilation: [1; 2],
        }
    }

    pub fn with_dilation(self, dilation: usize) -> Self {
        ConvSpec {
            dilation: [dilation; 2],
            ..self
        }
    }
}

/// The geometry of a convolution in conv2d terms: input [n, c, h, w],
/// weight [k, c, kh, kw], output [n, k, oh, ow].
#[derive(Clone, Copy, Debug)]
pub struct ConvGeometry {
    pub n: usize,
    pub c: usize,
    pub h: usize,
    pub w: usize,
    pub k: usize,
    pub kh: usize,
    pub kw: usize,
    pub oh: usize,
    pub ow: usize,
    pub spec: ConvSpec,
}

/// Which side of a convolution's geometry a gather GEMM reads from: the
/// input (the forward pass) or the output (the input gradient).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Side {
    Forward,
    InputGrad,
}

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    batch: u32,
    src_channels: u32,
    src_h: u32,
    src_w: u32,
    dst_channels: u32,
    dst_h: u32,
    dst_w: u32,
    kh: u32,
    kw: u32,
    mul: [i32; 2],
    off: [i32; 2],
    tap: [i32; 2],
    div: [i32; 2],
    cols: u32,
    has_bias: u32,
    pack_mode: u32,
    split_len: u32,
    splits: u32,
}

/// Register block of the gemm kernels: output pixels x columns per invocation.
const PIX: usize = 4;
const COLS: usize = 4;
const GEMM_WORKGROUP: usize = 64;
/// Packed weight rows are padded to this many columns.
const COL_ALIGN: usize = 16;

fn out_extent(input: usize, kernel: usize, stride: usize, pad: usize, dil: usize) -> Option<usize> {
    let span = dil * (kernel - 1) + 1;
    (input + 2 * pad).checked_sub(span).map(|v| v / stride + 1)
}

impl ConvGeometry {
    /// Operations of one pass (forward, input or weight gradient): 2 per
    /// multiply-add of the convolution, whose taps into padding count.
    pub fn flops(&self) -> u64 {
        2 * (self.n * self.k * self.oh * self.ow * self.c * self.kh * self.kw) as u64
    }

    /// Geometry of conv2d(x, weight); errors name the shapes.
    pub fn conv2d(op: &'static str, x: &Tensor, weight: &Tensor, spec: ConvSpec) -> Result<Self> {
        let [n, c, h, w] = x.dims4(op)?;
        let [k, wc, kh, kw] = weight.dims4(op)?;
        if wc != c {
            return shape_err(
                op,
                format!(
                    "input {:?} has {c} channels, weight {:?} expects {wc}",
                    x.shape(),
                    weight.shape()
                ),
            );
        }
        if spec.stride.contains(&0) || spec.dilation.contains(&0) {
            return shape_err(
                op,
                format!("stride and dilation must be positive: {spec:?}"),
            );
        }
        let oh = out_extent(h, kh, spec.stride[0], spec.padding[0], spec.dilation[0]);
        let ow = out_extent(w, kw, spec.stride[1], spec.padding[1], spec.dilation[1]);
        match (oh, ow) {
            (Some(oh), Some(ow)) => Ok(ConvGeometry {
                n,
                c,
                h,
                w,
                k,
                kh,
                kw,
                oh,
                ow,
                spec,
            }),
            _ => shape_err(
                op,
                format!(
                    "kernel {kh}x{kw} with {spec:?} does not fit input {:?}",
                    x.shape()
                ),
            ),
        }
    }

    fn base(&self) -> Result<Params> {
        let op = "conv2d";
        Ok(Params {
            batch: dim(op, self.n)?,
            kh: dim(op, self.kh)?,
            kw: dim(op, self.kw)?,
            ..Params::default()
        })
    }

    /// Parameters with the conv input as source and its output as destination.
    fn forward_params(&self) -> Result<Params> {
        let s = self.spec;
        let op = "conv2d";
        Ok(Params {
            src_channels: dim(op, self.c)?,
            src_h: dim(op, self.h)?,
            src_w: dim(op, self.w)?,
            dst_channels: dim(op, self.k)?,
            dst_h: dim(op, self.oh)?,
            dst_w: dim(op, self.ow)?,
            mul: [s.stride[0] as i32, s.stride[1] as i32],
            off: [-(s.padding[0] as i32), -(s.padding[1] as i32)],
            tap: [s.dilation[0] as i32, s.dilation[1] as i32],
            div: [1, 1],
            ..self.base()?
        })
    }

    /// Parameters with the conv output (gradient) as source and its input as destination.
    fn input_grad_params(&self) -> Result<Params> {
        let s = self.spec;
        let op = "conv2d";
        Ok(Params {
            src_channels: dim(op, self.k)?,
            src_h: dim(op, self.oh)?,
            src_w: dim(op, self.ow)?,
            dst_channels: dim(op, self.c)?,
            dst_h: dim(op, self.h)?,
            dst_w: dim(op, self.w)?,
            mul: [1, 1],
            off: [s.padding[0] as i32, s.padding[1] as i32],
            tap: [-(s.dilation[0] as i32), -(s.dilation[1] as i32)],
            div: [s.stride[0] as i32, s.stride[1] as i32],
            ..self.base()?
        })
    }
}

/// The gather GEMM of one side, on the adapter's best kernels.
fn gather(
    src: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    g: &ConvGeometry,
    side: Side,
) -> Result<Tensor> {
    src.gpu().count_flops(g.flops());
    let out_shape = match side {
        Side::Forward => [g.n, g.k, g.oh, g.ow],
        Side::InputGrad => [g.n, g.c, g.h, g.w],
    };
    if src.gpu().subgroup8() && conv3x3_rows::applies(g) {
        return conv3x3_rows::gather(src, weight, bias, g, side);
    }
    if src.gpu().subgroup8() {
        return conv2d_subgroup::gather(src, weight, bias, g, side, out_shape);
    }
    let (params, pack_mode) = match side {
        Side::Forward => (g.forward_params()?, 0),
        Side::InputGrad => (g.input_grad_params()?, 1),
    };
    portable_gather(src, weight, bias, params, pack_mode, out_shape)
}

/// The portable gather: packs the weight as the B matrix and runs the GEMM.
fn portable_gather(
    src: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    mut params: Params,
    pack_mode: u32,
    out_shape: [usize; 4],
) -> Result<Tensor> {
    let gpu = src.gpu();
    let op = "conv2d";
    let taps = (params.kh * params.kw) as usize;
    let rows = params.src_channels as usize * taps;
    let cols = (params.dst_channels as usize).next_multiple_of(COL_ALIGN);
    params.cols = dim(op, cols)?;
    params.pack_mode = pack_mode;
    let packed = Tensor::empty(gpu, op, &[rows, cols], DType::F32)?;
    launch(
        gpu,
        &shaders::CONV2D,
        "pack",
        &params,
        &[weight, weight, weight, &packed],
        per_element(gpu, rows * cols)?,
    )?;
    params.has_bias = bias.is_some() as u32;
    let out = Tensor::empty(gpu, op, &out_shape, DType::F32)?;
    let pixels = out_shape[0] * out_shape[2] * out_shape[3];
    let groups = gpu.grid(
        pixels.div_ceil(PIX * GEMM_WORKGROUP) as u64,
        dim(op, (params.dst_channels as usize).div_ceil(COLS))?,
    )?;
    launch(
        gpu,
        &shaders::CONV2D,
        "gemm",
        &params,
        &[src, &packed, bias.unwrap_or(&packed), &out],
        groups,
    )?;
    Ok(out)
}

fn check_bias(op: &'static str, bias: Option<&Tensor>, channels: usize) -> Result<()> {
    match bias {
        Some(b) if b.shape() != [channels] => {
            shape_err(op, format!("bias {:?} should be [{channels}]", b.shape()))
        }
        _ => Ok(()),
    }
}

/// y = conv2d(x, weight) + bias.
pub fn conv2d(
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    spec: ConvSpec,
) -> Result<Tensor> {
    let g = ConvGeometry::conv2d("conv2d", x, weight, spec)?;
    check_bias("conv2d", bias, g.k)?;
    gather(x, weight, bias, &g, Side::Forward)
}

/// Gradient of conv2d with respect to its input.
pub fn conv2d_input_grad(grad_out: &Tensor, weight: &Tensor, g: &ConvGeometry) -> Result<Tensor> {
    check_grad("conv2d_input_grad", grad_out, [g.n, g.k, g.oh, g.ow])?;
    gather(grad_out, weight, None, g, Side::InputGrad)
}

fn check_grad(op: &'static str, t: &Tensor, shape: [usize; 4]) -> Result<()> {
    if t.shape() != shape {
        return shape_err(op, format!("gradient {:?} should be {shape:?}", t.shape()));
    }
    Ok(())
}

/// Gradient of conv2d with respect to its weight, [k, c, kh, kw].
pub fn conv2d_weight_grad(x: &Tensor, grad_out: &Tensor, g: &ConvGeometry) -> Result<Tensor> {
    let op = "conv2d_weight_grad";
    check_grad(op, grad_out, [g.n, g.k, g.oh, g.ow])?;
    check_grad(op, x, [g.n, g.c, g.h, g.w])?;
    x.gpu().count_flops(g.flops());
    if x.gpu().subgroup8() && conv3x3_rows::applies(g) {
        return conv3x3_rows::weight_grad(x, grad_out, g);
    }
    if x.gpu().subgroup8() {
        return conv2d_subgroup::weight_grad(x, grad_out, g);
    }
    let gpu = x.gpu();
    let pixels = g.n * g.oh * g.ow;
    let rows = g.c * g.kh * g.kw;
    let blocks = g.k.div_ceil(PIX) * rows.div_ceil(COLS);
    // Enough parallel work for the device, chunks long enough to amortise the partial sums.
    let splits = (4096 / blocks).clamp(1, pixels.div_ceil(256).max(1));
    let split_len = pixels.div_ceil(splits);
    let splits = pixels.div_ceil(split_len);
    let params = Params {
        split_len: dim(op, split_len)?,
        ..g.forward_params()?
    };
    let partial = Tensor::empty(gpu, op, &[splits, g.k, rows], DType::F32)?;
    let groups = gpu.grid(blocks.div_ceil(GEMM_WORKGROUP) as u64, dim(op, splits)?)?;
    launch(
        gpu,
        &shaders::CONV2D,
        "weight_grad",
        &params,
        &[x, grad_out, grad_out, &partial],
        groups,
    )?;
    sum_splits(&partial, g)
}

/// Items per split of a weight gradient's reduction over `items` (pixels or
/// pixel blocks): enough splits that `lanes` busy lanes per split fill the
/// device, none shorter than `min_items`, a multiple of `multiple` long.
pub(crate) fn split_len(lanes: usize, items: usize, min_items: usize, multiple: usize) -> usize {
    let splits = (8192 / lanes.max(1)).clamp(1, items.div_ceil(min_items).max(1));
    items.div_ceil(splits).next_multiple_of(multiple)
}

/// Adds the [splits, k, c * kh * kw] partial weight gradients into [k, c, kh, kw].
pub(crate) fn sum_splits(partial: &Tensor, g: &ConvGeometry) -> Result<Tensor> {
    let op = "conv2d_weight_grad";
    let gpu = partial.gpu();
    let params = Params {
        splits: dim(op, partial.shape()[0])?,
        ..g.forward_params()?
    };
    let out = Tensor::empty(gpu, op, &[g.k, g.c, g.kh, g.kw], DType::F32)?;
    launch(
        gpu,
        &shaders::CONV2D,
        "sum_splits",
        &params,
        &[partial, partial, partial, &out],
        per_element(gpu, out.numel())?,
    )?;
    Ok(out)
}

/// Transposed convolution geometry: in conv2d terms its output is the conv input.
#[derive(Clone, Copy, Debug)]
pub struct ConvTransposeSpec {
    pub conv: ConvSpec,
    pub output_padding: [usize; 2],
}

/// The conv2d geometry whose input gradient is conv_transpose2d(x, weight).
pub fn conv_transpose_geometry(
    x: &Tensor,
    weight: &Tensor,
    spec: ConvTransposeSpec,
) -> Result<ConvGeometry> {
    let op = "conv_transpose2d";
    let [n, cin, h, w] = x.dims4(op)?;
    let [wcin, cout, kh, kw] = weight.dims4(op)?;
    if wcin != cin {
        return shape_err(
            op,
            format!(
                "input {:?} has {cin} channels, weight {:?} expects {wcin}",
                x.shape(),
                weight.shape()
            ),
        );
    }
    let s = spec.conv;
    if s.stride.contains(&0) || s.dilation.contains(&0) {
        return shape_err(op, format!("stride and dilation must be positive: {s:?}"));
    }
    let extent = |i: usize, axis: usize, k: usize| -> Option<usize> {
        ((i - 1) * s.stride[axis] + s.dilation[axis] * (k - 1) + spec.output_padding[axis] + 1)
            .checked_sub(2 * s.padding[axis])
    };
    let valid_op = (0..2).all(|a| spec.output_padding[a] < s.stride[a].max(s.dilation[a]));
    match (extent(h, 0, kh), extent(w, 1, kw)) {
        (Some(oh), Some(ow)) if valid_op && oh > 0 && ow > 0 => Ok(ConvGeometry {
            n,
            c: cout,
            h: oh,
            w: ow,
            k: cin,
            kh,
            kw,
            oh: h,
            ow: w,
            spec: s,
        }),
        _ => shape_err(
            op,
            format!(
                "kernel {kh}x{kw} with {spec:?} gives no valid output for input {:?}",
                x.shape()
            ),
        ),
    }
}

/// y = conv_transpose2d(x, weight) + bias, weight [in, out, kh, kw].
pub fn conv_transpose2d(
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    spec: ConvTransposeSpec,
) -> Result<Tensor> {
    let g = conv_transpose_geometry(x, weight, spec)?;
    check_bias("conv_transpose2d", bias, g.c)?;
    gather(x, weight, bias, &g, Side::InputGrad)
}

/// Gradient of conv_transpose2d with respect to its input (a plain conv2d).
pub fn conv_transpose2d_input_grad(
    grad_out: &Tensor,
    weight: &Tensor,
    g: &ConvGeometry,
) -> Result<Tensor> {
    check_grad(
        "conv_transpose2d_input_grad",
        grad_out,
        [g.n, g.c, g.h, g.w],
    )?;
    gather(grad_out, weight, None, g, Side::Forward)
}

/// Gradient of conv_transpose2d with respect to its weight, [in, out, kh, kw].
pub fn conv_transpose2d_weight_grad(
    x: &Tensor,
    grad_out: &Tensor,
    g: &ConvGeometry,
) -> Result<Tensor> {
    conv2d_weight_grad(grad_out, x, g)
}
