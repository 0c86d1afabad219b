//! Evaluation (ROPE-SPEC section 7): ADD, ADD-S, ADD(-S), AUC, 2D projection error,
//! 5 cm 5 deg, landmark residual and incoherence, per-object reports, BOP results CSV.

mod atomic;
pub mod auc;
pub mod bop_csv;
pub mod landmark_errors;
pub mod metrics;
pub mod models_info;
pub mod report;

pub use auc::{accuracy, auc};
pub use bop_csv::{read_bop_csv, write_bop_csv, BopCsvError, BopResult, BOP_CSV_HEADER};
pub use landmark_errors::LandmarkErrors;
pub use metrics::{add, add_s, projection_error_2d, ModelPoints, ModelPointsError};
pub use models_info::{load_models_info, ModelInfo, ModelsInfoError};
pub use report::{EvalConfig, EvalObject, PoseErrors, Report, ReportSummary};
