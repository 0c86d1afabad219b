//! The rigid transform between matched 3-D point sets (Kabsch / Umeyama without scale).

use nalgebra::{Matrix3, Vector3};

use crate::geometry::pose::Pose;

/// The pose minimising `sum |R model_i + t - camera_i|²`; `None` if the SVD fails.
///
/// Works from three non-collinear pairs: the reflection fix picks the proper rotation
/// even when the cross-covariance has rank 2.
pub(crate) fn absolute_orientation(
    model: &[Vector3<f64>],
    camera: &[Vector3<f64>],
) -> Option<Pose> {
    let n = model.len().min(camera.len()) as f64;
    let model_mean = model.iter().sum::<Vector3<f64>>() / n;
    let camera_mean = camera.iter().sum::<Vector3<f64>>() / n;
    let cross: Matrix3<f64> = model
        .iter()
        .zip(camera)
        .map(|(m, c)| (c - camera_mean) * (m - model_mean).transpose())
        .sum();
    let svd = cross.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let handedness = (u * v_t).determinant().signum();
    let rotation = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, handedness)) * v_t;
    let pose = Pose::new(rotation, camera_mean - rotation * model_mean);
    pose.is_finite().then_some(pose)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_transform_from_three_points() {
        let truth =
            Pose::from_rotation_vector(&Vector3::new(0.4, 2.0, -0.7), Vector3::new(1.0, 2.0, 3.0));
        let model = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(100.0, 0.0, 0.0),
            Vector3::new(0.0, 50.0, 10.0),
        ];
        let camera: Vec<_> = model.iter().map(|p| truth.transform(p)).collect();
        let pose = absolute_orientation(&model, &camera).unwrap();
        assert!(pose.rotation_error_deg(&truth) < 1e-9);
        assert!(pose.translation_error(&truth) < 1e-9);
    }
}
