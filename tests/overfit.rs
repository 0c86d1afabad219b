//! Overfitting 8 rendered images of a built-in object with a small config in
//! 300 steps: every loss part must fall by a large factor (3x), inference
//! must detect every image, and head 1's landmarks must fit: the median
//! error under 1 px, at least 80% of them within 3 px, and in every image at
//! least 6 of the 11 within 3 px (PnP needs 4). The images are 320 x 240 (the
//! cpu config's network resolution, with the camera scaled to match) and go
//! in unscaled, to keep the test within CI time (4 to 11 minutes on 2 cores,
//! with the day's machine).
//!
//! Not the mean: after 300 steps most landmarks are under 1 px, but 4-12 of
//! the 88 are still 11-72 px off, and which ones (so the mean, 1.6-6 px) is
//! chaotic in the summation order. A reduction that only reordered its sums
//! took seed 21's mean from 1.74 to 4.06 px and seed 22's from 2.34 to 2.09
//! (benches/RESULTS.md, session 18). In those runs the median was 0.30-0.55
//! px and 86-95% were within 3 px. The per-landmark errors are printed, and
//! `ROPE_OVERFIT_SEED` renders other images.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rope_gpu::autograd::Adam;
use rope_gpu::data::bop::{BopDataset, Filter};
use rope_gpu::data::builtin::builtin;
use rope_gpu::data::loader::{BopSource, SampleSource};
use rope_gpu::data::synth::{synthesize, Background, SynthConfig, SynthObject};
use rope_gpu::model::input::prepare;
use rope_gpu::model::{ImageTargets, ObjectModel, Rope, RopeConfig};
use rope_gpu::nn::Module;
use rope_gpu::ops::optim::AdamConfig;
use rope_gpu::Gpu;

const LR: f32 = 2e-3;

/// The tiny config with room to memorise eight images' landmarks.
fn overfit_config() -> RopeConfig {
    let mut c = RopeConfig::tiny();
    let w = env_or("ROPE_OVERFIT_WIDTH", 8);
    c.backbone.stem_width = w;
    c.backbone.layer1_planes = w / 2;
    c.backbone.stages[0].widths = vec![w, 2 * w];
    c.box_head.representation = 32;
    c.input_scale = 1.0;
    c.keypoints.width = 2 * w;
    c
}

fn env_or(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn eight_images_are_overfitted_every_loss_part_falls() {
    let gpu = Gpu::shared().unwrap();
    let object = builtin("elbow").unwrap();
    let data = std::env::temp_dir().join(format!("rope-gpu-overfit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&data);
    let mut cfg = SynthConfig {
        train: 8,
        test: 0,
        background: Background::Procedural,
        seed: env_or("ROPE_OVERFIT_SEED", 21) as u64,
        width: 320,
        height: 240,
        ..SynthConfig::default()
    };
    for row in &mut cfg.k[..2] {
        row.iter_mut().for_each(|v| *v /= 2.0);
    }
    let obj = SynthObject {
        obj_id: 1,
        mesh: &object.mesh,
        info: &object.info,
    };
    synthesize(&gpu, &obj, &data, &cfg).unwrap();
    let dataset = BopDataset::open(&data).unwrap();
    let config = overfit_config();
    let model_object = ObjectModel::from_dataset(&dataset, 1, config.keypoints.landmarks).unwrap();
    let split = dataset.split("train", &Filter::default()).unwrap();
    let source = BopSource::new(
        split,
        BTreeMap::from([(1, model_object.landmarks_3d.clone())]),
        None,
        false,
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let samples: Vec<_> = (0..source.len())
        .map(|i| source.sample(i, &mut rng).unwrap())
        .collect();
    let images: Vec<_> = samples.iter().map(|s| &s.image).collect();

    let model = Rope::new(&gpu, &config, 1).unwrap();
    let params: Vec<_> = model.parameters().into_iter().map(|(_, v)| v).collect();
    let mut adam = Adam::new(AdamConfig::default());
    let input = prepare(&gpu, &images, config.input_scale).unwrap();
    let targets: Vec<ImageTargets> = samples
        .iter()
        .map(|s| ImageTargets::from_sample(s, input.scale))
        .collect();
    let steps = env_or("ROPE_OVERFIT_STEPS", 300);
    let (mut first, mut last, mut peak) = (Vec::new(), Vec::new(), vec![0.0f32; 7]);
    for step in 0..steps {
        let losses = model
            .losses(
                &input,
                &targets,
                &mut ChaCha8Rng::seed_from_u64(step as u64),
            )
            .unwrap();
        let parts: Vec<f32> = losses
            .parts
            .iter()
            .map(|(_, v)| v.value().item().unwrap())
            .collect();
        losses.total().unwrap().backward().unwrap();
        adam.step(&params, LR).unwrap();
        params.iter().for_each(|p| p.zero_grad());
        if step == 0 {
            first = parts.clone();
        }
        peak.iter_mut()
            .zip(&parts)
            .for_each(|(p, v)| *p = p.max(*v));
        if step % 25 == 0 {
            eprintln!("step {step}: {parts:.4?}");
        }
        last = parts;
    }
    eprintln!("first {first:.4?}\nlast  {last:.4?}");
    let detections = model.detect(&images).unwrap();
    let mut errors = Vec::new();
    for (d, s) in detections.iter().zip(&samples) {
        let d = d.as_ref().expect("every training image detected");
        for (p, t) in d.landmarks[0].iter().zip(&s.landmarks_2d) {
            errors.push(((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2)).sqrt());
        }
    }
    let mut sorted = errors.clone();
    sorted.sort_by(f64::total_cmp);
    eprintln!("landmark errors, image by image: {errors:.1?}\nsorted: {sorted:.2?}");
    let median = sorted[sorted.len() / 2];
    let within = |e: &[f64]| e.iter().filter(|&&e| e < 3.0).count();
    let share = within(&errors) as f64 / errors.len() as f64;
    eprintln!("median {median:.2} px, {:.0}% within 3 px", 100.0 * share);
    assert!(median < 1.0, "median landmark error {median:.2} px");
    assert!(
        share >= 0.8,
        "{:.0}% of landmarks within 3 px",
        100.0 * share
    );
    for (i, image) in errors.chunks(config.keypoints.landmarks).enumerate() {
        assert!(within(image) >= 6, "image {i}: errors {image:.1?}");
    }
    // Box regression starts near 0 (the first positives are mostly the GT
    // boxes themselves) and rises as the RPN finds the object: it must fall
    // from its peak. Every other part falls from its first value.
    for (i, (name, _)) in model
        .losses(&input, &targets, &mut ChaCha8Rng::seed_from_u64(0))
        .unwrap()
        .parts
        .iter()
        .enumerate()
    {
        let from = if name == "box_regression" {
            peak[i]
        } else {
            first[i]
        };
        assert!(last[i] < from / 3.0, "{name}: {} -> {}", from, last[i]);
    }
    let _ = std::fs::remove_dir_all(&data);
}
