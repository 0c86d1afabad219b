//! Training-time matching and sampling, as torchvision 0.7's `det_utils.Matcher` and
//! `BalancedPositiveNegativeSampler`: which anchors (RPN) or proposals (box head) are
//! positives of which GT box, which are background, which are ignored, and which of them a
//! training step looks at.

use crate::geometry::{box_iou, BoxXyxy};
use rand::seq::SliceRandom;
use rand::Rng;

/// What a candidate box (anchor or proposal) is matched to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Match {
    /// A positive of the GT box with this index.
    Gt(usize),
    /// A negative: its best IoU is below the low threshold.
    Background,
    /// Neither (low <= best IoU < high): the sampler never picks it.
    Ignore,
}

/// IoU thresholds of torchvision's `Matcher`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Matcher {
    /// Best IoU >= `high` makes a positive.
    pub high: f32,
    /// Best IoU < `low` makes a negative; in between is ignored.
    pub low: f32,
    /// Give every GT its best candidates even below `high` (`set_low_quality_matches_`).
    pub allow_low_quality: bool,
}

impl Matcher {
    /// The RPN's matcher: fg IoU >= 0.7, bg < 0.3, low-quality matches allowed.
    pub fn rpn() -> Self {
        Self {
            high: 0.7,
            low: 0.3,
            allow_low_quality: true,
        }
    }

    /// The box head's matcher: fg IoU >= 0.5, bg < 0.5, no low-quality matches.
    pub fn box_head() -> Self {
        Self {
            high: 0.5,
            low: 0.5,
            allow_low_quality: false,
        }
    }

    /// Matches every candidate, as torchvision's `Matcher.__call__` on `box_iou(gt, candidates)`.
    ///
    /// Each candidate takes the GT of highest IoU (the first on ties), then the thresholds
    /// decide. With `allow_low_quality`, for each GT every candidate whose IoU equals that GT's
    /// best IoU gets its own argmax GT back, which may be another GT. As in torchvision, a GT
    /// that overlaps no candidate at all (best IoU 0) so restores every candidate of IoU 0 with
    /// it, and those whose IoUs are all 0 become positives of GT 0; the caller keeps GT boxes
    /// non-degenerate and inside the anchors' reach. No GT at all: everything is background
    /// (torchvision's empty-target path).
    pub fn match_boxes(&self, gt: &[BoxXyxy], candidates: &[BoxXyxy]) -> Vec<Match> {
        if gt.is_empty() {
            return vec![Match::Background; candidates.len()];
        }
        let n = candidates.len();
        // GT-major: quality[g * n + c], as torchvision's M x N match-quality matrix.
        let quality = box_iou(gt, candidates);
        let best: Vec<(usize, f32)> = (0..n)
            .map(|c| {
                (1..gt.len()).fold((0, quality[c]), |best, g| {
                    let q = quality[g * n + c];
                    // Strictly greater: the first GT wins ties, like torch's argmax.
                    if q > best.1 {
                        (g, q)
                    } else {
                        best
                    }
                })
            })
            .collect();
        let mut matches: Vec<Match> = best
            .iter()
            .map(|&(g, q)| {
                if q >= self.high {
                    Match::Gt(g)
                } else if q >= self.low {
                    Match::Ignore
                } else {
                    Match::Background
                }
            })
            .collect();
        if self.allow_low_quality {
            for row in quality.chunks_exact(n.max(1)).take(gt.len()) {
                let top = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                for (c, &q) in row.iter().enumerate() {
                    // Exact equality, as torchvision: ties all count.
                    if q == top {
                        matches[c] = Match::Gt(best[c].0);
                    }
                }
            }
        }
        matches
    }
}

/// The candidates one training step uses: indices into the matched candidates.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Sampled {
    /// Sampled positives (`Match::Gt`), in the random order they were drawn.
    pub positives: Vec<usize>,
    /// Sampled negatives (`Match::Background`), in the random order they were drawn.
    pub negatives: Vec<usize>,
}

impl Sampled {
    /// Number of sampled candidates, positives and negatives.
    pub fn len(&self) -> usize {
        self.positives.len() + self.negatives.len()
    }

    /// Whether nothing was sampled.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Draws up to `batch_size` candidates, as torchvision's `BalancedPositiveNegativeSampler`:
/// `floor(batch_size * positive_fraction)` positives at most, the rest of the batch from the
/// negatives; ignored candidates are never drawn. Each subset is the head of a uniformly random
/// permutation, like `torch.randperm(n)[:k]` (the draws differ from torch's generator).
pub fn sample_balanced(
    labels: &[Match],
    batch_size: usize,
    positive_fraction: f32,
    rng: &mut (impl Rng + ?Sized),
) -> Sampled {
    let of_kind = |want: fn(&Match) -> bool| -> Vec<usize> {
        labels
            .iter()
            .enumerate()
            .filter(|(_, m)| want(m))
            .map(|(i, _)| i)
            .collect()
    };
    let positives = of_kind(|m| matches!(m, Match::Gt(_)));
    let negatives = of_kind(|m| *m == Match::Background);
    // Python's int(batch * fraction), computed in f64 like Python's float.
    let quota = ((batch_size as f64 * f64::from(positive_fraction)) as usize).min(batch_size);
    let num_pos = quota.min(positives.len());
    let num_neg = (batch_size - num_pos).min(negatives.len());
    Sampled {
        positives: random_subset(positives, num_pos, rng),
        negatives: random_subset(negatives, num_neg, rng),
    }
}

/// `k` distinct elements of `pool` in random order: a Fisher-Yates shuffle stopped after `k`
/// steps, which is the head of a uniformly random permutation at O(k) cost.
fn random_subset(mut pool: Vec<usize>, k: usize, rng: &mut (impl Rng + ?Sized)) -> Vec<usize> {
    pool.partial_shuffle(rng, k).0.to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::collections::HashSet;

    const UNIT: BoxXyxy = [0.0, 0.0, 10.0, 10.0];
    const FAR: BoxXyxy = [100.0, 100.0, 110.0, 110.0];

    fn thresholds_only() -> Matcher {
        Matcher {
            allow_low_quality: false,
            ..Matcher::rpn()
        }
    }

    #[test]
    fn configs_are_torchvisions() {
        assert_eq!(
            (Matcher::rpn().high, Matcher::rpn().low),
            (0.7, 0.3),
            "RPN thresholds"
        );
        assert!(Matcher::rpn().allow_low_quality);
        let head = Matcher::box_head();
        assert_eq!(
            (head.high, head.low, head.allow_low_quality),
            (0.5, 0.5, false)
        );
    }

    #[test]
    fn thresholds_by_hand() {
        let candidates = [
            UNIT,                   // IoU 1
            [5.0, 0.0, 15.0, 10.0], // 50 / 150 = 1/3
            [0.0, 0.0, 10.0, 20.0], // 100 / 200 = 0.5
            [0.0, 0.0, 3.0, 10.0],  // 30 / 100 = 0.3, exactly the low threshold
            [8.0, 0.0, 18.0, 10.0], // 20 / 180 = 0.11
            [0.0, 0.0, 10.0, 7.0],  // 70 / 100 = 0.7, exactly the high threshold
            FAR,                    // 0
        ];
        use Match::*;
        assert_eq!(
            thresholds_only().match_boxes(&[UNIT], &candidates),
            vec![Gt(0), Ignore, Ignore, Ignore, Background, Gt(0), Background]
        );
        // Box head: one threshold, 0.5 inclusive for positives, nothing ignored.
        assert_eq!(
            Matcher::box_head().match_boxes(&[UNIT], &candidates),
            vec![
                Gt(0),
                Background,
                Gt(0),
                Background,
                Background,
                Gt(0),
                Background
            ]
        );
    }

    #[test]
    fn best_gt_wins_and_first_gt_wins_ties() {
        let right = [5.0, 0.0, 15.0, 10.0];
        let candidates = [[4.0, 0.0, 14.0, 10.0], [1.0, 0.0, 11.0, 10.0]];
        let m = Matcher::box_head();
        assert_eq!(
            m.match_boxes(&[UNIT, right], &candidates),
            vec![Match::Gt(1), Match::Gt(0)]
        );
        assert_eq!(m.match_boxes(&[UNIT, UNIT], &[UNIT]), vec![Match::Gt(0)]);
    }

    #[test]
    fn low_quality_match_keeps_a_poorly_covered_gt() {
        // The GT's best candidate has IoU 0.2 < 0.3, still it becomes a positive.
        let candidates = [[8.0, 0.0, 18.0, 10.0], [0.0, 0.0, 2.0, 10.0], FAR];
        use Match::*;
        assert_eq!(
            Matcher::rpn().match_boxes(&[UNIT, FAR], &candidates),
            vec![Background, Gt(0), Gt(1)]
        );
        assert_eq!(
            thresholds_only().match_boxes(&[UNIT, FAR], &candidates),
            vec![Background, Background, Gt(1)]
        );
    }

    #[test]
    fn low_quality_ties_give_several() {
        // Both candidates have IoU 0.2 with the GT: both are its best.
        let candidates = [[0.0, 0.0, 2.0, 10.0], [8.0, 0.0, 10.0, 10.0], FAR];
        use Match::*;
        assert_eq!(
            Matcher::rpn().match_boxes(&[UNIT, FAR], &candidates),
            vec![Gt(0), Gt(0), Gt(1)]
        );
    }

    #[test]
    fn low_quality_restores_the_candidates_own_argmax() {
        // Candidate 0 is GT 0's best (IoU 0.2) but overlaps GT 1 more (IoU 0.5, ignored by
        // the thresholds): torchvision gives it back its argmax, GT 1, not GT 0.
        let gt1 = [-2.0, 0.0, 2.0, 10.0];
        let candidates = [[0.0, 0.0, 2.0, 10.0], gt1];
        assert_eq!(
            thresholds_only().match_boxes(&[UNIT, gt1], &candidates),
            vec![Match::Ignore, Match::Gt(1)]
        );
        assert_eq!(
            Matcher::rpn().match_boxes(&[UNIT, gt1], &candidates),
            vec![Match::Gt(1), Match::Gt(1)]
        );
    }

    #[test]
    fn gt_overlapping_nothing_behaves_like_torchvision() {
        // Best IoU 0 for the GT: every candidate at IoU 0 "ties", and gets argmax GT 0.
        let candidates = [UNIT, [20.0, 20.0, 30.0, 30.0]];
        assert_eq!(
            Matcher::rpn().match_boxes(&[FAR], &candidates),
            vec![Match::Gt(0), Match::Gt(0)]
        );
        assert_eq!(
            thresholds_only().match_boxes(&[FAR], &candidates),
            vec![Match::Background; 2]
        );
    }

    #[test]
    fn empty_inputs() {
        assert_eq!(
            Matcher::rpn().match_boxes(&[], &[UNIT, FAR]),
            vec![Match::Background; 2]
        );
        assert!(Matcher::rpn().match_boxes(&[UNIT], &[]).is_empty());
        assert!(Matcher::rpn().match_boxes(&[], &[]).is_empty());
    }

    /// `pos` positives, `neg` negatives, `ignored` ignored, interleaved.
    fn labels(pos: usize, neg: usize, ignored: usize) -> Vec<Match> {
        let mut l: Vec<Match> = (0..pos).map(|i| Match::Gt(i % 3)).collect();
        l.extend(std::iter::repeat_n(Match::Background, neg));
        l.extend(std::iter::repeat_n(Match::Ignore, ignored));
        l.shuffle(&mut ChaCha8Rng::seed_from_u64(99));
        l
    }

    fn check_valid(l: &[Match], s: &Sampled) {
        assert!(s.positives.iter().all(|&i| matches!(l[i], Match::Gt(_))));
        assert!(s.negatives.iter().all(|&i| l[i] == Match::Background));
        let all: HashSet<usize> = s.positives.iter().chain(&s.negatives).copied().collect();
        assert_eq!(all.len(), s.len(), "duplicates");
    }

    #[test]
    fn plentiful_fills_the_quota() {
        let l = labels(1000, 2000, 500);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let s = sample_balanced(&l, 256, 0.5, &mut rng);
        assert_eq!((s.positives.len(), s.negatives.len()), (128, 128));
        check_valid(&l, &s);
        let s = sample_balanced(&l, 512, 0.25, &mut rng);
        assert_eq!((s.positives.len(), s.negatives.len()), (128, 384));
        check_valid(&l, &s);
        // int(10 * 0.33) = 3.
        let s = sample_balanced(&l, 10, 0.33, &mut rng);
        assert_eq!((s.positives.len(), s.negatives.len()), (3, 7));
    }

    #[test]
    fn scarce_positives_leave_room_for_negatives() {
        let l = labels(10, 1000, 50);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let s = sample_balanced(&l, 256, 0.5, &mut rng);
        assert_eq!((s.positives.len(), s.negatives.len()), (10, 246));
        check_valid(&l, &s);
        // All positives taken: exactly the set of positives.
        let mut got = s.positives.clone();
        got.sort_unstable();
        let want: Vec<usize> = (0..l.len())
            .filter(|&i| matches!(l[i], Match::Gt(_)))
            .collect();
        assert_eq!(got, want);
    }

    #[test]
    fn scarce_everything_takes_all() {
        let l = labels(10, 20, 5);
        let s = sample_balanced(&l, 256, 0.5, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!((s.positives.len(), s.negatives.len()), (10, 20));
        check_valid(&l, &s);
        let none = sample_balanced(&[Match::Ignore; 4], 256, 0.5, &mut rand::thread_rng());
        assert!(none.is_empty());
        // No positives at all (no GT): the whole batch is negatives.
        let l = labels(0, 1000, 0);
        let s = sample_balanced(&l, 256, 0.5, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!((s.positives.len(), s.negatives.len()), (0, 256));
    }

    #[test]
    fn deterministic_for_a_seed_and_random_across_seeds() {
        let l = labels(300, 3000, 100);
        let draw = |seed| sample_balanced(&l, 256, 0.5, &mut ChaCha8Rng::seed_from_u64(seed));
        assert_eq!(draw(7), draw(7));
        assert_ne!(draw(7), draw(8));
        // A trait object works too.
        let mut boxed: Box<dyn rand::RngCore> = Box::new(ChaCha8Rng::seed_from_u64(7));
        assert_eq!(sample_balanced(&l, 256, 0.5, &mut *boxed), draw(7));
    }

    #[test]
    fn every_candidate_gets_drawn_eventually_and_order_is_random() {
        // 20 negatives, 5 drawn per step: after 100 seeds each has been drawn (P(miss) ~ 1e-13).
        let l = labels(0, 20, 0);
        let mut seen = HashSet::new();
        let mut sorted_draws = 0;
        for seed in 0..100 {
            let s = sample_balanced(&l, 5, 0.5, &mut ChaCha8Rng::seed_from_u64(seed));
            assert_eq!(s.negatives.len(), 5);
            sorted_draws += s.negatives.windows(2).all(|w| w[0] < w[1]) as usize;
            seen.extend(s.negatives);
        }
        assert_eq!(seen.len(), 20);
        // A sorted draw of 5 has probability 1/120: not the usual case.
        assert!(sorted_draws < 10, "{sorted_draws}");
    }
}
