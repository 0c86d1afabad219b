//! Inference (ROPE-SPEC section 3): the top-scoring detection of each image
//! and its landmarks by the soft-argmax path of heads 1 and 2 (head 1 alone
//! for the ablations): the box expanded 1.005 about its centre, the 112x112
//! logits resized bicubically to the box's size in image pixels, softmax,
//! expectation over cell centres, mapped back to the image.

use image::RgbImage;

use crate::autograd::{no_grad, Var};
use crate::error::Result;
use crate::geometry::boxes::BoxXyxy;
use crate::model::input::prepare;
use crate::model::proposals::{
    box_detections, rpn_head_layout, rpn_proposals, BoxHeadConfig, ProposalConfig,
};
use crate::model::rope::{Rope, BOX_POOL, KEYPOINT_POOL};
use crate::ops::bicubic::bicubic;
use crate::ops::roi_align::roi_boxes;
use crate::ops::soft_argmax::soft_argmax;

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
        let [n, _, h, w] = features.value().dims4("rope_detect")?;
        let [_, _, ih, iw] = input.pixels.dims4("rope_detect")?;
        let anchors = self.anchors.grid_anchors(h, w, ih / h, iw / w);
        let a = self.anchors.anchors_per_location();
        let (objectness, deltas) = self.rpn.forward(&features)?;
        let (obj_host, deltas_host) = (objectness.value().to_vec()?, deltas.value().to_vec()?);
        let plane = a * h * w;
        let cfg = ProposalConfig {
            pre_nms_top_n: self.config.rpn.pre_nms_test,
            post_nms_top_n: self.config.rpn.post_nms_test,
            ..ProposalConfig::test()
        };
        let mut rois = Vec::new();
        let mut owner = Vec::new();
        for i in 0..n {
            let (scores, image_deltas) = rpn_head_layout(
                &obj_host[i * plane..(i + 1) * plane],
                &deltas_host[i * 4 * plane..(i + 1) * 4 * plane],
                a,
                h,
                w,
            );
            let size = (input.sizes[i].0 as f32, input.sizes[i].1 as f32);
            for (b, _) in rpn_proposals(&scores, &image_deltas, &anchors, size, &cfg) {
                rois.push([i as f32, b[0], b[1], b[2], b[3]]);
                owner.push(i);
            }
        }
        let mut detections = vec![None; n];
        if rois.is_empty() {
            return Ok(detections);
        }
        let pooled = features.roi_align(&roi_boxes(gpu, &rois, n)?, BOX_POOL)?;
        let (class_logits, box_deltas) = self.box_head.forward(&pooled)?;
        let (logits_host, deltas_host) =
            (class_logits.value().to_vec()?, box_deltas.value().to_vec()?);
        for (i, slot) in detections.iter_mut().enumerate() {
            let mine: Vec<usize> = (0..rois.len()).filter(|&r| owner[r] == i).collect();
            let logits: Vec<[f32; 2]> = mine
                .iter()
                .map(|&r| [logits_host[2 * r], logits_host[2 * r + 1]])
                .collect();
            let deltas: Vec<[f32; 8]> = mine
                .iter()
                .map(|&r| std::array::from_fn(|c| deltas_host[8 * r + c]))
                .collect();
            let proposals: Vec<BoxXyxy> = mine
                .iter()
                .map(|&r| [rois[r][1], rois[r][2], rois[r][3], rois[r][4]])
                .collect();
            let size = (input.sizes[i].0 as f32, input.sizes[i].1 as f32);
            let found = box_detections(&logits, &deltas, &proposals, size, &BoxHeadConfig::rope());
            if let Some(top) = found.first() {
                let landmarks = self.landmarks(&features, i, &top.bbox, input.scale)?;
                *slot = Some(Detection {
                    bbox: top.bbox.map(|v| v as f64 / input.scale),
                    score: top.score,
                    landmarks,
                });
            }
        }
        Ok(detections)
    }

    /// The landmarks of the test-time heads for the box `bbox` (network pixels) of image `image`.
    fn landmarks(
        &self,
        features: &Var,
        image: usize,
        bbox: &BoxXyxy,
        scale: f64,
    ) -> Result<Vec<Vec<[f64; 2]>>> {
        let gpu = features.value().gpu();
        let indexed = [image as f32, bbox[0], bbox[1], bbox[2], bbox[3]];
        let n = features.shape()[0];
        let pooled = features.roi_align(&roi_boxes(gpu, &[indexed], n)?, KEYPOINT_POOL)?;
        let [x1, y1, x2, y2] = bbox.map(|v| v as f64 / scale);
        let (cx, cy) = ((x1 + x2) / 2.0, (y1 + y2) / 2.0);
        let (bw, bh) = ((x2 - x1) * BOX_EXPANSION, (y2 - y1) * BOX_EXPANSION);
        let (x0, y0) = (cx - bw / 2.0, cy - bh / 2.0);
        let (cols, rows) = (bw.ceil().max(1.0), bh.ceil().max(1.0));
        self.keypoint_heads
            .iter()
            .take(TEST_HEADS)
            .map(|head| {
                let logits = head.forward(&pooled)?;
                let resized = bicubic(logits.value(), [rows as usize, cols as usize])?;
                let cells = soft_argmax(&resized)?.to_vec()?;
                Ok(cells
                    .chunks_exact(2)
                    .map(|c| [x0 + c[0] as f64 * bw / cols, y0 + c[1] as f64 * bh / rows])
                    .collect())
            })
            .collect()
    }
}
