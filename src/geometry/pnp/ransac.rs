//! RANSAC over minimal PnP solves, as OpenCV's `solvePnPRansac` (adaptive iteration count).

use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::correspondences::Correspondences;
use super::{initial_pose, PnpError};
use crate::geometry::pose::Pose;

/// RANSAC settings; the defaults are OpenCV's `solvePnPRansac` defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RansacParams {
    /// Upper bound on hypotheses; lowered as the inlier ratio becomes known.
    pub max_iterations: usize,
    /// A correspondence is an inlier if its reprojection error is at most this, pixels.
    pub reprojection_threshold_px: f64,
    /// Wanted probability of drawing at least one all-inlier sample.
    pub confidence: f64,
    /// Points per hypothesis: 5 (EPnP, OpenCV's default) or 4 (P3P, the fourth point choosing).
    pub sample_size: usize,
    /// Seed of the sampler, so that results are reproducible.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            reprojection_threshold_px: 8.0,
            confidence: 0.99,
            sample_size: 5,
            seed: 0,
        }
    }
}

/// The hypothesis with the most inliers, and those inliers (ascending indices).
pub(crate) fn ransac(
    data: &Correspondences,
    params: &RansacParams,
) -> Result<(Pose, Vec<usize>), PnpError> {
    let n = data.len();
    let sample_size = params.sample_size.clamp(4, n);
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut best: Option<(Pose, Vec<usize>)> = None;
    let mut iterations = params.max_iterations;
    let mut done = 0;
    while done < iterations {
        done += 1;
        let subset: Vec<usize> = sample(&mut rng, n, sample_size).into_vec();
        let model: Vec<_> = subset.iter().map(|&i| data.object[i]).collect();
        let normalised: Vec<_> = subset.iter().map(|&i| data.normalised[i]).collect();
        let Some(pose) = initial_pose(&model, &normalised) else {
            continue;
        };
        let inliers = data.inliers(&pose, params.reprojection_threshold_px);
        // As OpenCV: a hypothesis must explain at least its own sample to count.
        let best_count = best.as_ref().map_or(sample_size - 1, |b| b.1.len());
        if inliers.len() > best_count {
            let outlier_ratio = (n - inliers.len()) as f64 / n as f64;
            iterations =
                update_iterations(params.confidence, outlier_ratio, sample_size, iterations);
            best = Some((pose, inliers));
        }
    }
    best.ok_or(PnpError::NoConsensus)
}

/// OpenCV's `RANSACUpdateNumIters`: hypotheses needed to draw an all-inlier sample with
/// probability `confidence`, never more than `current`.
fn update_iterations(
    confidence: f64,
    outlier_ratio: f64,
    sample_size: usize,
    current: usize,
) -> usize {
    let num = (1.0 - confidence).max(f64::MIN_POSITIVE).ln();
    let all_inlier = (1.0 - outlier_ratio.clamp(0.0, 1.0)).powi(sample_size as i32);
    let denom = 1.0 - all_inlier;
    if denom < f64::MIN_POSITIVE {
        return 0;
    }
    let denom = denom.ln();
    if denom >= 0.0 || -num >= current as f64 * -denom {
        current
    } else {
        (num / denom).round() as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iteration_update_matches_opencv() {
        // ln(0.01) / ln(1 - 0.7^5) = 25.0.
        assert_eq!(update_iterations(0.99, 0.3, 5, 100), 25);
        assert_eq!(update_iterations(0.99, 0.0, 5, 100), 0);
        assert_eq!(update_iterations(0.99, 0.9, 5, 100), 100);
        // 145 would be needed: capped at the current count.
        assert_eq!(update_iterations(0.99, 0.5, 5, 100), 100);
    }
}
