//! Per-landmark residual and incoherence (the paper's landmark statistics).

use nalgebra::Vector2;

/// Residuals `r_i = |x_i - x_i*|` and incoherences `c_i = |(x_i - x_i*) - m|` of one image's
/// landmarks, where `m` is the image's mean error vector, pixels.
///
/// Incoherence discounts an error shared by all landmarks (which PnP turns into a small
/// translation) and keeps the spread that distorts the pose.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LandmarkErrors {
    /// `r_i` per landmark.
    pub residuals: Vec<f64>,
    /// `c_i` per landmark.
    pub incoherences: Vec<f64>,
}

impl LandmarkErrors {
    /// Errors of predicted landmarks against the true projections, matched by index (the
    /// longer slice's extra entries are ignored).
    pub fn new(predicted: &[Vector2<f64>], truth: &[Vector2<f64>]) -> Self {
        let errors: Vec<Vector2<f64>> = predicted.iter().zip(truth).map(|(p, t)| p - t).collect();
        if errors.is_empty() {
            return Self::default();
        }
        let mean = errors.iter().sum::<Vector2<f64>>() / errors.len() as f64;
        Self {
            residuals: errors.iter().map(|e| e.norm()).collect(),
            incoherences: errors.iter().map(|e| (e - mean).norm()).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_shift_is_residual_but_not_incoherence() {
        let truth = [
            Vector2::new(0.0, 0.0),
            Vector2::new(10.0, 0.0),
            Vector2::new(0.0, 10.0),
        ];
        let shifted: Vec<_> = truth.iter().map(|t| t + Vector2::new(3.0, 4.0)).collect();
        let e = LandmarkErrors::new(&shifted, &truth);
        assert_eq!(e.residuals, vec![5.0; 3]);
        assert!(e.incoherences.iter().all(|c| c.abs() < 1e-12));
    }

    #[test]
    fn incoherence_by_hand() {
        let truth = [Vector2::zeros(), Vector2::zeros()];
        let predicted = [Vector2::new(2.0, 0.0), Vector2::new(-2.0, 2.0)];
        // Mean error (0, 1): c = |(2, -1)| and |(-2, 1)|.
        let e = LandmarkErrors::new(&predicted, &truth);
        assert_eq!(e.residuals, vec![2.0, 8.0f64.sqrt()]);
        assert_eq!(e.incoherences, vec![5.0f64.sqrt(); 2]);
        assert_eq!(LandmarkErrors::new(&[], &truth), LandmarkErrors::default());
    }
}
