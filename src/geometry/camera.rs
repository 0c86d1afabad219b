//! Pinhole camera intrinsics: projection and back-projection in pixels.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::pose::Pose;

/// Why a camera matrix was refused.
#[derive(Debug, Error, PartialEq)]
pub enum CameraError {
    /// The 3x3 matrix is not a finite upper-triangular K with a last row of (0, 0, 1).
    #[error("camera matrix {0:?} is not a pinhole K (finite, fx, fy > 0, last row 0 0 1)")]
    NotPinhole([f64; 9]),
}

/// Pinhole intrinsics `K = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`, pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Axis skew (zero for every BOP dataset).
    pub skew: f64,
}

impl Intrinsics {
    /// Intrinsics without skew.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self {
            fx,
            fy,
            cx,
            cy,
            skew: 0.0,
        }
    }

    /// The camera of LINEMOD / Occluded-LINEMOD (640x480).
    pub fn linemod() -> Self {
        Self::new(572.4114, 573.57043, 325.2611, 242.04899)
    }

    /// Reads BOP's `cam_K` (9 floats, row-major).
    pub fn from_row_major(k: &[f64; 9]) -> Result<Self, CameraError> {
        let pinhole = k.iter().all(|v| v.is_finite())
            && k[0] > 0.0
            && k[4] > 0.0
            && k[3] == 0.0
            && k[6] == 0.0
            && k[7] == 0.0
            && k[8] == 1.0;
        if !pinhole {
            return Err(CameraError::NotPinhole(*k));
        }
        Ok(Self {
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            skew: k[1],
        })
    }

    /// K as 9 row-major floats (BOP's `cam_K`).
    pub fn to_row_major(&self) -> [f64; 9] {
        [
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        ]
    }

    /// Pixel of a point on the normalised image plane (z = 1).
    pub fn to_pixel(&self, normalised: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.fx * normalised.x + self.skew * normalised.y + self.cx,
            self.fy * normalised.y + self.cy,
        )
    }

    /// Point on the normalised image plane (z = 1) seen at a pixel.
    pub fn to_normalised(&self, pixel: &Vector2<f64>) -> Vector2<f64> {
        let y = (pixel.y - self.cy) / self.fy;
        Vector2::new((pixel.x - self.cx - self.skew * y) / self.fx, y)
    }

    /// Projects a camera-frame point; `None` unless it lies strictly in front of the camera.
    pub fn project_camera_point(&self, point: &Vector3<f64>) -> Option<Vector2<f64>> {
        (point.z > 0.0).then(|| self.to_pixel(&(point.xy() / point.z)))
    }

    /// Projects a model point seen under `pose`; `None` if it lands behind the camera.
    pub fn project(&self, pose: &Pose, model_point: &Vector3<f64>) -> Option<Vector2<f64>> {
        self.project_camera_point(&pose.transform(model_point))
    }

    /// The camera-frame point at `depth` (millimetres along z) seen at `pixel`.
    pub fn back_project(&self, pixel: &Vector2<f64>, depth: f64) -> Vector3<f64> {
        self.to_normalised(pixel).push(1.0) * depth
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_major_round_trip_and_refusals() {
        let k = Intrinsics::linemod().to_row_major();
        assert_eq!(Intrinsics::from_row_major(&k), Ok(Intrinsics::linemod()));
        let mut bad = k;
        bad[8] = 0.0;
        assert!(Intrinsics::from_row_major(&bad).is_err());
        bad = k;
        bad[0] = f64::NAN;
        assert!(Intrinsics::from_row_major(&bad).is_err());
    }

    #[test]
    fn projection_matches_hand_computation() {
        let cam = Intrinsics::new(500.0, 400.0, 320.0, 240.0);
        let pose = Pose::new(
            nalgebra::Matrix3::identity(),
            Vector3::new(0.0, 0.0, 1000.0),
        );
        let px = cam
            .project(&pose, &Vector3::new(100.0, -50.0, 0.0))
            .unwrap();
        assert_eq!(px, Vector2::new(320.0 + 50.0, 240.0 - 20.0));
        assert_eq!(
            cam.project(&Pose::identity(), &Vector3::new(0.0, 0.0, -1.0)),
            None
        );
    }

    #[test]
    fn back_projection_inverts_projection_with_skew() {
        let cam = Intrinsics {
            skew: 1.5,
            ..Intrinsics::linemod()
        };
        let p = Vector3::new(-30.0, 45.0, 700.0);
        let px = cam.project_camera_point(&p).unwrap();
        assert!((cam.back_project(&px, p.z) - p).norm() < 1e-9);
    }
}
