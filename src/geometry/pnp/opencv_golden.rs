//! Agreement with OpenCV 4.10 on the goldens written by `tools/gen_pnp_goldens.py`.
//!
//! - Noise-free cases (inputs rounded to 1e-6), every method: ours is within 1e-5 deg of
//!   the truth and reprojects no worse than OpenCV. Ours is better for P3P: OpenCV's loses
//!   digits (up to 2e-4 deg here) and in one case picks a wrong solution (32 deg off, 5 px).
//! - RANSAC and ITERATIVE on noisy data end in Levenberg-Marquardt on the same inliers, so
//!   both land on the same minimum: within 1e-4 deg and 1e-3 mm, same inlier sets.
//! - EPnP on noisy data depends on the signs of the PCA axes that place the control points,
//!   which each SVD picks arbitrarily; so the two agree in quality, not digit for digit:
//!   ours reprojects within 10% of OpenCV's error and lies within 2 deg of its pose.
//! - 4 noisy points: OpenCV stops at the minimal P3P / AP3P solution, ours adds LM, so its
//!   reprojection error is never larger: ours is better.

use nalgebra::{Vector2, Vector3};
use serde::Deserialize;

use super::*;

#[derive(Deserialize)]
struct Golden {
    camera_k: [f64; 9],
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    method: String,
    noise_px: f64,
    object_points: Vec<[f64; 3]>,
    image_points: Vec<[f64; 2]>,
    true_rvec: [f64; 3],
    true_tvec: [f64; 3],
    ok: bool,
    rvec: [f64; 3],
    tvec: [f64; 3],
    inliers: Vec<usize>,
}

fn pose(rvec: &[f64; 3], tvec: &[f64; 3]) -> Pose {
    Pose::from_rotation_vector(&Vector3::from(*rvec), Vector3::from(*tvec))
}

#[test]
fn agrees_with_opencv() {
    let golden: Golden =
        serde_json::from_str(include_str!("../golden/pnp_opencv.json")).expect("golden JSON");
    let camera = Intrinsics::from_row_major(&golden.camera_k).unwrap();
    assert!(golden.cases.len() >= 30);
    for (index, case) in golden.cases.iter().enumerate() {
        let model: Vec<_> = case
            .object_points
            .iter()
            .map(|p| Vector3::from(*p))
            .collect();
        let pixels: Vec<_> = case
            .image_points
            .iter()
            .map(|p| Vector2::from(*p))
            .collect();
        let normalised: Vec<_> = pixels.iter().map(|p| camera.to_normalised(p)).collect();
        let theirs = pose(&case.rvec, &case.tvec);
        let rmse = |p: &Pose| {
            let all: Vec<usize> = (0..model.len()).collect();
            Correspondences::new(&model, &pixels, &camera)
                .unwrap()
                .rmse(p, &all)
        };
        let label = format!("case {index} ({}, {} px)", case.method, case.noise_px);
        assert!(case.ok, "{label}: OpenCV failed");

        let ours = match case.method.as_str() {
            "epnp" => epnp(&model, &normalised).unwrap(),
            "iterative" => refine_lm(
                &model,
                &pixels,
                &camera,
                &epnp(&model, &normalised).unwrap(),
            ),
            _ => {
                let sol = solve_pnp(&model, &pixels, &camera, &RansacParams::default()).unwrap();
                assert_eq!(sol.inliers, case.inliers, "{label}: inliers");
                sol.pose
            }
        };
        let (deg, mm) = (
            ours.rotation_error_deg(&theirs),
            ours.translation_error(&theirs),
        );
        if case.noise_px == 0.0 {
            let truth = pose(&case.true_rvec, &case.true_tvec);
            assert!(
                ours.rotation_error_deg(&truth) < 1e-5,
                "{label}: off the truth"
            );
            assert!(
                rmse(&ours) <= rmse(&theirs) + 1e-6,
                "{label}: reprojects worse"
            );
            continue;
        }
        match case.method.as_str() {
            "ransac" | "iterative" => {
                assert!(
                    deg < 1e-4 && mm < 1e-3,
                    "{label}: {deg} deg, {mm} mm from OpenCV"
                );
            }
            "epnp" => {
                assert!(
                    rmse(&ours) <= 1.1 * rmse(&theirs),
                    "{label}: reprojects worse"
                );
                assert!(deg < 2.0, "{label}: {deg} deg from OpenCV");
            }
            _ => assert!(
                rmse(&ours) <= rmse(&theirs) + 1e-9,
                "{label}: reprojects worse"
            ),
        }
    }
}
