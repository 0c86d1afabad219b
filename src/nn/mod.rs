//! Layers with named parameters (state-dict names like torch's), their
//! initialisations, and safetensors save / load.

mod init;
mod layers;
mod state;

pub use init::{Init, InitRng};
pub use layers::{BatchNorm2d, Conv2d, ConvTranspose2d, Linear};
pub use state::{load, save, StateDict};

use crate::autograd::Var;
use crate::tensor::Tensor;

/// One named tensor of a module: a trained parameter or a buffer (running statistics).
pub enum Entry<'a> {
    Param(&'a Var),
    Buffer(&'a Tensor),
}

impl Entry<'_> {
    pub fn tensor(&self) -> &Tensor {
        match self {
            Entry::Param(v) => v.value(),
            Entry::Buffer(t) => t,
        }
    }
}

/// Anything made of named tensors.
pub trait Module {
    /// Calls `f` with the full name (`prefix` + field name) of every tensor.
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>));

    /// The trainable parameters with their names.
    fn parameters(&self) -> Vec<(String, Var)> {
        let mut out = Vec::new();
        self.visit("", &mut |name, e| {
            if let Entry::Param(v) = e {
                out.push((name, v.clone()));
            }
        });
        out
    }
}

/// `prefix` joined to `name` with a dot, as state-dict names are.
pub fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}
