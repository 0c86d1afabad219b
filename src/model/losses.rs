//! The seven training losses of ROPE (ROPE-SPEC section 2): RPN objectness and
//! box, box classifier and regression, and one JSD heatmap loss per keypoint
//! head. The GPU runs the network; the sampling between the heads (anchor and
//! RoI matching, proposals) runs on the CPU from one readback of the RPN.

use rand::Rng;

use crate::autograd::Var;
use crate::data::sample::Sample;
use crate::data::targets::{roi_targets, GRID};
use crate::error::Result;
use crate::geometry::boxes::BoxXyxy;
use crate::model::input::NetworkInput;
use crate::model::proposals::{box_head_targets, rpn_targets, BoxHeadSample};
use crate::model::rope::{Rope, BOX_POOL, KEYPOINT_POOL};
use crate::model::rpn::indexed;
use crate::ops::det_loss::Reduction;
use crate::ops::roi_align::roi_boxes;
use crate::tensor::Tensor;

/// torchvision's smooth-L1 beta for both box losses.
const BOX_BETA: f32 = 1.0 / 9.0;

/// The ground truth of one image, in network-input pixels.
#[derive(Clone, Debug)]
pub struct ImageTargets {
    pub bbox: BoxXyxy,
    pub landmarks: Vec<[f64; 2]>,
}

impl ImageTargets {
    /// A sample's box and landmarks at the network's `scale`.
    pub fn from_sample(sample: &Sample, scale: f64) -> Self {
        ImageTargets {
            bbox: sample.bbox.map(|v| (v * scale) as f32),
            landmarks: sample
                .landmarks_2d
                .iter()
                .map(|p| [p[0] * scale, p[1] * scale])
                .collect(),
        }
    }
}

/// Named loss parts, each [1]; the total is their sum.
pub struct Losses {
    pub parts: Vec<(String, Var)>,
}

impl Losses {
    pub fn total(&self) -> Result<Var> {
        let mut parts = self.parts.iter().map(|(_, v)| v.clone());
        let first = parts.next().expect("losses have parts");
        parts.try_fold(first, |sum, v| sum.add(&v))
    }
}

impl Rope {
    /// The losses of one training batch (`targets[n]` belongs to image n);
    /// `rng` drives the anchor and RoI sampling.
    pub fn losses(
        &self,
        input: &NetworkInput,
        targets: &[ImageTargets],
        rng: &mut impl Rng,
    ) -> Result<Losses> {
        self.losses_from(input, targets, None, rng)
    }

    /// The losses with the box and keypoint heads fed `proposals` (per image)
    /// instead of the RPN's. The RPN's proposals are not a differentiable
    /// input of the heads' losses, so with them fixed the total loss is a
    /// smooth function of every parameter: what a gradient check needs.
    pub fn losses_with_proposals(
        &self,
        input: &NetworkInput,
        targets: &[ImageTargets],
        proposals: &[Vec<BoxXyxy>],
        rng: &mut impl Rng,
    ) -> Result<Losses> {
        self.losses_from(input, targets, Some(proposals), rng)
    }

    fn losses_from(
        &self,
        input: &NetworkInput,
        targets: &[ImageTargets],
        fixed_proposals: Option<&[Vec<BoxXyxy>]>,
        rng: &mut impl Rng,
    ) -> Result<Losses> {
        let gpu = input.pixels.gpu();
        let batch_statistics = !self.frozen_batch_norm;
        let features = self.features(&Var::constant(input.pixels.clone()), batch_statistics)?;
        let [n, _, h, w] = features.value().dims4("rope_losses")?;
        let rpn = self.rpn_pass(&features, input, true)?;
        let (a, anchors) = (rpn.anchors_per_location(), &rpn.anchors);
        let (objectness, deltas) = (&rpn.objectness, &rpn.deltas);

        // RPN: targets laid out as the head's [N, A, h, w] and [N, 4A, h, w].
        let plane = a * h * w;
        let mut obj_target = vec![0.0; n * plane];
        let mut obj_weight = vec![0.0; n * plane];
        let mut box_target = vec![0.0; 4 * n * plane];
        let mut box_weight = vec![0.0; 4 * n * plane];
        let cfg = &self.config.rpn;
        let mut samples: Vec<_> = targets
            .iter()
            .map(|t| {
                rpn_targets(
                    anchors,
                    &[t.bbox],
                    cfg.batch_per_image,
                    cfg.positive_fraction,
                    rng,
                )
            })
            .collect();
        // Both RPN losses are normalised by the anchors sampled in the whole batch.
        let total: usize = samples.iter().map(|s| s.len()).sum();
        for (i, sample) in samples.iter_mut().enumerate() {
            sample.normalise_over(total);
            for anchor in 0..anchors.len() {
                let (loc, ai) = (anchor / a, anchor % a);
                let at = i * plane + ai * h * w + loc;
                obj_target[at] = sample.objectness_target[anchor];
                obj_weight[at] = sample.objectness_weight[anchor];
                for c in 0..4 {
                    let at = (i * 4 * a + ai * 4 + c) * h * w + loc;
                    box_target[at] = sample.box_target[anchor][c];
                    box_weight[at] = sample.box_weight[anchor];
                }
            }
        }
        let upload = |v: &[f32], like: &Var| Tensor::from_f32(gpu, v, like.shape());
        let mut parts = vec![
            (
                "rpn_objectness".to_string(),
                objectness.weighted_bce_with_logits(
                    &upload(&obj_target, objectness)?,
                    &upload(&obj_weight, objectness)?,
                    Reduction::Sum,
                )?,
            ),
            (
                "rpn_box".to_string(),
                deltas.weighted_smooth_l1(
                    &upload(&box_target, deltas)?,
                    &upload(&box_weight, deltas)?,
                    BOX_BETA,
                    Reduction::Sum,
                )?,
            ),
        ];

        let proposals = fixed_proposals.unwrap_or(&rpn.proposals);

        // Box head on the sampled proposals (GT boxes appended).
        let mut rois = Vec::new();
        let mut labels = Vec::new();
        let mut regression = Vec::new();
        let mut regression_weight = Vec::new();
        let mut keypoint_rois = Vec::new();
        let mut keypoint_gt = Vec::new();
        let mut samples = Vec::with_capacity(n);
        for (found, t) in proposals.iter().zip(targets) {
            samples.push(box_head_targets(
                found,
                &[t.bbox],
                self.config.box_head.batch_per_image,
                self.config.box_head.positive_fraction,
                rng,
            ));
        }
        let total: usize = samples.iter().map(|s| s.len()).sum();
        let cap = self.config.keypoints.rois_per_image;
        for (i, sample) in samples.iter_mut().enumerate() {
            sample.normalise_over(total);
            for (k, roi) in sample.rois.iter().enumerate() {
                rois.push(indexed(i, roi));
                labels.push(sample.labels[k]);
                regression.push(sample.regression[k]);
                regression_weight.push(sample.box_weight[k]);
            }
            for roi in keypoint_boxes(sample, &targets[i].bbox, cap) {
                keypoint_rois.push(indexed(i, &roi));
                keypoint_gt.push(i);
            }
        }
        let r = rois.len();
        let boxes = roi_boxes(gpu, &rois, n)?;
        let (class_logits, box_deltas) = self
            .box_head
            .forward(&features.roi_align(&boxes, BOX_POOL)?)?;
        let mut reg_target = vec![0.0; r * 8];
        let mut reg_weight = vec![0.0; r * 8];
        // Only the object class's deltas (columns 4..8) regress.
        for (k, (d, &weight)) in regression.iter().zip(&regression_weight).enumerate() {
            reg_target[k * 8 + 4..k * 8 + 8].copy_from_slice(d);
            reg_weight[k * 8 + 4..k * 8 + 8].fill(weight);
        }
        parts.push((
            "box_classifier".to_string(),
            class_logits.cross_entropy(&Tensor::from_u32(gpu, &labels, &[r])?, Reduction::Mean)?,
        ));
        parts.push((
            "box_regression".to_string(),
            box_deltas.weighted_smooth_l1(
                &upload(&reg_target, &box_deltas)?,
                &upload(&reg_weight, &box_deltas)?,
                BOX_BETA,
                Reduction::Sum,
            )?,
        ));

        // Keypoint heads on the positive RoIs, each against its own sigma.
        let heads = self.keypoint_heads.len();
        let landmarks = self.config.keypoints.landmarks;
        if keypoint_rois.is_empty() {
            for h in 0..heads {
                let zero = Var::constant(Tensor::zeros(gpu, &[1])?);
                parts.push((format!("keypoint_{}", h + 1), zero));
            }
            return Ok(Losses { parts });
        }
        let k = keypoint_rois.len();
        let map = GRID * GRID;
        let mut maps = vec![vec![0.0f32; k * landmarks * map]; heads];
        let mut mask = vec![0u32; k * landmarks];
        for (j, (roi, &i)) in keypoint_rois.iter().zip(&keypoint_gt).enumerate() {
            let roi = [roi[1], roi[2], roi[3], roi[4]].map(f64::from);
            let (iw, ih) = (input.sizes[i].0 as u32, input.sizes[i].1 as u32);
            let t = roi_targets(&targets[i].landmarks, roi, iw, ih);
            for (l, &valid) in t.valid.iter().enumerate() {
                mask[j * landmarks + l] = valid as u32;
            }
            for (head, out) in maps.iter_mut().enumerate() {
                let src = &t.maps[head * landmarks * map..(head + 1) * landmarks * map];
                out[j * landmarks * map..(j + 1) * landmarks * map].copy_from_slice(src);
            }
        }
        let shape = [k, landmarks, GRID, GRID];
        let mask = Tensor::from_u32(gpu, &mask, &[k * landmarks])?;
        let pooled = features.roi_align(&roi_boxes(gpu, &keypoint_rois, n)?, KEYPOINT_POOL)?;
        for (h, head) in self.keypoint_heads.iter().enumerate() {
            let logits = head.forward(&pooled)?;
            let target = Tensor::from_f32(gpu, &maps[h], &shape)?;
            parts.push((
                format!("keypoint_{}", h + 1),
                logits.jsd_loss(&target, &mask)?,
            ));
        }
        Ok(Losses { parts })
    }
}

/// The keypoint heads' RoIs of one image: all sampled positives (torchvision),
/// or with a cap the GT box and then sampled positives. Uncapped, with the
/// spec's 128 positives per image, the appended GT box is nearly always among
/// them; a cap of a few would mostly drop it, and it is the one RoI that holds
/// every landmark (the others cut off landmarks near the box edges, which then
/// go unsupervised).
fn keypoint_boxes(sample: &BoxHeadSample, gt: &BoxXyxy, cap: Option<usize>) -> Vec<BoxXyxy> {
    let positives = sample
        .rois
        .iter()
        .zip(&sample.labels)
        .filter(|(_, &label)| label == 1)
        .map(|(roi, _)| *roi);
    match cap {
        None => positives.collect(),
        Some(cap) => std::iter::once(*gt)
            .chain(positives.filter(|roi| roi != gt))
            .take(cap)
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(rois: &[BoxXyxy], labels: &[u32]) -> BoxHeadSample {
        let n = rois.len();
        BoxHeadSample {
            rois: rois.to_vec(),
            labels: labels.to_vec(),
            regression: vec![[0.0; 4]; n],
            matched_gt: labels.iter().map(|&l| (l == 1).then_some(0)).collect(),
            num_positive: labels.iter().filter(|&&l| l == 1).count(),
            class_weight: vec![1.0; n],
            box_weight: vec![1.0; n],
        }
    }

    #[test]
    fn a_cap_keeps_the_gt_box_first_and_no_negatives() {
        let gt = [10.0, 10.0, 50.0, 60.0];
        let (a, b, neg) = ([12.0, 8.0, 47.0, 55.0], [9.0, 14.0, 52.0, 63.0], [0.0; 4]);
        // GT not drawn: it comes first anyway
        let s = sample(&[a, b, neg], &[1, 1, 0]);
        assert_eq!(keypoint_boxes(&s, &gt, Some(2)), [gt, a]);
        assert_eq!(keypoint_boxes(&s, &gt, None), [a, b]);
        // GT drawn after another positive: first, and once
        let s = sample(&[a, gt, b, neg], &[1, 1, 1, 0]);
        assert_eq!(keypoint_boxes(&s, &gt, Some(2)), [gt, a]);
        assert_eq!(keypoint_boxes(&s, &gt, Some(8)), [gt, a, b]);
        assert_eq!(keypoint_boxes(&s, &gt, None), [a, gt, b]);
    }
}
