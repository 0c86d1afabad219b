//! Differentiable RoIAlign w.r.t. the features (the boxes get no gradient).

use crate::autograd::{Backward, Var};
use crate::error::Result;
use crate::ops::roi_align::{self as k, RoiAlignSpec};
use crate::tensor::Tensor;

struct RoiAlign {
    boxes: Tensor,
    features: [usize; 4],
    spec: RoiAlignSpec,
}

impl Backward for RoiAlign {
    fn name(&self) -> &'static str {
        "roi_align"
    }
    fn backward(&self, grad: &Tensor, _: &[Var], _: &Tensor) -> Result<Vec<Option<Tensor>>> {
        Ok(vec![Some(k::roi_align_backward(
            grad,
            &self.boxes,
            self.features,
            &self.spec,
        )?)])
    }
}

impl Var {
    /// RoIAlign of `boxes` ([R, 5]: batch_index, x1, y1, x2, y2) from these
    /// [N, C, H, W] features to [R, C, ph, pw].
    pub fn roi_align(&self, boxes: &Tensor, spec: RoiAlignSpec) -> Result<Var> {
        let y = k::roi_align(self.value(), boxes, &spec)?;
        let rule = RoiAlign {
            boxes: boxes.clone(),
            features: self.value().dims4("roi_align")?,
            spec,
        };
        Ok(Var::from_op(y, vec![self.clone()], rule))
    }
}
