//! The CPU steps of torchvision 0.7's Keypoint R-CNN between the GPU heads, for one image:
//! RPN proposals (`RegionProposalNetwork.filter_proposals`), box-head detections
//! (`RoIHeads.postprocess_detections`), and the training targets of both heads
//! (`assign_targets_to_anchors`, `select_training_samples`).
//!
//! # Losses
//!
//! The targets carry weights that turn torchvision's loss normalisation into plain weighted
//! sums, with `smooth_l1(x) = 0.5 x^2 / beta` if `|x| < beta`, else `|x| - 0.5 beta`, and
//! `beta = 1/9`:
//! - RPN objectness: `sum_i objectness_weight[i] * bce_with_logits(logit[i], objectness_target[i])`
//!   over all anchors (torchvision: the mean over the sampled anchors);
//! - RPN boxes: `sum_i box_weight[i] * sum_c smooth_l1(delta[i][c] - box_target[i][c])`
//!   (torchvision: the sum over the positives divided by the number of sampled anchors);
//! - box-head classes: `sum_r class_weight[r] * cross_entropy(logits[r], labels[r])` over the
//!   sampled RoIs (torchvision: the mean);
//! - box-head boxes: `sum_r box_weight[r] * sum_c smooth_l1(deltas[r][4 + c] - regression[r][c])`,
//!   the object class's deltas only (torchvision: the sum over positives divided by the number
//!   of sampled RoIs).
//!
//! The weights are `1 / n` with `n` this image's sampled count. torchvision normalises by the
//! count over the whole batch: for several images call `normalise_over` on each sample with
//! the sum of their `len()`s.

use super::sampling::{sample_balanced, Match, Matcher};
use crate::geometry::{clip_to_image, nms, BoxCoder, BoxXyxy};
use rand::Rng;

/// Proposal filtering of the RPN, torchvision's `RegionProposalNetwork` settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProposalConfig {
    /// Anchors kept by objectness before NMS.
    pub pre_nms_top_n: usize,
    /// Proposals kept after NMS.
    pub post_nms_top_n: usize,
    /// NMS IoU threshold.
    pub nms_iou: f32,
    /// Proposals narrower or lower than this (pixels) are dropped.
    pub min_size: f32,
}

impl ProposalConfig {
    /// Training: 2000 before NMS, 2000 after, NMS 0.7.
    pub fn train() -> Self {
        Self {
            pre_nms_top_n: 2000,
            post_nms_top_n: 2000,
            nms_iou: 0.7,
            min_size: 1e-3,
        }
    }

    /// Inference: 1000 before NMS, 1000 after, NMS 0.7.
    pub fn test() -> Self {
        Self {
            pre_nms_top_n: 1000,
            post_nms_top_n: 1000,
            ..Self::train()
        }
    }
}

/// Reorders the RPN head's outputs from `[A, H, W]` objectness and `[4A, H, W]` deltas to
/// torchvision's `concat_box_prediction_layers` order: location-major (row-major over the
/// `h x w` map), the location's `A` anchors innermost, which is the order of
/// `AnchorGenerator::grid_anchors`. Delta channel `a * 4 + c` is coordinate `c` of anchor `a`.
///
/// # Panics
/// If the slice lengths are not `A * h * w` and `4 * A * h * w`.
pub fn rpn_head_layout(
    objectness_chw: &[f32],
    deltas_chw: &[f32],
    anchors_per_location: usize,
    h: usize,
    w: usize,
) -> (Vec<f32>, Vec<[f32; 4]>) {
    let (a, hw) = (anchors_per_location, h * w);
    assert_eq!(objectness_chw.len(), a * hw, "objectness must be [A, H, W]");
    assert_eq!(deltas_chw.len(), 4 * a * hw, "deltas must be [4A, H, W]");
    let mut objectness = Vec::with_capacity(a * hw);
    let mut deltas = Vec::with_capacity(a * hw);
    for p in 0..hw {
        for k in 0..a {
            objectness.push(objectness_chw[k * hw + p]);
            deltas.push(std::array::from_fn(|c| deltas_chw[(k * 4 + c) * hw + p]));
        }
    }
    (objectness, deltas)
}

/// The proposals of one image (one feature level), highest objectness first, each with its
/// objectness logit (torchvision 0.7 keeps logits; no sigmoid).
///
/// Inputs are per anchor, in `AnchorGenerator::grid_anchors` order (see `rpn_head_layout`).
/// `image_size` is `(width, height)` of the image itself, not of the padded batch. Steps:
/// the `pre_nms_top_n` best logits (ties keep anchor order; NaN ranks lowest), decoded with
/// `BoxCoder::rpn()`, clipped, boxes under `min_size` dropped, NMS, the first `post_nms_top_n`.
///
/// # Panics
/// If `objectness`, `deltas` and `anchors` differ in length.
pub fn rpn_proposals(
    objectness: &[f32],
    deltas: &[[f32; 4]],
    anchors: &[BoxXyxy],
    image_size: (f32, f32),
    cfg: &ProposalConfig,
) -> Vec<(BoxXyxy, f32)> {
    assert_eq!(objectness.len(), anchors.len(), "one logit per anchor");
    assert_eq!(deltas.len(), anchors.len(), "one delta per anchor");
    let coder = BoxCoder::rpn();
    let (width, height) = image_size;
    let mut boxes = Vec::new();
    let mut scores = Vec::new();
    for i in top_n_descending(objectness, cfg.pre_nms_top_n) {
        let b = clip_to_image(&coder.decode(&deltas[i], &anchors[i]), width, height);
        if big_enough(&b, cfg.min_size) {
            boxes.push(b);
            scores.push(objectness[i]);
        }
    }
    // `nms` sorts stably by score with NaN last, so the order above carries through.
    nms(&boxes, &scores, cfg.nms_iou)
        .into_iter()
        .take(cfg.post_nms_top_n)
        .map(|k| (boxes[k], scores[k]))
        .collect()
}

/// Post-processing of the box head, torchvision's `RoIHeads` inference settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxHeadConfig {
    /// Detections need an object probability strictly above this.
    pub score_threshold: f32,
    /// NMS IoU threshold.
    pub nms_iou: f32,
    /// At most this many detections per image.
    pub detections: usize,
    /// Boxes narrower or lower than this (pixels) are dropped.
    pub min_size: f32,
}

impl BoxHeadConfig {
    /// ROPE's (torchvision's defaults): score > 0.05, NMS 0.5, 100 detections.
    pub fn rope() -> Self {
        Self {
            score_threshold: 0.05,
            nms_iou: 0.5,
            detections: 100,
            min_size: 1e-2,
        }
    }
}

/// One detected object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// The box, clipped to the image.
    pub bbox: BoxXyxy,
    /// Softmax probability of the object class.
    pub score: f32,
}

/// The detections of one image from the box head's outputs on its proposals, highest score
/// first. Two classes (background, object): softmax probabilities, the object class's deltas
/// (columns 4..8) decoded with `BoxCoder::box_head()`, clipped, kept if the score is above
/// the threshold and the box not too small, NMS, at most `detections`.
///
/// # Panics
/// If `class_logits`, `deltas` and `proposals` differ in length.
pub fn box_detections(
    class_logits: &[[f32; 2]],
    deltas: &[[f32; 8]],
    proposals: &[BoxXyxy],
    image_size: (f32, f32),
    cfg: &BoxHeadConfig,
) -> Vec<Detection> {
    assert_eq!(
        class_logits.len(),
        proposals.len(),
        "one logit pair per RoI"
    );
    assert_eq!(deltas.len(), proposals.len(), "one delta row per RoI");
    let coder = BoxCoder::box_head();
    let (width, height) = image_size;
    let mut boxes = Vec::new();
    let mut scores = Vec::new();
    for ((logits, d), p) in class_logits.iter().zip(deltas).zip(proposals) {
        let score = object_probability(logits);
        // A NaN score (NaN logits) fails this comparison and is dropped.
        if score > cfg.score_threshold {
            let b = clip_to_image(&coder.decode(&[d[4], d[5], d[6], d[7]], p), width, height);
            if big_enough(&b, cfg.min_size) {
                boxes.push(b);
                scores.push(score);
            }
        }
    }
    nms(&boxes, &scores, cfg.nms_iou)
        .into_iter()
        .take(cfg.detections)
        .map(|k| Detection {
            bbox: boxes[k],
            score: scores[k],
        })
        .collect()
}

/// The RPN's training targets for one image, full length (one entry per anchor) so that the
/// caller can upload them as they are; see the module docs for the loss they define.
#[derive(Clone, Debug, PartialEq)]
pub struct RpnSample {
    /// Sampled anchors: positives first (in drawn order), then negatives.
    pub sampled: Vec<usize>,
    /// How many of `sampled` are positives.
    pub num_positive: usize,
    /// 1 on positive anchors, else 0.
    pub objectness_target: Vec<f32>,
    /// `1 / n` on sampled anchors, else 0.
    pub objectness_weight: Vec<f32>,
    /// `BoxCoder::rpn()` deltas from each positive anchor to its GT box; zeros elsewhere.
    pub box_target: Vec<[f32; 4]>,
    /// `1 / n` on positive anchors, else 0.
    pub box_weight: Vec<f32>,
}

impl RpnSample {
    /// Number of sampled anchors.
    pub fn len(&self) -> usize {
        self.sampled.len()
    }

    /// Whether no anchor was sampled.
    pub fn is_empty(&self) -> bool {
        self.sampled.is_empty()
    }

    /// Sets the weights to `1 / total_sampled` (0 if it is 0): pass the sum of `len()` over
    /// the batch to normalise like torchvision over several images.
    pub fn normalise_over(&mut self, total_sampled: usize) {
        let w = inverse(total_sampled);
        for (j, &i) in self.sampled.iter().enumerate() {
            self.objectness_weight[i] = w;
            if j < self.num_positive {
                self.box_weight[i] = w;
            }
        }
    }
}

/// Matches the anchors to the GT boxes with `Matcher::rpn()` and samples `batch` of them,
/// `positive_fraction` positive at most (ROPE: 256 and 0.5). No GT: negatives only.
pub fn rpn_targets(
    anchors: &[BoxXyxy],
    gt: &[BoxXyxy],
    batch: usize,
    positive_fraction: f32,
    rng: &mut (impl Rng + ?Sized),
) -> RpnSample {
    let matches = Matcher::rpn().match_boxes(gt, anchors);
    let drawn = sample_balanced(&matches, batch, positive_fraction, rng);
    let n = anchors.len();
    let coder = BoxCoder::rpn();
    let mut sample = RpnSample {
        num_positive: drawn.positives.len(),
        objectness_target: vec![0.0; n],
        objectness_weight: vec![0.0; n],
        box_target: vec![[0.0; 4]; n],
        box_weight: vec![0.0; n],
        sampled: drawn.positives,
    };
    for &i in &sample.sampled {
        let g = matched(matches[i]);
        sample.objectness_target[i] = 1.0;
        sample.box_target[i] = coder.encode(&gt[g], &anchors[i]);
    }
    sample.sampled.extend(drawn.negatives);
    sample.normalise_over(sample.sampled.len());
    sample
}

/// The box head's training RoIs for one image; see the module docs for the loss they define.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxHeadSample {
    /// Sampled RoIs: positives first (in drawn order), then negatives.
    pub rois: Vec<BoxXyxy>,
    /// 1 (object) for positives, 0 (background) for negatives.
    pub labels: Vec<u32>,
    /// `BoxCoder::box_head()` deltas from each positive RoI to its GT box; zeros for negatives.
    pub regression: Vec<[f32; 4]>,
    /// The GT box of each positive (for the keypoint targets); `None` for negatives.
    pub matched_gt: Vec<Option<usize>>,
    /// How many of `rois` are positives.
    pub num_positive: usize,
    /// `1 / n` for every RoI.
    pub class_weight: Vec<f32>,
    /// `1 / n` for positives, 0 for negatives.
    pub box_weight: Vec<f32>,
}

impl BoxHeadSample {
    /// Number of sampled RoIs.
    pub fn len(&self) -> usize {
        self.rois.len()
    }

    /// Whether no RoI was sampled.
    pub fn is_empty(&self) -> bool {
        self.rois.is_empty()
    }

    /// Sets the weights to `1 / total_sampled` (0 if it is 0): pass the sum of `len()` over
    /// the batch to normalise like torchvision over several images.
    pub fn normalise_over(&mut self, total_sampled: usize) {
        let w = inverse(total_sampled);
        self.class_weight = vec![w; self.rois.len()];
        self.box_weight = (0..self.rois.len())
            .map(|r| if r < self.num_positive { w } else { 0.0 })
            .collect();
    }
}

/// torchvision's `select_training_samples` for one image: the GT boxes are appended to the
/// proposals (so every GT is a positive candidate of itself), matched with
/// `Matcher::box_head()`, and `batch` RoIs sampled, `positive_fraction` positive at most
/// (ROPE: 512 and 0.25). A GT is sampled for sure only while there are at most
/// `batch * positive_fraction` positives. No GT: negatives only.
pub fn box_head_targets(
    proposals: &[BoxXyxy],
    gt: &[BoxXyxy],
    batch: usize,
    positive_fraction: f32,
    rng: &mut (impl Rng + ?Sized),
) -> BoxHeadSample {
    let candidates: Vec<BoxXyxy> = proposals.iter().chain(gt).copied().collect();
    let matches = Matcher::box_head().match_boxes(gt, &candidates);
    let drawn = sample_balanced(&matches, batch, positive_fraction, rng);
    let coder = BoxCoder::box_head();
    let mut sample = BoxHeadSample {
        rois: Vec::with_capacity(drawn.len()),
        labels: Vec::with_capacity(drawn.len()),
        regression: Vec::with_capacity(drawn.len()),
        matched_gt: Vec::with_capacity(drawn.len()),
        num_positive: drawn.positives.len(),
        class_weight: Vec::new(),
        box_weight: Vec::new(),
    };
    for &i in &drawn.positives {
        let g = matched(matches[i]);
        sample.rois.push(candidates[i]);
        sample.labels.push(1);
        sample.regression.push(coder.encode(&gt[g], &candidates[i]));
        sample.matched_gt.push(Some(g));
    }
    for &i in &drawn.negatives {
        sample.rois.push(candidates[i]);
        sample.labels.push(0);
        sample.regression.push([0.0; 4]);
        sample.matched_gt.push(None);
    }
    sample.normalise_over(sample.rois.len());
    sample
}

/// The GT of a sampled positive (the sampler only draws `Match::Gt` as positives).
fn matched(m: Match) -> usize {
    match m {
        Match::Gt(g) => g,
        other => unreachable!("sampled positive matched {other:?}"),
    }
}

fn inverse(n: usize) -> f32 {
    if n == 0 {
        0.0
    } else {
        1.0 / n as f32
    }
}

/// torchvision's `remove_small_boxes` test, written so that NaN coordinates fail it.
fn big_enough(b: &BoxXyxy, min_size: f32) -> bool {
    b[2] - b[0] >= min_size && b[3] - b[1] >= min_size
}

/// Softmax probability of class 1 of two, shifted by the max like torch's softmax.
fn object_probability(logits: &[f32; 2]) -> f32 {
    let m = logits[0].max(logits[1]);
    let (e0, e1) = ((logits[0] - m).exp(), (logits[1] - m).exp());
    e1 / (e0 + e1)
}

/// Indices of the `n` highest scores, descending, ties in index order, NaN lowest: the head
/// of a stable descending sort, found by selection first so 57600 anchors cost O(N).
fn top_n_descending(scores: &[f32], n: usize) -> Vec<usize> {
    let rank = |i: usize| {
        if scores[i].is_nan() {
            f32::NEG_INFINITY
        } else {
            scores[i]
        }
    };
    // A total order (score descending, then index), so selection plus sort equals a stable sort.
    let before = |i: &usize, j: &usize| rank(*j).total_cmp(&rank(*i)).then(i.cmp(j));
    let mut order: Vec<usize> = (0..scores.len()).collect();
    if n == 0 {
        return Vec::new();
    }
    if n < order.len() {
        order.select_nth_unstable_by(n - 1, before);
        order.truncate(n);
    }
    order.sort_unstable_by(before);
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{iou, AnchorGenerator};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::collections::HashSet;

    const IMAGE: (f32, f32) = (640.0, 480.0);

    fn close(a: &BoxXyxy, b: &BoxXyxy, tol: f32) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    fn config(pre: usize, post: usize) -> ProposalConfig {
        ProposalConfig {
            pre_nms_top_n: pre,
            post_nms_top_n: post,
            ..ProposalConfig::train()
        }
    }

    /// Proposals from anchors with zero deltas: the anchors themselves, clipped.
    fn propose(anchors: &[BoxXyxy], logits: &[f32], cfg: &ProposalConfig) -> Vec<(BoxXyxy, f32)> {
        rpn_proposals(logits, &vec![[0.0; 4]; anchors.len()], anchors, IMAGE, cfg)
    }

    #[test]
    fn configs_are_torchvisions() {
        assert_eq!(ProposalConfig::train(), config(2000, 2000));
        assert_eq!(
            (
                ProposalConfig::test().pre_nms_top_n,
                ProposalConfig::test().post_nms_top_n
            ),
            (1000, 1000)
        );
        let t = ProposalConfig::train();
        assert_eq!((t.nms_iou, t.min_size), (0.7, 1e-3));
        let r = BoxHeadConfig::rope();
        assert_eq!(
            (r.score_threshold, r.nms_iou, r.detections, r.min_size),
            (0.05, 0.5, 100, 1e-2)
        );
    }

    #[test]
    fn head_layout_by_hand() {
        // A = 2 anchors on a 1 x 2 map. Objectness [A, H, W] = [a0p0, a0p1, a1p0, a1p1].
        let objectness = [0.0, 1.0, 2.0, 3.0];
        // Deltas [4A, H, W]: channel c, pixel p holds 10 c + p.
        let deltas: Vec<f32> = (0..8)
            .flat_map(|c| [10.0 * c as f32, 10.0 * c as f32 + 1.0])
            .collect();
        let (o, d) = rpn_head_layout(&objectness, &deltas, 2, 1, 2);
        assert_eq!(o, vec![0.0, 2.0, 1.0, 3.0]);
        assert_eq!(
            d,
            vec![
                [0.0, 10.0, 20.0, 30.0],
                [40.0, 50.0, 60.0, 70.0],
                [1.0, 11.0, 21.0, 31.0],
                [41.0, 51.0, 61.0, 71.0],
            ]
        );
    }

    #[test]
    fn head_layout_follows_grid_anchors() {
        let (a, h, w) = (3, 2, 3);
        let hw = h * w;
        // Objectness of anchor k at (y, x) encodes (k, y, x); its deltas repeat it per coordinate.
        let code = |k: usize, y: usize, x: usize| (100 * k + 10 * y + x) as f32;
        let mut objectness = vec![0.0; a * hw];
        let mut deltas = vec![0.0; 4 * a * hw];
        for k in 0..a {
            for p in 0..hw {
                objectness[k * hw + p] = code(k, p / w, p % w);
                for c in 0..4 {
                    deltas[(k * 4 + c) * hw + p] = code(k, p / w, p % w) + 0.25 * c as f32;
                }
            }
        }
        let (o, d) = rpn_head_layout(&objectness, &deltas, a, h, w);
        let gen = AnchorGenerator::rope();
        let anchors = gen.grid_anchors(h, w, 4, 4);
        let cells = gen.cell_anchors();
        for y in 0..h {
            for x in 0..w {
                for (k, cell) in cells.iter().enumerate() {
                    let i = (y * w + x) * a + k;
                    assert_eq!(o[i], code(k, y, x));
                    assert_eq!(d[i], [0.0, 0.25, 0.5, 0.75].map(|c| code(k, y, x) + c));
                    let (sx, sy) = (4.0 * x as f32, 4.0 * y as f32);
                    assert_eq!(
                        anchors[i],
                        [cell[0] + sx, cell[1] + sy, cell[2] + sx, cell[3] + sy]
                    );
                }
            }
        }
    }

    #[test]
    #[should_panic(expected = "deltas must be")]
    fn head_layout_checks_lengths() {
        rpn_head_layout(&[0.0; 6], &[0.0; 23], 3, 1, 2);
    }

    #[test]
    fn proposals_decode_with_the_rpn_coder() {
        let anchors = [[100.0, 100.0, 132.0, 132.0], [300.0, 200.0, 346.0, 222.0]];
        let targets = [[90.0, 105.0, 150.0, 125.0], [310.0, 190.0, 330.0, 260.0]];
        let coder = BoxCoder::rpn();
        let deltas: Vec<[f32; 4]> = targets
            .iter()
            .zip(&anchors)
            .map(|(t, a)| coder.encode(t, a))
            .collect();
        let out = rpn_proposals(
            &[0.5, 2.0],
            &deltas,
            &anchors,
            IMAGE,
            &ProposalConfig::test(),
        );
        assert_eq!(out.len(), 2);
        // Highest logit first.
        assert_eq!((out[0].1, out[1].1), (2.0, 0.5));
        assert!(close(&out[0].0, &targets[1], 1e-3), "{:?}", out[0]);
        assert!(close(&out[1].0, &targets[0], 1e-3), "{:?}", out[1]);
    }

    /// A1 overlaps A0 (IoU 30/34 > 0.7); the rest are apart.
    const CLUSTER: [BoxXyxy; 5] = [
        [0.0, 0.0, 32.0, 32.0],
        [2.0, 0.0, 34.0, 32.0],
        [100.0, 100.0, 132.0, 132.0],
        [200.0, 100.0, 232.0, 132.0],
        [300.0, 100.0, 332.0, 132.0],
    ];
    const CLUSTER_LOGITS: [f32; 5] = [1.0, 3.0, 2.0, 0.5, -1.0];

    fn scores(p: &[(BoxXyxy, f32)]) -> Vec<f32> {
        p.iter().map(|x| x.1).collect()
    }

    #[test]
    fn top_n_then_nms_then_top_n() {
        let all = propose(&CLUSTER, &CLUSTER_LOGITS, &config(10, 10));
        // A0 is suppressed by A1; the others come out by descending logit.
        assert_eq!(scores(&all), vec![3.0, 2.0, 0.5, -1.0]);
        assert_eq!(all[0].0, CLUSTER[1]);
        // pre-NMS top 3 = A1, A2, A0; NMS removes A0: two proposals, though post allows 10.
        assert_eq!(
            scores(&propose(&CLUSTER, &CLUSTER_LOGITS, &config(3, 10))),
            vec![3.0, 2.0]
        );
        // post-NMS top 3 of the four survivors.
        assert_eq!(
            scores(&propose(&CLUSTER, &CLUSTER_LOGITS, &config(10, 3))),
            vec![3.0, 2.0, 0.5]
        );
        // A looser NMS keeps A0, in its logit place.
        let loose = ProposalConfig {
            nms_iou: 0.9,
            ..config(10, 10)
        };
        assert_eq!(
            scores(&propose(&CLUSTER, &CLUSTER_LOGITS, &loose)),
            vec![3.0, 2.0, 1.0, 0.5, -1.0]
        );
        assert!(propose(&CLUSTER, &CLUSTER_LOGITS, &config(0, 10)).is_empty());
        assert!(propose(&[], &[], &config(10, 10)).is_empty());
    }

    #[test]
    fn equal_logits_keep_anchor_order() {
        let anchors = &CLUSTER[2..];
        let out = propose(anchors, &[0.0; 3], &config(2, 10));
        let boxes: Vec<BoxXyxy> = out.iter().map(|p| p.0).collect();
        assert_eq!(boxes, vec![anchors[0], anchors[1]]);
        // Selection and full sort agree on many ties.
        let many: Vec<f32> = (0..1000).map(|i| (i % 7) as f32).collect();
        let top = top_n_descending(&many, 300);
        let mut stable: Vec<usize> = (0..1000).collect();
        stable.sort_by(|&i, &j| many[j].total_cmp(&many[i]));
        assert_eq!(top, stable[..300].to_vec());
    }

    #[test]
    fn nan_logits_rank_lowest_without_panicking() {
        let anchors = &CLUSTER[2..];
        let logits = [f32::NAN, 1.0, f32::NAN];
        let out = propose(anchors, &logits, &config(10, 10));
        assert_eq!(out.len(), 3);
        assert_eq!(out[0], (anchors[1], 1.0));
        assert!(out[1].1.is_nan() && out[2].1.is_nan());
        assert_eq!((out[1].0, out[2].0), (anchors[0], anchors[2]));
        // Cut before NMS: the NaN ones go first.
        assert_eq!(
            propose(anchors, &logits, &config(1, 10)),
            vec![(anchors[1], 1.0)]
        );
        assert_eq!(propose(anchors, &[f32::NAN; 3], &config(10, 10)).len(), 3);
        // NaN deltas make a NaN box, which the size test drops.
        let deltas = [[f32::NAN; 4], [0.0; 4], [0.0, f32::NAN, 0.0, 0.0]];
        let out = rpn_proposals(&[1.0, 0.0, 2.0], &deltas, anchors, IMAGE, &config(10, 10));
        assert_eq!(out, vec![(anchors[1], 0.0)]);
    }

    #[test]
    fn proposals_are_clipped_and_small_ones_dropped() {
        let anchors = [
            [-10.0, -10.0, 22.0, 22.0],
            [620.0, 460.0, 652.0, 492.0],
            [-50.0, -50.0, -10.0, -10.0], // outside: clipped to a point
            [0.0, 100.0, 0.0005, 120.0],  // 5e-4 wide
        ];
        let out = propose(&anchors, &[4.0, 3.0, 2.0, 1.0], &config(10, 10));
        let boxes: Vec<BoxXyxy> = out.iter().map(|p| p.0).collect();
        assert_eq!(
            boxes,
            vec![[0.0, 0.0, 22.0, 22.0], [620.0, 460.0, 640.0, 480.0]]
        );
        let lenient = ProposalConfig {
            min_size: 1e-4,
            ..config(10, 10)
        };
        assert_eq!(propose(&anchors, &[4.0, 3.0, 2.0, 1.0], &lenient).len(), 3);
    }

    const ROIS: [BoxXyxy; 6] = [
        [0.0, 0.0, 50.0, 50.0],
        [2.0, 0.0, 52.0, 50.0], // IoU 48/52 with RoI 0
        [100.0, 100.0, 150.0, 150.0],
        [200.0, 200.0, 250.0, 250.0],
        [300.0, 100.0, 350.0, 150.0],
        [600.0, 440.0, 680.0, 520.0], // crosses the image corner
    ];

    fn sigmoid(x: f32) -> f32 {
        1.0 / (1.0 + (-x).exp())
    }

    #[test]
    fn detections_threshold_nms_and_order() {
        let logits = [
            [0.0, 2.0],
            [0.0, 1.0],
            [0.0, 3.0],
            [3.0, 0.0],
            [0.0, 0.0],
            [f32::NAN, 0.0],
        ];
        let mut deltas = [[0.0; 8]; 6];
        // Background-class deltas are ignored.
        deltas[2][..4].copy_from_slice(&[100.0, 100.0, 5.0, 5.0]);
        let target = [310.0, 110.0, 340.0, 140.0];
        deltas[4][4..].copy_from_slice(&BoxCoder::box_head().encode(&target, &ROIS[4]));
        let dets = box_detections(&logits, &deltas, &ROIS, IMAGE, &BoxHeadConfig::rope());
        // RoI 1 loses NMS to RoI 0, RoI 3 (p = 0.047) and the NaN one fail the threshold.
        assert_eq!(dets.len(), 3);
        assert_eq!(dets[0].bbox, ROIS[2]);
        assert!((dets[0].score - sigmoid(3.0)).abs() < 1e-6);
        assert_eq!(dets[1].bbox, ROIS[0]);
        assert!((dets[1].score - sigmoid(2.0)).abs() < 1e-6);
        assert!(close(&dets[2].bbox, &target, 1e-3), "{:?}", dets[2]);
        assert_eq!(dets[2].score, 0.5);
        let two = BoxHeadConfig {
            detections: 2,
            ..BoxHeadConfig::rope()
        };
        assert_eq!(
            box_detections(&logits, &deltas, &ROIS, IMAGE, &two),
            dets[..2].to_vec()
        );
        // The threshold is strict: 0.5 is not above 0.5.
        let half = BoxHeadConfig {
            score_threshold: 0.5,
            ..BoxHeadConfig::rope()
        };
        assert_eq!(
            box_detections(&logits, &deltas, &ROIS, IMAGE, &half).len(),
            2
        );
        // Large logits do not overflow the softmax.
        let huge = box_detections(
            &[[0.0, 1e4]],
            &[[0.0; 8]],
            &ROIS[2..3],
            IMAGE,
            &BoxHeadConfig::rope(),
        );
        assert_eq!(huge[0].score, 1.0);
    }

    #[test]
    fn detections_are_clipped_and_small_ones_dropped() {
        let rois = [ROIS[5], [10.0, 10.0, 10.005, 30.0]];
        let dets = box_detections(
            &[[0.0, 1.0]; 2],
            &[[0.0; 8]; 2],
            &rois,
            IMAGE,
            &BoxHeadConfig::rope(),
        );
        assert_eq!(dets.len(), 1);
        assert_eq!(dets[0].bbox, [600.0, 440.0, 640.0, 480.0]);
    }

    /// `count` boxes: jittered copies of `around` (up to `jitter` px per side) or random.
    fn boxes(
        rng: &mut ChaCha8Rng,
        count: usize,
        around: Option<BoxXyxy>,
        jitter: f32,
    ) -> Vec<BoxXyxy> {
        (0..count)
            .map(|_| match around {
                Some(b) => b.map(|v| v + rng.gen_range(-jitter..=jitter)),
                None => {
                    let (x, y) = (rng.gen_range(0.0..600.0), rng.gen_range(0.0..440.0));
                    [
                        x,
                        y,
                        x + rng.gen_range(8.0..120.0),
                        y + rng.gen_range(8.0..120.0),
                    ]
                }
            })
            .collect()
    }

    const GT: [BoxXyxy; 2] = [[100.0, 100.0, 200.0, 200.0], [300.0, 300.0, 360.0, 400.0]];

    fn max_iou(b: &BoxXyxy, gt: &[BoxXyxy]) -> f32 {
        gt.iter().map(|g| iou(b, g)).fold(0.0, f32::max)
    }

    fn check_box_head_sample(s: &BoxHeadSample, gt: &[BoxXyxy]) {
        let n = s.len();
        assert!(n > 0);
        assert_eq!(
            (s.labels.len(), s.regression.len(), s.matched_gt.len()),
            (n, n, n)
        );
        let coder = BoxCoder::box_head();
        for r in 0..n {
            if r < s.num_positive {
                assert_eq!(s.labels[r], 1);
                let g = s.matched_gt[r].unwrap();
                assert!(iou(&s.rois[r], &gt[g]) >= 0.5);
                assert_eq!(iou(&s.rois[r], &gt[g]), max_iou(&s.rois[r], gt));
                assert!(close(
                    &coder.decode(&s.regression[r], &s.rois[r]),
                    &gt[g],
                    1e-3
                ));
            } else {
                assert_eq!(
                    (s.labels[r], s.matched_gt[r], s.regression[r]),
                    (0, None, [0.0; 4])
                );
                assert!(max_iou(&s.rois[r], gt) < 0.5);
            }
        }
        let class_sum: f32 = s.class_weight.iter().sum();
        let box_sum: f32 = s.box_weight.iter().sum();
        assert!((class_sum - 1.0).abs() < 1e-4, "{class_sum}");
        assert!(
            (box_sum - s.num_positive as f32 / n as f32).abs() < 1e-4,
            "{box_sum}"
        );
        assert!(s.box_weight[s.num_positive..].iter().all(|&w| w == 0.0));
        let distinct: HashSet<[u32; 4]> = s.rois.iter().map(|b| b.map(f32::to_bits)).collect();
        assert_eq!(distinct.len(), n, "duplicate RoIs");
    }

    #[test]
    fn box_head_targets_include_the_gt_and_weigh_as_documented() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut proposals = boxes(&mut rng, 30, Some(GT[0]), 12.0);
        proposals.extend(boxes(&mut rng, 30, Some(GT[1]), 12.0));
        proposals.extend(boxes(&mut rng, 1500, None, 0.0));
        let s = box_head_targets(&proposals, &GT, 512, 0.25, &mut rng);
        check_box_head_sample(&s, &GT);
        let all = Matcher::box_head().match_boxes(&GT, &[proposals.clone(), GT.to_vec()].concat());
        let positives = all.iter().filter(|m| matches!(m, Match::Gt(_))).count();
        assert!(positives < 128);
        assert_eq!((s.num_positive, s.len()), (positives, 512));
        for (g, b) in GT.iter().enumerate() {
            let r = s
                .rois
                .iter()
                .position(|roi| roi == b)
                .expect("GT among the RoIs");
            assert_eq!(
                (s.labels[r], s.matched_gt[r], s.regression[r]),
                (1, Some(g), [0.0; 4])
            );
        }
        // Same seed, same sample.
        let again = |seed| {
            box_head_targets(
                &proposals,
                &GT,
                512,
                0.25,
                &mut ChaCha8Rng::seed_from_u64(seed),
            )
        };
        assert_eq!(again(9), again(9));
    }

    #[test]
    fn box_head_targets_cap_positives_and_handle_no_gt() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut proposals = boxes(&mut rng, 400, Some(GT[0]), 5.0);
        proposals.extend(boxes(&mut rng, 1600, None, 0.0));
        let s = box_head_targets(&proposals, &GT, 512, 0.25, &mut rng);
        check_box_head_sample(&s, &GT);
        assert_eq!((s.num_positive, s.len()), (128, 512));
        let empty = box_head_targets(&proposals[..100], &[], 512, 0.25, &mut rng);
        assert_eq!((empty.num_positive, empty.len()), (0, 100));
        assert!(empty.labels.iter().all(|&l| l == 0));
        assert!(empty.box_weight.iter().all(|&w| w == 0.0));
        assert!((empty.class_weight.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let mut batch = s.clone();
        batch.normalise_over(1024);
        assert!(batch.class_weight.iter().all(|&w| w == 1.0 / 1024.0));
        assert_eq!(batch.box_weight.iter().filter(|&&w| w > 0.0).count(), 128);
    }

    fn bce_with_logits(x: f32, t: f32) -> f32 {
        x.max(0.0) - x * t + (-x.abs()).exp().ln_1p()
    }

    #[test]
    fn rpn_targets_weigh_as_documented() {
        // A 160 x 120 image: 40 x 30 locations at stride 4, 3600 anchors.
        let anchors = AnchorGenerator::rope().grid_anchors(30, 40, 4, 4);
        let gt = [[20.0, 20.0, 60.0, 52.0], [100.0, 40.0, 124.0, 90.0]];
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let s = rpn_targets(&anchors, &gt, 256, 0.5, &mut rng);
        let matches = Matcher::rpn().match_boxes(&gt, &anchors);
        let positives = matches.iter().filter(|m| matches!(m, Match::Gt(_))).count();
        assert!(positives > 0 && positives < 128, "{positives}");
        assert_eq!((s.num_positive, s.len()), (positives, 256));
        let n = anchors.len();
        assert_eq!(
            (
                s.objectness_target.len(),
                s.objectness_weight.len(),
                s.box_target.len(),
                s.box_weight.len()
            ),
            (n, n, n, n)
        );
        let distinct: HashSet<usize> = s.sampled.iter().copied().collect();
        assert_eq!(distinct.len(), 256);
        let coder = BoxCoder::rpn();
        let mut covered = HashSet::new();
        for (j, &i) in s.sampled.iter().enumerate() {
            assert_eq!(s.objectness_weight[i], 1.0 / 256.0);
            if j < s.num_positive {
                let Match::Gt(g) = matches[i] else {
                    panic!("{:?}", matches[i])
                };
                covered.insert(g);
                assert_eq!(
                    (s.objectness_target[i], s.box_weight[i]),
                    (1.0, 1.0 / 256.0)
                );
                assert!(close(
                    &coder.decode(&s.box_target[i], &anchors[i]),
                    &gt[g],
                    1e-3
                ));
            } else {
                assert_eq!(matches[i], Match::Background);
                assert_eq!(
                    (s.objectness_target[i], s.box_weight[i], s.box_target[i]),
                    (0.0, 0.0, [0.0; 4])
                );
            }
        }
        // Low-quality matching gives both GTs anchors, and all positives fit the quota.
        assert_eq!(covered.len(), 2);
        let unsampled = (0..n).filter(|i| !distinct.contains(i));
        assert!(unsampled
            .clone()
            .all(|i| s.objectness_weight[i] == 0.0 && s.box_weight[i] == 0.0));
        assert!((s.objectness_weight.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        let box_sum: f32 = s.box_weight.iter().sum();
        assert!((box_sum - positives as f32 / 256.0).abs() < 1e-5);
        // The weighted sum is torchvision's mean BCE over the sampled anchors.
        let logits: Vec<f32> = (0..n).map(|i| ((i * 37) % 11) as f32 - 5.0).collect();
        let weighted: f32 = (0..n)
            .map(|i| s.objectness_weight[i] * bce_with_logits(logits[i], s.objectness_target[i]))
            .sum();
        let mean = s
            .sampled
            .iter()
            .map(|&i| bce_with_logits(logits[i], s.objectness_target[i]))
            .sum::<f32>()
            / 256.0;
        assert!((weighted - mean).abs() < 1e-4, "{weighted} {mean}");
        // Batch normalisation, and determinism.
        let mut batch = s.clone();
        batch.normalise_over(512);
        assert!((batch.objectness_weight.iter().sum::<f32>() - 0.5).abs() < 1e-4);
        let again = rpn_targets(&anchors, &gt, 256, 0.5, &mut ChaCha8Rng::seed_from_u64(11));
        assert_eq!(again, s);
    }

    #[test]
    fn rpn_targets_without_gt_are_all_negative() {
        let anchors = AnchorGenerator::rope().grid_anchors(10, 10, 4, 4);
        let s = rpn_targets(&anchors, &[], 256, 0.5, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!((s.num_positive, s.len()), (0, 256));
        assert!(s.objectness_target.iter().all(|&t| t == 0.0));
        assert!(s.box_weight.iter().all(|&w| w == 0.0));
        assert!((s.objectness_weight.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    }
}
