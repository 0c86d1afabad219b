//! Soft-argmax of logit maps (ROPE-SPEC section 3): the expected cell centre
//! under the channel softmax, x = sum p * (j + 0.5), y = sum p * (i + 0.5), in
//! cell units. It takes logits, not probabilities, so the softmax is fused into
//! the one kernel (forward and backward) instead of a 70 MB intermediate.

use crate::error::{shape_err, Result};
use crate::ops::launch;
use crate::ops::softmax::{map_dims, map_entry, per_map};
use crate::shaders;
use crate::tensor::{DType, Tensor};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    maps: u32,
    h: u32,
    w: u32,
}

/// Pixels a map may have: the kernels find rows by f32 division, exact below this.
const MAX_PIXELS: u32 = 1 << 23;

fn soft_argmax_dims(op: &'static str, logits: &Tensor) -> Result<[u32; 3]> {
    let [maps, h, w] = map_dims(op, logits)?;
    if h as u64 * w as u64 >= MAX_PIXELS as u64 {
        return shape_err(
            op,
            format!(
                "maps of {h} x {w} pixels: at most {} allowed",
                MAX_PIXELS - 1
            ),
        );
    }
    Ok([maps, h, w])
}

/// The kernel parameters of `logits` and its [N, C], once each of `named`
/// (what it is called, the tensor) is an f32 [N, C, 2] of per-map (x, y).
fn per_map_coords(
    op: &'static str,
    logits: &Tensor,
    named: &[(&str, &Tensor)],
) -> Result<(Params, [usize; 2])> {
    let [maps, h, w] = soft_argmax_dims(op, logits)?;
    let [n, c, ..] = logits.dims4(op)?;
    if named.iter().any(|(_, t)| t.shape() != [n, c, 2]) {
        let given: Vec<String> = named
            .iter()
            .map(|(name, t)| format!("{name} {:?}", t.shape()))
            .collect();
        return shape_err(
            op,
            format!(
                "{} for logits {:?} (want [{n}, {c}, 2])",
                given.join(" and "),
                logits.shape()
            ),
        );
    }
    for (_, t) in named {
        t.expect_dtype(op, DType::F32)?;
    }
    Ok((Params { maps, h, w }, [n, c]))
}

/// [N, C, H, W] logits -> [N, C, 2] expected (x, y).
pub fn soft_argmax(logits: &Tensor) -> Result<Tensor> {
    let op = "soft_argmax";
    let [maps, h, w] = soft_argmax_dims(op, logits)?;
    let [n, c, ..] = logits.dims4(op)?;
    let coords = Tensor::empty(logits.gpu(), op, &[n, c, 2], DType::F32)?;
    launch(
        logits.gpu(),
        &shaders::SOFT_ARGMAX,
        map_entry(h * w, "soft_argmax", "soft_argmax4"),
        &Params { maps, h, w },
        &[logits, &coords],
        per_map(logits, maps)?,
    )?;
    Ok(coords)
}

/// [N, C, H, W] logits and their [N, C, 2] soft-argmax -> [N, C, 3] covariance
/// (xx, xy, yy) of the cell centre under the channel softmax, in cells².
/// Inference only: it has no gradient.
pub fn soft_argmax_spread(logits: &Tensor, coords: &Tensor) -> Result<Tensor> {
    let op = "soft_argmax_spread";
    let (params, [n, c]) = per_map_coords(op, logits, &[("coords", coords)])?;
    let spread = Tensor::empty(logits.gpu(), op, &[n, c, 3], DType::F32)?;
    launch(
        logits.gpu(),
        &shaders::SOFT_ARGMAX,
        "soft_argmax_spread",
        &params,
        &[logits, coords, &spread],
        per_map(logits, params.maps)?,
    )?;
    Ok(spread)
}

/// Gradient w.r.t. the logits from the forward's `coords` and their gradient.
pub fn soft_argmax_backward(logits: &Tensor, coords: &Tensor, grad: &Tensor) -> Result<Tensor> {
    let op = "soft_argmax_backward";
    let (params, _) = per_map_coords(op, logits, &[("coords", coords), ("gradient", grad)])?;
    let out = Tensor::empty(logits.gpu(), op, logits.shape(), DType::F32)?;
    launch(
        logits.gpu(),
        &shaders::SOFT_ARGMAX,
        map_entry(
            params.h * params.w,
            "soft_argmax_backward",
            "soft_argmax_backward4",
        ),
        &params,
        &[logits, coords, grad, &out],
        per_map(logits, params.maps)?,
    )?;
    Ok(out)
}
