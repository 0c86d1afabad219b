//! The ROPE network: configs, the HRNet backbone, the detector's heads, the
//! CPU detection logic between them (`sampling`: matching and balanced
//! sampling; `proposals`: RPN proposals, box-head detections, training
//! targets), the training losses, inference, and pretrained backbone weights.

mod blocks;
pub mod config;
mod heads;
pub mod hrnet;
pub mod input;
mod losses;
pub mod object;
mod predict;
pub mod pretrained;
pub mod proposals;
pub mod rope;
mod rpn;
pub mod sampling;

pub use config::{RopeConfig, Variant};
pub use hrnet::{Hrnet, HrnetConfig, StageConfig};
pub use losses::{ImageTargets, Losses};
pub use object::ObjectModel;
pub use predict::Detection;
pub use rope::Rope;
