//! Heatmap targets of the three keypoint heads (ROPE-SPEC section 2), on the
//! CPU: per (RoI, landmark) a normalised Gaussian on the 112 x 112 RoI grid,
//! centred on the cell the landmark falls in.

/// Cells per side of a RoI's heatmap.
pub const GRID: usize = 112;

/// Gaussian widths, in grid cells, of heads 1 (high precision), 2 and 3.
pub const SIGMAS: [f64; 3] = [1.5, 3.0, 8.0];

/// The grid cell `[column, row]` of each landmark, or `None` where the
/// landmark is not supervised: outside the RoI `[x1, y1, x2, y2]` or off the
/// `width` x `height` image. A landmark on the right / bottom edge maps to 111.
pub fn landmark_cells(
    landmarks_2d: &[[f64; 2]],
    roi: [f64; 4],
    width: u32,
    height: u32,
) -> Vec<Option<[usize; 2]>> {
    let [x1, y1, x2, y2] = roi;
    let cell = |v: f64, lo: f64, hi: f64| -> Option<usize> {
        if !(hi > lo && (lo..=hi).contains(&v)) {
            return None;
        }
        let idx = ((v - lo) * GRID as f64 / (hi - lo)).floor() as usize;
        Some(idx.min(GRID - 1))
    };
    landmarks_2d
        .iter()
        .map(|&p| {
            if !super::landmarks::inside_image(p, width, height) {
                return None;
            }
            Some([cell(p[0], x1, x2)?, cell(p[1], y1, y2)?])
        })
        .collect()
}

/// Writes the normalised Gaussian centred on cell `[column, row]` into `out`
/// (`GRID * GRID`, row-major): `exp(-d^2 / 2 sigma^2)` over cell centres, the
/// same for both axes, divided by its sum plus 1e-24.
pub fn gaussian_map(cell: [usize; 2], sigma: f64, out: &mut [f32]) {
    assert_eq!(out.len(), GRID * GRID, "a heatmap has GRID x GRID cells");
    let along = |c: usize| -> [f64; GRID] {
        std::array::from_fn(|j| {
            // Both the cell centres and the target centre are at idx + 0.5.
            let d = j as f64 - c as f64;
            (-d * d / (2.0 * sigma * sigma)).exp()
        })
    };
    let (gx, gy) = (along(cell[0]), along(cell[1]));
    let total: f64 = gx.iter().sum::<f64>() * gy.iter().sum::<f64>() + 1e-24;
    for (row, y) in out.chunks_exact_mut(GRID).zip(gy) {
        for (v, x) in row.iter_mut().zip(gx) {
            *v = (x * y / total) as f32;
        }
    }
}

/// All targets of one RoI.
#[derive(Debug, Clone, PartialEq)]
pub struct RoiTargets {
    /// Per landmark, whether it is supervised.
    pub valid: Vec<bool>,
    /// `[head][landmark][row][column]` as one flat array (zeros where invalid).
    pub maps: Vec<f32>,
}

/// The three heads' targets of one RoI.
pub fn roi_targets(
    landmarks_2d: &[[f64; 2]],
    roi: [f64; 4],
    width: u32,
    height: u32,
) -> RoiTargets {
    let cells = landmark_cells(landmarks_2d, roi, width, height);
    let plane = GRID * GRID;
    let mut maps = vec![0.0; SIGMAS.len() * cells.len() * plane];
    for (h, &sigma) in SIGMAS.iter().enumerate() {
        for (l, cell) in cells.iter().enumerate() {
            if let Some(cell) = *cell {
                let at = (h * cells.len() + l) * plane;
                gaussian_map(cell, sigma, &mut maps[at..at + plane]);
            }
        }
    }
    RoiTargets {
        valid: cells.iter().map(Option::is_some).collect(),
        maps,
    }
}
