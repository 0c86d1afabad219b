//! Checkpoints: the model's tensors, Adam's moments (`optimizer.<name>.exp_avg`,
//! `.exp_avg_sq`) and, in the metadata, the config, the step and Adam's
//! update count of each parameter by name (older checkpoints list them in the
//! model's parameter order); written atomically by `nn::save`.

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

/// The copy of the checkpoint of `step` that `TrainOptions::keep_checkpoints`
/// asks for, beside [`CHECKPOINT_FILE`] (which the next save replaces).
pub fn kept_checkpoint_file(step: usize) -> String {
    format!("checkpoint-{step}.safetensors")
}

const STEP_KEY: &str = "step";
const ADAM_STEPS_KEY: &str = "adam_steps";

/// Adam's update counts as a checkpoint stores them. By name, a checkpoint
/// can be edited by tools that add parameters (each new one starting at 0)
/// without knowing the order in which the model visits its parameters.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
enum AdamSteps {
    ByName(BTreeMap<String, u32>),
    InParameterOrder(Vec<u32>),
}

impl AdamSteps {
    /// The counts in the order of `names` (the model's parameters).
    fn in_order(self, names: &[String]) -> std::result::Result<Vec<u32>, String> {
        match self {
            AdamSteps::InParameterOrder(steps) => Ok(steps),
            AdamSteps::ByName(by_name) => names
                .iter()
                .map(|n| {
                    by_name
                        .get(n)
                        .copied()
                        .ok_or_else(|| format!("no Adam step count for {n}"))
                })
                .collect(),
        }
    }
}

/// A model with its optimiser state, visited as one module.
struct Checkpoint<'a> {
    model: &'a Rope,
    /// Each parameter's name, moments and update count.
    moments: Vec<(String, &'a Tensor, &'a Tensor, u32)>,
}

impl<'a> Checkpoint<'a> {
    fn new(model: &'a Rope, adam: &'a Adam) -> Self {
        let names = model.parameters().into_iter().map(|(n, _)| n);
        let moments = names
            .zip(adam.state())
            .map(|(name, (m, v, steps))| (name, m, v, steps))
            .collect();
        Checkpoint { model, moments }
    }

    fn steps_by_name(&self) -> AdamSteps {
        AdamSteps::ByName(
            self.moments
                .iter()
                .map(|(n, _, _, s)| (n.clone(), *s))
                .collect(),
        )
    }
}

impl Module for Checkpoint<'_> {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        self.model.visit(prefix, f);
        for (name, m, v, _) in &self.moments {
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
    let checkpoint = Checkpoint::new(model, adam);
    metadata.insert(
        ADAM_STEPS_KEY.into(),
        serde_json::to_string(&checkpoint.steps_by_name()).expect("names and numbers serialise"),
    );
    nn::save(path, &checkpoint, &metadata)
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
    let config = RopeConfig::from_metadata(path, &state.metadata)?;
    let step: usize = get(STEP_KEY)?
        .parse()
        .map_err(|e| bad(format!("bad step: {e}")))?;
    let steps: AdamSteps = serde_json::from_str(get(ADAM_STEPS_KEY)?)
        .map_err(|e| bad(format!("bad Adam step counts: {e}")))?;
    let model = Rope::new(gpu, &config, 0)?;
    let (names, params): (Vec<_>, Vec<_>) = model.parameters().into_iter().unzip();
    let steps = steps.in_order(&names).map_err(bad)?;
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

#[cfg(test)]
mod tests {
    use super::AdamSteps;

    fn parse(json: &str) -> AdamSteps {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn adam_steps_by_name_follow_the_parameter_order_and_old_lists_load() {
        let names = ["b".to_string(), "a".to_string()];
        assert_eq!(
            parse(r#"{"a": 7, "b": 3}"#).in_order(&names),
            Ok(vec![3, 7])
        );
        assert_eq!(parse("[5, 6]").in_order(&names), Ok(vec![5, 6]));
        let err = parse(r#"{"a": 7}"#).in_order(&names).unwrap_err();
        assert!(err.contains("no Adam step count for b"), "{err}");
    }
}
