//! The kernel correctness suite: every kernel against a plain f64 CPU reference
//! on random inputs of several shapes (odd sizes, non-square, batch > 1), outputs
//! poisoned first; every backward against finite differences and the reference
//! backward; PyTorch goldens for the semantics ROPE inherits.

mod common;
mod conv;
mod elementwise;
mod matmul;
mod batch_norm;
mod channels;
mod resize;
mod autograd;
mod runtime;
mod golden;
