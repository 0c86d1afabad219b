//! The subcommands of the `rope-gpu` binary, one file each.

pub mod synth;
pub mod train;
