//! Regular augmentation (ROPE-SPEC section 4), like imgaug's SomeOf(3..6) in
//! fixed order: rotate, translate, scale, brightness, hue/saturation, gamma.
//! The geometric operations are composed into one affine map and sampled once
//! (bilinear, black fill), so the image is resampled only once.

use image::RgbImage;
use rand::Rng;

use super::landmarks::{gt_box, inside_image, padded_extent};
use super::sample::{Affine, Sample, IDENTITY};

/// Ranges of the operations; every `[lo, hi]` is drawn uniformly.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentConfig {
    /// Fewest and most of the six operations applied to one image.
    pub ops: [usize; 2],
    /// Rotation about the image centre, degrees, drawn in `[-rotate_deg, rotate_deg]`.
    pub rotate_deg: f64,
    /// Scale about the image centre.
    pub scale: [f64; 2],
    /// Translation keeps the padded box at least this many pixels inside.
    pub margin: f64,
    /// Brightness factor.
    pub brightness_mul: [f64; 2],
    /// Brightness offset, 0..255 units.
    pub brightness_add: [f64; 2],
    /// Hue factor.
    pub hue_mul: [f64; 2],
    /// Saturation factor.
    pub saturation_mul: [f64; 2],
    /// Gamma exponent.
    pub gamma: [f64; 2],
    /// Scale applied first to synthetic images, always.
    pub synthetic_scale: [f64; 2],
}

impl Default for AugmentConfig {
    /// ROPE's ranges.
    fn default() -> Self {
        Self {
            ops: [3, 6],
            rotate_deg: 30.0,
            scale: [0.8, 1.2],
            margin: 10.0,
            brightness_mul: [0.7, 1.3],
            brightness_add: [-30.0, 30.0],
            hue_mul: [0.95, 1.05],
            saturation_mul: [0.5, 1.5],
            gamma: [0.8, 1.2],
            synthetic_scale: [0.35, 0.6],
        }
    }
}

const ROTATE: usize = 0;
const TRANSLATE: usize = 1;
const SCALE: usize = 2;
const BRIGHTNESS: usize = 3;
const HUE_SATURATION: usize = 4;
const GAMMA: usize = 5;

/// Augments image, landmarks and box consistently. If the warp would move a
/// landmark off the image, the un-augmented sample is returned.
pub fn augment(sample: Sample, config: &AugmentConfig, rng: &mut impl Rng) -> Sample {
    let (w, h) = sample.image.dimensions();
    let mut chosen = [false; 6];
    let [fewest, most] = config.ops.map(|n| n.min(6));
    let count = rng.gen_range(fewest..=most.max(fewest));
    for i in rand::seq::index::sample(rng, 6, count) {
        chosen[i] = true;
    }
    let centre = [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
    let mut warp = IDENTITY;
    if sample.synthetic {
        warp = compose(&scaling(centre, draw(rng, config.synthetic_scale)), &warp);
    }
    if chosen[ROTATE] {
        let angle = draw(rng, [-config.rotate_deg, config.rotate_deg]).to_radians();
        warp = compose(&rotation(centre, angle), &warp);
    }
    if chosen[SCALE] {
        warp = compose(&scaling(centre, draw(rng, config.scale)), &warp);
    }
    // Translation goes last, where the final box is known, so that the range
    // keeping the box inside is exact.
    if chosen[TRANSLATE] {
        let [x1, y1, x2, y2] = padded_extent(&warp_points(&warp, &sample.landmarks_2d));
        let m = config.margin;
        let tx = draw_or_zero(rng, [m - x1, w as f64 - 1.0 - m - x2]);
        let ty = draw_or_zero(rng, [m - y1, h as f64 - 1.0 - m - y2]);
        warp = compose(&translation([tx, ty]), &warp);
    }
    let landmarks_2d = warp_points(&warp, &sample.landmarks_2d);
    let inside = |points: &[[f64; 2]]| points.iter().filter(|&&p| inside_image(p, w, h)).count();
    if inside(&landmarks_2d) < inside(&sample.landmarks_2d) {
        return sample;
    }
    let mut image = if warp == IDENTITY {
        sample.image
    } else {
        warp_bilinear(&sample.image, &invert(&warp))
    };
    let brightness = chosen[BRIGHTNESS].then(|| {
        (
            draw(rng, config.brightness_mul),
            draw(rng, config.brightness_add),
        )
    });
    let hue_saturation = chosen[HUE_SATURATION]
        .then(|| (draw(rng, config.hue_mul), draw(rng, config.saturation_mul)));
    let gamma = chosen[GAMMA].then(|| draw(rng, config.gamma));
    adjust_colours(&mut image, brightness, hue_saturation, gamma);
    Sample {
        bbox: gt_box(&landmarks_2d, w, h),
        landmarks_2d,
        image,
        warp: compose(&warp, &sample.warp),
        ..sample
    }
}

fn draw(rng: &mut impl Rng, [lo, hi]: [f64; 2]) -> f64 {
    lo + (hi - lo) * rng.gen::<f64>()
}

/// Zero where no translation keeps the box inside.
fn draw_or_zero(rng: &mut impl Rng, range: [f64; 2]) -> f64 {
    if range[0] <= range[1] {
        draw(rng, range)
    } else {
        0.0
    }
}

fn warp_points(warp: &Affine, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    points.iter().map(|&p| apply(warp, p)).collect()
}

/// `a` after `b`.
pub fn compose(a: &Affine, b: &Affine) -> Affine {
    let row = |r: [f64; 3]| {
        [
            r[0] * b[0][0] + r[1] * b[1][0],
            r[0] * b[0][1] + r[1] * b[1][1],
            r[0] * b[0][2] + r[1] * b[1][2] + r[2],
        ]
    };
    [row(a[0]), row(a[1])]
}

/// Applies an affine map to a point.
pub fn apply(a: &Affine, p: [f64; 2]) -> [f64; 2] {
    let row = |r: [f64; 3]| r[0] * p[0] + r[1] * p[1] + r[2];
    [row(a[0]), row(a[1])]
}

fn invert(a: &Affine) -> Affine {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let (i00, i01, i10, i11) = (a[1][1] / det, -a[0][1] / det, -a[1][0] / det, a[0][0] / det);
    [
        [i00, i01, -(i00 * a[0][2] + i01 * a[1][2])],
        [i10, i11, -(i10 * a[0][2] + i11 * a[1][2])],
    ]
}

fn about(centre: [f64; 2], l: [[f64; 2]; 2]) -> Affine {
    let [cx, cy] = centre;
    [
        [l[0][0], l[0][1], cx - l[0][0] * cx - l[0][1] * cy],
        [l[1][0], l[1][1], cy - l[1][0] * cx - l[1][1] * cy],
    ]
}

/// Moves every point by `[tx, ty]`.
pub fn translation([tx, ty]: [f64; 2]) -> Affine {
    [[1.0, 0.0, tx], [0.0, 1.0, ty]]
}

fn scaling(centre: [f64; 2], s: f64) -> Affine {
    about(centre, [[s, 0.0], [0.0, s]])
}

fn rotation(centre: [f64; 2], angle: f64) -> Affine {
    let (sin, cos) = angle.sin_cos();
    about(centre, [[cos, -sin], [sin, cos]])
}

/// Resamples `src` so that output pixel p shows `src` at `inverse(p)`;
/// samples off the image count as black.
fn warp_bilinear(src: &RgbImage, inverse: &Affine) -> RgbImage {
    let (w, h) = src.dimensions();
    let (wi, hi) = (w as i64, h as i64);
    let data = src.as_raw();
    let stride = w as usize * 3;
    // The 2x2 neighbourhood at (x0, y0) as two rows of two pixels.
    let neighbours = |x0: i64, y0: i64| -> [[f32; 6]; 2] {
        if x0 >= 0 && y0 >= 0 && x0 + 1 < wi && y0 + 1 < hi {
            let at = y0 as usize * stride + x0 as usize * 3;
            let row = |at: usize| -> [f32; 6] {
                let r = &data[at..at + 6];
                std::array::from_fn(|i| f32::from(r[i]))
            };
            return [row(at), row(at + stride)];
        }
        std::array::from_fn(|dy| {
            std::array::from_fn(|i| {
                let (x, y) = (x0 + (i / 3) as i64, y0 + dy as i64);
                let inside = (0..wi).contains(&x) && (0..hi).contains(&y);
                if inside {
                    f32::from(data[y as usize * stride + x as usize * 3 + i % 3])
                } else {
                    0.0
                }
            })
        })
    };
    let mut out = RgbImage::new(w, h);
    for (y, row) in out.chunks_exact_mut(stride).enumerate() {
        let [sx0, sy0] = apply(inverse, [0.0, y as f64]);
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            // f64 per pixel: no drift along the row.
            let (sx, sy) = (
                sx0 + inverse[0][0] * x as f64,
                sy0 + inverse[1][0] * x as f64,
            );
            let (x0, y0) = (floor(sx), floor(sy));
            if x0 < -1 || y0 < -1 || x0 >= wi || y0 >= hi {
                continue;
            }
            let (fx, fy) = ((sx - x0 as f64) as f32, (sy - y0 as f64) as f32);
            let [top, bottom] = neighbours(x0, y0);
            for c in 0..3 {
                let upper = top[c] + (top[c + 3] - top[c]) * fx;
                let lower = bottom[c] + (bottom[c + 3] - bottom[c]) * fx;
                px[c] = (upper + (lower - upper) * fy + 0.5) as u8;
            }
        }
    }
    out
}

/// `f64::floor` without the libm call it is on baseline x86-64.
fn floor(v: f64) -> i64 {
    let t = v as i64;
    t - i64::from(v < t as f64)
}

/// Brightness then hue/saturation then gamma, each rounding to 8 bits like
/// imgaug; the per-channel steps are lookup tables.
fn adjust_colours(
    image: &mut RgbImage,
    brightness: Option<(f64, f64)>,
    hue_saturation: Option<(f64, f64)>,
    gamma: Option<f64>,
) {
    if brightness.is_none() && hue_saturation.is_none() && gamma.is_none() {
        return;
    }
    let table = |f: &dyn Fn(f64) -> f64| -> [u8; 256] {
        std::array::from_fn(|v| f(v as f64).round().clamp(0.0, 255.0) as u8)
    };
    let before = table(&|v| brightness.map_or(v, |(mul, add)| v * mul + add));
    let after = table(&|v| gamma.map_or(v, |g| 255.0 * (v / 255.0).powf(g)));
    match hue_saturation {
        None => {
            let both: [u8; 256] = std::array::from_fn(|v| after[before[v] as usize]);
            image.iter_mut().for_each(|v| *v = both[*v as usize]);
        }
        Some((hue_mul, sat_mul)) => {
            // Runs of 16 pixels with the table look-ups outside the arithmetic,
            // so that the compiler vectorises the colour-space round trip.
            for run in image.chunks_mut(3 * 16) {
                let mut rgb = [[0.0f32; 16]; 3];
                for (i, px) in run.chunks_exact(3).enumerate() {
                    for c in 0..3 {
                        rgb[c][i] = f32::from(before[px[c] as usize]);
                    }
                }
                let mut out = [[0u8; 16]; 3];
                for i in 0..16 {
                    let scaled = scale_hue_saturation(
                        [rgb[0][i], rgb[1][i], rgb[2][i]],
                        hue_mul as f32,
                        sat_mul as f32,
                    );
                    for c in 0..3 {
                        out[c][i] = scaled[c];
                    }
                }
                for (i, px) in run.chunks_exact_mut(3).enumerate() {
                    for c in 0..3 {
                        px[c] = after[out[c][i] as usize];
                    }
                }
            }
        }
    }
}

// Written without floor / round / rem (libm calls on baseline x86-64) and
// with selects rather than branches: this runs for every pixel of noisy images.
#[inline(always)]
fn scale_hue_saturation([r, g, b]: [f32; 3], hue_mul: f32, sat_mul: f32) -> [u8; 3] {
    let max = r.max(g).max(b);
    let chroma = max - r.min(g).min(b);
    let inv = if chroma > 0.0 { 1.0 / chroma } else { 0.0 };
    let sector = if max == r {
        (g - b) * inv
    } else if max == g {
        (b - r) * inv + 2.0
    } else {
        (r - g) * inv + 4.0
    };
    let hue = wrap6(wrap6(sector) * hue_mul);
    let saturation = if max > 0.0 {
        (chroma / max * sat_mul).min(1.0)
    } else {
        0.0
    };
    // HSV to RGB: channel n is v - v s clamp(min(k, 4 - k), 0, 1), k = (n + h) mod 6.
    let channel = |n: f32| {
        let k = wrap6(n + hue);
        let v = max - max * saturation * k.min(4.0 - k).clamp(0.0, 1.0);
        (v + 0.5) as u8
    };
    [channel(5.0), channel(3.0), channel(1.0)]
}

/// Brings a hue in sectors (6 a turn) from [-6, 12) into [0, 6).
fn wrap6(h: f32) -> f32 {
    if h < 0.0 {
        h + 6.0
    } else if h >= 6.0 {
        h - 6.0
    } else {
        h
    }
}
