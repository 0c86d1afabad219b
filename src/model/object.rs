//! What a model knows about its object: id, 3-D landmarks (farthest point
//! sampling over the mesh, ROPE-SPEC section 5), diameter and symmetry. A
//! weights file carries it in its metadata, so inference needs no dataset.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::data::bop::{BopDataset, ModelInfo};
use crate::data::mesh::Mesh;
use crate::error::{Error, Result};
use crate::geometry::{farthest_point_sampling, FpsError};

/// Metadata key of the object in a weights file.
pub const OBJECT_KEY: &str = "rope_object";

/// Diameters within this fraction are the same object: datasets that share a
/// mesh share its models_info entry (LM-O uses LINEMOD's meshes), and 1%
/// leaves room for a re-exported mesh.
const DIAMETER_TOLERANCE: f64 = 0.01;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectModel {
    pub obj_id: u32,
    /// Model-frame landmarks, millimetres.
    pub landmarks_3d: Vec<[f64; 3]>,
    pub diameter: f64,
    pub symmetric: bool,
}

impl ObjectModel {
    /// Object `obj_id` of a BOP dataset: its mesh's `count` FPS landmarks.
    pub fn from_dataset(dataset: &BopDataset, obj_id: u32, count: usize) -> Result<Self> {
        let info = dataset
            .models_info()
            .get(&obj_id)
            .ok_or_else(|| Error::File {
                path: dataset.root().join("models/models_info.json"),
                msg: format!(
                    "object {obj_id} is not in the dataset (objects: {:?})",
                    dataset.models_info().keys().collect::<Vec<_>>()
                ),
            })?;
        let mesh = dataset.load_model(obj_id)?;
        Self::from_mesh(obj_id, &mesh, info, count).map_err(|e| Error::File {
            path: dataset.model_path(obj_id),
            msg: e.to_string(),
        })
    }

    /// Object `obj_id` with this mesh and models_info entry: the mesh's
    /// `count` FPS landmarks.
    pub fn from_mesh(
        obj_id: u32,
        mesh: &Mesh,
        info: &ModelInfo,
        count: usize,
    ) -> std::result::Result<Self, FpsError> {
        let points: Vec<Vector3<f64>> = mesh.points_f64().iter().map(|&p| p.into()).collect();
        let chosen = farthest_point_sampling(&points, count)?;
        Ok(ObjectModel {
            obj_id,
            landmarks_3d: chosen.iter().map(|&i| points[i].into()).collect(),
            diameter: info.diameter,
            symmetric: info.is_symmetric(),
        })
    }

    pub fn to_metadata(&self, metadata: &mut BTreeMap<String, String>) {
        let json = serde_json::to_string(self).expect("an object serialises");
        metadata.insert(OBJECT_KEY.into(), json);
    }

    /// The object stored in the metadata of the weights file `path`.
    pub fn from_metadata(metadata: &BTreeMap<String, String>, path: &Path) -> Result<Self> {
        let bad = |msg: String| Error::File {
            path: path.into(),
            msg,
        };
        let json = metadata
            .get(OBJECT_KEY)
            .ok_or_else(|| bad(format!("no '{OBJECT_KEY}' in the metadata")))?;
        serde_json::from_str(json).map_err(|e| bad(format!("bad '{OBJECT_KEY}': {e}")))
    }

    /// None when `diameter` (mm) is this object's, else what differs. Object
    /// ids repeat across datasets, so without this, weights of another object
    /// would be evaluated against the wrong model without a word.
    pub fn diameter_mismatch(&self, diameter: f64) -> Option<String> {
        ((self.diameter - diameter).abs() > DIAMETER_TOLERANCE * diameter).then(|| {
            format!(
                "the object measures {diameter:.1} mm across, but the weights were trained \
                 on one of {:.1} mm: weights of another object?",
                self.diameter
            )
        })
    }
}
