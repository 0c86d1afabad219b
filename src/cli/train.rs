//! `rope-gpu train`: train (or resume) a ROPE model.

use std::path::PathBuf;

use rope_gpu::model::{RopeConfig, Variant};
use rope_gpu::train::{train, TrainOptions};

#[derive(clap::Args)]
pub struct TrainArgs {
    /// BOP dataset root: its `train` split trains, its `test` split (if any) validates.
    #[arg(long)]
    pub data: PathBuf,
    /// The split that trains (BOP's physically based renders: train_pbr).
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Object id to train for (one model per object).
    #[arg(long)]
    pub obj: u32,
    /// Network size: faithful (the paper's HRNet-W32), cpu (trains on lavapipe),
    /// tiny (tests), a JSON config file, or a .safetensors weights file (the
    /// config it was trained with: its input scale too).
    #[arg(long, default_value = "cpu")]
    pub config: String,
    /// full (three heads + OBA), mv1 (head 1 only, OBA), mv2 (head 1 only, no OBA).
    #[arg(long, value_enum, default_value_t = Variant::Full)]
    pub variant: Variant,
    /// Training steps; the learning-rate schedule is scaled to this length.
    #[arg(long, default_value_t = 5000)]
    pub steps: usize,
    /// Output folder: checkpoint, train_log.jsonl, weights.safetensors.
    #[arg(long)]
    pub out: PathBuf,
    /// Clean images per step (each followed by its OBA copy unless mv2).
    #[arg(long, default_value_t = 2)]
    pub batch: usize,
    /// Base learning rate of Adam (the paper's 2e-4).
    #[arg(long, default_value_t = 2e-4)]
    pub lr: f32,
    /// Seed of the initialisation, data order, augmentation and sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write a checkpoint every this many steps (and at the end).
    #[arg(long, default_value_t = 200)]
    pub checkpoint_every: usize,
    /// Also keep the checkpoints of these steps (comma-separated, each from 1
    /// to --steps), as checkpoint-STEP.safetensors in --out, to choose among
    /// once the run has gone past them (`export --checkpoint` takes any).
    #[arg(long, value_name = "STEPS", value_delimiter = ',')]
    pub keep_checkpoints: Vec<usize>,
    /// Validate on the test split every this many steps (0: only at the end).
    #[arg(long, default_value_t = 500)]
    pub validate_every: usize,
    /// Test images used for each validation.
    #[arg(long, default_value_t = 16)]
    pub validation_images: usize,
    /// Continue from the checkpoint in --out (same seed, same data order, same optimiser state).
    #[arg(long)]
    pub resume: bool,
    /// Start the backbone from these weights instead of a random initialisation:
    /// ImageNet HRNet converted by tools/convert_hrnet_imagenet.py (W32, for
    /// --config faithful). Not used by --resume when the checkpoint exists: it
    /// already has the weights.
    #[arg(long, value_name = "FILE")]
    pub pretrained_backbone: Option<PathBuf>,
    /// Start the whole model from a weights file of the same architecture
    /// (what `train` or `export` wrote) with a fresh optimiser and schedule:
    /// fine-tuning, or training a shipped model further in a new run. The
    /// run's name, input_scale and sampling sizes apply. An mv1 / mv2 run may
    /// start from a full model: it keeps the file's head 1 (sigma 1.5). Not
    /// used by --resume when the checkpoint exists.
    #[arg(long, value_name = "FILE", conflicts_with = "pretrained_backbone")]
    pub init_weights: Option<PathBuf>,
    /// Stop after this many steps of this call (checkpoint written); continue later with --resume.
    #[arg(long)]
    pub stop_after: Option<usize>,
    /// Data-loading threads.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Train on random WIDTHxHEIGHT windows of the augmented images that
    /// hold the object (ours, not the spec's, which trains on whole images):
    /// 320x240 windows of 640x480 images make a `cpu` step about twice as
    /// fast, with the object at the same size. Inference still takes whole
    /// images. Off by default.
    #[arg(long, value_name = "WIDTHxHEIGHT", value_parser = parse_crop)]
    pub crop: Option<[u32; 2]>,
    /// Train with the backbone's batch norm on its running statistics, kept
    /// as they are, as at test time (ours; the spec's uses the batch's). Use
    /// it with --crop, whose windows' statistics are not a whole image's, and
    /// to fine-tune trained weights; it needs --init-weights or
    /// --pretrained-backbone (a fresh network's statistics normalise nothing).
    #[arg(long)]
    pub frozen_batch_norm: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn parse_crop(text: &str) -> Result<[u32; 2], String> {
    let (w, h) = text
        .split_once('x')
        .ok_or("no 'x' between the width and the height (e.g. 320x240)")?;
    let side = |name: &str, v: &str| match v.trim().parse::<u32>() {
        Ok(0) => Err(format!("the {name} must be at least 1 pixel")),
        Ok(v) => Ok(v),
        Err(_) => Err(format!(
            "the {name} '{}' is not a whole number of pixels",
            v.trim()
        )),
    };
    Ok([side("width", w)?, side("height", h)?])
}

pub fn run(args: TrainArgs) -> Result<(), Box<dyn std::error::Error>> {
    let mut config = RopeConfig::named_or_file(&args.config)?;
    config.variant = args.variant;
    let gpu = rope_gpu::Gpu::shared()?;
    let opts = TrainOptions {
        data: args.data,
        split: args.split,
        obj_id: args.obj,
        config,
        steps: args.steps,
        out: args.out,
        batch: args.batch,
        seed: args.seed,
        lr: args.lr,
        checkpoint_every: args.checkpoint_every,
        keep_checkpoints: args.keep_checkpoints,
        validate_every: args.validate_every,
        validation_images: args.validation_images,
        resume: args.resume,
        pretrained_backbone: args.pretrained_backbone,
        init_weights: args.init_weights,
        stop_after: args.stop_after,
        workers: args.workers,
        progress: !args.quiet,
        crop: args.crop,
        frozen_batch_norm: args.frozen_batch_norm,
    };
    let summary = train(&gpu, &opts)?;
    let show = |parts: &[(String, f32)]| {
        parts
            .iter()
            .map(|(n, v)| format!("{n} {v:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let (Some(report), Some(path)) = (&summary.pretrained, &opts.pretrained_backbone) {
        println!(
            "backbone from {}: {} tensors ({} classification-head tensors skipped)",
            path.display(),
            report.loaded,
            report.skipped
        );
    }
    println!("first step: {}", show(&summary.first));
    println!("last step:  {}", show(&summary.last));
    if let Some(v) = &summary.validation {
        println!(
            "validation on {} images: detection rate {:.3}, head-1 landmark error {:.2} px",
            v.images, v.detection_rate, v.landmark_error_px
        );
    }
    println!(
        "{} steps in {:.0} s; weights: {}",
        summary.steps,
        summary.seconds,
        summary.weights.display()
    );
    Ok(())
}

#[derive(clap::Args)]
pub struct ExportArgs {
    /// A training checkpoint (checkpoint.safetensors of a train --out folder).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// The weights file to write (model only, with its config and object).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn export(args: ExportArgs) -> Result<(), Box<dyn std::error::Error>> {
    let gpu = rope_gpu::Gpu::shared()?;
    let step = rope_gpu::train::export_weights(&gpu, &args.checkpoint, &args.out)?;
    println!("wrote {} (step {step})", args.out.display());
    Ok(())
}
