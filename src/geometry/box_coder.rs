//! torchvision's `BoxCoder`: box deltas `(dx, dy, dw, dh)` relative to a reference box.

use super::boxes::BoxXyxy;

/// Encodes boxes as weighted deltas against reference boxes (anchors or proposals), and back.
///
/// Widths are `x2 - x1` (no `+ 1`), centres `x1 + w / 2`, as torchvision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxCoder {
    /// Weights `(wx, wy, ww, wh)` multiplying the deltas.
    pub weights: [f32; 4],
    /// Upper clamp of the decoded `dw`, `dh` before `exp`, so huge deltas cannot overflow.
    pub scale_clamp: f32,
}

impl BoxCoder {
    /// A coder with the given weights and torchvision's clamp `ln(1000 / 16)`.
    pub fn new(weights: [f32; 4]) -> Self {
        Self {
            weights,
            scale_clamp: (1000.0f32 / 16.0).ln(),
        }
    }

    /// The RPN's coder, weights (1, 1, 1, 1).
    pub fn rpn() -> Self {
        Self::new([1.0, 1.0, 1.0, 1.0])
    }

    /// The box head's coder, weights (10, 10, 5, 5).
    pub fn box_head() -> Self {
        Self::new([10.0, 10.0, 5.0, 5.0])
    }

    /// Deltas that move `reference` onto `target`.
    pub fn encode(&self, target: &BoxXyxy, reference: &BoxXyxy) -> [f32; 4] {
        let [wx, wy, ww, wh] = self.weights;
        let (rx, ry, rw, rh) = centre_size(reference);
        let (tx, ty, tw, th) = centre_size(target);
        [
            wx * (tx - rx) / rw,
            wy * (ty - ry) / rh,
            ww * (tw / rw).ln(),
            wh * (th / rh).ln(),
        ]
    }

    /// The box that `deltas` make of `reference`; `dw`, `dh` are clamped at `scale_clamp`.
    pub fn decode(&self, deltas: &[f32; 4], reference: &BoxXyxy) -> BoxXyxy {
        let [wx, wy, ww, wh] = self.weights;
        let (rx, ry, rw, rh) = centre_size(reference);
        let cx = deltas[0] / wx * rw + rx;
        let cy = deltas[1] / wy * rh + ry;
        let w = (deltas[2] / ww).min(self.scale_clamp).exp() * rw;
        let h = (deltas[3] / wh).min(self.scale_clamp).exp() * rh;
        [cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h]
    }
}

fn centre_size(b: &BoxXyxy) -> (f32, f32, f32, f32) {
    let w = b[2] - b[0];
    let h = b[3] - b[1];
    (b[0] + 0.5 * w, b[1] + 0.5 * h, w, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f32; 4], b: &[f32; 4], tol: f32) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn encode_by_hand() {
        // Reference centre (15, 30), size 10 x 20; target centre (20, 30), size 20 x 10.
        let reference = [10.0, 20.0, 20.0, 40.0];
        let target = [10.0, 25.0, 30.0, 35.0];
        let d = BoxCoder::box_head().encode(&target, &reference);
        let want = [10.0 * 0.5, 0.0, 5.0 * 2.0f32.ln(), 5.0 * 0.5f32.ln()];
        assert!(close(&d, &want, 1e-5), "{d:?}");
    }

    #[test]
    fn round_trip_for_both_weightings() {
        let reference = [100.0, 50.0, 132.0, 66.0];
        let target = [90.0, 55.0, 150.0, 100.0];
        for coder in [BoxCoder::rpn(), BoxCoder::box_head()] {
            let back = coder.decode(&coder.encode(&target, &reference), &reference);
            assert!(close(&back, &target, 1e-3), "{back:?}");
        }
    }

    #[test]
    fn decode_clamps_scale_like_torchvision() {
        let reference = [0.0, 0.0, 16.0, 16.0];
        let decoded = BoxCoder::rpn().decode(&[0.0, 0.0, 100.0, 100.0], &reference);
        // exp(ln(1000 / 16)) * 16 = 1000 pixels, centred on (8, 8).
        assert!(
            close(&decoded, &[-492.0, -492.0, 508.0, 508.0], 1e-2),
            "{decoded:?}"
        );
        let coder = BoxCoder::box_head();
        let decoded = coder.decode(&[0.0, 0.0, 5.0 * 1000.0, -5.0], &reference);
        assert!((decoded[2] - decoded[0] - 1000.0).abs() < 1e-2);
        assert!((decoded[3] - decoded[1] - 16.0 / std::f32::consts::E).abs() < 1e-4);
    }
}
