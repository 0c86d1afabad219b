//! Levenberg-Marquardt refinement of the pixel reprojection error.

use nalgebra::{Matrix6, Rotation3, SMatrix, Vector2, Vector3, Vector6};

use crate::geometry::camera::Intrinsics;
use crate::geometry::pose::Pose;

/// OpenCV's `solvePnP(SOLVEPNP_ITERATIVE)` stops after 20 iterations too.
const MAX_ITERATIONS: usize = 20;

/// Small, because the start is already a PnP solution: near Gauss-Newton steps at once.
const INITIAL_DAMPING: f64 = 1e-3;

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
    let mut pose = *initial;
    let Some(mut cost) = squared_error_sum(model, pixels, camera, &pose) else {
        return pose;
    };
    let mut damping = INITIAL_DAMPING;
    for _ in 0..MAX_ITERATIONS {
        let (normal, gradient) = normal_equations(model, pixels, camera, &pose);
        let mut improved = false;
        while damping < 1e12 {
            let damped = normal + Matrix6::from_diagonal(&normal.diagonal()) * damping;
            let Some(step) = damped.cholesky().map(|c| c.solve(&-gradient)) else {
                damping *= 10.0;
                continue;
            };
            let candidate = apply(&pose, &step);
            match squared_error_sum(model, pixels, camera, &candidate) {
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

/// Sum of squared pixel errors; `None` if a point is behind the camera or the sum not finite.
fn squared_error_sum(
    model: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    camera: &Intrinsics,
    pose: &Pose,
) -> Option<f64> {
    let mut sum = 0.0;
    for (m, px) in model.iter().zip(pixels) {
        sum += (camera.project(pose, m)? - px).norm_squared();
    }
    sum.is_finite().then_some(sum)
}

/// `JᵀJ` and `Jᵀr` for the parameters (rotation increment w, translation increment).
fn normal_equations(
    model: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    camera: &Intrinsics,
    pose: &Pose,
) -> (Matrix6<f64>, Vector6<f64>) {
    let mut normal = Matrix6::zeros();
    let mut gradient = Vector6::zeros();
    for (m, px) in model.iter().zip(pixels) {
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
        normal += jacobian.transpose() * jacobian;
        gradient += jacobian.transpose() * residual;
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

    #[test]
    fn converges_from_a_perturbed_pose_and_never_gets_worse() {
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
        let refined = refine_lm(&model, &pixels, &camera, &start);
        assert!(refined.rotation_error_deg(&truth) < 1e-7);
        assert!(refined.translation_error(&truth) < 1e-6);
        // Already optimal: stays put.
        let again = refine_lm(&model, &pixels, &camera, &truth);
        assert!(again.rotation_error_deg(&truth) < 1e-9);
    }
}
