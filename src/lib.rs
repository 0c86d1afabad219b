//! rope-gpu: a GPU compute engine on wgpu with hand-written WGSL kernels and a
//! small autograd, and the ROPE object-pose estimator built on it.
//!
//! ```no_run
//! use rope_gpu::{ops, Gpu, Tensor};
//! # fn main() -> rope_gpu::Result<()> {
//! let gpu = Gpu::shared()?;
//! let x = Tensor::from_f32(&gpu, &[1.0, -2.0, 3.0, -4.0], &[1, 1, 2, 2])?;
//! let y = ops::elementwise::relu(&x)?;
//! assert_eq!(y.to_vec()?, vec![1.0, 0.0, 3.0, 0.0]);
//! # Ok(())
//! # }
//! ```

pub mod autograd;
pub mod data;
pub mod error;
pub mod eval;
pub mod geometry;
pub mod gpu;
pub mod ops;
pub mod shaders;
pub mod tensor;

pub use error::{Error, Result};
pub use gpu::Gpu;
pub use tensor::{DType, Tensor};
