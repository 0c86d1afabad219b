//! safetensors save / load of a module's named tensors. The file's metadata
//! carries whatever the caller stores (the model config), so a weights file
//! describes itself; writes go to a temporary file renamed into place.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};

use crate::error::{Error, Result};
use crate::nn::Module;

fn file_err(path: &Path, msg: impl Into<String>) -> Error {
    Error::File {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

/// Writes every tensor of `module` (downloaded from the device) and `metadata`.
pub fn save(path: &Path, module: &dyn Module, metadata: &BTreeMap<String, String>) -> Result<()> {
    let mut names = Vec::new();
    let mut values = Vec::new();
    let mut failure = None;
    module.visit("", &mut |name, entry| match entry.tensor().to_vec() {
        Ok(v) => {
            names.push((name, entry.tensor().shape().to_vec()));
            values.push(v);
        }
        Err(e) => failure = Some(e),
    });
    if let Some(e) = failure {
        return Err(e);
    }
    let views = names
        .iter()
        .zip(&values)
        .map(|((name, shape), v)| {
            let view = TensorView::new(Dtype::F32, shape.clone(), bytemuck::cast_slice(v))
                .map_err(|e| file_err(path, format!("{name}: {e}")))?;
            Ok((name.clone(), view))
        })
        .collect::<Result<Vec<_>>>()?;
    let meta: HashMap<String, String> = metadata.clone().into_iter().collect();
    let bytes =
        safetensors::serialize(views, &Some(meta)).map_err(|e| file_err(path, e.to_string()))?;
    let tmp = path.with_extension("safetensors.tmp");
    std::fs::write(&tmp, bytes).map_err(|e| file_err(&tmp, e.to_string()))?;
    std::fs::rename(&tmp, path).map_err(|e| file_err(path, e.to_string()))
}

/// The tensors and metadata of a weights file, read into host memory.
pub struct StateDict {
    path: std::path::PathBuf,
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    pub metadata: BTreeMap<String, String>,
}

/// Reads a safetensors file; a truncated or foreign file is an error naming it.
pub fn load(path: &Path) -> Result<StateDict> {
    let bytes = std::fs::read(path).map_err(|e| file_err(path, e.to_string()))?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| file_err(path, format!("not a valid safetensors file: {e}")))?;
    let (_, header) =
        SafeTensors::read_metadata(&bytes).map_err(|e| file_err(path, e.to_string()))?;
    let metadata = header
        .metadata()
        .clone()
        .unwrap_or_default()
        .into_iter()
        .collect();
    let mut tensors = BTreeMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(file_err(
                path,
                format!("{name}: dtype {:?}, expected F32", view.dtype()),
            ));
        }
        let values = bytemuck::pod_collect_to_vec(view.data());
        tensors.insert(name, (view.shape().to_vec(), values));
    }
    Ok(StateDict {
        path: path.to_path_buf(),
        tensors,
        metadata,
    })
}

impl StateDict {
    /// Writes every tensor of `module` from this file; names and shapes must
    /// match exactly, both ways. Everything is checked before anything is
    /// written, so a mismatched file leaves the module as it was.
    pub fn apply(&self, module: &dyn Module) -> Result<()> {
        self.check(module)?;
        let mut failure = None;
        module.visit("", &mut |name, entry| {
            if failure.is_none() {
                failure = entry.tensor().write_f32(&self.tensors[&name].1).err();
            }
        });
        failure.map_or(Ok(()), Err)
    }

    /// Whether this file has exactly the tensors of `module`, with their shapes.
    fn check(&self, module: &dyn Module) -> Result<()> {
        let mut seen = Vec::new();
        let mut failure = None;
        module.visit("", &mut |name, entry| {
            if failure.is_some() {
                return;
            }
            let expected = entry.tensor().shape();
            failure = match self.tensors.get(&name) {
                None => Some(file_err(&self.path, format!("has no tensor {name}"))),
                Some((shape, _)) if shape != expected => Some(file_err(
                    &self.path,
                    format!("{name} is {shape:?}, the model expects {expected:?}"),
                )),
                Some(_) => None,
            };
            seen.push(name);
        });
        if let Some(e) = failure {
            return Err(e);
        }
        let extra: Vec<&String> = self.tensors.keys().filter(|k| !seen.contains(k)).collect();
        if !extra.is_empty() {
            // A whole foreign state dict (a training checkpoint, another
            // network) would list hundreds: the count and a few say enough.
            const SHOWN: usize = 10;
            let more = if extra.len() > SHOWN { ", ..." } else { "" };
            return Err(file_err(
                &self.path,
                format!(
                    "{} tensors the model does not have: {:?}{more}",
                    extra.len(),
                    &extra[..extra.len().min(SHOWN)]
                ),
            ));
        }
        Ok(())
    }
}
