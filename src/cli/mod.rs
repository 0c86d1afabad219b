//! The subcommands of the `rope-gpu` binary, one file each.

pub mod demo;
pub mod eval;
pub mod infer;
mod overlay;
pub mod synth;
pub mod train;
