//! Per-object evaluation: pose errors of each image, summarised like the paper's Table 1.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::atomic::write_atomically;
use super::auc::{accuracy, auc};
use super::landmark_errors::LandmarkErrors;
use super::metrics::{add, add_s, projection_error_2d, ModelPoints};
use super::models_info::ModelInfo;
use crate::geometry::{Intrinsics, Pose};

/// Thresholds of the reported metrics (ROPE-SPEC section 7).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalConfig {
    /// ADD(-S) is correct below this fraction of the model diameter.
    pub add_diameter_fraction: f64,
    /// AUC thresholds run from 0 to this, mm.
    pub auc_max_mm: f64,
    /// Number of AUC thresholds, ends included.
    pub auc_steps: usize,
    /// 2D projection error is correct below this, pixels.
    pub projection_px: f64,
    /// "5 cm 5 deg": rotation error below this, degrees...
    pub rotation_deg: f64,
    /// ...and translation error below this, mm.
    pub translation_mm: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            add_diameter_fraction: 0.1,
            auc_max_mm: 100.0,
            auc_steps: 51,
            projection_px: 5.0,
            rotation_deg: 5.0,
            translation_mm: 50.0,
        }
    }
}

/// An object as the evaluation sees it.
#[derive(Clone, Debug)]
pub struct EvalObject {
    /// BOP object id.
    pub obj_id: u32,
    /// Name for the table.
    pub name: String,
    /// Model points (the vertices of `models/obj_ID.ply`), mm.
    pub model: ModelPoints,
    /// Model diameter, mm.
    pub diameter: f64,
    /// Whether ADD(-S) uses ADD-S for this object.
    pub symmetric: bool,
}

impl EvalObject {
    /// An object whose diameter and symmetry come from its `models_info.json` entry.
    pub fn from_models_info(obj_id: u32, name: &str, model: ModelPoints, info: &ModelInfo) -> Self {
        Self {
            obj_id,
            name: name.to_string(),
            model,
            diameter: info.diameter,
            symmetric: info.is_symmetric(),
        }
    }

    /// All errors of one estimate against the truth; `None` (no detection) counts as failure.
    pub fn evaluate(
        &self,
        camera: &Intrinsics,
        estimate: Option<&Pose>,
        truth: &Pose,
    ) -> PoseErrors {
        let Some(estimate) = estimate.filter(|p| p.is_finite()) else {
            return PoseErrors::missed();
        };
        PoseErrors {
            add_mm: add(&self.model, estimate, truth),
            add_s_mm: add_s(&self.model, estimate, truth),
            projection_px: projection_error_2d(&self.model, camera, estimate, truth),
            rotation_deg: estimate.rotation_error_deg(truth),
            translation_mm: estimate.translation_error(truth),
        }
    }
}

/// The errors of one estimate; all infinite when there was none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseErrors {
    /// ADD, mm.
    pub add_mm: f64,
    /// ADD-S, mm.
    pub add_s_mm: f64,
    /// Mean 2D projection error, pixels.
    pub projection_px: f64,
    /// Rotation error, degrees.
    pub rotation_deg: f64,
    /// Translation error, mm.
    pub translation_mm: f64,
}

impl PoseErrors {
    /// The errors of a missed detection.
    pub fn missed() -> Self {
        Self {
            add_mm: f64::INFINITY,
            add_s_mm: f64::INFINITY,
            projection_px: f64::INFINITY,
            rotation_deg: f64::INFINITY,
            translation_mm: f64::INFINITY,
        }
    }

    /// ADD-S for a symmetric object, ADD otherwise.
    pub fn add_or_add_s(&self, symmetric: bool) -> f64 {
        if symmetric {
            self.add_s_mm
        } else {
            self.add_mm
        }
    }
}

/// Why a report could not be written.
#[derive(Debug, Error)]
pub enum ReportError {
    /// Writing the file failed.
    #[error("{path}: cannot write report: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The summary did not serialise.
    #[error("{path}: cannot encode report as JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
}

/// Collects the errors of every evaluated image, per object.
#[derive(Clone, Debug, Default)]
pub struct Report {
    config: EvalConfig,
    objects: BTreeMap<u32, ObjectRecords>,
}

#[derive(Clone, Debug)]
struct ObjectRecords {
    name: String,
    diameter: f64,
    symmetric: bool,
    poses: Vec<PoseErrors>,
    residuals: Vec<f64>,
    incoherences: Vec<f64>,
}

impl Report {
    /// An empty report with the given thresholds.
    pub fn new(config: EvalConfig) -> Self {
        Self {
            config,
            objects: BTreeMap::new(),
        }
    }

    /// Adds one image's pose errors for `object`.
    pub fn record(&mut self, object: &EvalObject, errors: PoseErrors) {
        self.entry(object).poses.push(errors);
    }

    /// Adds one image's landmark statistics for `object`.
    pub fn record_landmarks(&mut self, object: &EvalObject, landmarks: &LandmarkErrors) {
        let entry = self.entry(object);
        entry.residuals.extend(&landmarks.residuals);
        entry.incoherences.extend(&landmarks.incoherences);
    }

    fn entry(&mut self, object: &EvalObject) -> &mut ObjectRecords {
        self.objects
            .entry(object.obj_id)
            .or_insert_with(|| ObjectRecords {
                name: object.name.clone(),
                diameter: object.diameter,
                symmetric: object.symmetric,
                poses: Vec::new(),
                residuals: Vec::new(),
                incoherences: Vec::new(),
            })
    }

    /// Percentages per object and their mean over objects (as the paper averages).
    pub fn summary(&self) -> ReportSummary {
        let objects: Vec<ObjectSummary> = self
            .objects
            .iter()
            .map(|(&obj_id, records)| self.summarise(obj_id, records))
            .collect();
        let average = Scores::mean(objects.iter().map(|o| &o.scores));
        ReportSummary {
            config: self.config,
            objects,
            average,
        }
    }

    fn summarise(&self, obj_id: u32, r: &ObjectRecords) -> ObjectSummary {
        let c = &self.config;
        let percent = |hit: &dyn Fn(&PoseErrors) -> bool| {
            100.0 * r.poses.iter().filter(|e| hit(e)).count() as f64 / r.poses.len().max(1) as f64
        };
        let add_threshold = c.add_diameter_fraction * r.diameter;
        let add_or_add_s: Vec<f64> = r
            .poses
            .iter()
            .map(|e| e.add_or_add_s(r.symmetric))
            .collect();
        let add_s_errors: Vec<f64> = r.poses.iter().map(|e| e.add_s_mm).collect();
        ObjectSummary {
            obj_id,
            name: r.name.clone(),
            symmetric: r.symmetric,
            images: r.poses.len(),
            detected: r.poses.iter().filter(|e| e.add_mm.is_finite()).count(),
            scores: Scores {
                add_or_add_s: 100.0 * accuracy(&add_or_add_s, add_threshold),
                add_s: 100.0 * accuracy(&add_s_errors, add_threshold),
                auc_add_or_add_s: auc(&add_or_add_s, c.auc_max_mm, c.auc_steps),
                auc_add_s: auc(&add_s_errors, c.auc_max_mm, c.auc_steps),
                projection_2d: percent(&|e| e.projection_px < c.projection_px),
                rotation_translation: percent(&|e| {
                    e.rotation_deg < c.rotation_deg && e.translation_mm < c.translation_mm
                }),
                mean_residual_px: mean(&r.residuals),
                mean_incoherence_px: mean(&r.incoherences),
            },
        }
    }

    /// Writes the summary as pretty JSON, atomically (temporary file, then rename).
    pub fn write_json(&self, path: &Path) -> Result<(), ReportError> {
        let json = serde_json::to_vec_pretty(&self.summary()).map_err(|e| ReportError::Json {
            path: path.to_path_buf(),
            source: e,
        })?;
        write_atomically(path, &json).map_err(|e| ReportError::Io {
            path: path.to_path_buf(),
            source: e,
        })
    }
}

/// The scores of one object (or their mean), percentages except the landmark statistics.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// ADD(-S) accuracy at the diameter fraction.
    pub add_or_add_s: f64,
    /// ADD-S accuracy at the diameter fraction.
    pub add_s: f64,
    /// AUC of ADD(-S) over 0..auc_max_mm.
    pub auc_add_or_add_s: f64,
    /// AUC of ADD-S over 0..auc_max_mm.
    pub auc_add_s: f64,
    /// 2D projection accuracy.
    pub projection_2d: f64,
    /// Share with both rotation and translation errors below the thresholds ("5 cm 5 deg").
    pub rotation_translation: f64,
    /// Mean landmark residual, pixels; `None` without landmark records.
    pub mean_residual_px: Option<f64>,
    /// Mean landmark incoherence, pixels; `None` without landmark records.
    pub mean_incoherence_px: Option<f64>,
}

impl Scores {
    fn mean<'a>(all: impl Iterator<Item = &'a Scores> + Clone) -> Option<Scores> {
        let n = all.clone().count();
        if n == 0 {
            return None;
        }
        let avg = |f: fn(&Scores) -> f64| all.clone().map(f).sum::<f64>() / n as f64;
        let avg_some =
            |f: fn(&Scores) -> Option<f64>| mean(&all.clone().filter_map(f).collect::<Vec<_>>());
        Some(Scores {
            add_or_add_s: avg(|s| s.add_or_add_s),
            add_s: avg(|s| s.add_s),
            auc_add_or_add_s: avg(|s| s.auc_add_or_add_s),
            auc_add_s: avg(|s| s.auc_add_s),
            projection_2d: avg(|s| s.projection_2d),
            rotation_translation: avg(|s| s.rotation_translation),
            mean_residual_px: avg_some(|s| s.mean_residual_px),
            mean_incoherence_px: avg_some(|s| s.mean_incoherence_px),
        })
    }
}

/// One object's row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectSummary {
    /// BOP object id.
    pub obj_id: u32,
    /// Object name.
    pub name: String,
    /// Whether ADD(-S) used ADD-S.
    pub symmetric: bool,
    /// Images evaluated.
    pub images: usize,
    /// Images with an estimate.
    pub detected: usize,
    /// The scores.
    pub scores: Scores,
}

/// Every object's row, the mean row, and the thresholds used; prints as a table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportSummary {
    /// Thresholds used.
    pub config: EvalConfig,
    /// One row per object, by id.
    pub objects: Vec<ObjectSummary>,
    /// Mean over objects; `None` for an empty report.
    pub average: Option<Scores>,
}

impl fmt::Display for ReportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<14} {:>6} {:>8} {:>8} {:>9} {:>9} {:>8} {:>8} {:>7} {:>7}",
            "object",
            "images",
            "ADD(-S)",
            "ADD-S",
            "AUC(-S)",
            "AUC ADD-S",
            "2D proj",
            "5cm 5deg",
            "r px",
            "c px"
        )?;
        let row = |f: &mut fmt::Formatter<'_>, name: &str, images: String, s: &Scores| {
            let px = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
            writeln!(
                f,
                "{:<14} {:>6} {:>8.2} {:>8.2} {:>9.2} {:>9.2} {:>8.2} {:>8.2} {:>7} {:>7}",
                name,
                images,
                s.add_or_add_s,
                s.add_s,
                s.auc_add_or_add_s,
                s.auc_add_s,
                s.projection_2d,
                s.rotation_translation,
                px(s.mean_residual_px),
                px(s.mean_incoherence_px)
            )
        };
        for o in &self.objects {
            let name = if o.symmetric {
                format!("{}*", o.name)
            } else {
                o.name.clone()
            };
            row(f, &name, o.images.to_string(), &o.scores)?;
        }
        if let Some(average) = &self.average {
            let images: usize = self.objects.iter().map(|o| o.images).sum();
            row(f, "average", images.to_string(), average)?;
        }
        if self.objects.iter().any(|o| o.symmetric) {
            writeln!(f, "* symmetric: ADD(-S) is ADD-S")?;
        }
        Ok(())
    }
}

fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};

    fn square_object(obj_id: u32, symmetric: bool) -> EvalObject {
        // Four corners of a 100 mm square in z = 0: a half turn about z maps it onto itself.
        let points = [(-50.0, -50.0), (50.0, -50.0), (50.0, 50.0), (-50.0, 50.0)]
            .map(|(x, y)| Vector3::new(x, y, 0.0))
            .to_vec();
        EvalObject {
            obj_id,
            name: format!("obj{obj_id}"),
            model: ModelPoints::new(points).unwrap(),
            diameter: 100.0 * 2f64.sqrt(),
            symmetric,
        }
    }

    fn truth() -> Pose {
        Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1000.0))
    }

    #[test]
    fn summary_of_hand_made_records() {
        let camera = Intrinsics::linemod();
        let mut report = Report::new(EvalConfig::default());
        let half_turn = Pose::new(
            Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI).into_inner(),
            truth().translation,
        );
        for symmetric in [false, true] {
            let object = square_object(if symmetric { 10 } else { 1 }, symmetric);
            // Exact, half turn, 5 mm off, missed.
            let shifted = Pose::new(Matrix3::identity(), Vector3::new(5.0, 0.0, 1000.0));
            for estimate in [Some(truth()), Some(half_turn), Some(shifted), None] {
                report.record(
                    &object,
                    object.evaluate(&camera, estimate.as_ref(), &truth()),
                );
            }
            let truth_px = vec![Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0)];
            let predicted = vec![Vector2::new(1.0, 0.0), Vector2::new(11.0, 0.0)];
            report.record_landmarks(&object, &LandmarkErrors::new(&predicted, &truth_px));
        }
        let summary = report.summary();
        let [plain, symmetric] = &summary.objects[..] else {
            panic!("two objects expected");
        };
        assert_eq!((plain.images, plain.detected), (4, 3));
        // Threshold 14.1 mm: exact and shifted pass ADD; the half turn also passes ADD-S.
        assert_eq!(plain.scores.add_or_add_s, 50.0);
        assert_eq!(plain.scores.add_s, 75.0);
        assert_eq!(symmetric.scores.add_or_add_s, 75.0);
        // 5 mm at 1 m is about 2.9 px: within 5 px; the half turn is 180 deg off.
        assert_eq!(plain.scores.projection_2d, 50.0);
        assert_eq!(plain.scores.rotation_translation, 50.0);
        assert_eq!(plain.scores.mean_residual_px, Some(1.0));
        assert_eq!(plain.scores.mean_incoherence_px, Some(0.0));
        let average = summary.average.unwrap();
        assert_eq!(average.add_or_add_s, 62.5);

        let table = summary.to_string();
        assert!(table.lines().next().unwrap().starts_with("object"));
        assert!(table.contains("obj10*"));
        assert!(table.contains("* symmetric: ADD(-S) is ADD-S"));
        assert!(table
            .lines()
            .any(|l| l.starts_with("average") && l.contains("62.50")));
    }

    #[test]
    fn json_is_written_atomically_and_reads_back() {
        let mut report = Report::new(EvalConfig::default());
        let object = square_object(1, false);
        report.record(&object, PoseErrors::missed());
        let dir = std::env::temp_dir().join(format!("rope-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("report.json");
        report.write_json(&path).unwrap();
        let back: ReportSummary =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(back, report.summary());
        assert_eq!(back.objects[0].scores.add_or_add_s, 0.0);
        assert!(
            !back.to_string().contains("symmetric"),
            "no symmetric object"
        );
        std::fs::remove_dir_all(&dir).unwrap();
        let err = report
            .write_json(Path::new("/nonexistent/dir/report.json"))
            .unwrap_err();
        assert!(err
            .to_string()
            .starts_with("/nonexistent/dir/report.json: cannot write report"));
    }

    #[test]
    fn empty_report_has_no_average() {
        let summary = Report::default().summary();
        assert!(summary.objects.is_empty() && summary.average.is_none());
        let table = summary.to_string();
        assert!(table.contains("object"));
        assert!(!table.contains("symmetric"), "a legend of no object");
    }
}
