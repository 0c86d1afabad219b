//! Levenberg-Marquardt refinement of the reprojection error: in plain pixels
//! (OpenCV's, the spec's), or weighted by each point's pixel covariance under a
//! robust loss (the uncertainty-weighted pose).

use nalgebra::{Matrix2, Matrix6, Rotation3, SMatrix, Vector2, Vector3, Vector6};

use crate::geometry::camera::Intrinsics;
use crate::geometry::pose::Pose;

/// OpenCV's `solvePnP(SOLVEPNP_ITERATIVE)` stops after 20 iterations too.
const MAX_ITERATIONS: usize = 20;

/// Small, because the start is already a PnP solution: near Gauss-Newton steps at once.
const INITIAL_DAMPING: f64 = 1e-3;

/// How much each point's reprojection error counts: `W_i r_i` with `W_iᵀ W_i`
/// the inverse of the point's pixel covariance, under Huber's loss with
/// threshold `huber` (in those whitened units), so that a point far outside
/// its own spread pulls with a bounded force.
#[derive(Clone, Debug, PartialEq)]
pub struct Weighting {
    pub whitening: Vec<Matrix2<f64>>,
    pub huber: f64,
}

impl Weighting {
    /// From each point's pixel covariance `[xx, xy, yy]`, with `floor` px² added to
    /// both variances (no point is trusted beyond it); `None` if a covariance is
    /// not positive definite once floored.
    pub fn from_covariances(covariances: &[[f64; 3]], floor: f64, huber: f64) -> Option<Self> {
        let whitening = covariances
            .iter()
            .map(|&[xx, xy, yy]| {
                let information = Matrix2::new(xx + floor, xy, xy, yy + floor).try_inverse()?;
                // information = L Lᵀ, so W = Lᵀ gives WᵀW = information
                Some(information.cholesky()?.l().transpose())
            })
            .collect::<Option<Vec<_>>>()?;
        Some(Self { whitening, huber })
    }
}

/// Refines `initial` to a local minimum of `sum |project(pose, model_i) - pixel_i|²`.
///
/// Rotation steps are taken on the left (`R <- exp(w) R`), so the rotation stays orthonormal.
/// A step is kept only if it lowers the error with every point in front of the camera, so
/// the result is never worse than `initial`.
pub fn refine_lm(
    model: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    camera: &Intrinsics,
    initial: &Pose,
) -> Pose {
    refine(model, pixels, None, camera, initial)
}

/// [`refine_lm`] of the weighted, robust error `sum rho(|W_i r_i|)` of `weighting`
/// (iteratively reweighted: Huber's weight per point at each step). `initial`
/// comes back unchanged where `weighting` has not one matrix per point.
pub fn refine_lm_weighted(
    model: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    weighting: &Weighting,
    camera: &Intrinsics,
    initial: &Pose,
) -> Pose {
    if weighting.whitening.len() != model.len().min(pixels.len()) {
        return *initial;
    }
    refine(model, pixels, Some(weighting), camera, initial)
}

fn refine(
    model: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    weighting: Option<&Weighting>,
    camera: &Intrinsics,
    initial: &Pose,
) -> Pose {
    let mut pose = *initial;
    let error = |pose: &Pose| error_sum(model, pixels, weighting, camera, pose);
    let Some(mut cost) = error(&pose) else {
        return pose;
    };
    let mut damping = INITIAL_DAMPING;
    for _ in 0..MAX_ITERATIONS {
        let (normal, gradient) = normal_equations(model, pixels, weighting, camera, &pose);
        let mut improved = false;
        while damping < 1e12 {
            let damped = normal + Matrix6::from_diagonal(&normal.diagonal()) * damping;
            let Some(step) = damped.cholesky().map(|c| c.solve(&-gradient)) else {
                damping *= 10.0;
                continue;
            };
            let candidate = apply(&pose, &step);
            match error(&candidate) {
                Some(c) if c < cost => {
                    let converged = cost - c <= 1e-14 * cost || step.norm() <= 1e-12;
                    pose = candidate;
                    cost = c;
                    damping = (damping / 10.0).max(1e-12);
                    improved = !converged;
                    break;
                }
                _ => damping *= 10.0,
            }
        }
        if !improved {
            break;
        }
    }
    pose
}

/// Sum of squared pixel errors, or of Huber's loss of the whitened ones; `None`
/// if a point is behind the camera or the sum not finite.
fn error_sum(
    model: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    weighting: Option<&Weighting>,
    camera: &Intrinsics,
    pose: &Pose,
) -> Option<f64> {
    let mut sum = 0.0;
    for (i, (m, px)) in model.iter().zip(pixels).enumerate() {
        let residual = camera.project(pose, m)? - px;
        sum += match weighting {
            None => residual.norm_squared(),
            Some(w) => huber_loss((w.whitening[i] * residual).norm(), w.huber),
        };
    }
    sum.is_finite().then_some(sum)
}

/// Huber's loss scaled to `s²` inside the threshold, so that it meets the plain squared error.
fn huber_loss(s: f64, threshold: f64) -> f64 {
    if s <= threshold {
        s * s
    } else {
        threshold * (2.0 * s - threshold)
    }
}

/// `JᵀJ` and `Jᵀr` for the parameters (rotation increment w, translation increment),
/// of the whitened residuals with Huber's weights where `weighting` is given.
fn normal_equations(
    model: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    weighting: Option<&Weighting>,
    camera: &Intrinsics,
    pose: &Pose,
) -> (Matrix6<f64>, Vector6<f64>) {
    let mut normal = Matrix6::zeros();
    let mut gradient = Vector6::zeros();
    for (i, (m, px)) in model.iter().zip(pixels).enumerate() {
        let rotated = pose.rotation * m;
        let p = rotated + pose.translation;
        let residual = camera.to_pixel(&(p.xy() / p.z)) - px;
        let inv_z = 1.0 / p.z;
        let d_pixel_d_point = SMatrix::<f64, 2, 3>::new(
            camera.fx * inv_z,
            camera.skew * inv_z,
            -(camera.fx * p.x + camera.skew * p.y) * inv_z * inv_z,
            0.0,
            camera.fy * inv_z,
            -camera.fy * p.y * inv_z * inv_z,
        );
        // d(exp(w) R m)/dw at w = 0 is -[R m]x; d/dt is the identity.
        let mut d_point = SMatrix::<f64, 3, 6>::zeros();
        d_point
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&-rotated.cross_matrix());
        d_point
            .fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&nalgebra::Matrix3::identity());
        let jacobian = d_pixel_d_point * d_point;
        let (jacobian, residual, weight) = match weighting {
            None => (jacobian, residual, 1.0),
            Some(w) => {
                let (jacobian, residual) = (w.whitening[i] * jacobian, w.whitening[i] * residual);
                let s = residual.norm();
                (
                    jacobian,
                    residual,
                    if s > w.huber { w.huber / s } else { 1.0 },
                )
            }
        };
        normal += jacobian.transpose() * jacobian * weight;
        gradient += jacobian.transpose() * residual * weight;
    }
    (normal, gradient)
}

fn apply(pose: &Pose, step: &Vector6<f64>) -> Pose {
    let rotation =
        Rotation3::new(step.fixed_rows::<3>(0).into_owned()).into_inner() * pose.rotation;
    Pose::new(rotation, pose.translation + step.fixed_rows::<3>(3))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> (Intrinsics, Pose, Vec<Vector3<f64>>, Vec<Vector2<f64>>, Pose) {
        let camera = Intrinsics::linemod();
        let truth = Pose::from_rotation_vector(
            &Vector3::new(0.5, -0.2, 2.5),
            Vector3::new(20.0, 10.0, 800.0),
        );
        let model: Vec<_> = (0..11)
            .map(|i| {
                let t = i as f64;
                Vector3::new(
                    (t * 1.7).sin() * 80.0,
                    (t * 0.9).cos() * 60.0,
                    (t * 2.3).sin() * 40.0,
                )
            })
            .collect();
        let pixels: Vec<_> = model
            .iter()
            .map(|m| camera.project(&truth, m).unwrap())
            .collect();
        let start = truth.compose(&Pose::from_rotation_vector(
            &Vector3::new(0.05, 0.03, -0.04),
            Vector3::new(5.0, -4.0, 30.0),
        ));
        (camera, truth, model, pixels, start)
    }

    #[test]
    fn converges_from_a_perturbed_pose_and_never_gets_worse() {
        let (camera, truth, model, pixels, start) = scene();
        let refined = refine_lm(&model, &pixels, &camera, &start);
        assert!(refined.rotation_error_deg(&truth) < 1e-7);
        assert!(refined.translation_error(&truth) < 1e-6);
        // Already optimal: stays put.
        let again = refine_lm(&model, &pixels, &camera, &truth);
        assert!(again.rotation_error_deg(&truth) < 1e-9);
    }

    #[test]
    fn whitening_inverts_the_floored_covariance() {
        let w = Weighting::from_covariances(&[[9.0, 2.0, 4.0], [0.0, 0.0, 0.0]], 1.0, 1.0).unwrap();
        let want = Matrix2::new(10.0, 2.0, 2.0, 5.0).try_inverse().unwrap();
        assert!((w.whitening[0].transpose() * w.whitening[0] - want).norm() < 1e-12);
        assert!((w.whitening[1] - Matrix2::identity()).norm() < 1e-12);
        // not positive definite even with the floor: no weighting
        assert!(Weighting::from_covariances(&[[1.0, 5.0, 1.0]], 1.0, 1.0).is_none());
    }

    #[test]
    fn weighting_by_spread_discounts_the_landmarks_it_says_are_uncertain() {
        let (camera, truth, model, mut pixels, start) = scene();
        // Exact landmarks: the weighted error is minimal at the truth too.
        let exact = Weighting::from_covariances(&[[4.0, 1.0, 9.0]; 11], 1.0, 1.0).unwrap();
        let refined = refine_lm_weighted(&model, &pixels, &exact, &camera, &start);
        assert!(refined.rotation_error_deg(&truth) < 1e-7);
        assert!(refined.translation_error(&truth) < 1e-6);
        // Three landmarks about 40 px off that say so (20 px spread), the rest
        // about 1 px off (their 1 px spread): the weighted pose keeps to the good ones.
        let mut covariances = vec![[1.0, 0.0, 1.0]; 11];
        for (i, px) in pixels.iter_mut().enumerate() {
            let t = i as f64;
            if i % 4 == 1 {
                *px += Vector2::new(25.0 + t, -30.0 + t);
                covariances[i] = [400.0, 0.0, 400.0];
            } else {
                *px += Vector2::new((2.1 * t).cos(), (1.3 * t).sin());
            }
        }
        let weighting = Weighting::from_covariances(&covariances, 0.0, 1.0).unwrap();
        let weighted = refine_lm_weighted(&model, &pixels, &weighting, &camera, &start);
        let plain = refine_lm(&model, &pixels, &camera, &start);
        let (dw, dp) = (
            weighted.translation_error(&truth),
            plain.translation_error(&truth),
        );
        assert!(dw < dp / 4.0, "weighted {dw} mm, plain {dp} mm");
        assert!(weighted.rotation_error_deg(&truth) < plain.rotation_error_deg(&truth) / 4.0);
        // a weighting for other points leaves the pose as it was
        let short = Weighting::from_covariances(&covariances[..5], 0.0, 1.0).unwrap();
        assert_eq!(
            refine_lm_weighted(&model, &pixels, &short, &camera, &start),
            start
        );
    }
}
