//! Pretrained backbone weights: ImageNet HRNet (HRNet-Image-Classification's
//! `cls_hrnet.py`) converted to safetensors by `tools/convert_hrnet_imagenet.py`.
//! Our backbone keeps HRNet's state-dict names, so the mapping is the prefix
//! the whole model gives them: `conv1.weight` is `backbone.conv1.weight`.
//! Files with HRNet's bare names load too, less its classification head.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use crate::error::{Error, Result};
use crate::model::hrnet::{Hrnet, HrnetConfig};
use crate::model::Rope;
use crate::nn::{self, join, Entry, Module};

/// What `load_backbone` did.
#[derive(Clone, Debug)]
pub struct LoadReport {
    /// Backbone tensors written: parameters and batch-norm running statistics.
    pub loaded: usize,
    /// Tensors of cls_hrnet's classification head in the file, not used.
    pub skipped: usize,
}

/// The name of the backbone in the whole model.
const BACKBONE: &str = "backbone";

/// Top-level modules of cls_hrnet's classification head.
const HEAD: [&str; 4] = [
    "incre_modules",
    "downsamp_modules",
    "final_layer",
    "classifier",
];

/// The backbone under its names in the whole model, so that errors name a
/// tensor as the converted file does.
struct Prefixed<'a>(&'a Hrnet);

impl Module for Prefixed<'_> {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        self.0.visit(&join(prefix, BACKBONE), f);
    }
}

/// Whether HRNet's `name` belongs to cls_hrnet's classification head: its own
/// modules, or the last module's fusions into the lower resolutions, which
/// only the head reads (pose HRNet, ROPE's backbone, fuses only into the
/// highest resolution there).
fn is_head(name: &str, config: &HrnetConfig) -> bool {
    let top = name.split('.').next().unwrap_or_default();
    let last_fusions = config.stages.last().map(|stage| {
        format!(
            "stage{}.{}.fuse_layers.",
            config.stages.len() + 1,
            stage.modules - 1
        )
    });
    HEAD.contains(&top)
        || last_fusions.is_some_and(|at| {
            name.strip_prefix(&at)
                .is_some_and(|row| !row.starts_with("0."))
        })
}

/// Writes every backbone tensor of `model` (parameters and running
/// statistics) from the safetensors file at `path`. Names are ours
/// (`backbone.conv1.weight`) or HRNet's (`conv1.weight`); every backbone
/// tensor must be there with its exact shape, and nothing else may be but
/// the classification head, which is skipped. On any error the model is left
/// as it was.
pub fn load_backbone(model: &Rope, path: &Path) -> Result<LoadReport> {
    let backbone = Prefixed(&model.backbone);
    let mut ours = HashSet::new();
    backbone.visit("", &mut |name, _| {
        ours.insert(name);
    });
    let mut state = nn::load(path)?;
    let prefix = format!("{BACKBONE}.");
    let mut tensors = BTreeMap::new();
    let mut skipped = 0;
    for (name, tensor) in std::mem::take(&mut state.tensors) {
        let bare = name.strip_prefix(&prefix).unwrap_or(&name);
        if is_head(bare, &model.backbone.config) {
            skipped += 1;
            continue;
        }
        // Anything else keeps the file's name, which an error then shows.
        let prefixed = format!("{prefix}{name}");
        let key = if ours.contains(&prefixed) {
            prefixed
        } else {
            name
        };
        if tensors.contains_key(&key) {
            return Err(Error::File {
                path: path.into(),
                msg: format!("has {key} twice, with and without the '{prefix}' prefix"),
            });
        }
        tensors.insert(key, tensor);
    }
    state.tensors = tensors;
    state.apply(&backbone)?;
    Ok(LoadReport {
        loaded: state.tensors.len(),
        skipped,
    })
}
