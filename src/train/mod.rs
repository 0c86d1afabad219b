//! The training loop (ROPE-SPEC sections 2, 4 and 6): batches of N clean
//! images and their N OBA copies, the seven losses summed, Adam with the
//! spec's warm-up and step decay scaled to the run, a JSONL log of every loss
//! part, periodic validation, atomic checkpoints and a bit-for-bit `--resume`.

mod checkpoint;
mod validate;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::autograd::Adam;
use crate::data::augment::AugmentConfig;
use crate::data::bop::{BopDataset, Filter};
use crate::data::loader::{BopSource, Loader, LoaderConfig};
use crate::data::oba::ObaConfig;
use crate::error::{Error, Result};
use crate::gpu::Gpu;
use crate::model::input::prepare;
use crate::model::pretrained::{load_backbone, LoadReport};
use crate::model::{ImageTargets, ObjectModel, Rope, RopeConfig};
use crate::nn::Module;
use crate::ops::optim::{AdamConfig, LrSchedule};

pub use checkpoint::{
    export_weights, kept_checkpoint_file, load_checkpoint, save_checkpoint, CHECKPOINT_FILE,
};
pub use validate::{validate, Validation};

/// Everything a run needs.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// BOP dataset root; `split` trains, `test` (if present) validates.
    pub data: PathBuf,
    pub split: String,
    pub obj_id: u32,
    pub config: RopeConfig,
    pub steps: usize,
    pub out: PathBuf,
    /// Clean images per step (each gets an OBA copy unless the variant is MV2).
    pub batch: usize,
    pub seed: u64,
    pub lr: f32,
    pub checkpoint_every: usize,
    /// Steps whose checkpoint is also kept ([`kept_checkpoint_file`]): the
    /// candidates a run is chosen among after it has gone past them.
    pub keep_checkpoints: Vec<usize>,
    /// Validate every this many steps (0: only at the end).
    pub validate_every: usize,
    /// Test images used for validation.
    pub validation_images: usize,
    pub resume: bool,
    /// Backbone weights to start from (ImageNet HRNet, converted by
    /// `tools/convert_hrnet_imagenet.py`); not used when resuming, as the
    /// checkpoint has the weights.
    pub pretrained_backbone: Option<PathBuf>,
    /// A weights file of the same config to start the whole model from (fresh
    /// optimiser and schedule); not used when resuming.
    pub init_weights: Option<PathBuf>,
    /// Stop (with a checkpoint) once this many steps ran in this call, as if
    /// interrupted: long runs in time-limited sessions, and resume tests.
    pub stop_after: Option<usize>,
    pub workers: usize,
    pub progress: bool,
    /// Train on random windows of this width and height that hold the
    /// object (None: whole images, as the spec).
    pub crop: Option<[u32; 2]>,
    /// Train with the backbone's batch norm on its running statistics
    /// ([`Rope::frozen_batch_norm`]; false: the batch's, as the spec).
    pub frozen_batch_norm: bool,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    /// Steps done so far (less than asked when stopped early).
    pub steps: usize,
    /// Loss parts of the first and last step of this run.
    pub first: Vec<(String, f32)>,
    pub last: Vec<(String, f32)>,
    pub seconds: f64,
    /// The final weights, or the checkpoint when stopped early.
    pub weights: PathBuf,
    pub validation: Option<Validation>,
    /// What `pretrained_backbone` loaded (None when not asked or resumed).
    pub pretrained: Option<LoadReport>,
}

/// The final weights file in the output folder.
pub const WEIGHTS_FILE: &str = "weights.safetensors";
/// The log of every step.
pub const LOG_FILE: &str = "train_log.jsonl";

/// One of a run's data and batch-norm settings, as its metadata keeps it.
struct RunSetting {
    key: &'static str,
    /// None where the run does as the spec.
    value: Option<String>,
    /// The command line that asks for a value.
    flag: fn(&str) -> String,
    /// What the spec does instead.
    spec: &'static str,
}

fn run_settings(opts: &TrainOptions) -> [RunSetting; 2] {
    [
        RunSetting {
            key: "crop",
            value: opts.crop.map(|[w, h]| format!("{w}x{h}")),
            flag: |v| format!("--crop {v}"),
            spec: "whole images",
        },
        RunSetting {
            key: "batch_norm",
            value: opts.frozen_batch_norm.then(|| "frozen".to_string()),
            flag: |_| "--frozen-batch-norm".to_string(),
            spec: "batch statistics",
        },
    ]
}

/// A resumed run must cut its images and normalise as the checkpoint's run
/// did, or its steps would not be the ones an uninterrupted run takes.
fn same_settings(saved: &BTreeMap<String, String>, opts: &TrainOptions, path: &Path) -> Result<()> {
    for setting in run_settings(opts) {
        let before = saved.get(setting.key);
        if before != setting.value.as_ref() {
            let show =
                |v: Option<&String>| v.map_or(setting.spec.to_string(), |v| (setting.flag)(v));
            return Err(Error::Training(format!(
                "{}: the run trained with {}, resumed with {}",
                path.display(),
                show(before),
                show(setting.value.as_ref())
            )));
        }
    }
    Ok(())
}

/// Milestones of the faithful schedule (epochs 60, 120, 170 of 200) as
/// fractions of the run.
const MILESTONES: [f64; 3] = [0.3, 0.6, 0.85];

/// `model`, read from `path`, when its config is the run's.
fn same_config(model: Rope, opts: &TrainOptions, path: &Path) -> Result<Rope> {
    if model.config != opts.config {
        return Err(Error::Training(format!(
            "{}: the file's config differs from --config (and --variant)",
            path.display()
        )));
    }
    Ok(model)
}

/// The schedule of a run of `steps` steps with `per_epoch` batches per epoch.
fn schedule(lr: f32, steps: usize, per_epoch: usize) -> LrSchedule {
    let epochs = steps as f64 / per_epoch as f64;
    let milestones: Vec<usize> = MILESTONES
        .iter()
        .map(|f| ((f * epochs).round() as usize).max(1))
        .collect();
    LrSchedule {
        base_lr: lr,
        ..LrSchedule::rope(per_epoch, &milestones)
    }
}

/// Trains (or resumes) as `opts` says; writes checkpoints, the log and the
/// final weights into `opts.out`.
pub fn train(gpu: &Gpu, opts: &TrainOptions) -> Result<TrainSummary> {
    let started = Instant::now();
    let checkpoint_path = opts.out.join(CHECKPOINT_FILE);
    let resuming = opts.resume && checkpoint_path.exists();
    let trained = resuming || opts.init_weights.is_some() || opts.pretrained_backbone.is_some();
    if opts.frozen_batch_norm && !trained {
        // a fresh network's running statistics (0 and 1) normalise nothing
        return Err(Error::Training(
            "--frozen-batch-norm needs trained running statistics: start from \
             --init-weights or --pretrained-backbone"
                .into(),
        ));
    }
    if let Some(step) = opts
        .keep_checkpoints
        .iter()
        .find(|&&s| s == 0 || s > opts.steps)
    {
        return Err(Error::Training(format!(
            "--keep-checkpoints: step {step} is not one of the run's steps 1..={}",
            opts.steps
        )));
    }
    let dataset = BopDataset::open(&opts.data)?;
    let object = ObjectModel::from_dataset(&dataset, opts.obj_id, opts.config.keypoints.landmarks)?;
    let filter = Filter {
        obj_id: Some(opts.obj_id),
        ..Filter::default()
    };
    let split = dataset.split(&opts.split, &filter)?;
    if split.instances.is_empty() {
        return Err(Error::Training(format!(
            "{}: no training images of object {}",
            opts.data.join(&opts.split).display(),
            opts.obj_id
        )));
    }
    let validation_split = dataset
        .splits()?
        .contains(&"test".to_string())
        .then(|| dataset.split("test", &filter))
        .transpose()?
        .filter(|split| !split.instances.is_empty());
    let landmarks = BTreeMap::from([(opts.obj_id, object.landmarks_3d.clone())]);
    // Our rendered scenes look like the test scenes, so they are not the
    // spec's close-up renderings that augmentation first shrinks.
    let source = BopSource::new(split, landmarks, Some(AugmentConfig::default()), false)?;
    let loader = Loader::new(
        source,
        LoaderConfig {
            batch_size: opts.batch,
            seed: opts.seed,
            shuffle: true,
            workers: opts.workers,
            prefetch: 2,
            oba: if opts.config.variant.oba() {
                ObaConfig::default()
            } else {
                ObaConfig::disabled()
            },
            crop: opts.crop,
        },
    )?;
    let per_epoch = loader.batches_per_epoch();
    let lr = schedule(opts.lr, opts.steps, per_epoch);
    if opts.progress {
        eprintln!("{}", lr.describe(per_epoch, opts.steps));
    }
    std::fs::create_dir_all(&opts.out).map_err(|e| Error::File {
        path: opts.out.clone(),
        msg: e.to_string(),
    })?;

    let mut adam = Adam::new(AdamConfig::default());
    let mut pretrained = None;
    let (mut model, start) = if resuming {
        let (model, step, metadata) = load_checkpoint(gpu, &checkpoint_path, &mut adam)?;
        same_settings(&metadata, opts, &checkpoint_path)?;
        (same_config(model, opts, &checkpoint_path)?, step)
    } else if let Some(path) = &opts.init_weights {
        // weights to start from need only the same architecture: they go on
        // with the run's resolution and sampling, and as the run's variant
        // where it has no more heads
        let (model, _) = Rope::load(gpu, path)?;
        let variant = opts.config.variant;
        let mut model = model.into_variant(variant).ok_or_else(|| {
            Error::Training(format!(
                "{}: too few keypoint heads for a {variant:?} run ({} needed)",
                path.display(),
                variant.heads()
            ))
        })?;
        model.config = model.config.with_settings_of(&opts.config);
        (same_config(model, opts, path)?, 0)
    } else {
        let model = Rope::new(gpu, &opts.config, opts.seed)?;
        if let Some(path) = &opts.pretrained_backbone {
            pretrained = Some(load_backbone(&model, path)?);
        }
        (model, 0)
    };
    model.frozen_batch_norm = opts.frozen_batch_norm;
    let params: Vec<_> = model.parameters().into_iter().map(|(_, v)| v).collect();
    adam.init_state(&params)?;
    let mut log = open_log(&opts.out.join(LOG_FILE), start)?;
    let mut metadata = BTreeMap::from([
        ("seed".to_string(), opts.seed.to_string()),
        ("data".to_string(), opts.data.display().to_string()),
    ]);
    for setting in run_settings(opts) {
        if let Some(value) = setting.value {
            metadata.insert(setting.key.into(), value);
        }
    }
    object.to_metadata(&mut metadata);

    let bar = progress_bar(opts, start);
    let (mut first, mut last) = (Vec::new(), Vec::new());
    let mut epoch_batches = None;
    let mut window = Instant::now();
    let end = opts
        .stop_after
        .map_or(opts.steps, |n| (start + n).min(opts.steps));
    for step in start..end {
        let (epoch, index) = (step / per_epoch, step % per_epoch);
        if index == 0 || epoch_batches.is_none() {
            epoch_batches = Some(loader.epoch_from(epoch as u64, index));
        }
        let batch = epoch_batches
            .as_mut()
            .and_then(|b| b.next())
            .ok_or_else(|| Error::Training(format!("step {step}: the loader ran dry")))??;
        let images: Vec<_> = batch.iter().map(|s| &s.image).collect();
        let input = prepare(gpu, &images, model.config.input_scale)?;
        let image_targets: Vec<_> = batch
            .iter()
            .map(|s| ImageTargets::from_sample(s, input.scale))
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(
            opts.seed ^ (step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let losses = model.losses(&input, &image_targets, &mut rng)?;
        let total = losses.total()?;
        let parts: Vec<(String, f32)> = losses
            .parts
            .iter()
            .map(|(name, v)| Ok((name.clone(), v.value().item()?)))
            .collect::<Result<_>>()?;
        if parts.iter().any(|(_, v)| !v.is_finite()) {
            let saved = if checkpoint_path.exists() {
                checkpoint_path.display().to_string()
            } else {
                "none yet".to_string()
            };
            return Err(Error::Training(format!(
                "step {step}: non-finite loss {parts:?}; last good checkpoint: {saved}"
            )));
        }
        total.backward()?;
        let rate = lr.lr(epoch, index);
        adam.step(&params, rate)?;
        params.iter().for_each(|p| p.zero_grad());

        let step_s = window.elapsed().as_secs_f64();
        window = Instant::now();
        let images_per_s = batch.len() as f64 / step_s;
        write_log(&mut log, step, epoch, rate, &parts, step_s, images_per_s)?;
        if first.is_empty() {
            first = parts.clone();
        }
        bar.set_message(format!(
            "loss {:.3} ({}) {images_per_s:.1} img/s",
            parts.iter().map(|p| p.1).sum::<f32>(),
            parts
                .iter()
                .map(|(n, v)| format!("{n} {v:.3}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        bar.inc(1);
        last = parts;
        let done = step + 1;
        let keep = opts.keep_checkpoints.contains(&done);
        if keep {
            // before the checkpoint: a crash between the two resumes before
            // this step and keeps it again, never past it without the copy
            let kept = opts.out.join(kept_checkpoint_file(done));
            save_checkpoint(&kept, &model, &adam, done, &metadata)?;
        }
        if done % opts.checkpoint_every.max(1) == 0 || done == end || keep {
            save_checkpoint(&checkpoint_path, &model, &adam, done, &metadata)?;
        }
        if let Some(split) = &validation_split {
            if opts.validate_every > 0 && done % opts.validate_every == 0 && done < opts.steps {
                let v = validate(&model, split, &object, opts.validation_images)?;
                write_validation(&mut log, done, &v)?;
            }
        }
    }
    bar.finish();
    if end < opts.steps {
        return Ok(TrainSummary {
            steps: end,
            first,
            last,
            seconds: started.elapsed().as_secs_f64(),
            weights: checkpoint_path,
            validation: None,
            pretrained,
        });
    }
    let validation = validation_split
        .as_ref()
        .map(|split| validate(&model, split, &object, opts.validation_images))
        .transpose()?;
    if let Some(v) = &validation {
        write_validation(&mut log, opts.steps, v)?;
    }
    let weights = opts.out.join(WEIGHTS_FILE);
    metadata.insert("steps".into(), opts.steps.to_string());
    model.save(&weights, &metadata)?;
    Ok(TrainSummary {
        steps: opts.steps,
        first,
        last,
        seconds: started.elapsed().as_secs_f64(),
        weights,
        validation,
        pretrained,
    })
}

fn progress_bar(opts: &TrainOptions, start: usize) -> indicatif::ProgressBar {
    if !opts.progress {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(opts.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "step {pos}/{len} [{elapsed_precise} < {eta_precise}] {msg}",
        )
        .expect("a valid template"),
    );
    bar.set_position(start as u64);
    bar
}

fn file_err(path: &Path, e: std::io::Error) -> Error {
    Error::File {
        path: path.into(),
        msg: e.to_string(),
    }
}

/// The log, keeping only the lines of steps before `start` (a resumed run
/// rewrites the steps after its checkpoint) and a validation at `start`:
/// that one measured the checkpoint itself, and the resumed run does not
/// repeat it.
fn open_log(path: &Path, start: usize) -> Result<std::fs::File> {
    let kept: Vec<String> = match std::fs::read_to_string(path) {
        Ok(text) => text
            .lines()
            .filter(|line| {
                let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                    return false;
                };
                match v["step"].as_u64().map(|s| s as usize) {
                    Some(s) => s < start || (s == start && v.get("validation").is_some()),
                    None => false,
                }
            })
            .map(String::from)
            .collect(),
        Err(_) => Vec::new(),
    };
    let mut file = std::fs::File::create(path).map_err(|e| file_err(path, e))?;
    for line in kept {
        writeln!(file, "{line}").map_err(|e| file_err(path, e))?;
    }
    Ok(file)
}

fn write_log(
    log: &mut std::fs::File,
    step: usize,
    epoch: usize,
    lr: f32,
    parts: &[(String, f32)],
    step_s: f64,
    images_per_s: f64,
) -> Result<()> {
    let mut line = serde_json::json!({
        "step": step,
        "epoch": epoch,
        "lr": lr,
        "loss": parts.iter().map(|p| p.1).sum::<f32>(),
        // the step's wall time, validation and checkpoints before it included:
        // a paused run shows as one long step
        "step_s": step_s,
        "images_per_s": images_per_s,
    });
    for (name, v) in parts {
        line[name] = (*v).into();
    }
    writeln!(log, "{line}").map_err(|e| file_err(Path::new(LOG_FILE), e))
}

fn write_validation(log: &mut std::fs::File, step: usize, v: &Validation) -> Result<()> {
    let line = serde_json::json!({
        "step": step,
        "validation": v,
    });
    writeln!(log, "{line}").map_err(|e| file_err(Path::new(LOG_FILE), e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_says_where_its_whole_epoch_milestones_fall() {
        // 2000 images, 2 a step: the 30% / 60% / 85% milestones of a
        // 5000-step run round to epochs 2, 3, 4; of a 2500-step run to 1, 2, 2
        assert_eq!(
            schedule(2e-4, 5000, 1000).describe(1000, 5000),
            "learning rate: warm-up from 2.0e-7 to 2.0e-4 at step 999, \
             4.0e-5 from step 2000, 8.0e-6 from step 3000, 1.6e-6 from step 4000 \
             (an epoch is 1000 steps, the run 5000)"
        );
        assert_eq!(
            schedule(2e-4, 2500, 1000).describe(1000, 2500),
            "learning rate: warm-up from 2.0e-7 to 2.0e-4 at step 999, \
             4.0e-5 from step 1000, 1.6e-6 from step 2000 (an epoch is 1000 steps, the run 2500)"
        );
        // a run shorter than an epoch reaches no milestone
        assert_eq!(
            schedule(1e-3, 300, 500).describe(500, 300),
            "learning rate: warm-up from 1.0e-6 to 1.0e-3 at step 499 \
             (an epoch is 500 steps, the run 300)"
        );
    }

    #[test]
    fn a_resumed_log_keeps_the_validation_of_its_checkpoint() {
        let dir = std::env::temp_dir().join(format!("rope-open-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(LOG_FILE);
        let lines = [
            r#"{"step":0,"loss":1.0}"#,
            r#"{"step":1,"loss":0.9}"#,
            r#"{"step":2,"validation":{"landmark_error_px":5.0}}"#,
            r#"{"step":2,"loss":0.8}"#,
            r#"{"step":3,"loss":0.7}"#,
            r#"{"step":4,"validation":{"landmark_error_px":4.0}}"#,
        ];
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        drop(open_log(&path, 2).unwrap());
        let kept = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(kept, lines[..3].join("\n") + "\n");
    }
}
