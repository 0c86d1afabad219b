//! Perspective-n-point: pose from 2D-3D correspondences, behaving like OpenCV's
//! `solvePnPRansac` defaults (ROPE-SPEC section 3).
//!
//! 4 points: minimal P3P solve, the fourth point choosing among the solutions; 5 points:
//! EPnP; 6 or more: RANSAC over EPnP on 5-point samples. Every path ends with
//! Levenberg-Marquardt on the inliers, and never returns a pose with a point behind the camera.

mod absolute_orientation;
mod correspondences;
mod epnp;
mod lm;
mod p3p;
mod ransac;

use nalgebra::{Vector2, Vector3};
use thiserror::Error;

use super::camera::Intrinsics;
use super::pose::Pose;
use correspondences::Correspondences;

pub use epnp::epnp;
pub use lm::{refine_lm, refine_lm_weighted, Weighting};
pub use p3p::p3p;
pub use ransac::RansacParams;

/// Why no pose came out.
#[derive(Debug, Error, PartialEq)]
pub enum PnpError {
    /// Model points and image points differ in number.
    #[error("PnP: {object} model points but {image} image points")]
    LengthMismatch {
        /// Model points given.
        object: usize,
        /// Image points given.
        image: usize,
    },
    /// At least 4 correspondences are needed.
    #[error("PnP: {0} correspondences, at least 4 needed")]
    TooFewPoints(usize),
    /// A coordinate is NaN or infinite.
    #[error("PnP: correspondence {0} is not finite")]
    NonFinite(usize),
    /// The geometry cannot fix a pose.
    #[error("PnP: degenerate input: {0}")]
    Degenerate(&'static str),
    /// The solver found no pose with the points in front of the camera.
    #[error("PnP: no solution with the points in front of the camera")]
    NoSolution,
    /// No RANSAC hypothesis explained even its own sample.
    #[error("PnP: RANSAC found no consensus (all correspondences outliers)")]
    NoConsensus,
    /// The only poses found put inliers behind the camera.
    #[error("PnP: the pose found puts points behind the camera")]
    BehindCamera,
}

/// A pose with the correspondences it explains.
#[derive(Clone, Debug, PartialEq)]
pub struct PnpSolution {
    /// Model-to-camera pose, millimetres.
    pub pose: Pose,
    /// Indices of the correspondences used for the final refinement (all, below 6 points).
    pub inliers: Vec<usize>,
    /// Root mean square reprojection error over the inliers, pixels.
    pub rmse_px: f64,
}

/// Pose of a model from its points and their pixels, as ROPE calls OpenCV.
///
/// `params` drives the RANSAC used from 6 correspondences on; fewer are all taken as inliers.
pub fn solve_pnp(
    object: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    camera: &Intrinsics,
    params: &RansacParams,
) -> Result<PnpSolution, PnpError> {
    let data = Correspondences::new(object, pixels, camera)?;
    let (start, inliers) = if data.len() >= 6 {
        ransac::ransac(&data, params)?
    } else {
        let pose = initial_pose(&data.object, &data.normalised).ok_or(PnpError::NoSolution)?;
        (pose, (0..data.len()).collect())
    };
    let model: Vec<_> = inliers.iter().map(|&i| data.object[i]).collect();
    let observed: Vec<_> = inliers.iter().map(|&i| data.pixels[i]).collect();
    let refined = refine_lm(&model, &observed, camera, &start);
    let pose = [refined, start]
        .into_iter()
        .find(|p| data.in_front(p, &inliers))
        .ok_or(PnpError::BehindCamera)?;
    Ok(PnpSolution {
        rmse_px: data.rmse(&pose, &inliers),
        pose,
        inliers,
    })
}

/// `start` refined on every correspondence with `weighting` ([`refine_lm_weighted`]);
/// the inliers are the correspondences within `threshold_px` of the result, and the
/// RMSE is over them (over all, where none is).
pub fn refine_pnp_weighted(
    object: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    weighting: &Weighting,
    camera: &Intrinsics,
    start: &Pose,
    threshold_px: f64,
) -> Result<PnpSolution, PnpError> {
    let data = Correspondences::new(object, pixels, camera)?;
    let pose = refine_lm_weighted(&data.object, &data.pixels, weighting, camera, start);
    let inliers = data.inliers(&pose, threshold_px);
    let all: Vec<usize> = (0..data.len()).collect();
    let rmse_px = data.rmse(&pose, if inliers.is_empty() { &all } else { &inliers });
    Ok(PnpSolution {
        pose,
        inliers,
        rmse_px,
    })
}

/// A first pose from 4 or more correspondences (pixels normalised to z = 1): EPnP from 5
/// points on, P3P on triples of the first four points where EPnP cannot (4 points, planar).
fn initial_pose(model: &[Vector3<f64>], normalised: &[Vector2<f64>]) -> Option<Pose> {
    if model.len() >= 5 {
        if let Ok(pose) = epnp(model, normalised) {
            return Some(pose);
        }
    }
    best_p3p(model, normalised)
}

/// The P3P solution over the triples of the first four points that reprojects all points best.
fn best_p3p(model: &[Vector3<f64>], normalised: &[Vector2<f64>]) -> Option<Pose> {
    const TRIPLES: [[usize; 3]; 4] = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]];
    if model.len() < 4 || normalised.len() < model.len() {
        return None;
    }
    TRIPLES
        .iter()
        .flat_map(|t| p3p(&t.map(|i| model[i]), &t.map(|i| normalised[i])))
        .map(|pose| (normalised_error(model, normalised, &pose), pose))
        .filter(|(e, _)| e.is_finite())
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, pose)| pose)
}

/// Sum of reprojection distances on the normalised image plane (OpenCV's EPnP criterion);
/// infinite if a point is behind the camera. Ranks the hypotheses of one solver call.
fn normalised_error(model: &[Vector3<f64>], normalised: &[Vector2<f64>], pose: &Pose) -> f64 {
    model
        .iter()
        .zip(normalised)
        .map(|(m, p)| {
            let c = pose.transform(m);
            if c.z > 0.0 {
                (c.xy() / c.z - p).norm()
            } else {
                f64::INFINITY
            }
        })
        .sum()
}

/// Whether a model point and its image point are both finite.
fn finite(model: &Vector3<f64>, image: &Vector2<f64>) -> bool {
    model.iter().chain(image.iter()).all(|v| v.is_finite())
}

#[cfg(test)]
mod opencv_golden;
#[cfg(test)]
mod tests;
