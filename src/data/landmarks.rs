//! Landmark projection and the ground-truth box (ROPE-SPEC section 4).

use super::camera::{project, Mat3, Pose};

/// Pixels added on each side of the landmarks' extent.
pub const BOX_PADDING: f64 = 15.0;

/// Projects model-frame landmarks (mm) into the image.
pub fn project_landmarks(k: &Mat3, pose: &Pose, landmarks: &[[f64; 3]]) -> Vec<[f64; 2]> {
    landmarks.iter().map(|&p| project(k, pose, p)).collect()
}

/// `[x1, y1, x2, y2]`: the landmarks' min / max, rounded, padded by
/// [`BOX_PADDING`] and clipped to the pixel centres of a `width` x `height`
/// image (so `x2 <= width - 1`). The box includes its edges.
pub fn gt_box(landmarks_2d: &[[f64; 2]], width: u32, height: u32) -> [f64; 4] {
    let [x1, y1, x2, y2] = padded_extent(landmarks_2d);
    let clip = |v: f64, size: u32| v.clamp(0.0, size as f64 - 1.0);
    [
        clip(x1, width),
        clip(y1, height),
        clip(x2, width),
        clip(y2, height),
    ]
}

/// The unclipped padded box, what translation augmentation keeps inside the image.
pub(crate) fn padded_extent(landmarks_2d: &[[f64; 2]]) -> [f64; 4] {
    let (lo, hi) = extent(landmarks_2d);
    [
        lo[0].round() - BOX_PADDING,
        lo[1].round() - BOX_PADDING,
        hi[0].round() + BOX_PADDING,
        hi[1].round() + BOX_PADDING,
    ]
}

fn extent(points: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    points.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    )
}

/// Whether a point lies on the image (within the outer pixels' centres).
pub fn inside_image(p: [f64; 2], width: u32, height: u32) -> bool {
    (0.0..=width as f64 - 1.0).contains(&p[0]) && (0.0..=height as f64 - 1.0).contains(&p[1])
}
