//! PnP on synthetic LINEMOD-like scenes: LINEMOD's camera, objects of 100-300 mm seen
//! from 500-1200 mm, 11 landmarks.

use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

struct Scene {
    model: Vec<Vector3<f64>>,
    truth: Pose,
    pixels: Vec<Vector2<f64>>,
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    // Box-Muller: keeps the test free of a distributions crate.
    let u: f64 = rng.gen_range(f64::EPSILON..1.0);
    let v: f64 = rng.gen();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

fn random_pose(rng: &mut ChaCha8Rng, camera: &Intrinsics) -> Pose {
    let q = Quaternion::new(gaussian(rng), gaussian(rng), gaussian(rng), gaussian(rng));
    let rotation = UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .into_inner();
    let depth = rng.gen_range(500.0..1200.0);
    let pixel = Vector2::new(rng.gen_range(150.0..490.0), rng.gen_range(120.0..360.0));
    Pose::new(rotation, camera.back_project(&pixel, depth))
}

/// `points` landmarks in a box of 100-300 mm, seen under a random pose with Gaussian
/// pixel noise of `noise_px` and `outliers` correspondences moved at least 30 px away.
fn scene(rng: &mut ChaCha8Rng, points: usize, noise_px: f64, outliers: usize) -> Scene {
    let camera = Intrinsics::linemod();
    let half = Vector3::from_fn(|_, _| rng.gen_range(50.0..150.0));
    let model: Vec<_> = (0..points)
        .map(|_| Vector3::from_fn(|i, _| rng.gen_range(-half[i]..half[i])))
        .collect();
    let truth = random_pose(rng, &camera);
    let mut pixels: Vec<_> = model
        .iter()
        .map(|m| {
            camera.project(&truth, m).unwrap()
                + Vector2::new(gaussian(rng), gaussian(rng)) * noise_px
        })
        .collect();
    for p in pixels.iter_mut().take(outliers) {
        let offset =
            Vector2::new(gaussian(rng), gaussian(rng)).normalize() * rng.gen_range(30.0..200.0);
        *p += offset;
    }
    Scene {
        model,
        truth,
        pixels,
    }
}

fn solve(s: &Scene) -> Result<PnpSolution, PnpError> {
    solve_pnp(
        &s.model,
        &s.pixels,
        &Intrinsics::linemod(),
        &RansacParams::default(),
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median rotation error (deg) and median translation error relative to depth over `trials`.
fn noisy_trials(seed: u64, trials: usize, points: usize, outliers: usize) -> (f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut rot, mut trans) = (Vec::new(), Vec::new());
    for _ in 0..trials {
        let s = scene(&mut rng, points, 1.0, outliers);
        let sol = solve(&s).expect("a pose for a well-posed scene");
        assert!(sol.pose.translation.z > 0.0);
        rot.push(sol.pose.rotation_error_deg(&s.truth));
        trans.push(sol.pose.translation_error(&s.truth) / s.truth.translation.z);
    }
    (median(rot), median(trans))
}

#[test]
fn exact_data_gives_exact_pose_for_4_5_and_11_points() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for points in [4, 5, 11] {
        for _ in 0..100 {
            let s = scene(&mut rng, points, 0.0, 0);
            let sol = solve(&s).unwrap();
            let rot = sol.pose.rotation_error_deg(&s.truth);
            assert!(rot < 1e-6, "{points} points: rotation error {rot} deg");
            assert!(sol.pose.translation_error(&s.truth) < 1e-6 * s.truth.translation.z);
            assert_eq!(sol.inliers, (0..points).collect::<Vec<_>>());
            assert!(sol.rmse_px < 1e-6);
        }
    }
}

#[test]
fn eleven_points_with_one_pixel_noise() {
    let (rot, trans) = noisy_trials(2, 1000, 11, 0);
    assert!(rot < 1.0, "median rotation error {rot} deg");
    assert!(trans < 0.01, "median translation error {trans} of depth");
}

#[test]
fn ransac_rejects_thirty_percent_gross_outliers() {
    let (rot, trans) = noisy_trials(3, 1000, 11, 3);
    assert!(rot < 1.0, "median rotation error {rot} deg");
    assert!(trans < 0.01, "median translation error {trans} of depth");
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let s = scene(&mut rng, 11, 0.0, 4);
    let sol = solve(&s).unwrap();
    assert_eq!(sol.inliers, (4..11).collect::<Vec<_>>());
    assert!(sol.pose.rotation_error_deg(&s.truth) < 1e-6);
}

#[test]
fn four_and_five_point_paths_with_noise() {
    // Fewer points average less noise away: looser bounds than for 11.
    for (seed, points, max_rot) in [(5, 4, 3.0), (6, 5, 2.0)] {
        let (rot, trans) = noisy_trials(seed, 300, points, 0);
        assert!(
            rot < max_rot,
            "{points} points: median rotation error {rot} deg"
        );
        assert!(
            trans < 0.02,
            "{points} points: median translation error {trans} of depth"
        );
    }
}

#[test]
fn planar_landmarks_are_solved_through_p3p() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut s = scene(&mut rng, 11, 0.0, 0);
    let camera = Intrinsics::linemod();
    s.model.iter_mut().for_each(|m| m.z = 0.0);
    s.pixels = s
        .model
        .iter()
        .map(|m| camera.project(&s.truth, m).unwrap())
        .collect();
    let sol = solve(&s).unwrap();
    assert!(sol.pose.rotation_error_deg(&s.truth) < 1e-6);
}

#[test]
fn degenerate_input_is_an_error_not_a_panic() {
    let camera = Intrinsics::linemod();
    let params = RansacParams::default();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let s = scene(&mut rng, 11, 0.0, 0);
    let run = |model: &[Vector3<f64>], pixels: &[Vector2<f64>]| {
        solve_pnp(model, pixels, &camera, &params)
    };

    assert_eq!(
        run(&s.model[..3], &s.pixels[..3]),
        Err(PnpError::TooFewPoints(3))
    );
    assert_eq!(run(&[], &[]), Err(PnpError::TooFewPoints(0)));
    assert!(matches!(
        run(&s.model, &s.pixels[..10]),
        Err(PnpError::LengthMismatch { .. })
    ));

    let mut nan = s.pixels.clone();
    nan[5].x = f64::NAN;
    assert_eq!(run(&s.model, &nan), Err(PnpError::NonFinite(5)));

    let line: Vec<_> = (0..8)
        .map(|i| Vector3::new(i as f64 * 10.0, i as f64 * 5.0, 0.0))
        .collect();
    assert!(matches!(
        run(&line, &s.pixels[..8]),
        Err(PnpError::Degenerate(_))
    ));
    let same = vec![Vector3::new(1.0, 2.0, 3.0); 6];
    assert!(matches!(
        run(&same, &s.pixels[..6]),
        Err(PnpError::Degenerate(_))
    ));
    let one_pixel = vec![Vector2::new(320.0, 240.0); 11];
    assert!(matches!(
        run(&s.model, &one_pixel),
        Err(PnpError::Degenerate(_))
    ));
}

#[test]
fn all_outliers_give_no_consensus() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..20 {
        let s = scene(&mut rng, 11, 0.0, 0);
        let pixels: Vec<_> = (0..11)
            .map(|_| Vector2::new(rng.gen_range(0.0..640.0), rng.gen_range(0.0..480.0)))
            .collect();
        let result = solve_pnp(
            &s.model,
            &pixels,
            &Intrinsics::linemod(),
            &RansacParams::default(),
        );
        assert_eq!(result, Err(PnpError::NoConsensus));
    }
}

#[test]
fn points_behind_the_camera_never_give_a_pose_behind_it() {
    let camera = Intrinsics::linemod();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for points in [4, 5, 11] {
        for _ in 0..20 {
            let s = scene(&mut rng, points, 0.0, 0);
            // Pixels of the object placed behind the camera: the only exact fit with the points
            // in front is its point reflection, which is not a rotation.
            let t = s.truth.translation;
            let behind = Pose::new(s.truth.rotation, Vector3::new(t.x, t.y, -t.z));
            let pixels: Vec<_> = s
                .model
                .iter()
                .map(|m| {
                    let c = behind.transform(m);
                    camera.to_pixel(&(c.xy() / c.z))
                })
                .collect();
            if let Ok(sol) = solve_pnp(&s.model, &pixels, &camera, &RansacParams::default()) {
                assert!(sol.pose.translation.z > 0.0);
                assert!(s.model.iter().all(|m| sol.pose.transform(m).z > 0.0));
            }
        }
    }
}

#[test]
fn weighted_refinement_counts_as_inliers_only_what_it_explains() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let camera = Intrinsics::linemod();
    // 2 outliers 30-200 px off whose spread says so (sd 100 px), the rest 0.5 px off
    let s = scene(&mut rng, 11, 0.5, 2);
    let covariances: Vec<[f64; 3]> = (0..11)
        .map(|i| {
            if i < 2 {
                [1e4, 0.0, 1e4]
            } else {
                [0.25, 0.0, 0.25]
            }
        })
        .collect();
    let weighting = Weighting::from_covariances(&covariances, 0.0, 1.0).unwrap();
    let start = solve_pnp(&s.model, &s.pixels, &camera, &RansacParams::default())
        .unwrap()
        .pose;
    let solution =
        refine_pnp_weighted(&s.model, &s.pixels, &weighting, &camera, &start, 8.0).unwrap();
    assert_eq!(solution.inliers, (2..11).collect::<Vec<_>>());
    assert!(solution.rmse_px < 1.5, "{}", solution.rmse_px);
    assert!(solution.pose.translation_error(&s.truth) < 5.0);
    // nothing explained within 0.01 px: the RMSE is over every point
    let none = refine_pnp_weighted(&s.model, &s.pixels, &weighting, &camera, &start, 0.01).unwrap();
    assert!(
        none.inliers.is_empty() && none.rmse_px > 10.0,
        "{}",
        none.rmse_px
    );
    // the correspondences are checked as every solver's are
    let short = refine_pnp_weighted(
        &s.model[..3],
        &s.pixels[..3],
        &weighting,
        &camera,
        &start,
        8.0,
    );
    assert_eq!(short.unwrap_err(), PnpError::TooFewPoints(3));
}
