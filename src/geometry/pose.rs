//! Rigid model-to-camera poses in BOP's conventions (row-major R, t in millimetres).

use nalgebra::{Matrix3, Rotation3, Vector3};

/// A rigid transform `x_camera = rotation * x_model + translation`, millimetres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation matrix (orthonormal, det +1).
    pub rotation: Matrix3<f64>,
    /// Translation in millimetres.
    pub translation: Vector3<f64>,
}

impl Pose {
    /// Builds a pose from a rotation matrix and a translation.
    pub fn new(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// The identity transform.
    pub fn identity() -> Self {
        Self::new(Matrix3::identity(), Vector3::zeros())
    }

    /// Builds a pose from BOP's `cam_R_m2c` (9 floats, row-major) and `cam_t_m2c` (mm).
    pub fn from_bop(rotation_row_major: &[f64; 9], translation: &[f64; 3]) -> Self {
        Self::new(
            Matrix3::from_row_slice(rotation_row_major),
            Vector3::from_column_slice(translation),
        )
    }

    /// The pose as BOP's row-major rotation and translation arrays.
    pub fn to_bop(&self) -> ([f64; 9], [f64; 3]) {
        let r = &self.rotation;
        let rows = [
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
        ];
        (rows, self.translation.into())
    }

    /// Builds a pose from an axis-angle (Rodrigues) rotation vector, as OpenCV's `rvec`.
    pub fn from_rotation_vector(rotation_vector: &Vector3<f64>, translation: Vector3<f64>) -> Self {
        Self::new(Rotation3::new(*rotation_vector).into_inner(), translation)
    }

    /// The rotation as an axis-angle (Rodrigues) vector, as OpenCV's `rvec`.
    pub fn rotation_vector(&self) -> Vector3<f64> {
        Rotation3::from_matrix_unchecked(self.rotation).scaled_axis()
    }

    /// Maps a model point into the camera frame.
    pub fn transform(&self, point: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * point + self.translation
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose::new(
            self.rotation * other.rotation,
            self.rotation * other.translation + self.translation,
        )
    }

    /// The inverse transform (camera to model).
    pub fn inverse(&self) -> Pose {
        let rt = self.rotation.transpose();
        Pose::new(rt, -(rt * self.translation))
    }

    /// Geodesic angle between the two rotations, in degrees.
    pub fn rotation_error_deg(&self, other: &Pose) -> f64 {
        rotation_angle(&(self.rotation.transpose() * other.rotation)).to_degrees()
    }

    /// Euclidean distance between the two translations, in millimetres.
    pub fn translation_error(&self, other: &Pose) -> f64 {
        (self.translation - other.translation).norm()
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.rotation
            .iter()
            .chain(self.translation.iter())
            .all(|v| v.is_finite())
    }
}

/// Rotation angle in radians; atan2 of sine and cosine instead of acos of the trace keeps
/// tiny angles exact (acos loses half the digits near 1).
fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    let sin_vector = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    let cos = (r.trace() - 1.0) / 2.0;
    (sin_vector.norm() / 2.0).atan2(cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_pose() -> Pose {
        Pose::from_rotation_vector(
            &Vector3::new(0.3, -0.5, 1.1),
            Vector3::new(10.0, -20.0, 800.0),
        )
    }

    #[test]
    fn bop_round_trip_is_row_major() {
        let r = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let pose = Pose::from_bop(&r, &[1.0, 2.0, 3.0]);
        // Row-major: the first row (0, -1, 0) sends the model's y axis to -x.
        let p = pose.transform(&Vector3::new(0.0, 1.0, 0.0));
        assert_eq!(p, Vector3::new(0.0, 2.0, 3.0));
        assert_eq!(pose.to_bop(), (r, [1.0, 2.0, 3.0]));
    }

    #[test]
    fn compose_with_inverse_is_identity() {
        let pose = sample_pose();
        let id = pose.compose(&pose.inverse());
        assert!(id.rotation_error_deg(&Pose::identity()) < 1e-9);
        assert!(id.translation_error(&Pose::identity()) < 1e-9);
        let p = Vector3::new(5.0, 6.0, 7.0);
        let q = pose
            .compose(&Pose::new(Matrix3::identity(), p))
            .transform(&Vector3::zeros());
        assert!((q - pose.transform(&p)).norm() < 1e-9);
    }

    #[test]
    fn rotation_error_is_exact_for_small_and_large_angles() {
        let base = sample_pose();
        for angle in [1e-9_f64, 1e-4, 0.5, 3.0] {
            let delta =
                Pose::from_rotation_vector(&Vector3::new(0.0, angle, 0.0), Vector3::zeros());
            let err = base.compose(&delta).rotation_error_deg(&base);
            assert!((err - angle.to_degrees()).abs() < 1e-9 * angle.to_degrees().max(1.0));
        }
    }

    #[test]
    fn rotation_vector_round_trip() {
        let pose = sample_pose();
        let back = Pose::from_rotation_vector(&pose.rotation_vector(), pose.translation);
        assert!(back.rotation_error_deg(&pose) < 1e-9);
    }
}
