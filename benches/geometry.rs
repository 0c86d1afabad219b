//! Geometry and evaluation speed: RANSAC PnP on ROPE's 11 landmarks (target < 0.5 ms per
//! pose), the spread-weighted refinement after it, and ADD-S on a 5,000-vertex model
//! (target < 5 ms per pose, one core).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rope_gpu::eval::{add, add_s, ModelPoints};
use rope_gpu::geometry::{
    refine_lm_weighted, solve_pnp, Intrinsics, Pose, RansacParams, Vector2, Vector3, Weighting,
};

/// A LINEMOD-like view: points in a 200 mm box at 800 mm, 1 px noise, `outliers` moved 50 px.
fn landmarks(rng: &mut ChaCha8Rng, outliers: usize) -> (Vec<Vector3<f64>>, Vec<Vector2<f64>>) {
    let camera = Intrinsics::linemod();
    let truth = random_pose(rng);
    let model: Vec<_> = (0..11)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-100.0..100.0)))
        .collect();
    let pixels = model
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let noise = Vector2::from_fn(|_, _| rng.gen_range(-1.0..1.0));
            let gross = if i < outliers {
                Vector2::new(50.0, -50.0)
            } else {
                Vector2::zeros()
            };
            camera.project(&truth, m).unwrap() + noise + gross
        })
        .collect();
    (model, pixels)
}

fn random_pose(rng: &mut ChaCha8Rng) -> Pose {
    let rotation = Vector3::from_fn(|_, _| rng.gen_range(-2.0..2.0));
    Pose::from_rotation_vector(&rotation, Vector3::new(20.0, -10.0, 800.0))
}

fn pnp(c: &mut Criterion) {
    let camera = Intrinsics::linemod();
    let epnp_samples = RansacParams::default();
    // OpenCV's P3P kernel: 4-point samples are all-inlier more often, each hypothesis is cheaper.
    let p3p_samples = RansacParams {
        sample_size: 4,
        ..epnp_samples
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for (name, outliers, params) in [
        ("ransac_pnp_11_points", 0, epnp_samples),
        ("ransac_pnp_11_points_3_outliers", 3, epnp_samples),
        (
            "ransac_pnp_11_points_3_outliers_p3p_samples",
            3,
            p3p_samples,
        ),
    ] {
        let scenes: Vec<_> = (0..64).map(|_| landmarks(&mut rng, outliers)).collect();
        let mut next = scenes.iter().cycle();
        c.bench_function(name, |b| {
            b.iter(|| {
                let (model, pixels) = next.next().unwrap();
                black_box(solve_pnp(model, pixels, &camera, &params).ok())
            })
        });
    }
    // `--pose uncertainty` after its RANSAC: the outliers' maps say they are broad.
    let covariances: Vec<[f64; 3]> = (0..11)
        .map(|i| {
            if i < 3 {
                [400.0, 0.0, 400.0]
            } else {
                [2.0, 0.5, 3.0]
            }
        })
        .collect();
    let weighting = Weighting::from_covariances(&covariances, 1.0, 1.0).unwrap();
    let scenes: Vec<_> = (0..64)
        .filter_map(|_| {
            let (model, pixels) = landmarks(&mut rng, 3);
            let start = solve_pnp(&model, &pixels, &camera, &epnp_samples).ok()?;
            Some((model, pixels, start.pose))
        })
        .collect();
    let mut next = scenes.iter().cycle();
    c.bench_function("weighted_lm_11_points_3_broad_outliers", |b| {
        b.iter(|| {
            let (model, pixels, start) = next.next().unwrap();
            black_box(refine_lm_weighted(
                model, pixels, &weighting, &camera, start,
            ))
        })
    });
}

fn metrics(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // Vertices on an ellipsoid's surface, like a scanned object's mesh.
    let vertices = (0..5000)
        .map(|_| {
            let v = Vector3::from_fn(|_, _| rng.gen_range(-1.0..1.0));
            v.normalize().component_mul(&Vector3::new(80.0, 60.0, 40.0))
        })
        .collect();
    let model = ModelPoints::new(vertices).unwrap();
    let truth = random_pose(&mut rng);
    let estimate = truth.compose(&Pose::from_rotation_vector(
        &Vector3::new(0.05, -0.02, 0.03),
        Vector3::new(3.0, 2.0, -5.0),
    ));
    c.bench_function("add_s_5000_vertices", |b| {
        b.iter(|| black_box(add_s(&model, &estimate, &truth)))
    });
    c.bench_function("add_5000_vertices", |b| {
        b.iter(|| black_box(add(&model, &estimate, &truth)))
    });
    c.bench_function("model_points_index_5000_vertices", |b| {
        b.iter(|| black_box(ModelPoints::new(model.points().to_vec())))
    });
}

criterion_group!(benches, pnp, metrics);
criterion_main!(benches);
