//! Accuracy at a threshold and the area under the accuracy-threshold curve (YCB-V's AUC).

/// Fraction of errors strictly below `threshold`; NaN and infinite errors (failures, missed
/// detections) never count. Zero for no errors.
pub fn accuracy(errors: &[f64], threshold: f64) -> f64 {
    if errors.is_empty() {
        return 0.0;
    }
    errors.iter().filter(|&&e| e < threshold).count() as f64 / errors.len() as f64
}

/// Area under accuracy(t) for t from 0 to `max_threshold` in `steps` evenly spaced
/// thresholds (ends included), trapezoid rule, normalised to 0..100. ROPE-SPEC section 7:
/// ADD(-S) errors in mm, `max_threshold` 100, `steps` 51.
pub fn auc(errors: &[f64], max_threshold: f64, steps: usize) -> f64 {
    let steps = steps.max(2);
    let curve: Vec<f64> = (0..steps)
        .map(|k| accuracy(errors, max_threshold * k as f64 / (steps - 1) as f64))
        .collect();
    let area: f64 = curve.windows(2).map(|w| (w[0] + w[1]) / 2.0).sum();
    100.0 * area / (steps - 1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accuracy_counts_strictly_below() {
        let errors = [1.0, 2.0, 3.0, f64::INFINITY, f64::NAN];
        assert_eq!(accuracy(&errors, 2.0), 0.2);
        assert_eq!(accuracy(&errors, 10.0), 0.6);
        assert_eq!(accuracy(&[], 1.0), 0.0);
    }

    #[test]
    fn auc_of_known_distributions() {
        // Half perfect, half missed: the curve is 0 at t = 0 and 0.5 after, so the area
        // loses half of the first of 50 intervals: 50 * (1 - 0.5 / 50) = 49.5.
        assert!((auc(&[0.0, f64::INFINITY], 100.0, 51) - 49.5).abs() < 1e-12);
        // Errors spread uniformly over 0..100 mm: accuracy(t) = t / 100, area one half.
        let uniform: Vec<f64> = (0..10_000).map(|i| (i as f64 + 0.5) / 100.0).collect();
        assert!((auc(&uniform, 100.0, 51) - 50.0).abs() < 1e-9);
        // All beyond 10 cm: zero; all tiny: 100 less the first half interval.
        assert_eq!(auc(&[150.0; 4], 100.0, 51), 0.0);
        assert!((auc(&[1e-6; 4], 100.0, 51) - 99.0).abs() < 1e-12);
    }
}
