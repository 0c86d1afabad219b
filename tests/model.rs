//! The whole ROPE model: analytic gradients against central finite
//! differences in every part, save -> load -> identical outputs, and a
//! training run resumed after an interruption matching an uninterrupted one;
//! the shipped weights are models of their built-in objects.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rope_gpu::autograd::no_grad;
use rope_gpu::data::builtin::{builtin, BUILTIN_NAMES};
use rope_gpu::data::synth::{synthesize, Background, SynthConfig, SynthObject};
use rope_gpu::infer::Estimator;
use rope_gpu::model::input::{prepare, NetworkInput};
use rope_gpu::model::{ImageTargets, ObjectModel, Rope, RopeConfig, Variant};
use rope_gpu::nn::{self, Module};
use rope_gpu::train::{kept_checkpoint_file, train, TrainOptions, WEIGHTS_FILE};
use rope_gpu::Gpu;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rope-gpu-model-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Two seeded noise images of 128 x 96 (64 x 48 at the tiny config's scale)
/// with a box and 11 landmarks inside it, in network pixels.
fn batch(gpu: &Gpu) -> (NetworkInput, Vec<ImageTargets>) {
    let mut state = 12345u32;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state
    };
    let images: Vec<RgbImage> = (0..2)
        .map(|_| RgbImage::from_fn(128, 96, |_, _| image::Rgb([0, 1, 2].map(|_| next() as u8))))
        .collect();
    let refs: Vec<&RgbImage> = images.iter().collect();
    let input = prepare(gpu, &refs, RopeConfig::tiny().input_scale).unwrap();
    let targets = (0..2)
        .map(|i| {
            let o = 4.0 * i as f64;
            ImageTargets {
                bbox: [10.0 + o as f32, 8.0, 50.0, 40.0 - o as f32],
                landmarks: (0..11)
                    .map(|l| {
                        [
                            12.0 + o + 3.3 * l as f64,
                            10.0 + 2.7 * ((l * 7) % 11) as f64,
                        ]
                    })
                    .collect(),
            }
        })
        .collect();
    (input, targets)
}

/// Fixed proposals around and off the GT boxes.
fn proposals() -> Vec<Vec<[f32; 4]>> {
    let near = |o: f32| {
        vec![
            [9.0 + o, 7.0, 49.0, 41.0 - o],
            [12.0, 10.0 + o, 52.0, 38.0],
            [0.0, 0.0, 30.0, 30.0],
            [30.0, 20.0, 62.0, 46.0],
        ]
    };
    vec![near(0.0), near(4.0)]
}

fn total_loss(model: &Rope, input: &NetworkInput, targets: &[ImageTargets]) -> f32 {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    no_grad(|| {
        let losses = model
            .losses_with_proposals(input, targets, &proposals(), &mut rng)
            .unwrap();
        losses.total().unwrap().value().item().unwrap()
    })
}

/// Directional derivatives of the total loss per parameter tensor, by central
/// differences, within 3%. Heads: along a random unit direction, a step of 1%
/// of the tensor's norm (at least 1e-3). Backbone: along a random direction
/// alone the derivative shrinks with the square root of the tensor's size
/// (48x for a 16x16x3x3 weight) and the loss moves by a few f32 ulps only (a
/// 14% miss on 2026-12-15 was that noise: a step sweep showed no step both
/// above the noise and below the curvature of its batch norms over two small
/// images), so the direction is the unit sum of the analytic gradient's
/// direction and a random one, and the step 0.01% of the norm, where a sweep
/// shows the quotient within 0.5% of the analytic value. The backbone is 16
/// channels wide (the tiny config's 4 leave too little averaging for that).
#[test]
fn whole_model_gradients_match_finite_differences_in_every_part() {
    let gpu = Gpu::shared().unwrap();
    let mut config = RopeConfig::tiny();
    config.backbone.stem_width = 16;
    config.backbone.layer1_planes = 8;
    config.backbone.stages[0].widths = vec![16, 32];
    let model = Rope::new(&gpu, &config, 5).unwrap();
    let (input, targets) = batch(&gpu);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let losses = model
        .losses_with_proposals(&input, &targets, &proposals(), &mut rng)
        .unwrap();
    assert_eq!(losses.parts.len(), 7);
    losses.total().unwrap().backward().unwrap();
    let params: BTreeMap<String, _> = model.parameters().into_iter().collect();
    let checked = [
        "backbone.conv1.weight",
        "backbone.layer1.0.conv2.weight",
        "backbone.stage2.0.branches.1.0.conv1.weight",
        "backbone.stage2.0.fuse_layers.0.1.0.weight",
        "rpn.head.conv.weight",
        "rpn.head.cls_logits.weight",
        "rpn.head.bbox_pred.bias",
        "roi_heads.box_head.fc6.weight",
        "roi_heads.box_predictor.cls_score.weight",
        "roi_heads.box_predictor.bbox_pred.weight",
        "roi_heads.keypoint_head1.conv_fcn1.weight",
        "roi_heads.keypoint_head2.conv_fcn2.bias",
        "roi_heads.keypoint_head3.conv_fcn1.weight",
        "roi_heads.keypoint_predictor1.kps_score_lowres.weight",
        "roi_heads.keypoint_predictor3.kps_score_lowres.bias",
    ];
    let mut dir_rng = ChaCha8Rng::seed_from_u64(11);
    let mut failures: Vec<String> = Vec::new();
    for name in checked {
        let p = params
            .get(name)
            .unwrap_or_else(|| panic!("no parameter {name}"));
        let theta = p.value().to_vec().unwrap();
        let grad = p.grad().as_ref().expect("a gradient").to_vec().unwrap();
        let unit = |v: Vec<f32>| {
            let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
            v.into_iter().map(|x| x / norm).collect::<Vec<f32>>()
        };
        let random = unit(
            theta
                .iter()
                .map(|_| rand::Rng::gen_range(&mut dir_rng, -1.0..1.0))
                .collect(),
        );
        let backbone = name.starts_with("backbone.");
        let d = if backbone {
            unit(
                unit(grad.clone())
                    .iter()
                    .zip(&random)
                    .map(|(g, r)| g + r)
                    .collect(),
            )
        } else {
            random
        };
        let theta_norm = theta.iter().map(|v| v * v).sum::<f32>().sqrt();
        let eps = if backbone {
            1e-4 * theta_norm
        } else {
            (1e-2 * theta_norm).max(1e-3)
        };
        let at = |s: f32| {
            let moved: Vec<f32> = theta.iter().zip(&d).map(|(t, d)| t + s * d).collect();
            p.value().write_f32(&moved).unwrap();
            total_loss(&model, &input, &targets) as f64
        };
        let fd = (at(eps) - at(-eps)) / (2.0 * eps as f64);
        p.value().write_f32(&theta).unwrap();
        let analytic: f64 = grad
            .iter()
            .zip(&d)
            .map(|(g, d)| (*g as f64) * (*d as f64))
            .sum();
        let err = (fd - analytic).abs();
        if err > 0.03 * analytic.abs() + 2e-4 {
            failures.push(format!(
                "{name}: finite difference {fd:.6e} vs analytic {analytic:.6e}"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn saved_and_loaded_models_give_identical_outputs() {
    let gpu = Gpu::shared().unwrap();
    let model = Rope::new(&gpu, &RopeConfig::tiny(), 9).unwrap();
    let dir = temp("save");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("w.safetensors");
    model
        .save(&path, &BTreeMap::from([("note".into(), "test".into())]))
        .unwrap();
    let (loaded, metadata) = Rope::load(&gpu, &path).unwrap();
    assert_eq!(metadata["note"], "test");
    assert_eq!(loaded.config, model.config);
    let (input, targets) = batch(&gpu);
    assert_eq!(
        total_loss(&model, &input, &targets).to_bits(),
        total_loss(&loaded, &input, &targets).to_bits()
    );
    let image = RgbImage::from_fn(128, 96, |x, y| {
        image::Rgb([x as u8, y as u8, (x ^ y) as u8])
    });
    assert_eq!(
        model.detect(&[&image]).unwrap(),
        loaded.detect(&[&image]).unwrap()
    );
    let mut other = RopeConfig::tiny();
    other.keypoints.width = 6;
    let wrong = Rope::new(&gpu, &other, 0).unwrap();
    nn::save(
        &path,
        &wrong,
        &BTreeMap::from([("rope_config".into(), RopeConfig::tiny().to_json())]),
    )
    .unwrap();
    let e = Rope::load(&gpu, &path)
        .err()
        .expect("shape mismatch")
        .to_string();
    assert!(
        e.contains("w.safetensors") && e.contains("keypoint_head1"),
        "{e}"
    );
}

/// Six rendered training images, made once for the tests that train.
fn dataset() -> PathBuf {
    static DATA: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DATA.get_or_init(render_dataset).clone()
}

fn render_dataset() -> PathBuf {
    let gpu = Gpu::shared().unwrap();
    let object = builtin("elbow").unwrap();
    let out = temp("data");
    let cfg = SynthConfig {
        train: 6,
        test: 0,
        background: Background::Procedural,
        seed: 4,
        ..SynthConfig::default()
    };
    let obj = SynthObject {
        obj_id: 1,
        mesh: &object.mesh,
        info: &object.info,
    };
    synthesize(&gpu, &obj, &out, &cfg).unwrap();
    out
}

/// 6 steps of the tiny config on [`dataset`], as the spec trains, into `out`.
fn tiny_run(out: PathBuf) -> TrainOptions {
    TrainOptions {
        data: dataset(),
        split: "train".into(),
        obj_id: 1,
        config: RopeConfig::tiny(),
        steps: 6,
        out,
        batch: 2,
        seed: 3,
        lr: 1e-3,
        checkpoint_every: 100,
        keep_checkpoints: Vec::new(),
        validate_every: 0,
        validation_images: 0,
        resume: false,
        pretrained_backbone: None,
        init_weights: None,
        stop_after: None,
        workers: 2,
        progress: false,
        crop: None,
        frozen_batch_norm: false,
    }
}

fn tensors(path: &std::path::Path) -> BTreeMap<String, (Vec<usize>, Vec<f32>)> {
    nn::load(path).unwrap().tensors
}

#[test]
fn a_resumed_run_matches_an_uninterrupted_one_and_init_weights_start_from_it() {
    let gpu = Gpu::shared().unwrap();
    let opts = |out: PathBuf| TrainOptions {
        // crops draw from each sample's RNG too, and resume the same
        crop: Some([320, 240]),
        ..tiny_run(out)
    };
    let whole = temp("whole");
    let summary = train(&gpu, &opts(whole.clone())).unwrap();
    assert_eq!(summary.steps, 6);

    // a step the run never reaches cannot be kept
    for step in [0, 7] {
        let e = train(
            &gpu,
            &TrainOptions {
                keep_checkpoints: vec![2, step],
                ..opts(temp("keep-beyond"))
            },
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains(&format!(
                "--keep-checkpoints: step {step} is not one of the run's steps 1..=6"
            )),
            "{e}"
        );
    }

    // kept checkpoints, one of each call, leave the training as it was
    let parts_opts = |out: PathBuf| TrainOptions {
        keep_checkpoints: vec![2, 5],
        ..opts(out)
    };
    let parts = temp("parts");
    let stopped = train(
        &gpu,
        &TrainOptions {
            stop_after: Some(3),
            ..parts_opts(parts.clone())
        },
    )
    .unwrap();
    assert_eq!(stopped.steps, 3);
    assert!(!parts.join(WEIGHTS_FILE).exists());
    // a resume that would cut or normalise otherwise is refused
    let resume = TrainOptions {
        resume: true,
        ..parts_opts(parts.clone())
    };
    for (other, expected) in [
        (
            TrainOptions {
                crop: None,
                ..resume.clone()
            },
            "trained with --crop 320x240, resumed with whole images",
        ),
        (
            TrainOptions {
                frozen_batch_norm: true,
                ..resume.clone()
            },
            "trained with batch statistics, resumed with --frozen-batch-norm",
        ),
    ] {
        let e = train(&gpu, &other).unwrap_err().to_string();
        assert!(
            e.contains("checkpoint.safetensors") && e.contains(expected),
            "{e}"
        );
    }
    train(&gpu, &resume).unwrap();

    let (a, b) = (
        tensors(&whole.join(WEIGHTS_FILE)),
        tensors(&parts.join(WEIGHTS_FILE)),
    );
    assert_eq!(a.len(), b.len());
    for (name, (shape, values)) in &a {
        let (s2, v2) = &b[name];
        assert_eq!(shape, s2, "{name}");
        assert!(
            values
                .iter()
                .zip(v2)
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "{name} differs"
        );
    }
    let initial = Rope::new(&gpu, &RopeConfig::tiny(), 3).unwrap();
    let moved = initial
        .parameters()
        .iter()
        .any(|(name, p)| p.value().to_vec().unwrap() != a[name].1);
    assert!(moved, "training changed no parameter");
    for step in [2, 5] {
        let kept = nn::load(&parts.join(kept_checkpoint_file(step))).unwrap();
        assert_eq!(kept.metadata["step"], step.to_string());
    }
    let kept: Vec<_> = std::fs::read_dir(&parts)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|name| name.starts_with("checkpoint-"))
        .collect();
    assert_eq!(kept.len(), 2, "{kept:?}");
    let log = std::fs::read_to_string(parts.join("train_log.jsonl")).unwrap();
    let rows: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let steps: Vec<u64> = rows.iter().filter_map(|r| r["step"].as_u64()).collect();
    assert_eq!(steps, (0..6).collect::<Vec<_>>());
    for row in &rows {
        // each step's time, and its images (2 clean + 2 OBA) over that time
        let step_s = row["step_s"].as_f64().unwrap();
        assert!(step_s > 0.0 && step_s.is_finite(), "{row}");
        let images = row["images_per_s"].as_f64().unwrap() * step_s;
        assert!((images - 4.0).abs() < 1e-9, "{row}");
    }

    // --init-weights: a new run starts from the finished one's parameters
    // (lr 0 keeps them; batch norm's running statistics still move)
    let weights = whole.join(WEIGHTS_FILE);
    // one step from `weights` as `config` at rate `lr`; the folder it wrote
    let start_from = |config: RopeConfig, lr: f32, name: &str| {
        let out = temp(name);
        let run = TrainOptions {
            init_weights: Some(weights.clone()),
            config,
            steps: 1,
            lr,
            ..opts(out.clone())
        };
        train(&gpu, &run).unwrap();
        out
    };
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let again = start_from(RopeConfig::tiny(), 0.0, "again");
    let c = tensors(&again.join(WEIGHTS_FILE));
    for (name, _) in initial.parameters() {
        assert_eq!(bits(&c[&name].1), bits(&a[&name].1), "{name}");
    }
    // ... also at another input scale and sampling (no parameter depends on
    // them), and the new run's weights then carry the run's config
    let mut rescaled = RopeConfig {
        name: "tiny-at-0.75".into(),
        input_scale: 0.75,
        ..RopeConfig::tiny()
    };
    rescaled.keypoints.rois_per_image = Some(3);
    rescaled.box_head.batch_per_image = 8;
    let finer = start_from(rescaled.clone(), 1e-3, "finer");
    let (saved, _) = Rope::load(&gpu, &finer.join(WEIGHTS_FILE)).unwrap();
    assert_eq!(saved.config, rescaled);
    // ... and as an ablation, which keeps the full model's first head
    let mv1 = RopeConfig {
        variant: Variant::Mv1,
        ..RopeConfig::tiny()
    };
    let ablation = start_from(mv1.clone(), 0.0, "ablation");
    let (saved, _) = Rope::load(&gpu, &ablation.join(WEIGHTS_FILE)).unwrap();
    assert_eq!(saved.config, mv1);
    let d = tensors(&ablation.join(WEIGHTS_FILE));
    for (name, _) in initial.parameters() {
        // a head's predictor is named beside it (keypoint_predictor2, ...)
        let head = name.replace("keypoint_predictor", "keypoint_head");
        let dropped = head.contains("keypoint_head2.") || head.contains("keypoint_head3.");
        match d.get(&name) {
            Some((_, kept)) => {
                assert!(!dropped, "{name} kept");
                assert_eq!(bits(kept), bits(&a[&name].1), "{name}");
            }
            None => assert!(dropped, "{name} missing"),
        }
    }
    // ... but not as another architecture or anchor set, nor as a full model
    // from an ablation's one head
    let mut wider = RopeConfig::tiny();
    wider.keypoints.width += 2;
    let mut anchors = RopeConfig::tiny();
    anchors.rpn.anchor_sizes = vec![48.0];
    for (config, from, expected) in [
        (wider, &weights, "config differs"),
        (anchors, &weights, "config differs"),
        (
            RopeConfig::tiny(),
            &ablation.join(WEIGHTS_FILE),
            "too few keypoint heads",
        ),
    ] {
        let other = TrainOptions {
            init_weights: Some(from.clone()),
            config,
            ..opts(temp("other"))
        };
        let err = train(&gpu, &other).unwrap_err().to_string();
        assert!(err.contains(expected), "{err}");
    }
}

/// Every shipped weights file is a `cpu` model of its built-in object (the
/// demo renders that object and scores against the file's landmarks): the
/// object that the built-in mesh and models_info entry give.
#[test]
fn shipped_weights_are_cpu_models_of_their_built_in_objects() {
    let gpu = Gpu::shared().unwrap();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("weights");
    let mut shipped = Vec::new();
    for name in BUILTIN_NAMES {
        let path = dir.join(format!("{name}.safetensors"));
        if !path.exists() {
            continue;
        }
        let estimator = Estimator::load(&gpu, &path).unwrap();
        // the whole config but the input scale, not its name: `train --config
        // cpu --init-weights` and the documented accuracy both need it; the
        // elbow's last run was at input scale 0.75
        let config = &estimator.model.config;
        let cpu = RopeConfig::cpu();
        let rescaled_cpu = RopeConfig {
            input_scale: config.input_scale,
            ..cpu
        };
        assert_eq!(*config, rescaled_cpu, "{name}");
        // `train --config <the file>` trains on as it was trained
        let stored = RopeConfig::named_or_file(path.to_str().unwrap()).unwrap();
        assert_eq!(stored, *config, "{name}");
        let built = builtin(name).unwrap();
        let count = config.keypoints.landmarks;
        let expected = ObjectModel::from_mesh(1, &built.mesh, &built.info, count).unwrap();
        let object = estimator.object();
        assert_eq!(
            (object.obj_id, object.diameter, object.symmetric),
            (expected.obj_id, expected.diameter, expected.symmetric),
            "{name}"
        );
        // the file's landmarks went through a PLY and JSON text: the last
        // bits may differ, a landmark of another mesh by millimetres
        assert_eq!(
            object.landmarks_3d.len(),
            expected.landmarks_3d.len(),
            "{name}"
        );
        for (got, want) in object.landmarks_3d.iter().zip(&expected.landmarks_3d) {
            let off = (0..3).map(|a| (got[a] - want[a]).abs()).fold(0.0, f64::max);
            assert!(
                off < 1e-9,
                "{name}: landmark {got:?} is {off} mm off {want:?}"
            );
        }
        shipped.push(name);
    }
    assert_eq!(shipped, ["elbow", "mug"]);
}

#[test]
fn frozen_batch_norm_keeps_the_running_statistics_and_resumes_so() {
    let gpu = Gpu::shared().unwrap();
    let opts = |out: PathBuf| TrainOptions {
        steps: 4,
        seed: 5,
        ..tiny_run(out)
    };
    let refused = temp("fresh-frozen");
    let fresh = TrainOptions {
        frozen_batch_norm: true,
        ..opts(refused.clone())
    };
    let e = train(&gpu, &fresh).unwrap_err().to_string();
    assert!(e.contains("needs trained running statistics"), "{e}");
    assert!(!refused.exists(), "a refused run made its folder");

    // trained statistics to start from: 2 steps on the batch's
    let start = temp("frozen-start");
    train(
        &gpu,
        &TrainOptions {
            steps: 2,
            ..opts(start.clone())
        },
    )
    .unwrap();
    let weights = start.join(WEIGHTS_FILE);
    let frozen = |out: PathBuf| TrainOptions {
        init_weights: Some(weights.clone()),
        frozen_batch_norm: true,
        ..opts(out)
    };
    let whole = temp("frozen-whole");
    let summary = train(&gpu, &frozen(whole.clone())).unwrap();
    let batch = train(
        &gpu,
        &TrainOptions {
            init_weights: Some(weights.clone()),
            steps: 1,
            ..opts(temp("batch-statistics"))
        },
    )
    .unwrap();
    assert_ne!(
        summary.first, batch.first,
        "the same losses on frozen statistics"
    );

    let (s, f) = (
        tensors(&weights),
        nn::load(&whole.join(WEIGHTS_FILE)).unwrap(),
    );
    assert_eq!(f.metadata["batch_norm"], "frozen");
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let means: Vec<&String> = s.keys().filter(|n| n.ends_with(".running_mean")).collect();
    assert!(!means.is_empty());
    let moved = |part: &str| {
        means.iter().any(|n| {
            let name = n.replace("running_mean", part);
            bits(&f.tensors[&name].1) != bits(&s[&name].1)
        })
    };
    for part in ["running_mean", "running_var"] {
        assert!(!moved(part), "{part} moved");
    }
    for part in ["weight", "bias"] {
        assert!(moved(part), "no batch-norm {part} trained");
    }

    // stopped and resumed, only as it trained, and then as if uninterrupted
    let parts = temp("frozen-parts");
    let stop = TrainOptions {
        stop_after: Some(2),
        ..frozen(parts.clone())
    };
    train(&gpu, &stop).unwrap();
    let unfrozen = TrainOptions {
        resume: true,
        frozen_batch_norm: false,
        ..frozen(parts.clone())
    };
    let e = train(&gpu, &unfrozen).unwrap_err().to_string();
    assert!(
        e.contains("trained with --frozen-batch-norm, resumed with batch statistics"),
        "{e}"
    );
    let resumed = TrainOptions {
        resume: true,
        ..frozen(parts.clone())
    };
    train(&gpu, &resumed).unwrap();
    let p = tensors(&parts.join(WEIGHTS_FILE));
    for (name, (_, values)) in &f.tensors {
        assert_eq!(bits(&p[name].1), bits(values), "{name}");
    }
}
