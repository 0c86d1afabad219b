//! A small reverse-mode autograd over the engine's ops.
//!
//! Each differentiable op is a struct implementing [`Backward`] with the state
//! its derivative needs; [`Var::backward`] walks the graph in reverse
//! topological order, sums gradients of values used more than once, frees
//! intermediate gradients once consumed and keeps those of parameters.

mod backward;
mod conv;
mod det_loss;
mod elementwise;
mod jsd;
mod linear;
mod norm;
mod optim;
mod reduce;
mod resize;
mod roi_align;
mod shape;
mod soft_argmax;
mod softmax;
mod var;

pub use norm::BatchNormState;
pub use optim::{sgd_step, Adam};
pub use var::{grad_enabled, no_grad, Backward, Var};
