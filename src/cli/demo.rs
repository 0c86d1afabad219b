//! `rope-gpu demo`: the whole product on an embedded default, no downloads:
//! render a small clean and a small occluded test set of a built-in object,
//! evaluate the shipped weights on both, print the tables, write overlays.

use std::path::{Path, PathBuf};

use rope_gpu::data::{builtin, synth};
use rope_gpu::infer::{Estimator, PoseMethod};

use super::eval::{evaluate, EvalJob};

#[derive(clap::Args)]
pub struct DemoArgs {
    /// Built-in object (elbow, mug, vase).
    #[arg(long, default_value = "elbow")]
    pub object: String,
    /// Weights file [default: weights/<object>.safetensors in the source tree or the current folder].
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Test images per set (clean and occluded).
    #[arg(long, default_value_t = 20)]
    pub images: usize,
    /// Overlays written per set.
    #[arg(long, default_value_t = 4)]
    pub overlays: usize,
    /// Output folder: data_clean/, data_occluded/, eval_clean/, eval_occluded/, overlays/.
    #[arg(long, default_value = "demo_out")]
    pub out: PathBuf,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// How landmarks become the pose evaluated (the tables report both methods).
    #[arg(long, value_enum, default_value_t = PoseMethod::Spec)]
    pub pose: PoseMethod,
}

/// Fixed seeds: the demo renders the same images every time (and not the
/// training sets, which `synth` makes with seed 0 by default).
const SEEDS: [u64; 2] = [1001, 1002];

/// The shipped weights of `object`: in the source tree, else the current folder.
fn default_weights(object: &str) -> Result<PathBuf, String> {
    let name = format!("{object}.safetensors");
    let candidates = [
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("weights")
            .join(&name),
        Path::new("weights").join(&name),
    ];
    candidates
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .ok_or_else(|| {
            format!(
                "no weights for '{object}': looked for {} and {}. Train them with\n  \
             rope-gpu synth --object {object} --out data/{object} --train 1000 --test 20 --background procedural\n  \
             rope-gpu train --data data/{object} --obj 1 --config cpu --out runs/{object}\n\
             and copy runs/{object}/weights.safetensors to weights/{name} (weights/README.md \
             has the settings of the shipped ones), or pass --weights FILE",
                candidates[0].display(),
                candidates[1].display(),
            )
        })
}

pub fn run(args: DemoArgs) -> Result<(), Box<dyn std::error::Error>> {
    let built = builtin::builtin(&args.object).ok_or_else(|| {
        format!(
            "--object {}: not a built-in object ({})",
            args.object,
            builtin::BUILTIN_NAMES.join(", ")
        )
    })?;
    let weights = match args.weights {
        Some(w) => w,
        None => default_weights(&args.object)?,
    };
    let gpu = rope_gpu::Gpu::shared()?;
    let mut estimator = Estimator::load(&gpu, &weights)?;
    estimator.solver.method = args.pose;
    if let Some(mismatch) = estimator.object().diameter_mismatch(built.info.diameter) {
        let (file, name) = (weights.display(), &args.object);
        return Err(format!("{file}: the built-in {name}: {mismatch}").into());
    }
    // Render with the weights' object id, so that eval finds it.
    let obj_id = estimator.object().obj_id;
    let object = synth::SynthObject {
        obj_id,
        mesh: &built.mesh,
        info: &built.info,
    };
    for ((label, occluded), seed) in [("clean", false), ("occluded", true)]
        .into_iter()
        .zip(SEEDS)
    {
        let data = args.out.join(format!("data_{label}"));
        let cfg = synth::SynthConfig {
            train: 0,
            test: args.images,
            occluded_test: occluded,
            seed,
            // as the shipped weights' training images (weights/README.md)
            background: synth::Background::Procedural,
            ..synth::SynthConfig::default()
        };
        synth::synthesize(&gpu, &object, &data, &cfg)?;
        let out = args.out.join(format!("eval_{label}"));
        let job = EvalJob {
            data: &data,
            split: "test",
            obj_id,
            scenes: None,
            visib: None,
            limit: None,
            out: &out,
            overlays: args.overlays,
            overlay_dir: args.out.join("overlays"),
            overlay_prefix: &format!("{label}_"),
            progress: !args.quiet,
            weights: &weights,
        };
        let output = evaluate(&estimator, &job)?;
        println!("== {} {label} ==", args.object);
        print!("{output}");
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
