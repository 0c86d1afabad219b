//! `rope-gpu eval`: a weights file on a BOP split. The split's JSON is read
//! once; images are decoded a chunk at a time, estimated, recorded and
//! dropped, so memory does not grow with the split.

use std::collections::BTreeSet;
use std::fmt;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Vector2;
use rope_gpu::data::bop::{BopDataset, Filter, ImageRecord};
use rope_gpu::data::camera::k_flat;
use rope_gpu::data::files::{save_image, write_json};
use rope_gpu::data::landmarks::{gt_box, project_landmarks};
use rope_gpu::eval::{
    write_bop_csv, BopResult, EvalConfig, EvalObject, LandmarkErrors, ModelPoints, Report,
    ReportSummary,
};
use rope_gpu::geometry::{iou, Intrinsics, Pose};
use rope_gpu::infer::{Estimator, PoseEstimate, PoseMethod, Timings, CHUNK};
use rope_gpu::model::Variant;
use serde::Serialize;

use super::overlay;

type AnyResult<T> = Result<T, Box<dyn std::error::Error>>;

#[derive(clap::Args)]
pub struct EvalArgs {
    /// BOP dataset root (models/ with models_info.json, and the split's scene folders).
    #[arg(long)]
    pub data: PathBuf,
    /// Split folder to evaluate on.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Object id (must match the weights' object).
    #[arg(long)]
    pub obj: u32,
    /// Weights file written by `rope-gpu train`; its variant (full, mv1, mv2) is in its metadata.
    #[arg(long)]
    pub weights: PathBuf,
    /// Only these scenes (comma-separated ids).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Option<Vec<u32>>,
    /// Output folder: eval.json and results_bop.csv (and overlays/).
    #[arg(long, default_value = "eval_out")]
    pub out: PathBuf,
    /// Only images whose object's visible fraction (scene_gt_info.json's
    /// visib_fract) is in MIN-MAX, both ends included; 0.3-0.8 is the
    /// occluded range of `synth --occluded`.
    #[arg(long, value_name = "MIN-MAX", value_parser = parse_visib)]
    pub visib: Option<RangeInclusive<f64>>,
    /// Only the first N images.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Overlays of the first N images in <out>/overlays.
    #[arg(long, default_value_t = 0)]
    pub overlays: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// How landmarks become the pose evaluated and written (the table reports both methods).
    #[arg(long, value_enum, default_value_t = PoseMethod::Spec)]
    pub pose: PoseMethod,
}

/// One evaluation to run with a loaded estimator.
pub struct EvalJob<'a> {
    pub data: &'a Path,
    pub split: &'a str,
    pub obj_id: u32,
    pub scenes: Option<BTreeSet<u32>>,
    pub visib: Option<RangeInclusive<f64>>,
    pub limit: Option<usize>,
    pub out: &'a Path,
    pub overlays: usize,
    /// Where overlays go, named <prefix><scene>_<image>.png.
    pub overlay_dir: PathBuf,
    pub overlay_prefix: &'a str,
    pub progress: bool,
    /// Recorded in eval.json.
    pub weights: &'a Path,
}

/// eval.json.
#[derive(Serialize)]
pub struct EvalOutput {
    pub data: PathBuf,
    pub split: String,
    pub obj_id: u32,
    pub weights: PathBuf,
    pub config: String,
    pub variant: Variant,
    /// How the evaluated poses were found.
    pub pose_method: PoseMethod,
    /// The visible fractions evaluated, where `--visib` chose them.
    pub visib_fract: Option<[f64; 2]>,
    pub images: usize,
    /// Images with a detection, percent.
    pub detected_percent: f64,
    /// Images whose detection has IoU >= 0.5 with the GT box (the padded box of the
    /// projected landmarks, the box training regresses), percent.
    pub detected_iou50_percent: f64,
    /// Images with a pose, percent.
    pub valid_pose_percent: f64,
    /// Pose metrics of the pipeline's output (`pose_method`), landmark
    /// statistics of the head-1 landmarks it used.
    pub summary: ReportSummary,
    /// ADD(-S) and landmark statistics per head (PnP on all its landmarks)
    /// and per pose method (the spec's filtered landmarks: the paper's
    /// heads-vs-combined comparison; every landmark weighted by its spread).
    pub landmark_sources: Vec<SourceScores>,
    /// Means per image; `wall_per_image` also counts image decoding.
    pub timings_ms: MeanTimings,
    /// Each image's error, in the order evaluated: what a paired comparison of
    /// two files resamples (tools/compare_evals.py).
    pub per_image: Vec<ImageError>,
}

#[derive(Serialize)]
pub struct ImageError {
    pub scene_id: u32,
    pub im_id: u32,
    /// ADD(-S) of the evaluated pose, mm; null without a detection or pose.
    pub add_or_add_s_mm: Option<f64>,
}

#[derive(Serialize)]
pub struct SourceScores {
    pub source: String,
    /// Mean landmarks given to PnP per detected image.
    pub mean_landmarks: Option<f64>,
    pub add_or_add_s: f64,
    pub mean_residual_px: Option<f64>,
    pub mean_incoherence_px: Option<f64>,
}

#[derive(Default, Serialize)]
pub struct MeanTimings {
    pub network: f64,
    pub filter: f64,
    pub pnp: f64,
    pub total: f64,
    pub wall_per_image: f64,
}

/// `MIN-MAX`: two fractions, 0 <= MIN <= MAX <= 1.
fn parse_visib(text: &str) -> Result<RangeInclusive<f64>, String> {
    let (min, max) = text
        .split_once('-')
        .ok_or("no '-' between the lowest and the highest fraction (e.g. 0.3-0.8)")?;
    let fraction = |v: &str| match v.trim().parse::<f64>() {
        Ok(f) if (0.0..=1.0).contains(&f) => Ok(f),
        _ => Err(format!("'{}' is not a fraction from 0 to 1", v.trim())),
    };
    let (min, max) = (fraction(min)?, fraction(max)?);
    if min > max {
        return Err(format!(
            "the lowest fraction {min} is above the highest {max}"
        ));
    }
    Ok(min..=max)
}

pub fn run(args: EvalArgs) -> AnyResult<()> {
    let gpu = rope_gpu::Gpu::shared()?;
    let mut estimator = Estimator::load(&gpu, &args.weights)?;
    estimator.solver.method = args.pose;
    let job = EvalJob {
        data: &args.data,
        split: &args.split,
        obj_id: args.obj,
        scenes: args.scenes.map(|s| s.into_iter().collect()),
        visib: args.visib,
        limit: args.limit,
        out: &args.out,
        overlays: args.overlays,
        overlay_dir: args.out.join("overlays"),
        overlay_prefix: "",
        progress: !args.quiet,
        weights: &args.weights,
    };
    let output = evaluate(&estimator, &job)?;
    print!("{output}");
    println!("wrote {}", args.out.display());
    Ok(())
}

/// Per landmark source (a head, or the filtered set): its report and how many landmarks it used.
struct Source {
    name: String,
    report: Report,
    landmarks_used: (usize, usize),
}

impl Source {
    fn new(name: String) -> Self {
        Self {
            name,
            report: Report::new(EvalConfig::default()),
            landmarks_used: (0, 0),
        }
    }

    /// Records one detected image: the pose found from `indices` of
    /// `predicted` and their landmark errors against `truth`.
    fn record(
        &mut self,
        object: &EvalObject,
        camera: &Intrinsics,
        pose: Option<Pose>,
        truth: &Pose,
        picked: (&[Vector2<f64>], &[Vector2<f64>]),
    ) {
        self.report
            .record(object, object.evaluate(camera, pose.as_ref(), truth));
        self.report
            .record_landmarks(object, &LandmarkErrors::new(picked.0, picked.1));
        self.landmarks_used.0 += picked.0.len();
        self.landmarks_used.1 += 1;
    }

    fn scores(&self) -> SourceScores {
        let summary = self.report.summary();
        let scores = summary.objects.first().map(|o| o.scores);
        let (used, images) = self.landmarks_used;
        SourceScores {
            source: self.name.clone(),
            mean_landmarks: (images > 0).then(|| used as f64 / images as f64),
            add_or_add_s: scores.map_or(0.0, |s| s.add_or_add_s),
            mean_residual_px: scores.and_then(|s| s.mean_residual_px),
            mean_incoherence_px: scores.and_then(|s| s.mean_incoherence_px),
        }
    }
}

/// Everything about the object the evaluation needs from the dataset.
fn eval_object(dataset: &BopDataset, obj_id: u32, estimator: &Estimator) -> AnyResult<EvalObject> {
    let info_path = dataset.root().join("models").join("models_info.json");
    let info = dataset.models_info().get(&obj_id).ok_or_else(|| {
        format!(
            "{}: object {obj_id} is not in the dataset (objects: {:?})",
            info_path.display(),
            dataset.models_info().keys().collect::<Vec<_>>()
        )
    })?;
    let trained = estimator.object().obj_id;
    if trained != obj_id {
        return Err(format!("the weights are for object {trained}, not --obj {obj_id}").into());
    }
    if let Some(mismatch) = estimator.object().diameter_mismatch(info.diameter) {
        return Err(format!("{}: object {obj_id}: {mismatch}", info_path.display()).into());
    }
    let points = dataset.load_model(obj_id)?.points_f64();
    let model = ModelPoints::new(points.into_iter().map(Into::into).collect())
        .map_err(|e| format!("{}: {e}", dataset.model_path(obj_id).display()))?;
    let name = format!("obj_{obj_id:06}");
    Ok(EvalObject::from_models_info(obj_id, &name, model, info))
}

fn camera_of(image: &ImageRecord) -> AnyResult<Intrinsics> {
    Intrinsics::from_row_major(&k_flat(&image.k)).map_err(|e| {
        let file = image.scene_dir.join("scene_camera.json");
        format!("{}: image {}: {e}", file.display(), image.im_id).into()
    })
}

fn vectors(points: &[[f64; 2]], indices: &[usize]) -> Vec<Vector2<f64>> {
    indices.iter().map(|&i| points[i].into()).collect()
}

/// Runs `job`, writes eval.json and results_bop.csv (and overlays) in `job.out`.
pub fn evaluate(estimator: &Estimator, job: &EvalJob) -> AnyResult<EvalOutput> {
    let dataset = BopDataset::open(job.data)?;
    let object = eval_object(&dataset, job.obj_id, estimator)?;
    let filter = Filter {
        obj_id: Some(job.obj_id),
        scene_ids: job.scenes.clone(),
        visib_fract: job.visib.clone(),
        ..Filter::default()
    };
    let split = dataset.split(job.split, &filter)?;
    let visib_fract = job.visib.as_ref().map(|v| [*v.start(), *v.end()]);
    // One estimate per image (the model's top detection): against the image's
    // first instance of the object.
    let mut targets: Vec<(usize, usize)> = Vec::new();
    for &(image, annotation) in &split.instances {
        if targets.last().is_none_or(|&(i, _)| i != image) {
            targets.push((image, annotation));
        }
    }
    targets.truncate(job.limit.unwrap_or(usize::MAX));
    if targets.is_empty() {
        let scenes = job.scenes.as_ref().map(|_| " in the scenes asked for");
        let visib = visib_fract.map(|v| format!(" with {} (scene_gt_info.json)", visib_text(v)));
        return Err(format!(
            "{}: no images of object {} in split '{}'{}{}",
            job.data.join(job.split).display(),
            job.obj_id,
            job.split,
            scenes.unwrap_or_default(),
            visib.unwrap_or_default()
        )
        .into());
    }

    let solver = &estimator.solver;
    let heads = estimator.model.config.variant.heads().min(2);
    let mut sources: Vec<Source> = (1..=heads)
        .map(|h| Source::new(format!("head {h} (all landmarks)")))
        .chain(METHODS.map(|(_, name)| Source::new(name.into())))
        .collect();
    let mut main = Report::new(EvalConfig::default());
    let (mut detected, mut detected_iou50, mut posed) = (0usize, 0usize, 0usize);
    let mut timings = Timings::default();
    let mut results = Vec::new();
    let mut per_image = Vec::with_capacity(targets.len());
    let model_points: Vec<[f64; 3]> = object.model.points().iter().map(|&p| p.into()).collect();
    let corners = overlay::box_corners(&model_points);
    let bar = progress_bar(job, targets.len());
    let started = Instant::now();
    let mut done = 0;
    for chunk in targets.chunks(CHUNK) {
        let records: Vec<_> = chunk
            .iter()
            .map(|&(i, a)| (&split.images[i], &split.images[i].annotations[a]))
            .collect();
        let images = records
            .iter()
            .map(|(r, _)| r.load_rgb())
            .collect::<Result<Vec<_>, _>>()?;
        let cameras = records
            .iter()
            .map(|(r, _)| camera_of(r))
            .collect::<AnyResult<Vec<_>>>()?;
        let estimates = estimator.estimate(&images.iter().collect::<Vec<_>>(), &cameras)?;
        for (k, estimate) in estimates.iter().enumerate() {
            let ((record, annotation), camera) = (records[k], &cameras[k]);
            let truth = &annotation.pose;
            let truth_px = project_landmarks(&record.k, truth, &solver.object.landmarks_3d);
            let pose = estimate.pose();
            let errors = object.evaluate(camera, pose.as_ref(), truth);
            main.record(&object, errors);
            per_image.push(ImageError {
                scene_id: record.scene_id,
                im_id: record.im_id,
                add_or_add_s_mm: Some(errors.add_or_add_s(object.symmetric))
                    .filter(|e| e.is_finite()),
            });
            add_timings(&mut timings, &estimate.timings_ms);
            if let Some(d) = &estimate.detection {
                detected += 1;
                let gt = gt_box(&truth_px, images[k].width(), images[k].height());
                if iou(&d.bbox.map(|v| v as f32), &gt.map(|v| v as f32)) >= 0.5 {
                    detected_iou50 += 1;
                }
                record_sources(
                    &mut sources,
                    &object,
                    camera,
                    estimate,
                    truth,
                    &truth_px,
                    estimator,
                );
                let kept = &estimate.kept;
                main.record_landmarks(
                    &object,
                    &LandmarkErrors::new(
                        &vectors(estimate.head1(), kept),
                        &vectors(&truth_px, kept),
                    ),
                );
            } else {
                for source in &mut sources {
                    source.report.record(&object, errors);
                }
            }
            if let (Some(p), Some(d)) = (&pose, &estimate.detection) {
                posed += 1;
                results.push(BopResult {
                    scene_id: record.scene_id,
                    im_id: record.im_id,
                    obj_id: job.obj_id,
                    score: d.score as f64,
                    pose: *p,
                    time_s: estimate.timings_ms.total / 1e3,
                });
            }
            if done < job.overlays {
                let picture = overlay::draw(&images[k], estimate, camera, &corners, Some(truth));
                let name = format!(
                    "{}{:06}_{:06}.png",
                    job.overlay_prefix, record.scene_id, record.im_id
                );
                save_image(&job.overlay_dir.join(name), &picture)?;
            }
            done += 1;
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let n = targets.len();
    let percent = |count: usize| 100.0 * count as f64 / n as f64;
    let mean = |v: f64| v / n as f64;
    let output = EvalOutput {
        data: job.data.to_path_buf(),
        split: job.split.to_string(),
        obj_id: job.obj_id,
        weights: job.weights.to_path_buf(),
        config: estimator.model.config.name.clone(),
        variant: estimator.model.config.variant,
        pose_method: solver.method,
        visib_fract,
        images: n,
        detected_percent: percent(detected),
        detected_iou50_percent: percent(detected_iou50),
        valid_pose_percent: percent(posed),
        summary: main.summary(),
        landmark_sources: sources.iter().map(Source::scores).collect(),
        timings_ms: MeanTimings {
            network: mean(timings.network),
            filter: mean(timings.filter),
            pnp: mean(timings.pnp),
            total: mean(timings.total),
            wall_per_image: started.elapsed().as_secs_f64() * 1e3 / n as f64,
        },
        per_image,
    };
    write_json(&job.out.join("eval.json"), &output)?;
    write_bop_csv(&job.out.join("results_bop.csv"), &results)?;
    Ok(output)
}

/// The rows of the pose methods after the per-head ones.
const METHODS: [(PoseMethod, &str); 2] = [
    (PoseMethod::Spec, "filtered (--pose spec)"),
    (PoseMethod::Uncertainty, "weighted (--pose uncertainty)"),
];

/// The per-head rows (PnP on all of a head's landmarks) and the rows of the
/// pose methods (the pipeline's own pose for its method) for one detected image.
fn record_sources(
    sources: &mut [Source],
    object: &EvalObject,
    camera: &Intrinsics,
    estimate: &PoseEstimate,
    truth: &Pose,
    truth_px: &[[f64; 2]],
    estimator: &Estimator,
) {
    let (heads, methods) = sources.split_at_mut(sources.len() - METHODS.len());
    for (source, head) in heads.iter_mut().zip(&estimate.landmarks) {
        let all: Vec<usize> = (0..head.len().min(truth_px.len())).collect();
        let pose = estimator
            .solver
            .pnp(head, &all, camera)
            .ok()
            .map(|s| s.pose);
        let picked = (vectors(head, &all), vectors(truth_px, &all));
        source.record(object, camera, pose, truth, (&picked.0, &picked.1));
    }
    let solver = &estimator.solver;
    let (landmarks, spreads) = (&estimate.landmarks, &estimate.spreads);
    for (source, (method, _)) in methods.iter_mut().zip(METHODS) {
        let (kept, pose) = if method == estimate.method {
            (estimate.kept.clone(), estimate.pose())
        } else {
            let kept = solver.landmarks_used(method, landmarks, spreads);
            let pose = solver.pose_from(method, landmarks, spreads, &kept, camera);
            (kept, pose.ok().map(|s| s.pose))
        };
        let picked = (vectors(estimate.head1(), &kept), vectors(truth_px, &kept));
        source.record(object, camera, pose, truth, (&picked.0, &picked.1));
    }
}

fn visib_text([min, max]: [f64; 2]) -> String {
    format!("visib_fract {min}-{max}")
}

fn add_timings(sum: &mut Timings, t: &Timings) {
    sum.network += t.network;
    sum.filter += t.filter;
    sum.pnp += t.pnp;
    sum.total += t.total;
}

fn progress_bar(job: &EvalJob, images: usize) -> indicatif::ProgressBar {
    if !job.progress {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(images as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} images [{elapsed_precise} < {eta_precise}]",
        )
        .expect("a valid template"),
    );
    bar.set_prefix(format!("eval {}", job.data.display()));
    bar
}

impl fmt::Display for EvalOutput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} / {}, object {}, {} images{}; weights {} ({} config, {} variant); pose {}",
            self.data.display(),
            self.split,
            self.obj_id,
            self.images,
            self.visib_fract
                .map_or(String::new(), |v| format!(" with {}", visib_text(v))),
            self.weights.display(),
            self.config,
            format!("{:?}", self.variant).to_lowercase(),
            format!("{:?}", self.pose_method).to_lowercase()
        )?;
        write!(f, "{}", self.summary)?;
        writeln!(
            f,
            "detected {:.1}% (IoU >= 0.5: {:.1}%), valid pose {:.1}%",
            self.detected_percent, self.detected_iou50_percent, self.valid_pose_percent
        )?;
        writeln!(
            f,
            "{:<29} {:>9} {:>8} {:>7} {:>7}",
            "landmarks", "per image", "ADD(-S)", "r px", "c px"
        )?;
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
        for s in &self.landmark_sources {
            writeln!(
                f,
                "{:<29} {:>9} {:>8.2} {:>7} {:>7}",
                s.source,
                opt(s.mean_landmarks),
                s.add_or_add_s,
                opt(s.mean_residual_px),
                opt(s.mean_incoherence_px)
            )?;
        }
        let t = &self.timings_ms;
        writeln!(
            f,
            "ms per image: network {:.1}, filter {:.3}, PnP {:.2}, total {:.1}; wall {:.1} (with decoding)",
            t.network, t.filter, t.pnp, t.total, t.wall_per_image
        )
    }
}
