//! Test-time landmark selection by agreement of two heads (ROPE-SPEC section 3).

use nalgebra::Vector2;

/// Which landmarks go to PnP: those where head 1 and head 2 agree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LandmarkFilter {
    /// A landmark passes when its two predictions are closer than this, image pixels.
    pub max_disagreement_px: f64,
    /// If fewer pass, the ones with the smallest disagreement are taken up to this count.
    pub min_landmarks: usize,
}

impl Default for LandmarkFilter {
    /// ROPE's setting: 1 px, at least 4 landmarks.
    fn default() -> Self {
        Self {
            max_disagreement_px: 1.0,
            min_landmarks: 4,
        }
    }
}

impl LandmarkFilter {
    /// Indices (ascending) of the landmarks to use, from head-1 and head-2 predictions.
    ///
    /// Pairs are matched by index; extra entries in the longer slice are ignored. A landmark
    /// with a non-finite prediction is never chosen, so fewer than `min_landmarks` can come back.
    pub fn select(&self, head1: &[Vector2<f64>], head2: &[Vector2<f64>]) -> Vec<usize> {
        let mut finite: Vec<(usize, f64)> = head1
            .iter()
            .zip(head2)
            .map(|(a, b)| (a - b).norm())
            .enumerate()
            .filter(|(_, d)| d.is_finite())
            .collect();
        finite.sort_by(|a, b| a.1.total_cmp(&b.1));
        let agreeing = finite
            .iter()
            .take_while(|(_, d)| *d < self.max_disagreement_px)
            .count();
        let mut chosen: Vec<usize> = finite
            .iter()
            .take(agreeing.max(self.min_landmarks))
            .map(|(i, _)| *i)
            .collect();
        chosen.sort_unstable();
        chosen
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heads(offsets: &[f64]) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
        let h1: Vec<_> = (0..offsets.len())
            .map(|i| Vector2::new(i as f64 * 10.0, 5.0))
            .collect();
        let h2 = h1
            .iter()
            .zip(offsets)
            .map(|(p, d)| p + Vector2::new(*d, 0.0))
            .collect();
        (h1, h2)
    }

    #[test]
    fn keeps_agreeing_landmarks() {
        let (h1, h2) = heads(&[0.1, 3.0, 0.5, 0.9, 0.2, 1.0, 0.0]);
        assert_eq!(
            LandmarkFilter::default().select(&h1, &h2),
            vec![0, 2, 3, 4, 6]
        );
    }

    #[test]
    fn falls_back_to_the_four_closest() {
        let (h1, h2) = heads(&[5.0, 3.0, 9.0, 2.0, 7.0, f64::NAN]);
        assert_eq!(LandmarkFilter::default().select(&h1, &h2), vec![0, 1, 3, 4]);
    }

    #[test]
    fn non_finite_predictions_are_never_chosen() {
        let (h1, h2) = heads(&[f64::NAN, 0.0, f64::INFINITY]);
        assert_eq!(LandmarkFilter::default().select(&h1, &h2), vec![1]);
    }
}
