//! Anchor boxes for one feature map, as torchvision's `AnchorGenerator`.

use super::boxes::BoxXyxy;

/// Anchor sizes and aspect ratios (height / width) for one feature map.
#[derive(Clone, Debug, PartialEq)]
pub struct AnchorGenerator {
    /// Anchor sizes: the side of the square anchor of ratio 1, pixels.
    pub sizes: Vec<f32>,
    /// Aspect ratios, height over width.
    pub aspect_ratios: Vec<f32>,
}

impl AnchorGenerator {
    /// ROPE's effective set on its stride-4 map: size 32, ratios 0.5, 1, 2.
    pub fn rope() -> Self {
        Self {
            sizes: vec![32.0],
            aspect_ratios: vec![0.5, 1.0, 2.0],
        }
    }

    /// Anchors per feature-map location.
    pub fn anchors_per_location(&self) -> usize {
        self.sizes.len() * self.aspect_ratios.len()
    }

    /// The anchors centred on the origin, ratio-major, rounded half to even like `torch.round`.
    pub fn cell_anchors(&self) -> Vec<BoxXyxy> {
        self.aspect_ratios
            .iter()
            .flat_map(|&ratio| {
                let h_ratio = ratio.sqrt();
                let w_ratio = 1.0 / h_ratio;
                self.sizes.iter().map(move |&size| {
                    let (w, h) = (w_ratio * size, h_ratio * size);
                    [-w, -h, w, h].map(|v| (v / 2.0).round_ties_even())
                })
            })
            .collect()
    }

    /// Anchors of a `grid_height x grid_width` map, row-major over locations with the
    /// location's anchors innermost; location `(y, x)` is shifted by `(y * stride_y, x * stride_x)`.
    /// torchvision's stride is `image_size / grid_size`, integer division, per axis.
    pub fn grid_anchors(
        &self,
        grid_height: usize,
        grid_width: usize,
        stride_y: usize,
        stride_x: usize,
    ) -> Vec<BoxXyxy> {
        let cell = self.cell_anchors();
        let mut anchors = Vec::with_capacity(grid_height * grid_width * cell.len());
        for y in 0..grid_height {
            let sy = (y * stride_y) as f32;
            for x in 0..grid_width {
                let sx = (x * stride_x) as f32;
                anchors.extend(
                    cell.iter()
                        .map(|a| [a[0] + sx, a[1] + sy, a[2] + sx, a[3] + sy]),
                );
            }
        }
        anchors
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rope_cell_anchors_match_torchvision() {
        // torchvision: ws = size / sqrt(r), hs = size * sqrt(r), round(stack(-ws, -hs, ws, hs) / 2).
        let cells = AnchorGenerator::rope().cell_anchors();
        assert_eq!(
            cells,
            vec![
                [-23.0, -11.0, 23.0, 11.0],
                [-16.0, -16.0, 16.0, 16.0],
                [-11.0, -23.0, 11.0, 23.0],
            ]
        );
    }

    #[test]
    fn grid_is_location_major_with_stride_shift() {
        let gen = AnchorGenerator::rope();
        let anchors = gen.grid_anchors(120, 160, 4, 4);
        assert_eq!(anchors.len(), 120 * 160 * 3);
        // Location (y = 1, x = 2) starts at index (1 * 160 + 2) * 3 and is shifted by (8, 4).
        assert_eq!(anchors[(160 + 2) * 3 + 1], [-8.0, -12.0, 24.0, 20.0]);
        assert_eq!(
            anchors.last(),
            Some(&[-11.0 + 636.0, -23.0 + 476.0, 11.0 + 636.0, 23.0 + 476.0])
        );
    }

    #[test]
    fn several_sizes_are_ratio_major() {
        let gen = AnchorGenerator {
            sizes: vec![16.0, 64.0],
            aspect_ratios: vec![1.0, 4.0],
        };
        assert_eq!(gen.anchors_per_location(), 4);
        let cells = gen.cell_anchors();
        assert_eq!(cells[1], [-32.0, -32.0, 32.0, 32.0]);
        assert_eq!(cells[2], [-4.0, -16.0, 4.0, 16.0]);
    }
}
