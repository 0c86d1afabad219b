//! ROPE's heatmap loss (ROPE-SPEC section 2, dsntnn's formula): the
//! Jensen-Shannon divergence between the channel softmax of logits and target
//! distributions, averaged over the (RoI, landmark) maps a mask marks valid.
//! With no valid map the loss is 0 and so is its gradient.

use crate::error::{shape_err, Result};
use crate::ops::launch;
use crate::ops::softmax::{map_dims, map_entry, per_map};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    maps: u32,
    size: u32,
    mask_f32: u32,
}

/// The loss and what its backward needs.
pub struct JsdLoss {
    /// Shape [1].
    pub loss: Tensor,
    /// 1 / (number of valid maps), 1 when there are none; shape [1].
    pub scale: Tensor,
}

/// Checks logits [N, C, H, W], targets of the same shape and a mask of N * C
/// elements (u32 or f32, nonzero = valid).
fn check(op: &'static str, logits: &Tensor, targets: &Tensor, mask: &Tensor) -> Result<Params> {
    let [maps, h, w] = map_dims(op, logits)?;
    targets.expect_dtype(op, DType::F32)?;
    if targets.shape() != logits.shape() {
        return shape_err(
            op,
            format!(
                "targets {:?} for logits {:?}",
                targets.shape(),
                logits.shape()
            ),
        );
    }
    if mask.numel() != maps as usize {
        return shape_err(
            op,
            format!(
                "mask {:?} needs one element per map of {:?}",
                mask.shape(),
                logits.shape()
            ),
        );
    }
    let mask_f32 = match mask.dtype() {
        DType::U32 => 0,
        DType::F32 => 1,
        d => return shape_err(op, format!("mask must be u32 or f32, got {d:?}")),
    };
    Ok(Params {
        maps,
        size: h * w,
        mask_f32,
    })
}

/// Mean JSD over the valid maps.
pub fn jsd_loss(logits: &Tensor, targets: &Tensor, mask: &Tensor) -> Result<JsdLoss> {
    let op = "jsd_loss";
    let params = check(op, logits, targets, mask)?;
    let gpu = logits.gpu();
    let per_map_loss = Tensor::empty(gpu, op, &[params.maps as usize], DType::F32)?;
    let loss = Tensor::empty(gpu, op, &[1], DType::F32)?;
    let scale = Tensor::empty(gpu, op, &[1], DType::F32)?;
    let buffers = [logits, targets, mask, &per_map_loss, &loss, &scale];
    let jsd = &shaders::JSD;
    launch(
        gpu,
        jsd,
        map_entry(params.size, "jsd_maps", "jsd_maps4"),
        &params,
        &buffers,
        per_map(logits, params.maps)?,
    )?;
    launch(gpu, jsd, "jsd_mean", &params, &buffers, [1, 1, 1])?;
    Ok(JsdLoss { loss, scale })
}

/// Gradient of `jsd_loss` w.r.t. the logits for the loss gradient `grad` ([1]).
pub fn jsd_loss_backward(
    logits: &Tensor,
    targets: &Tensor,
    mask: &Tensor,
    scale: &Tensor,
    grad: &Tensor,
) -> Result<Tensor> {
    let op = "jsd_loss_backward";
    let params = check(op, logits, targets, mask)?;
    if grad.numel() != 1 || scale.numel() != 1 {
        return shape_err(
            op,
            format!(
                "loss gradient {:?} and scale {:?} must be single values",
                grad.shape(),
                scale.shape()
            ),
        );
    }
    let gpu = logits.gpu();
    let out = Tensor::empty(gpu, op, logits.shape(), DType::F32)?;
    launch(
        gpu,
        &shaders::JSD,
        map_entry(params.size, "jsd_backward", "jsd_backward4"),
        &params,
        // bindings 4 and 5 (per-map losses, loss) are unused here
        &[logits, targets, mask, scale, scale, scale, grad, &out],
        per_map(logits, params.maps)?,
    )?;
    Ok(out)
}
