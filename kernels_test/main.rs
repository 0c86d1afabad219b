//! The kernel correctness suite: every kernel against a plain f64 CPU reference
//! on random inputs of several shapes (odd sizes, non-square, batch > 1), outputs
//! poisoned first; every backward against finite differences and the reference
//! backward; PyTorch goldens for the semantics ROPE inherits.

mod autograd;
mod batch_norm;
mod bicubic;
mod channels;
mod common;
mod conv;
mod det_loss;
mod elementwise;
mod golden;
mod jsd;
mod matmul;
mod optim;
mod resize;
mod roi_align;
mod runtime;
mod soft_argmax;
mod softmax;
