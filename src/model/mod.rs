//! The ROPE network. So far: the HRNet backbone, and the CPU detection logic between the
//! heads (`sampling`: matching and balanced sampling; `proposals`: RPN proposals, box-head
//! detections, training targets).

mod blocks;
pub mod hrnet;
pub mod proposals;
pub mod sampling;

pub use hrnet::{Hrnet, HrnetConfig, StageConfig};
