//! Validation during training: on a fixed subset of the test split, the
//! share of images whose top detection overlaps the GT box (IoU >= 0.5) and
//! the mean landmark error of head 1 on those, in original image pixels.

use serde::Serialize;

use crate::data::bop::Split;
use crate::data::landmarks::{gt_box, project_landmarks};
use crate::error::Result;
use crate::geometry::boxes::iou;
use crate::model::{ObjectModel, Rope};

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Validation {
    pub images: usize,
    pub detection_rate: f64,
    /// Mean over detected images and landmarks; NaN if nothing was detected.
    pub landmark_error_px: f64,
}

/// Evaluates `count` instances spread evenly over `split`.
pub fn validate(
    model: &Rope,
    split: &Split,
    object: &ObjectModel,
    count: usize,
) -> Result<Validation> {
    let total = split.instances.len();
    let count = count.min(total);
    let (mut detected, mut error_sum, mut error_count) = (0, 0.0, 0);
    for k in 0..count {
        let (image, a) = split.instance(k * total / count);
        let rgb = image.load_rgb()?;
        let truth = project_landmarks(&image.k, &a.pose, &object.landmarks_3d);
        let gt = gt_box(&truth, rgb.width(), rgb.height()).map(|v| v as f32);
        let Some(found) = model.detect(&[&rgb])?.pop().flatten() else {
            continue;
        };
        if iou(&found.bbox.map(|v| v as f32), &gt) < 0.5 {
            continue;
        }
        detected += 1;
        for (p, t) in found.landmarks[0].iter().zip(&truth) {
            error_sum += ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2)).sqrt();
            error_count += 1;
        }
    }
    Ok(Validation {
        images: count,
        detection_rate: detected as f64 / count.max(1) as f64,
        landmark_error_px: error_sum / error_count as f64,
    })
}
