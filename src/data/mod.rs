//! Data: BOP datasets, meshes, built-in objects, landmarks, augmentation,
//! training crops, OBA and heatmap targets (ROPE-SPEC sections 1, 2, 4, 5). Everything here
//! runs on the CPU; the synthetic renderer lives beside it on the GPU runtime.

pub mod augment;
pub mod bop;
pub mod builtin;
pub mod camera;
pub mod crop;
pub mod error;
pub mod files;
pub mod landmarks;
pub mod loader;
pub mod mesh;
pub mod oba;
pub mod render;
pub mod sample;
pub mod synth;
pub mod targets;

#[cfg(test)]
mod tests;

pub use error::{DataError, Result};
pub use sample::Sample;
