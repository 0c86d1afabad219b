//! One training sample: an image with one object's landmarks and box.

use image::RgbImage;

use super::camera::{Mat3, Pose};
use super::landmarks::{gt_box, project_landmarks};

/// A 2x3 affine map of pixel coordinates, `[x', y'] = A [x, y, 1]`.
pub type Affine = [[f64; 3]; 2];

/// The identity [`Affine`].
pub const IDENTITY: Affine = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

/// An image and the targets of one object in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The (possibly augmented) image.
    pub image: RgbImage,
    /// Landmarks in this image's pixel coordinates (may lie outside it).
    pub landmarks_2d: Vec<[f64; 2]>,
    /// `[x1, y1, x2, y2]` ground-truth box in pixel-centre coordinates, edges included.
    pub bbox: [f64; 4],
    /// Object id.
    pub obj_id: u32,
    /// Intrinsics of the original image.
    pub k: Mat3,
    /// Ground-truth pose in the original image.
    pub pose: Pose,
    /// The map from original to augmented pixel coordinates.
    pub warp: Affine,
    /// Where it came from: scene id, image id, GT index.
    pub origin: (u32, u32, usize),
    /// Rendered rather than real (augmentation first scales these down).
    pub synthetic: bool,
}

impl Sample {
    /// A sample with landmarks projected by `pose` and the box they give.
    pub fn new(
        image: RgbImage,
        k: Mat3,
        pose: Pose,
        landmarks_3d: &[[f64; 3]],
        obj_id: u32,
    ) -> Self {
        let landmarks_2d = project_landmarks(&k, &pose, landmarks_3d);
        let bbox = gt_box(&landmarks_2d, image.width(), image.height());
        Self {
            image,
            landmarks_2d,
            bbox,
            obj_id,
            k,
            pose,
            warp: IDENTITY,
            origin: (0, 0, 0),
            synthetic: false,
        }
    }
}
