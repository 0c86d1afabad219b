//! Checkpoints: the model's tensors, Adam's moments (`optimizer.<name>.exp_avg`,
//! `.exp_avg_sq`) and, in the metadata, the config, the step and Adam's
//! update counts; written atomically by `nn::save`.

use std::collections::BTreeMap;
use std::path::Path;

use crate::autograd::Adam;
use crate::error::{Error, Result};
use crate::gpu::Gpu;
use crate::model::rope::CONFIG_KEY;
use crate::model::{Rope, RopeConfig};
use crate::nn::{self, join, Entry, Module};
use crate::tensor::Tensor;

/// The checkpoint file in a run's output folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";

const STEP_KEY: &str = "step";
const ADAM_STEPS_KEY: &str = "adam_steps";

/// A model with its optimiser state, visited as one module.
struct Checkpoint<'a> {
    model: &'a Rope,
    moments: Vec<(String, &'a Tensor, &'a Tensor)>,
}

impl<'a> Checkpoint<'a> {
    fn new(model: &'a Rope, adam: &'a Adam) -> Self {
        let names = model.parameters().into_iter().map(|(n, _)| n);
        let moments = names
            .zip(adam.state())
            .map(|(name, (m, v, _))| (name, m, v))
            .collect();
        Checkpoint { model, moments }
    }
}

impl Module for Checkpoint<'_> {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        self.model.visit(prefix, f);
        for (name, m, v) in &self.moments {
            let at = join(prefix, &format!("optimizer.{name}"));
            f(join(&at, "exp_avg"), Entry::Buffer(m));
            f(join(&at, "exp_avg_sq"), Entry::Buffer(v));
        }
    }
}

/// Writes the state after `step` steps (with `metadata` added).
pub fn save_checkpoint(
    path: &Path,
    model: &Rope,
    adam: &Adam,
    step: usize,
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let mut metadata = metadata.clone();
    metadata.insert(CONFIG_KEY.into(), model.config.to_json());
    metadata.insert(STEP_KEY.into(), step.to_string());
    let steps: Vec<u32> = adam.state().iter().map(|s| s.2).collect();
    metadata.insert(
        ADAM_STEPS_KEY.into(),
        serde_json::to_string(&steps).expect("numbers serialise"),
    );
    nn::save(path, &Checkpoint::new(model, adam), &metadata)
}

/// The model and Adam state of a checkpoint, the step it was taken after, and its metadata.
pub fn load_checkpoint(
    gpu: &Gpu,
    path: &Path,
    adam: &mut Adam,
) -> Result<(Rope, usize, BTreeMap<String, String>)> {
    let state = nn::load(path)?;
    let bad = |msg: String| Error::File {
        path: path.into(),
        msg,
    };
    let get = |key: &str| {
        state
            .metadata
            .get(key)
            .ok_or_else(|| bad(format!("not a checkpoint: no '{key}' in the metadata")))
    };
    let config = RopeConfig::from_json(get(CONFIG_KEY)?).map_err(bad)?;
    let step: usize = get(STEP_KEY)?
        .parse()
        .map_err(|e| bad(format!("bad step: {e}")))?;
    let steps: Vec<u32> = serde_json::from_str(get(ADAM_STEPS_KEY)?)
        .map_err(|e| bad(format!("bad Adam step counts: {e}")))?;
    let model = Rope::new(gpu, &config, 0)?;
    let params: Vec<_> = model.parameters().into_iter().map(|(_, v)| v).collect();
    adam.init_state(&params)?;
    state.apply(&Checkpoint::new(&model, adam))?;
    adam.set_steps(&steps)?;
    Ok((model, step, state.metadata))
}

/// Writes the model of a checkpoint as a weights file (the optimiser state
/// left out, the metadata kept and the step recorded); returns the step.
pub fn export_weights(gpu: &Gpu, checkpoint: &Path, out: &Path) -> Result<usize> {
    let (model, step, mut metadata) =
        load_checkpoint(gpu, checkpoint, &mut Adam::new(Default::default()))?;
    metadata.remove(ADAM_STEPS_KEY);
    metadata.insert("steps".into(), step.to_string());
    model.save(out, &metadata)?;
    Ok(step)
}
