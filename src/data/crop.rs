//! Training crops (ours, not the spec's, which trains on whole images): a
//! random window of the augmented image that holds the object's box. The
//! backbone's and the RPN's cost grow with the image's area while the
//! keypoint heads' does not, so 320x240 windows of 640x480 images halve a
//! `cpu`-config step (benches/RESULTS.md), with the object at its size in
//! the whole image. Cut before the OBA copy, whose patches then come from
//! the window beside the box; they fit unless the box nearly fills it.

use image::imageops;
use rand::Rng;

use super::augment::{compose, translation};
use super::landmarks::gt_box;
use super::sample::Sample;

/// A `size[0]` x `size[1]` window of `sample` (each side at least 1 pixel
/// and at most the image's) holding its box, drawn uniformly among such windows; where the
/// box is larger than the window, the window is centred on it.
pub fn crop_around_box(sample: Sample, size: [u32; 2], rng: &mut impl Rng) -> Sample {
    let (w, h) = sample.image.dimensions();
    let (cw, ch) = (size[0].max(1).min(w), size[1].max(1).min(h));
    if (cw, ch) == (w, h) {
        return sample;
    }
    let [x1, y1, x2, y2] = sample.bbox;
    let x0 = window_start(rng, x1, x2, cw, w);
    let y0 = window_start(rng, y1, y2, ch, h);
    let image = imageops::crop_imm(&sample.image, x0, y0, cw, ch).to_image();
    let shift = [-(x0 as f64), -(y0 as f64)];
    let landmarks_2d: Vec<[f64; 2]> = sample
        .landmarks_2d
        .iter()
        .map(|p| [p[0] + shift[0], p[1] + shift[1]])
        .collect();
    Sample {
        bbox: gt_box(&landmarks_2d, cw, ch),
        landmarks_2d,
        image,
        warp: compose(&translation(shift), &sample.warp),
        ..sample
    }
}

/// The first pixel of a `window`-wide span of `0..size` holding the pixels
/// `lo..=hi`, drawn uniformly among such spans; centred on `lo..=hi` (and
/// kept within `0..size`) where none holds it.
fn window_start(rng: &mut impl Rng, lo: f64, hi: f64, window: u32, size: u32) -> u32 {
    let last = (size - window) as f64;
    let earliest = (hi.ceil() - window as f64 + 1.0).clamp(0.0, last);
    let latest = lo.floor().clamp(0.0, last);
    if earliest <= latest {
        rng.gen_range(earliest as u32..=latest as u32)
    } else {
        ((lo + hi + 1.0 - window as f64) / 2.0)
            .round()
            .clamp(0.0, last) as u32
    }
}
