//! RoIAlign (torchvision 0.7+ semantics) from NCHW features and [R, 5] boxes
//! (batch_index, x1, y1, x2, y2) to [R, C, ph, pw], and its gradient w.r.t. the
//! features (a deterministic gather, see `shaders/roi_align.wgsl`).

use crate::error::{shape_err, Result};
use crate::ops::{dim, launch, per_element};
use crate::shaders;
use crate::tensor::{DType, Tensor};
use crate::Gpu;

/// Most samples per bin axis: the cap of adaptive grids in the kernel and the
/// largest fixed `sampling_ratio` accepted.
pub const MAX_SAMPLING_RATIO: usize = 256;

/// torchvision's `roi_align` arguments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoiAlignSpec {
    /// (ph, pw)
    pub output: [usize; 2],
    /// Box coordinates times this are feature-map coordinates (1/4 for ROPE).
    pub spatial_scale: f32,
    /// Samples per bin axis; <= 0: adaptive, ceil(roi size / output size).
    pub sampling_ratio: i32,
    /// Half-pixel offset and no minimum RoI size of 1.
    pub aligned: bool,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    rois: u32,
    channels: u32,
    height: u32,
    width: u32,
    pooled_h: u32,
    pooled_w: u32,
    batch: u32,
    sampling_ratio: u32,
    aligned: u32,
    spatial_scale: f32,
    /// The channels_last pass's [outer, channels, plane].
    outer: u32,
    plane: u32,
}

/// What the channels_last pass transposes: the features [N, C, H * W] before
/// the forward, the output gradient [R, C, ph * pw] in the backward.
enum ChannelsLast {
    Features,
    Gradient,
}

fn params(
    op: &'static str,
    features: [usize; 4],
    boxes: &Tensor,
    spec: &RoiAlignSpec,
    transposed: ChannelsLast,
) -> Result<Params> {
    boxes.expect_dtype(op, DType::F32)?;
    let rois = match boxes.shape() {
        [r, 5] if *r > 0 => *r,
        s => return shape_err(op, format!("boxes must be [R > 0, 5], got {s:?}")),
    };
    let [n, c, h, w] = features;
    if features.contains(&0) || spec.output.contains(&0) {
        return shape_err(
            op,
            format!("features {features:?}, output {:?}", spec.output),
        );
    }
    if spec.sampling_ratio > MAX_SAMPLING_RATIO as i32 {
        return shape_err(
            op,
            format!(
                "sampling_ratio {} exceeds {MAX_SAMPLING_RATIO}",
                spec.sampling_ratio
            ),
        );
    }
    if !spec.spatial_scale.is_finite() {
        return shape_err(op, format!("spatial_scale {}", spec.spatial_scale));
    }
    let [outer, plane] = match transposed {
        ChannelsLast::Features => [n, h * w],
        ChannelsLast::Gradient => [rois, spec.output[0] * spec.output[1]],
    };
    Ok(Params {
        rois: dim(op, rois)?,
        channels: dim(op, c)?,
        height: dim(op, h)?,
        width: dim(op, w)?,
        pooled_h: dim(op, spec.output[0])?,
        pooled_w: dim(op, spec.output[1])?,
        batch: dim(op, n)?,
        sampling_ratio: spec.sampling_ratio.max(0) as u32,
        aligned: spec.aligned as u32,
        spatial_scale: spec.spatial_scale,
        outer: dim(op, outer)?,
        plane: dim(op, plane)?,
    })
}

fn dispatch(
    entry: &'static str,
    p: &Params,
    tensors: &[&Tensor],
    invocations: usize,
) -> Result<()> {
    let gpu = tensors[0].gpu();
    launch(
        gpu,
        &shaders::ROI_ALIGN,
        entry,
        p,
        tensors,
        per_element(gpu, invocations)?,
    )
}

/// Pools every box of `boxes` ([R, 5] f32) from `features` ([N, C, H, W]) to
/// [R, C, ph, pw]. Boxes the host did not check (see [`roi_boxes`]) are defined
/// too: a non-finite box or a batch index outside [0, N) pools zeros.
pub fn roi_align(features: &Tensor, boxes: &Tensor, spec: &RoiAlignSpec) -> Result<Tensor> {
    let op = "roi_align";
    features.expect_dtype(op, DType::F32)?;
    let dims = features.dims4(op)?;
    let p = params(op, dims, boxes, spec, ChannelsLast::Features)?;
    let c = dims[1];
    let [r, ph, pw] = [boxes.shape()[0], spec.output[0], spec.output[1]];
    let gpu = features.gpu();
    let out = Tensor::empty(gpu, op, &[r, c, ph, pw], DType::F32)?;
    let channels_last = channels_last_buffer(gpu, op, &p)?;
    let tensors = [features, boxes, &out, &channels_last];
    dispatch("channels_last", &p, &tensors, channels_last.numel() / 4)?;
    // one invocation per 4 bins of a row and 4 channels
    dispatch(
        "forward",
        &p,
        &tensors,
        r * ph * pw.div_ceil(4) * c.div_ceil(4),
    )?;
    Ok(out)
}

/// Gradient of [`roi_align`] w.r.t. features of shape `features` ([N, C, H, W]).
pub fn roi_align_backward(
    grad: &Tensor,
    boxes: &Tensor,
    features: [usize; 4],
    spec: &RoiAlignSpec,
) -> Result<Tensor> {
    let op = "roi_align_backward";
    grad.expect_dtype(op, DType::F32)?;
    let p = params(op, features, boxes, spec, ChannelsLast::Gradient)?;
    let rois = boxes.shape()[0];
    let want = [rois, features[1], spec.output[0], spec.output[1]];
    if grad.shape() != want {
        return shape_err(
            op,
            format!("gradient {:?}, expected {want:?}", grad.shape()),
        );
    }
    let gpu = grad.gpu();
    let out = Tensor::empty(gpu, op, &features, DType::F32)?;
    let [n, c, h, w] = features;
    let [ph, pw] = spec.output;
    let footprints = Tensor::empty(gpu, op, &[rois + n, 4], DType::U32)?;
    let table = rois * (ph * h + pw * w);
    let weights = Tensor::empty(gpu, op, &[table], DType::F32)?;
    let channels_last = channels_last_buffer(gpu, op, &p)?;
    let tensors = [grad, boxes, &out, &channels_last, &footprints, &weights];
    dispatch("footprint", &p, &tensors, rois + n)?;
    dispatch("axis_weights", &p, &tensors, table)?;
    dispatch("channels_last", &p, &tensors, channels_last.numel() / 4)?;
    // one invocation per feature pixel and 8 channels
    dispatch("backward", &p, &tensors, n * c.div_ceil(8) * h * w)?;
    Ok(out)
}

/// The channels_last pass's output, [outer * plane, C rounded up to 8]:
/// whole vec4s for the forward, two per invocation of the backward's gather.
fn channels_last_buffer(gpu: &Gpu, op: &'static str, p: &Params) -> Result<Tensor> {
    let padded = p.channels.next_multiple_of(8) as usize;
    Tensor::empty(
        gpu,
        op,
        &[p.outer as usize * p.plane as usize * padded],
        DType::F32,
    )
}

/// Uploads boxes (batch_index, x1, y1, x2, y2) after checking on the host what
/// the kernel cannot report: finite values and integral batch indices in [0, batch).
pub fn roi_boxes(gpu: &Gpu, boxes: &[[f32; 5]], batch: usize) -> Result<Tensor> {
    let op = "roi_boxes";
    for (r, b) in boxes.iter().enumerate() {
        if b.iter().any(|v| !v.is_finite()) {
            return shape_err(op, format!("box {r} {b:?} is not finite"));
        }
        if b[0] < 0.0 || b[0] >= batch as f32 || b[0].fract() != 0.0 {
            return shape_err(
                op,
                format!("box {r}: batch index {} outside a batch of {batch}", b[0]),
            );
        }
    }
    Tensor::from_f32(gpu, boxes.as_flattened(), &[boxes.len(), 5])
}
