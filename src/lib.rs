#![doc = include_str!("../README.md")]

pub mod autograd;
pub mod data;
pub mod error;
pub mod eval;
pub mod geometry;
pub mod gpu;
pub mod infer;
pub mod model;
pub mod nn;
pub mod ops;
pub mod shaders;
pub mod tensor;
pub mod train;

pub use error::{Error, Result};
pub use gpu::Gpu;
pub use tensor::{DType, Tensor};
