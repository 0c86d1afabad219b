//! Training crops (ours, not the spec's): a random window of the augmented
//! image that holds the object's box. The backbone's and the RPN's cost grow
//! with the image's area while the keypoint heads' does not, so a window of
//! half the image's sides makes a `cpu`-config step about twice as fast, with
//! the object at the same size as in the whole image.

use image::RgbImage;
use rand::Rng;

use super::augment::compose;
use super::landmarks::gt_box;
use super::sample::Sample;

/// A `size[0]` x `size[1]` window of `sample` (each side at most the
/// image's) holding its box, drawn uniformly among such windows; where the
/// box is larger than the window, the window is centred on it.
pub fn crop_around_box(sample: Sample, size: [u32; 2], rng: &mut impl Rng) -> Sample {
    let (w, h) = sample.image.dimensions();
    let (cw, ch) = (size[0].min(w), size[1].min(h));
    if (cw, ch) == (w, h) {
        return sample;
    }
    let [x1, y1, x2, y2] = sample.bbox;
    let x0 = window_start(rng, x1, x2, cw, w);
    let y0 = window_start(rng, y1, y2, ch, h);
    let image = RgbImage::from_fn(cw, ch, |x, y| *sample.image.get_pixel(x0 + x, y0 + y));
    let shift = [x0 as f64, y0 as f64];
    let landmarks_2d: Vec<[f64; 2]> = sample
        .landmarks_2d
        .iter()
        .map(|p| [p[0] - shift[0], p[1] - shift[1]])
        .collect();
    Sample {
        bbox: gt_box(&landmarks_2d, cw, ch),
        landmarks_2d,
        image,
        warp: compose(
            &[[1.0, 0.0, -shift[0]], [0.0, 1.0, -shift[1]]],
            &sample.warp,
        ),
        ..sample
    }
}

/// First pixel of a `window`-wide span of `0..size` that holds `lo..=hi`.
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
