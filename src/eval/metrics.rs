//! Pose error metrics (ROPE-SPEC section 7): ADD, ADD-S, 2D projection error.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Vector3;
use thiserror::Error;

use crate::geometry::{Intrinsics, Pose};

/// Why a point set cannot be used for evaluation.
#[derive(Debug, Error, PartialEq)]
pub enum ModelPointsError {
    /// No points at all.
    #[error("evaluation model has no points")]
    Empty,
    /// A point has a NaN or infinite coordinate.
    #[error("evaluation model point {0} is not finite")]
    NonFinite(usize),
}

/// A model's points (millimetres) with a k-d tree (kiddo) for ADD-S's closest points.
#[derive(Clone, Debug)]
pub struct ModelPoints {
    points: Vec<Vector3<f64>>,
    tree: ImmutableKdTree<f64, 3>,
}

impl ModelPoints {
    /// Indexes the points; refuses an empty or non-finite set.
    pub fn new(points: Vec<Vector3<f64>>) -> Result<Self, ModelPointsError> {
        if points.is_empty() {
            return Err(ModelPointsError::Empty);
        }
        if let Some(bad) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(ModelPointsError::NonFinite(bad));
        }
        let coordinates: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&coordinates);
        Ok(Self { points, tree })
    }

    /// The points, model frame, millimetres.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }
}

/// ADD: mean distance between each model point under the estimated and the true pose, mm.
pub fn add(model: &ModelPoints, estimate: &Pose, truth: &Pose) -> f64 {
    mean(
        model
            .points
            .iter()
            .map(|p| (estimate.transform(p) - truth.transform(p)).norm()),
    )
}

/// ADD-S: mean distance from each truly posed point to the closest estimated-posed point, mm
/// (the BOP toolkit's direction).
///
/// The tree holds the model frame: a truly posed point is mapped back through the estimate,
/// and rigid motions keep distances, so no tree is built per pose.
pub fn add_s(model: &ModelPoints, estimate: &Pose, truth: &Pose) -> f64 {
    let to_estimate_frame = estimate.inverse().compose(truth);
    mean(model.points.iter().map(|p| {
        let q = to_estimate_frame.transform(p);
        model
            .tree
            .nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z])
            .distance
            .sqrt()
    }))
}

/// Mean pixel distance between the model's projections under both poses; infinite if a point
/// falls behind the camera under either.
pub fn projection_error_2d(
    model: &ModelPoints,
    camera: &Intrinsics,
    estimate: &Pose,
    truth: &Pose,
) -> f64 {
    mean(model.points.iter().map(|p| {
        match (camera.project(estimate, p), camera.project(truth, p)) {
            (Some(a), Some(b)) => (a - b).norm(),
            _ => f64::INFINITY,
        }
    }))
}

fn mean(values: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = values.len();
    values.sum::<f64>() / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> ModelPoints {
        let points = (0..8)
            .map(|i| {
                Vector3::new(
                    if i & 1 == 0 { -50.0 } else { 50.0 },
                    if i & 2 == 0 { -50.0 } else { 50.0 },
                    if i & 4 == 0 { -50.0 } else { 50.0 },
                )
            })
            .collect();
        ModelPoints::new(points).unwrap()
    }

    fn at_depth(rotation: nalgebra::Matrix3<f64>) -> Pose {
        Pose::new(rotation, Vector3::new(0.0, 0.0, 800.0))
    }

    #[test]
    fn pure_translation_offset_gives_exact_add() {
        let truth = at_depth(nalgebra::Matrix3::identity());
        let estimate = Pose::new(
            truth.rotation,
            truth.translation + Vector3::new(3.0, 4.0, 0.0),
        );
        assert_eq!(add(&cube(), &estimate, &truth), 5.0);
        // Corners are 100 mm apart: each one's closest estimated corner is itself.
        assert!((add_s(&cube(), &estimate, &truth) - 5.0).abs() < 1e-12);
        assert_eq!(add(&cube(), &truth, &truth), 0.0);
    }

    #[test]
    fn symmetric_rotation_has_zero_add_s_but_large_add() {
        // A quarter turn about z maps the cube onto itself.
        let truth = at_depth(nalgebra::Matrix3::identity());
        let quarter =
            nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let estimate = at_depth(quarter.into_inner());
        assert!(add_s(&cube(), &estimate, &truth) < 1e-9);
        // Each corner moves by the chord of a quarter turn on a circle of radius 50 sqrt(2).
        assert!((add(&cube(), &estimate, &truth) - 100.0).abs() < 1e-9);
    }

    #[test]
    fn projection_error_by_hand() {
        let camera = Intrinsics::new(500.0, 500.0, 320.0, 240.0);
        let truth = at_depth(nalgebra::Matrix3::identity());
        let model = ModelPoints::new(vec![Vector3::zeros()]).unwrap();
        assert_eq!(projection_error_2d(&model, &camera, &truth, &truth), 0.0);
        // 8 mm sideways at 800 mm is 5 px at f = 500.
        let shifted = Pose::new(
            truth.rotation,
            truth.translation + Vector3::new(8.0, 0.0, 0.0),
        );
        assert!((projection_error_2d(&model, &camera, &shifted, &truth) - 5.0).abs() < 1e-9);
        let behind = Pose::new(truth.rotation, -truth.translation);
        assert_eq!(
            projection_error_2d(&model, &camera, &behind, &truth),
            f64::INFINITY
        );
    }

    #[test]
    fn bad_models_are_refused() {
        assert_eq!(
            ModelPoints::new(vec![]).unwrap_err(),
            ModelPointsError::Empty
        );
        let nan = vec![Vector3::zeros(), Vector3::new(0.0, f64::NAN, 0.0)];
        assert_eq!(
            ModelPoints::new(nan).unwrap_err(),
            ModelPointsError::NonFinite(1)
        );
    }
}
