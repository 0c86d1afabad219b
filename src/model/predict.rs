//! Inference (ROPE-SPEC section 3): the top-scoring detection of each image
//! and its landmarks by the soft-argmax path of heads 1 and 2 (head 1 alone
//! for the ablations): the box expanded 1.005 about its centre, the 112x112
//! logits resized bicubically to the box's size in image pixels, softmax,
//! expectation over cell centres, mapped back to the image; and each
//! landmark's spread (the covariance of its softmax), which the
//! uncertainty-weighted pose uses.

use image::RgbImage;

use crate::autograd::{no_grad, Var};
use crate::error::Result;
use crate::model::input::prepare;
use crate::model::proposals::{box_detections, BoxHeadConfig, Detection as BoxDetection};
use crate::model::rope::{Rope, BOX_POOL, KEYPOINT_POOL};
use crate::model::rpn::indexed;
use crate::ops::bicubic::bicubic;
use crate::ops::channels::concat;
use crate::ops::roi_align::roi_boxes;
use crate::ops::soft_argmax::{soft_argmax, soft_argmax_spread};

/// Heads used at test time (head 3 only trains).
const TEST_HEADS: usize = 2;

/// The box of the decoding grid: the detection expanded about its centre.
const BOX_EXPANSION: f64 = 1.005;

/// One image's detection, in the original image's pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    pub bbox: [f64; 4],
    pub score: f32,
    /// Per test-time head (heads 1 and 2, or head 1 alone), the landmarks.
    pub landmarks: Vec<Vec<[f64; 2]>>,
    /// Per head and landmark, the covariance `[xx, xy, yy]` (px²) of the
    /// heatmap's softmax about the landmark.
    pub spreads: Vec<Vec<[f64; 3]>>,
}

impl Rope {
    /// The top detection of each image with its landmarks; None where the
    /// detector finds nothing above the score threshold.
    pub fn detect(&self, images: &[&RgbImage]) -> Result<Vec<Option<Detection>>> {
        no_grad(|| self.detect_untracked(images))
    }

    fn detect_untracked(&self, images: &[&RgbImage]) -> Result<Vec<Option<Detection>>> {
        let gpu = &self.gpu;
        let input = prepare(gpu, images, self.config.input_scale)?;
        let features = self.features(&Var::constant(input.pixels.clone()), false)?;
        let n = features.shape()[0];
        let proposals = self.rpn_pass(&features, &input, false)?.proposals;
        let rois: Vec<[f32; 5]> = proposals
            .iter()
            .enumerate()
            .flat_map(|(i, boxes)| boxes.iter().map(move |b| indexed(i, b)))
            .collect();
        let mut detections = vec![None; n];
        if rois.is_empty() {
            return Ok(detections);
        }
        let pooled = features.roi_align(&roi_boxes(gpu, &rois, n)?, BOX_POOL)?;
        let (class_logits, box_deltas) = self.box_head.forward(&pooled)?;
        let (logits_host, deltas_host) =
            (class_logits.value().to_vec()?, box_deltas.value().to_vec()?);
        let mut first = 0;
        for (i, (slot, boxes)) in detections.iter_mut().zip(&proposals).enumerate() {
            let mine = first..first + boxes.len();
            first = mine.end;
            let logits: Vec<[f32; 2]> = mine
                .clone()
                .map(|r| [logits_host[2 * r], logits_host[2 * r + 1]])
                .collect();
            let deltas: Vec<[f32; 8]> = mine
                .map(|r| std::array::from_fn(|c| deltas_host[8 * r + c]))
                .collect();
            let size = (input.sizes[i].0 as f32, input.sizes[i].1 as f32);
            let found = box_detections(&logits, &deltas, boxes, size, &BoxHeadConfig::rope());
            if let Some(top) = found.first() {
                *slot = Some(self.with_landmarks(&features, i, top, input.scale)?);
            }
        }
        Ok(detections)
    }

    /// The box `top` (network pixels) of image `image` with the landmarks of
    /// the test-time heads and their spreads, in original image pixels.
    fn with_landmarks(
        &self,
        features: &Var,
        image: usize,
        top: &BoxDetection,
        scale: f64,
    ) -> Result<Detection> {
        let bbox = &top.bbox;
        let gpu = features.value().gpu();
        let n = features.shape()[0];
        let pooled =
            features.roi_align(&roi_boxes(gpu, &[indexed(image, bbox)], n)?, KEYPOINT_POOL)?;
        let original = bbox.map(|v| v as f64 / scale);
        let [x1, y1, x2, y2] = original;
        let (cx, cy) = ((x1 + x2) / 2.0, (y1 + y2) / 2.0);
        let (bw, bh) = ((x2 - x1) * BOX_EXPANSION, (y2 - y1) * BOX_EXPANSION);
        let (x0, y0) = (cx - bw / 2.0, cy - bh / 2.0);
        let (cols, rows) = (bw.ceil().max(1.0), bh.ceil().max(1.0));
        let (sx, sy) = (bw / cols, bh / rows);
        // Both heads' maps as one batch: one resize, one soft-argmax and spread, one
        // readback of each for the image.
        let logits = self
            .keypoint_heads
            .iter()
            .take(TEST_HEADS)
            .map(|head| head.forward(&pooled))
            .collect::<Result<Vec<Var>>>()?;
        let maps = concat(&logits.iter().map(Var::value).collect::<Vec<_>>())?;
        let resized = bicubic(&maps, [rows as usize, cols as usize])?;
        let coords = soft_argmax(&resized)?;
        let spread = soft_argmax_spread(&resized, &coords)?.to_vec()?;
        let cells = coords.to_vec()?;
        let landmarks = self.config.keypoints.landmarks;
        let detection = Detection {
            bbox: original,
            score: top.score,
            landmarks: per_head(&cells, landmarks, |c| {
                [x0 + c[0] as f64 * sx, y0 + c[1] as f64 * sy]
            }),
            spreads: per_head(&spread, landmarks, |v| {
                [
                    v[0] as f64 * sx * sx,
                    v[1] as f64 * sx * sy,
                    v[2] as f64 * sy * sy,
                ]
            }),
        };
        Ok(detection)
    }
}

/// Values read back for every head's `landmarks` maps, `K` per map, split by
/// head and each map's values turned into the image's by `to_image`.
fn per_head<const K: usize>(
    values: &[f32],
    landmarks: usize,
    to_image: impl Fn(&[f32]) -> [f64; K],
) -> Vec<Vec<[f64; K]>> {
    values
        .chunks_exact(K * landmarks)
        .map(|head| head.chunks_exact(K).map(&to_image).collect())
        .collect()
}
