//! The test-time pipeline (ROPE-SPEC section 3): image -> top detection and
//! its landmarks (`Rope::detect`) -> landmark filtering -> RANSAC PnP -> pose;
//! or, as `PoseMethod::Uncertainty`, every head-1 landmark weighted by the
//! spread of its heatmap.
//!
//! The network part needs a GPU; the rest (`PoseSolver`) is plain CPU code,
//! so it is tested on synthetic landmarks without a model.

use std::path::Path;
use std::time::Instant;

use image::RgbImage;
use nalgebra::{Vector2, Vector3};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::geometry::{
    refine_pnp_weighted, solve_pnp, Intrinsics, LandmarkFilter, PnpError, PnpSolution, Pose,
    RansacParams, Weighting,
};
use crate::gpu::Gpu;
use crate::model::{Detection, ObjectModel, Rope};

/// Images per `Rope::detect` call: batching amortises the dispatch and
/// readback overhead, while a small chunk bounds the activations held at once.
pub const CHUNK: usize = 4;

/// How the landmarks become a pose.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PoseMethod {
    /// ROPE-SPEC section 3: the head-1 landmarks where heads 1 and 2 agree
    /// within 1 px (at least 4), RANSAC PnP.
    #[default]
    Spec,
    /// Every head-1 landmark: RANSAC PnP to start, then Levenberg-Marquardt on
    /// the reprojection errors weighted by the inverse of each landmark's
    /// spread (its heatmap's covariance), under Huber's loss. Not the paper's:
    /// it trusts a landmark as far as its own map does, where the spec's
    /// filter needs two heads to agree within 1 px.
    Uncertainty,
}

/// Variance added to each landmark's spread, px²: no landmark is trusted
/// beyond about a pixel, and a collapsed map cannot outweigh the rest.
pub const SPREAD_FLOOR_PX2: f64 = 1.0;

/// Huber threshold on each landmark's whitened residual: its Mahalanobis
/// distance under its own spread (1 is one standard deviation along the
/// residual's direction). Beyond it a landmark pulls with a bounded force.
pub const HUBER_SIGMAS: f64 = 1.0;

/// What came out for one image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// A pose was found.
    Ok,
    /// The detector found nothing above its score threshold.
    NoDetection,
    /// A detection, but PnP gave no pose (too few landmarks, degenerate, behind the camera).
    NoValidPose,
}

/// The top detection's box and score.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BoxScore {
    /// `[x1, y1, x2, y2]`, original image pixels.
    pub bbox: [f64; 4],
    pub score: f32,
}

/// A pose found by PnP.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EstimatedPose {
    /// Model-to-camera rotation, row-major (BOP's `cam_R_m2c`).
    pub rotation: [f64; 9],
    /// Model-to-camera translation, mm (BOP's `cam_t_m2c`).
    pub translation: [f64; 3],
    /// Landmark indices PnP kept as inliers (a subset of `PoseEstimate::kept`).
    pub inliers: Vec<usize>,
    pub inlier_count: usize,
    /// Reprojection RMSE over the inliers, pixels.
    pub reprojection_rmse_px: f64,
}

impl EstimatedPose {
    pub fn to_pose(&self) -> Pose {
        Pose::from_bop(&self.rotation, &self.translation)
    }
}

/// Milliseconds per stage. The network runs batched, so `network` is the
/// batch's time divided by its images.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Timings {
    pub network: f64,
    pub filter: f64,
    pub pnp: f64,
    pub total: f64,
}

/// One image's result: everything the JSON output and the evaluation need.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseEstimate {
    pub status: Status,
    /// `None` when nothing was detected.
    pub detection: Option<BoxScore>,
    /// Per test-time head (1 and 2, or head 1 alone), the landmarks in
    /// original image pixels; empty when nothing was detected.
    pub landmarks: Vec<Vec<[f64; 2]>>,
    /// Per head and landmark, the covariance `[xx, xy, yy]` (px²) of its heatmap.
    pub spreads: Vec<Vec<[f64; 3]>>,
    /// How the pose was found.
    pub method: PoseMethod,
    /// Indices of the landmarks that went to PnP (ascending).
    pub kept: Vec<usize>,
    pub pose: Option<EstimatedPose>,
    /// Why there is no pose, when there is none.
    pub failure: Option<String>,
    pub timings_ms: Timings,
}

impl PoseEstimate {
    /// Head 1's landmarks (empty when nothing was detected).
    pub fn head1(&self) -> &[[f64; 2]] {
        first(&self.landmarks)
    }

    /// The spreads of head 1's landmarks (empty when nothing was detected).
    pub fn head1_spreads(&self) -> &[[f64; 3]] {
        first(&self.spreads)
    }

    /// The pose as the geometry type, if one was found.
    pub fn pose(&self) -> Option<Pose> {
        self.pose.as_ref().map(EstimatedPose::to_pose)
    }
}

/// Filtering and PnP for one object: the CPU half of the pipeline.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseSolver {
    pub object: ObjectModel,
    pub method: PoseMethod,
    pub filter: LandmarkFilter,
    pub ransac: RansacParams,
}

impl PoseSolver {
    /// The spec's settings: its pose method, 1 px / 4 landmarks filter, OpenCV's RANSAC defaults.
    pub fn new(object: ObjectModel) -> Self {
        Self {
            object,
            method: PoseMethod::Spec,
            filter: LandmarkFilter::default(),
            ransac: RansacParams::default(),
        }
    }

    /// The landmark indices that go to PnP: where heads 1 and 2 agree, or
    /// every head-1 landmark when the model has one head.
    pub fn keep(&self, heads: &[Vec<[f64; 2]>]) -> Vec<usize> {
        match heads {
            [] => Vec::new(),
            [only] => (0..only.len()).collect(),
            [head1, head2, ..] => self.filter.select(&vectors(head1), &vectors(head2)),
        }
    }

    /// The landmarks `method` gives to PnP, from a detection's `landmarks`
    /// and `spreads` (per head, as in [`Detection`]): the spec's filter, or
    /// every head-1 landmark whose position and spread are finite.
    pub fn landmarks_used(
        &self,
        method: PoseMethod,
        landmarks: &[Vec<[f64; 2]>],
        spreads: &[Vec<[f64; 3]>],
    ) -> Vec<usize> {
        match method {
            PoseMethod::Spec => self.keep(landmarks),
            PoseMethod::Uncertainty => {
                let (head1, spread1) = (first(landmarks), first(spreads));
                (0..head1.len().min(spread1.len()))
                    .filter(|&i| head1[i].iter().chain(&spread1[i]).all(|v| v.is_finite()))
                    .collect()
            }
        }
    }

    /// The pose `method` finds from the head-1 landmarks `kept`.
    pub fn pose_from(
        &self,
        method: PoseMethod,
        landmarks: &[Vec<[f64; 2]>],
        spreads: &[Vec<[f64; 3]>],
        kept: &[usize],
        camera: &Intrinsics,
    ) -> std::result::Result<PnpSolution, PnpError> {
        match method {
            PoseMethod::Spec => self.pnp(first(landmarks), kept, camera),
            PoseMethod::Uncertainty => self.weighted_pnp(landmarks, first(spreads), kept, camera),
        }
    }

    /// RANSAC PnP on the head-1 landmarks `indices` (the spec's pose where
    /// RANSAC finds no consensus or only one behind the camera), then LM on
    /// all of them weighted by their `spreads` (`refine_pnp_weighted`, with
    /// RANSAC's threshold for the inliers). Without a usable spread for every
    /// landmark the start is returned, unweighted.
    fn weighted_pnp(
        &self,
        landmarks: &[Vec<[f64; 2]>],
        spreads: &[[f64; 3]],
        indices: &[usize],
        camera: &Intrinsics,
    ) -> std::result::Result<PnpSolution, PnpError> {
        let pixels = first(landmarks);
        let start = match self.pnp(pixels, indices, camera) {
            Err(e @ (PnpError::NoConsensus | PnpError::BehindCamera)) => self
                .pnp(pixels, &self.keep(landmarks), camera)
                .map_err(|_| e),
            result => result,
        }?;
        let covariances: Option<Vec<[f64; 3]>> =
            indices.iter().map(|&i| spreads.get(i).copied()).collect();
        let Some(weighting) = covariances
            .and_then(|c| Weighting::from_covariances(&c, SPREAD_FLOOR_PX2, HUBER_SIGMAS))
        else {
            return Ok(start);
        };
        let (object, image) = self.correspondences(pixels, indices)?;
        let threshold = self.ransac.reprojection_threshold_px;
        let solution =
            refine_pnp_weighted(&object, &image, &weighting, camera, &start.pose, threshold)?;
        Ok(by_landmark(solution, indices))
    }

    /// The model points and pixels of the landmarks `indices`.
    fn correspondences(
        &self,
        pixels: &[[f64; 2]],
        indices: &[usize],
    ) -> std::result::Result<Matched, PnpError> {
        let model = &self.object.landmarks_3d;
        if let Some(&bad) = indices
            .iter()
            .find(|&&i| i >= model.len() || i >= pixels.len())
        {
            return Err(PnpError::LengthMismatch {
                object: model.len(),
                image: pixels.len().max(bad + 1),
            });
        }
        Ok((
            indices.iter().map(|&i| model[i].into()).collect(),
            indices.iter().map(|&i| pixels[i].into()).collect(),
        ))
    }

    /// RANSAC PnP on the landmarks `indices` of `pixels` (one head's
    /// predictions); inliers come back as landmark indices. A pose with
    /// t_z <= 0 is a failure, never negated.
    pub fn pnp(
        &self,
        pixels: &[[f64; 2]],
        indices: &[usize],
        camera: &Intrinsics,
    ) -> std::result::Result<PnpSolution, PnpError> {
        let (object, image) = self.correspondences(pixels, indices)?;
        let solution = solve_pnp(&object, &image, camera, &self.ransac)?;
        if !(solution.pose.translation.z > 0.0 && solution.pose.is_finite()) {
            return Err(PnpError::BehindCamera);
        }
        Ok(by_landmark(solution, indices))
    }

    /// Filtering and PnP on one detection; `network_ms` is recorded as given.
    pub fn solve(
        &self,
        detection: Option<&Detection>,
        camera: &Intrinsics,
        network_ms: f64,
    ) -> PoseEstimate {
        let mut estimate = PoseEstimate {
            status: Status::NoDetection,
            detection: None,
            landmarks: Vec::new(),
            spreads: Vec::new(),
            method: self.method,
            kept: Vec::new(),
            pose: None,
            failure: None,
            timings_ms: Timings {
                network: network_ms,
                ..Timings::default()
            },
        };
        let Some(detection) = detection else {
            estimate.timings_ms.total = network_ms;
            return estimate;
        };
        estimate.detection = Some(BoxScore {
            bbox: detection.bbox,
            score: detection.score,
        });
        estimate.landmarks = detection.landmarks.clone();
        estimate.spreads = detection.spreads.clone();
        let (landmarks, spreads) = (&detection.landmarks, &detection.spreads);
        let started = Instant::now();
        estimate.kept = self.landmarks_used(self.method, landmarks, spreads);
        let filtered = Instant::now();
        match self.pose_from(self.method, landmarks, spreads, &estimate.kept, camera) {
            Ok(solution) => {
                let (rotation, translation) = solution.pose.to_bop();
                estimate.status = Status::Ok;
                estimate.pose = Some(EstimatedPose {
                    rotation,
                    translation,
                    inlier_count: solution.inliers.len(),
                    inliers: solution.inliers,
                    reprojection_rmse_px: solution.rmse_px,
                });
            }
            Err(e) => {
                estimate.status = Status::NoValidPose;
                estimate.failure = Some(e.to_string());
            }
        }
        let ms = |from: Instant, to: Instant| (to - from).as_secs_f64() * 1e3;
        let done = Instant::now();
        estimate.timings_ms.filter = ms(started, filtered);
        estimate.timings_ms.pnp = ms(filtered, done);
        estimate.timings_ms.total = network_ms + ms(started, done);
        estimate
    }
}

/// Model points and their pixels, in the order of the landmark indices.
type Matched = (Vec<Vector3<f64>>, Vec<Vector2<f64>>);

/// `solution` of the correspondences of landmarks `indices`, its inliers
/// renamed from correspondence to landmark indices.
fn by_landmark(mut solution: PnpSolution, indices: &[usize]) -> PnpSolution {
    solution.inliers = solution.inliers.iter().map(|&k| indices[k]).collect();
    solution
}

/// Head 1's entries, if any.
fn first<T>(heads: &[Vec<T>]) -> &[T] {
    heads.first().map_or(&[], |h| h)
}

fn vectors(points: &[[f64; 2]]) -> Vec<Vector2<f64>> {
    points.iter().map(|&p| p.into()).collect()
}

/// A trained model and its object: images in, poses out.
pub struct Estimator {
    pub model: Rope,
    pub solver: PoseSolver,
}

impl Estimator {
    /// Loads a weights file written by `rope-gpu train` (the config and the
    /// object travel in its metadata).
    pub fn load(gpu: &Gpu, weights: &Path) -> Result<Self> {
        let (model, metadata) = Rope::load(gpu, weights)?;
        let object = ObjectModel::from_metadata(&metadata, weights)?;
        let predicted = model.config.keypoints.landmarks;
        if object.landmarks_3d.len() != predicted {
            return Err(Error::File {
                path: weights.into(),
                msg: format!(
                    "the network predicts {predicted} landmarks but the object has {}",
                    object.landmarks_3d.len()
                ),
            });
        }
        Ok(Self {
            model,
            solver: PoseSolver::new(object),
        })
    }

    pub fn object(&self) -> &ObjectModel {
        &self.solver.object
    }

    /// One estimate per image; `cameras[i]` is image i's camera. The network
    /// runs on chunks of up to [`CHUNK`] images.
    pub fn estimate(
        &self,
        images: &[&RgbImage],
        cameras: &[Intrinsics],
    ) -> Result<Vec<PoseEstimate>> {
        if images.len() != cameras.len() {
            return Err(Error::Shape {
                op: "estimate",
                msg: format!("{} images but {} cameras", images.len(), cameras.len()),
            });
        }
        let mut estimates = Vec::with_capacity(images.len());
        for (chunk, chunk_cameras) in images.chunks(CHUNK).zip(cameras.chunks(CHUNK)) {
            let started = Instant::now();
            let detections = self.model.detect(chunk)?;
            let network_ms = started.elapsed().as_secs_f64() * 1e3 / chunk.len() as f64;
            estimates.extend(
                detections
                    .iter()
                    .zip(chunk_cameras)
                    .map(|(d, camera)| self.solver.solve(d.as_ref(), camera, network_ms)),
            );
        }
        Ok(estimates)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eleven landmarks spread through a 120 mm box (not coplanar).
    fn object() -> ObjectModel {
        let landmarks_3d = (0..11)
            .map(|i| {
                let t = i as f64;
                [
                    60.0 * (1.7 * t).sin(),
                    55.0 * (2.3 * t + 0.4).cos(),
                    50.0 * (0.9 * t + 1.1).sin(),
                ]
            })
            .collect();
        ObjectModel {
            obj_id: 1,
            landmarks_3d,
            diameter: 200.0,
            symmetric: false,
        }
    }

    fn truth() -> Pose {
        Pose::from_rotation_vector(
            &Vector3::new(0.4, -0.9, 2.1),
            Vector3::new(-40.0, 25.0, 750.0),
        )
    }

    fn projected(object: &ObjectModel, camera: &Intrinsics) -> Vec<[f64; 2]> {
        object
            .landmarks_3d
            .iter()
            .map(|&p| camera.project(&truth(), &p.into()).unwrap().into())
            .collect()
    }

    /// Landmarks whose maps spread 2 px (sd) each way.
    fn detection(heads: Vec<Vec<[f64; 2]>>) -> Detection {
        Detection {
            bbox: [100.0, 100.0, 300.0, 300.0],
            score: 0.9,
            spreads: heads
                .iter()
                .map(|h| vec![[4.0, 0.5, 4.0]; h.len()])
                .collect(),
            landmarks: heads,
        }
    }

    /// Head 2 for `head1`: it agrees on 0, 3, 5 (< 1 px) and is off by 2 px or
    /// more elsewhere; landmark 8 is the closest of the rest, so the spec's
    /// filter keeps 0, 3, 5, 8.
    fn disagreeing(head1: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let offsets = [0.2, 4.0, 5.0, 0.5, 6.0, 0.9, 7.0, 8.0, 2.0, 9.0, 3.0];
        head1
            .iter()
            .zip(offsets)
            .map(|(p, d)| [p[0] + d, p[1]])
            .collect()
    }

    fn assert_exact(estimate: &PoseEstimate) {
        assert_eq!(estimate.status, Status::Ok, "{:?}", estimate.failure);
        let pose = estimate.pose().unwrap();
        let (dr, dt) = (
            pose.rotation_error_deg(&truth()),
            pose.translation_error(&truth()),
        );
        assert!(dr < 1e-6 && dt < 1e-6, "{dr} deg, {dt} mm");
    }

    #[test]
    fn perfect_landmarks_give_the_pose() {
        let solver = PoseSolver::new(object());
        let camera = Intrinsics::linemod();
        let p = projected(&solver.object, &camera);
        let estimate = solver.solve(Some(&detection(vec![p.clone(), p])), &camera, 2.0);
        assert_exact(&estimate);
        assert_eq!(estimate.kept, (0..11).collect::<Vec<_>>());
        assert_eq!(estimate.pose.as_ref().unwrap().inlier_count, 11);
        assert_eq!(estimate.timings_ms.network, 2.0);
        assert!(estimate.timings_ms.total >= 2.0);
    }

    #[test]
    fn disagreeing_landmarks_are_dropped_down_to_the_p3p_path() {
        let solver = PoseSolver::new(object());
        let camera = Intrinsics::linemod();
        let head1 = projected(&solver.object, &camera);
        let head2 = disagreeing(&head1);
        let estimate = solver.solve(Some(&detection(vec![head1, head2])), &camera, 0.0);
        assert_eq!(estimate.kept, vec![0, 3, 5, 8]);
        assert_exact(&estimate);
    }

    #[test]
    fn one_head_uses_every_landmark() {
        let solver = PoseSolver::new(object());
        let camera = Intrinsics::new(600.0, 610.0, 320.0, 240.0);
        let p = projected(&solver.object, &camera);
        let estimate = solver.solve(Some(&detection(vec![p])), &camera, 0.0);
        assert_eq!(estimate.kept.len(), 11);
        assert_exact(&estimate);
    }

    #[test]
    fn too_few_landmarks_is_no_valid_pose() {
        let solver = PoseSolver::new(object());
        let camera = Intrinsics::linemod();
        let mut p = projected(&solver.object, &camera);
        // Non-finite predictions are never kept: three usable landmarks remain.
        for q in &mut p[3..] {
            *q = [f64::NAN, f64::NAN];
        }
        let estimate = solver.solve(Some(&detection(vec![p.clone(), p])), &camera, 0.0);
        assert_eq!(estimate.status, Status::NoValidPose);
        assert_eq!(estimate.kept, vec![0, 1, 2]);
        assert!(estimate.pose.is_none());
        assert!(estimate.failure.as_ref().unwrap().contains("at least 4"));

        let short = projected(&solver.object, &camera)[..3].to_vec();
        let estimate = solver.solve(Some(&detection(vec![short])), &camera, 0.0);
        assert_eq!(estimate.status, Status::NoValidPose);
    }

    #[test]
    fn uncertainty_uses_every_finite_landmark_and_reports_its_method() {
        let mut solver = PoseSolver::new(object());
        solver.method = PoseMethod::Uncertainty;
        let camera = Intrinsics::linemod();
        let p = projected(&solver.object, &camera);
        let mut detection = detection(vec![p.clone(), p]);
        let estimate = solver.solve(Some(&detection), &camera, 0.0);
        assert_exact(&estimate);
        assert_eq!(estimate.kept, (0..11).collect::<Vec<_>>());
        assert_eq!(estimate.pose.as_ref().unwrap().inlier_count, 11);
        assert_eq!(estimate.spreads, detection.spreads);
        let json = serde_json::to_value(&estimate).unwrap();
        assert_eq!(json["method"], "uncertainty");
        // a landmark with no usable spread is left out, not trusted blindly
        detection.spreads[0][4] = [f64::NAN; 3];
        let estimate = solver.solve(Some(&detection), &camera, 0.0);
        assert_exact(&estimate);
        assert!(!estimate.kept.contains(&4) && estimate.kept.len() == 10);
    }

    #[test]
    fn uncertainty_trusts_landmarks_as_far_as_their_spread_says() {
        let mut solver = PoseSolver::new(object());
        let camera = Intrinsics::linemod();
        // Four landmarks 7.6 px off the same way with maps that spread 12 px,
        // the rest 1 px off with maps of 2 px: all within RANSAC's 8 px, so only the
        // weighting can tell them apart. Heads 1 and 2 agree nowhere within
        // 1 px, so the spec's filter keeps 4 landmarks, broad ones among them.
        let mut head1 = projected(&solver.object, &camera);
        let mut spreads = vec![[4.0, 0.0, 4.0]; 11];
        for (i, p) in head1.iter_mut().enumerate() {
            let angle = 2.1 * i as f64;
            *p = if i % 3 == 0 {
                spreads[i] = [144.0, 0.0, 144.0];
                [p[0] + 7.0, p[1] + 3.0]
            } else {
                [p[0] + angle.cos(), p[1] + angle.sin()]
            };
        }
        let head2: Vec<[f64; 2]> = head1.iter().map(|p| [p[0] + 1.5, p[1]]).collect();
        let detection = Detection {
            spreads: vec![spreads.clone(), spreads],
            ..detection(vec![head1.clone(), head2])
        };
        let error = |solver: &PoseSolver| {
            let pose = solver.solve(Some(&detection), &camera, 0.0).pose().unwrap();
            pose.translation_error(&truth())
        };
        let spec = error(&solver);
        let all: Vec<usize> = (0..11).collect();
        let unweighted = solver.pnp(&head1, &all, &camera).unwrap();
        assert_eq!(
            unweighted.inliers, all,
            "every landmark within RANSAC's threshold"
        );
        let unweighted = unweighted.pose.translation_error(&truth());
        solver.method = PoseMethod::Uncertainty;
        let weighted = error(&solver);
        assert!(
            weighted < spec / 2.0 && weighted < unweighted / 2.0,
            "weighted {weighted} mm, spec {spec} mm, unweighted {unweighted} mm"
        );
    }

    #[test]
    fn uncertainty_starts_from_the_spec_pose_where_ransac_finds_none() {
        let mut solver = PoseSolver::new(object());
        let camera = Intrinsics::linemod();
        // Landmarks scattered with no pose behind them: no 5-point sample
        // explains itself within 8 px, while the spec's 4 kept landmarks
        // still give P3P's pose.
        let head1: Vec<[f64; 2]> = (0..11)
            .map(|i| {
                let t = i as f64;
                [
                    320.0 + 90.0 * (7.3 * t).sin(),
                    240.0 + 80.0 * (5.1 * t).cos(),
                ]
            })
            .collect();
        let detection = detection(vec![head1.clone(), disagreeing(&head1)]);
        let all: Vec<usize> = (0..11).collect();
        assert_eq!(
            solver.pnp(&head1, &all, &camera).unwrap_err(),
            PnpError::NoConsensus
        );
        let spec = solver.solve(Some(&detection), &camera, 0.0);
        assert_eq!(spec.status, Status::Ok, "{:?}", spec.failure);
        solver.method = PoseMethod::Uncertainty;
        let weighted = solver.solve(Some(&detection), &camera, 0.0);
        assert_eq!(weighted.status, Status::Ok, "{:?}", weighted.failure);
        // A length error is not a missing consensus: no fallback past it.
        let mut short = solver.clone();
        short.object.landmarks_3d.truncate(10);
        let weighted = short.solve(Some(&detection), &camera, 0.0);
        assert_eq!(weighted.status, Status::NoValidPose);
        assert!(weighted.failure.unwrap().contains("10 model points"));
    }

    #[test]
    fn no_detection_is_reported_as_such() {
        let solver = PoseSolver::new(object());
        let estimate = solver.solve(None, &Intrinsics::linemod(), 5.0);
        assert_eq!(estimate.status, Status::NoDetection);
        assert!(estimate.detection.is_none() && estimate.landmarks.is_empty());
        let json = serde_json::to_value(&estimate).unwrap();
        assert_eq!(json["status"], "no_detection");
        assert_eq!(json["timings_ms"]["total"], 5.0);
    }

    #[test]
    fn a_landmark_index_beyond_the_object_is_refused() {
        let solver = PoseSolver::new(object());
        let p = vec![[0.0, 0.0]; 12];
        let err = solver
            .pnp(&p, &[0, 1, 2, 11], &Intrinsics::linemod())
            .unwrap_err();
        assert!(matches!(err, PnpError::LengthMismatch { .. }));
    }
}
