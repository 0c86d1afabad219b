//! Occlude-and-blackout (ROPE-SPEC section 4): on a copy of an augmented
//! image, occlude grid cells of the padded box with noise or patches from
//! outside it, then zero everything outside the box.

use image::RgbImage;
use rand::Rng;

use super::sample::Sample;

/// OBA parameters; [`ObaConfig::default`] is ROPE's LINEMOD setting.
#[derive(Debug, Clone, PartialEq)]
pub struct ObaConfig {
    /// Off: no OBA copies, the batch is not doubled (ablation MV2).
    pub enabled: bool,
    /// Chance that the box is occluded at all (blackout happens regardless).
    pub probability: f64,
    /// Grid sizes n (n x n cells), one drawn uniformly per image.
    pub grid_sizes: Vec<u32>,
    /// Per-image cell occlusion probability, drawn in `[lo, hi)`.
    pub cell_probability: [f64; 2],
    /// Fraction of occluded cells filled with uniform noise instead of a patch.
    pub noise_fraction: f64,
}

impl Default for ObaConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            probability: 0.95,
            grid_sizes: vec![3, 4, 5],
            cell_probability: [0.15, 0.7],
            noise_fraction: 0.1,
        }
    }
}

impl ObaConfig {
    /// ROPE's YCB-V setting: fewer occluded cells.
    pub fn ycbv() -> Self {
        Self {
            cell_probability: [0.1, 0.4],
            ..Self::default()
        }
    }

    /// No OBA.
    pub fn disabled() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }
}

/// The OBA copy of a sample: same targets, new image.
pub fn oba_copy(sample: &Sample, config: &ObaConfig, rng: &mut impl Rng) -> Sample {
    Sample {
        image: occlude_and_blackout(&sample.image, sample.bbox, config, rng),
        ..sample.clone()
    }
}

/// Pixel rectangle `[x0, y0, x1, y1)`.
type Rect = [u32; 4];

/// Occludes cells of `bbox` (`[x1, y1, x2, y2]`, edges included) and zeroes
/// the image outside it.
pub fn occlude_and_blackout(
    image: &RgbImage,
    bbox: [f64; 4],
    config: &ObaConfig,
    rng: &mut impl Rng,
) -> RgbImage {
    let (w, h) = image.dimensions();
    if w == 0 || h == 0 {
        return image.clone();
    }
    let to_px = |v: f64, size: u32| (v.round().max(0.0) as u32).min(size - 1);
    let area: Rect = [
        to_px(bbox[0], w),
        to_px(bbox[1], h),
        to_px(bbox[2], w) + 1,
        to_px(bbox[3], h) + 1,
    ];
    let mut out = RgbImage::new(w, h);
    let corner = [area[0], area[1]];
    copy_rect(
        image,
        &mut out,
        corner,
        corner,
        [area[2] - area[0], area[3] - area[1]],
    );
    if !config.grid_sizes.is_empty() && rng.gen_bool(config.probability.clamp(0.0, 1.0)) {
        let n = config.grid_sizes[rng.gen_range(0..config.grid_sizes.len())].max(1);
        let [lo, hi] = config.cell_probability;
        let p = (lo + (hi - lo) * rng.gen::<f64>()).clamp(0.0, 1.0);
        for cell in grid(area, n) {
            if !rng.gen_bool(p) {
                continue;
            }
            let source = (!rng.gen_bool(config.noise_fraction.clamp(0.0, 1.0)))
                .then(|| patch_outside(area, cell, w, h, rng))
                .flatten();
            let size = [cell[2] - cell[0], cell[3] - cell[1]];
            match source {
                Some(from) => copy_rect(image, &mut out, from, [cell[0], cell[1]], size),
                None => fill_noise(&mut out, cell, rng),
            }
        }
    }
    out
}

fn grid(area: Rect, n: u32) -> Vec<Rect> {
    let split = |lo: u32, hi: u32, i: u32| lo + (hi - lo) * i / n;
    let mut cells = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (x0, x1) = (split(area[0], area[2], i), split(area[0], area[2], i + 1));
            let (y0, y1) = (split(area[1], area[3], j), split(area[1], area[3], j + 1));
            if x1 > x0 && y1 > y0 {
                cells.push([x0, y0, x1, y1]);
            }
        }
    }
    cells
}

/// A uniformly drawn top-left corner of a cell-sized patch lying wholly
/// left of, right of, above or below the box; `None` if no such patch fits.
fn patch_outside(area: Rect, cell: Rect, w: u32, h: u32, rng: &mut impl Rng) -> Option<[u32; 2]> {
    let (cw, ch) = (cell[2] - cell[0], cell[3] - cell[1]);
    let (max_x, max_y) = (w.checked_sub(cw)?, h.checked_sub(ch)?);
    // Ranges of valid corners, inclusive; overlapping corners count twice, harmlessly.
    let regions = [
        area[0].checked_sub(cw).map(|x| [0, 0, x, max_y]),
        (area[2] <= max_x).then_some([area[2], 0, max_x, max_y]),
        area[1].checked_sub(ch).map(|y| [0, 0, max_x, y]),
        (area[3] <= max_y).then_some([0, area[3], max_x, max_y]),
    ];
    let size = |r: &[u32; 4]| (r[2] - r[0] + 1) as u64 * (r[3] - r[1] + 1) as u64;
    let total: u64 = regions.iter().flatten().map(size).sum();
    if total == 0 {
        return None;
    }
    let mut pick = rng.gen_range(0..total);
    for r in regions.iter().flatten() {
        if pick < size(r) {
            let width = (r[2] - r[0] + 1) as u64;
            return Some([r[0] + (pick % width) as u32, r[1] + (pick / width) as u32]);
        }
        pick -= size(r);
    }
    None
}

fn copy_rect(src: &RgbImage, dst: &mut RgbImage, from: [u32; 2], to: [u32; 2], size: [u32; 2]) {
    let stride = src.width() as usize * 3;
    let len = size[0] as usize * 3;
    for dy in 0..size[1] as usize {
        let s = (from[1] as usize + dy) * stride + from[0] as usize * 3;
        let d = (to[1] as usize + dy) * stride + to[0] as usize * 3;
        dst.as_mut()[d..d + len].copy_from_slice(&src.as_raw()[s..s + len]);
    }
}

fn fill_noise(image: &mut RgbImage, cell: Rect, rng: &mut impl Rng) {
    let stride = image.width() as usize * 3;
    for y in cell[1] as usize..cell[3] as usize {
        let row = &mut image.as_mut()
            [y * stride + cell[0] as usize * 3..y * stride + cell[2] as usize * 3];
        rng.fill(row);
    }
}
