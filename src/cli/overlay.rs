//! Overlay images: the detection box, head-1 landmarks (kept ones filled,
//! dropped ones as rings) with the one-standard-deviation ellipse of their
//! heatmap's spread, and the object's 3-D bounding box projected with the
//! estimated pose (and, where known, the true one). Hand-written
//! rasterisation on an `RgbImage`, enough for a picture to look at.

use image::{Rgb, RgbImage};
use rope_gpu::geometry::{Intrinsics, Pose};
use rope_gpu::infer::PoseEstimate;

const BOX: Rgb<u8> = Rgb([0, 255, 0]);
const ESTIMATE: Rgb<u8> = Rgb([0, 160, 255]);
const TRUTH: Rgb<u8> = Rgb([255, 255, 255]);
const KEPT: Rgb<u8> = Rgb([255, 230, 0]);
const DROPPED: Rgb<u8> = Rgb([255, 40, 40]);

/// The 12 edges of a box whose corner k has bit 0, 1, 2 choosing max x, y, z.
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// The corners of the axis-aligned box around model-frame points (mm).
pub fn box_corners(points: &[[f64; 3]]) -> [[f64; 3]; 8] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    std::array::from_fn(|k| std::array::from_fn(|a| if k >> a & 1 == 1 { hi[a] } else { lo[a] }))
}

/// A copy of `image` with `estimate` drawn on it.
pub fn draw(
    image: &RgbImage,
    estimate: &PoseEstimate,
    camera: &Intrinsics,
    corners: &[[f64; 3]; 8],
    truth: Option<&Pose>,
) -> RgbImage {
    let mut out = image.clone();
    if let Some(truth) = truth {
        cuboid(&mut out, camera, truth, corners, TRUTH);
    }
    if let Some(pose) = estimate.pose() {
        cuboid(&mut out, camera, &pose, corners, ESTIMATE);
    }
    if let Some(d) = &estimate.detection {
        let [x1, y1, x2, y2] = d.bbox;
        for (a, b) in [
            ([x1, y1], [x2, y1]),
            ([x2, y1], [x2, y2]),
            ([x2, y2], [x1, y2]),
            ([x1, y2], [x1, y1]),
        ] {
            line(&mut out, a, b, BOX);
        }
    }
    let spreads = estimate.head1_spreads();
    for (i, &p) in estimate.head1().iter().enumerate() {
        let kept = estimate.kept.contains(&i);
        let colour = if kept { KEPT } else { DROPPED };
        dot(&mut out, p, 3.0, !kept, colour);
        if let Some(&spread) = spreads.get(i) {
            ellipse(&mut out, p, spread, colour);
        }
    }
    out
}

/// The one-standard-deviation ellipse of the covariance `[xx, xy, yy]` about
/// `centre`: `centre + L u` over the unit circle, with `L Lᵀ` the covariance.
/// Nothing where the covariance is not positive definite.
fn ellipse(image: &mut RgbImage, centre: [f64; 2], [xx, xy, yy]: [f64; 3], colour: Rgb<u8>) {
    let l11 = xx.sqrt();
    let l21 = xy / l11;
    let l22 = (yy - l21 * l21).sqrt();
    if !(l11 > 0.0 && l22 > 0.0 && l11.is_finite() && l22.is_finite()) {
        return;
    }
    const SEGMENTS: usize = 32;
    let at = |k: usize| {
        let (sin, cos) = (k as f64 * std::f64::consts::TAU / SEGMENTS as f64).sin_cos();
        [centre[0] + l11 * cos, centre[1] + l21 * cos + l22 * sin]
    };
    for k in 0..SEGMENTS {
        line(image, at(k), at(k + 1), colour);
    }
}

fn cuboid(
    image: &mut RgbImage,
    camera: &Intrinsics,
    pose: &Pose,
    corners: &[[f64; 3]; 8],
    colour: Rgb<u8>,
) {
    let projected = corners.map(|c| camera.project(pose, &c.into()).map(|p| [p.x, p.y]));
    for (a, b) in EDGES {
        // An edge with a corner behind the camera has no sensible picture.
        if let (Some(a), Some(b)) = (projected[a], projected[b]) {
            line(image, a, b, colour);
        }
    }
}

fn put(image: &mut RgbImage, x: f64, y: f64, colour: Rgb<u8>) {
    let (x, y) = (x.round(), y.round());
    if x >= 0.0 && y >= 0.0 && x < image.width() as f64 && y < image.height() as f64 {
        image.put_pixel(x as u32, y as u32, colour);
    }
}

/// A one-pixel line by uniform steps along its longer axis (DDA), clipped to
/// the image first so that a wild projection costs no more than the picture.
fn line(image: &mut RgbImage, a: [f64; 2], b: [f64; 2], colour: Rgb<u8>) {
    let size = [image.width() as f64, image.height() as f64];
    let Some((a, b)) = clip(a, b, size) else {
        return;
    };
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let steps = dx.abs().max(dy.abs()).ceil().max(1.0);
    for s in 0..=steps as usize {
        let t = s as f64 / steps;
        put(image, a[0] + t * dx, a[1] + t * dy, colour);
    }
}

/// Liang-Barsky: the part of segment a-b inside [-1, w] x [-1, h]; None if
/// none is, or a coordinate is not finite.
fn clip(a: [f64; 2], b: [f64; 2], size: [f64; 2]) -> Option<([f64; 2], [f64; 2])> {
    if !a.iter().chain(&b).all(|v| v.is_finite()) {
        return None;
    }
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for axis in 0..2 {
        let d = b[axis] - a[axis];
        for (p, q) in [(-d, a[axis] + 1.0), (d, size[axis] - a[axis])] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else if p < 0.0 {
                t0 = t0.max(q / p);
            } else {
                t1 = t1.min(q / p);
            }
        }
    }
    let at = |t: f64| [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
    (t0 <= t1).then(|| (at(t0), at(t1)))
}

/// A disk of `radius` pixels, or only its rim when `ring`.
fn dot(image: &mut RgbImage, centre: [f64; 2], radius: f64, ring: bool, colour: Rgb<u8>) {
    if !(centre[0].is_finite() && centre[1].is_finite()) {
        return;
    }
    let r = radius.ceil() as i64;
    for oy in -r..=r {
        for ox in -r..=r {
            let d = ((ox * ox + oy * oy) as f64).sqrt();
            if d <= radius && (!ring || d > radius - 1.5) {
                put(
                    image,
                    centre[0].round() + ox as f64,
                    centre[1].round() + oy as f64,
                    colour,
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_corners_span_the_extent() {
        let c = box_corners(&[[0.0, 1.0, 2.0], [3.0, -1.0, 5.0]]);
        assert_eq!(c[0], [0.0, -1.0, 2.0]);
        assert_eq!(c[7], [3.0, 1.0, 5.0]);
        assert_eq!(c[1], [3.0, -1.0, 2.0]);
    }

    #[test]
    fn lines_stay_inside_the_image() {
        let mut image = RgbImage::new(10, 10);
        line(&mut image, [-50.0, 5.0], [1e9, 5.0], BOX);
        line(&mut image, [f64::NAN, 0.0], [3.0, 3.0], BOX);
        assert_eq!(*image.get_pixel(9, 5), BOX);
        dot(&mut image, [0.0, 0.0], 3.0, true, KEPT);
    }

    #[test]
    fn a_spread_is_drawn_as_its_standard_deviation_ellipse() {
        let mut image = RgbImage::new(100, 100);
        // sd 10 px across, 5 px down
        ellipse(&mut image, [50.0, 50.0], [100.0, 0.0, 25.0], KEPT);
        for (x, y) in [(60, 50), (40, 50), (50, 55), (50, 45)] {
            assert_eq!(*image.get_pixel(x, y), KEPT, "({x}, {y})");
        }
        for (x, y) in [(50, 50), (65, 50), (50, 60)] {
            assert_ne!(*image.get_pixel(x, y), KEPT, "({x}, {y})");
        }
        let before = image.clone();
        ellipse(&mut image, [50.0, 50.0], [1.0, 5.0, 1.0], DROPPED);
        ellipse(&mut image, [50.0, 50.0], [f64::NAN, 0.0, 1.0], DROPPED);
        assert_eq!(image, before, "no ellipse of a covariance that is not one");
    }
}
