//! Validated 2D-3D correspondences shared by every PnP solver.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use super::{finite, PnpError};
use crate::geometry::camera::Intrinsics;
use crate::geometry::pose::Pose;

/// Spread below this fraction of the largest (in squared units) counts as no spread: it
/// separates collinear or coincident sets from real ones at any scale.
const DEGENERATE_SPREAD: f64 = 1e-12;

/// Model points with their observed pixels, checked finite and non-degenerate.
#[derive(Clone, Debug)]
pub(crate) struct Correspondences {
    /// Model points, millimetres.
    pub object: Vec<Vector3<f64>>,
    /// Observed pixels.
    pub pixels: Vec<Vector2<f64>>,
    /// The pixels on the normalised image plane (z = 1).
    pub normalised: Vec<Vector2<f64>>,
    /// The camera that saw them.
    pub camera: Intrinsics,
}

impl Correspondences {
    /// Checks the input: equal lengths, at least 4 finite pairs, model points and pixels
    /// neither coincident nor collinear.
    pub fn new(
        object: &[Vector3<f64>],
        pixels: &[Vector2<f64>],
        camera: &Intrinsics,
    ) -> Result<Self, PnpError> {
        if object.len() != pixels.len() {
            return Err(PnpError::LengthMismatch {
                object: object.len(),
                image: pixels.len(),
            });
        }
        if object.len() < 4 {
            return Err(PnpError::TooFewPoints(object.len()));
        }
        if let Some(bad) = (0..object.len()).find(|&i| !finite(&object[i], &pixels[i])) {
            return Err(PnpError::NonFinite(bad));
        }
        if is_collinear_3d(object) {
            return Err(PnpError::Degenerate(
                "model points are collinear or coincident",
            ));
        }
        let normalised: Vec<_> = pixels.iter().map(|p| camera.to_normalised(p)).collect();
        if is_collinear_2d(&normalised) {
            return Err(PnpError::Degenerate(
                "image points are collinear or coincident",
            ));
        }
        Ok(Self {
            object: object.to_vec(),
            pixels: pixels.to_vec(),
            normalised,
            camera: *camera,
        })
    }

    /// Number of correspondences.
    pub fn len(&self) -> usize {
        self.object.len()
    }

    /// Squared reprojection error of correspondence `i`, pixels²; infinite behind the camera.
    pub fn squared_error(&self, pose: &Pose, i: usize) -> f64 {
        self.camera
            .project(pose, &self.object[i])
            .map_or(f64::INFINITY, |p| (p - self.pixels[i]).norm_squared())
    }

    /// The correspondences (ascending) within `threshold_px` of their pixel under `pose`.
    pub fn inliers(&self, pose: &Pose, threshold_px: f64) -> Vec<usize> {
        let threshold = threshold_px * threshold_px;
        (0..self.len())
            .filter(|&i| self.squared_error(pose, i) <= threshold)
            .collect()
    }

    /// Root mean square reprojection error over `indices`, pixels.
    pub fn rmse(&self, pose: &Pose, indices: &[usize]) -> f64 {
        let sum: f64 = indices.iter().map(|&i| self.squared_error(pose, i)).sum();
        (sum / indices.len().max(1) as f64).sqrt()
    }

    /// Whether the pose is finite with `t_z > 0` and every listed model point in front.
    pub fn in_front(&self, pose: &Pose, indices: &[usize]) -> bool {
        pose.is_finite()
            && pose.translation.z > 0.0
            && indices
                .iter()
                .all(|&i| pose.transform(&self.object[i]).z > 0.0)
    }
}

/// Whether 3-D points have no spread in a second direction (collinear or coincident).
pub(crate) fn is_collinear_3d(points: &[Vector3<f64>]) -> bool {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let scatter: Matrix3<f64> = points
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum();
    let mut spread: Vec<f64> = scatter.symmetric_eigenvalues().iter().copied().collect();
    spread.sort_by(|a, b| b.total_cmp(a));
    spread[1] <= DEGENERATE_SPREAD * spread[0]
}

/// Whether 2-D points have no spread in a second direction (collinear or coincident).
pub(crate) fn is_collinear_2d(points: &[Vector2<f64>]) -> bool {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector2<f64>>() / n;
    let scatter: Matrix2<f64> = points
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum();
    // Closed-form eigenvalues of the symmetric 2x2 scatter.
    let half_trace = scatter.trace() / 2.0;
    let gap = (half_trace * half_trace - scatter.determinant())
        .max(0.0)
        .sqrt();
    half_trace - gap <= DEGENERATE_SPREAD * (half_trace + gap)
}
