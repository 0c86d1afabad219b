//! The ROPE network. So far: the HRNet backbone.

mod blocks;
pub mod hrnet;

pub use hrnet::{Hrnet, HrnetConfig, StageConfig};
