//! `rope-gpu infer`: poses of images from a weights file, as JSON and overlays.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rope_gpu::data::bop::CameraEntry;
use rope_gpu::data::files::{load_rgb, read_json, save_image, write_json};
use rope_gpu::data::mesh::Mesh;
use rope_gpu::geometry::Intrinsics;
use rope_gpu::infer::{Estimator, PoseEstimate, PoseMethod, CHUNK};
use serde::Serialize;

use super::overlay;

#[derive(clap::Args)]
pub struct InferArgs {
    /// Weights file written by `rope-gpu train` (config and object in its metadata).
    #[arg(long)]
    pub weights: PathBuf,
    /// Images (png or jpg); several may follow one --image.
    #[arg(long, required = true, num_args = 1..)]
    pub image: Vec<PathBuf>,
    /// Camera intrinsics in pixels. Without --camera or --scene-camera, the
    /// LINEMOD camera (572.4114,573.57043,325.2611,242.04899) is used.
    #[arg(long, value_name = "FX,FY,CX,CY", value_parser = parse_camera, conflicts_with = "scene_camera")]
    pub camera: Option<Intrinsics>,
    /// A BOP scene_camera.json; each image's id is its file stem as an integer
    /// (BOP layout: rgb/000042.png is image 42).
    #[arg(long)]
    pub scene_camera: Option<PathBuf>,
    /// The object's mesh (.ply / .obj, mm) for the overlay's 3-D box; without
    /// it, the box around the model's landmarks.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Output folder: <stem>.json and <stem>_overlay.png per image.
    #[arg(long)]
    pub out: PathBuf,
    /// How landmarks become a pose.
    #[arg(long, value_enum, default_value_t = PoseMethod::Spec)]
    pub pose: PoseMethod,
}

/// `fx,fy,cx,cy` in pixels.
pub fn parse_camera(text: &str) -> Result<Intrinsics, String> {
    let values = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("'{}' is not a number", v.trim()))
        })
        .collect::<Result<Vec<f64>, String>>()?;
    let [fx, fy, cx, cy] = values[..] else {
        return Err(format!(
            "{} values given, expected 4: fx,fy,cx,cy in pixels",
            values.len()
        ));
    };
    if fx <= 0.0 || fy <= 0.0 {
        return Err("the focal lengths fx and fy must be positive".into());
    }
    Ok(Intrinsics::new(fx, fy, cx, cy))
}

/// What <stem>.json holds: the image, its camera, the object, the estimate.
#[derive(Serialize)]
struct ImageResult<'a> {
    image: &'a Path,
    camera: Intrinsics,
    obj_id: u32,
    #[serde(flatten)]
    estimate: &'a PoseEstimate,
}

pub fn run(args: InferArgs) -> Result<(), Box<dyn std::error::Error>> {
    // Everything about the input that can be checked cheaply is, before the model loads.
    let cameras = image_cameras(&args)?;
    let stems = args
        .image
        .iter()
        .map(|p| stem(p))
        .collect::<Result<Vec<_>, _>>()?;
    let gpu = rope_gpu::Gpu::shared()?;
    let mut estimator = Estimator::load(&gpu, &args.weights)?;
    estimator.solver.method = args.pose;
    let corners = match &args.model {
        Some(path) => overlay::box_corners(&Mesh::load(path)?.points_f64()),
        None => overlay::box_corners(&estimator.object().landmarks_3d),
    };
    for ((paths, cams), stems) in args
        .image
        .chunks(CHUNK)
        .zip(cameras.chunks(CHUNK))
        .zip(stems.chunks(CHUNK))
    {
        let images = paths
            .iter()
            .map(|p| load_rgb(p))
            .collect::<Result<Vec<_>, _>>()?;
        let refs: Vec<_> = images.iter().collect();
        let estimates = estimator.estimate(&refs, cams)?;
        for (i, estimate) in estimates.iter().enumerate() {
            let result = ImageResult {
                image: &paths[i],
                camera: cams[i],
                obj_id: estimator.object().obj_id,
                estimate,
            };
            write_json(&args.out.join(format!("{}.json", stems[i])), &result)?;
            let picture = overlay::draw(&images[i], estimate, &cams[i], &corners, None);
            save_image(
                &args.out.join(format!("{}_overlay.png", stems[i])),
                &picture,
            )?;
            println!("{}: {}", paths[i].display(), describe(estimate));
        }
    }
    Ok(())
}

/// A one-line summary for the terminal.
pub fn describe(e: &PoseEstimate) -> String {
    let t = &e.timings_ms;
    let outcome = match (&e.pose, &e.failure) {
        (Some(p), _) => format!(
            "t = [{:.1}, {:.1}, {:.1}] mm, {} of {} kept landmarks inliers",
            p.translation[0],
            p.translation[1],
            p.translation[2],
            p.inlier_count,
            e.kept.len()
        ),
        (None, Some(why)) => format!("no valid pose ({why})"),
        (None, None) => "no detection".into(),
    };
    format!(
        "{outcome}; {:.0} ms (network {:.0}, filter {:.2}, PnP {:.2})",
        t.total, t.network, t.filter, t.pnp
    )
}

fn stem(path: &Path) -> Result<String, String> {
    path.file_stem()
        .and_then(|s| s.to_str())
        .map(String::from)
        .ok_or_else(|| format!("{}: not an image file name", path.display()))
}

/// The camera of each image: --camera, the image's scene_camera.json entry,
/// or LINEMOD's.
fn image_cameras(args: &InferArgs) -> Result<Vec<Intrinsics>, Box<dyn std::error::Error>> {
    let Some(path) = &args.scene_camera else {
        let camera = args.camera.unwrap_or_else(Intrinsics::linemod);
        return Ok(vec![camera; args.image.len()]);
    };
    let entries: BTreeMap<String, CameraEntry> = read_json(path)?;
    args.image
        .iter()
        .map(|image| -> Result<Intrinsics, Box<dyn std::error::Error>> {
            let s = stem(image)?;
            let id: u32 = s.parse().map_err(|_| {
                format!(
                    "{}: with --scene-camera the file stem must be the BOP image id (an integer)",
                    image.display()
                )
            })?;
            let entry = entries.get(&id.to_string()).ok_or_else(|| {
                format!(
                    "{}: no entry for image {id} (of {})",
                    path.display(),
                    image.display()
                )
            })?;
            Intrinsics::from_row_major(&entry.cam_k)
                .map_err(|e| format!("{}: image {id}: {e}", path.display()).into())
        })
        .collect()
}
