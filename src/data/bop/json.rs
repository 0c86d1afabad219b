//! The BOP JSON files as serde types (field names as BOP spells them).

use serde::{Deserialize, Serialize};

use crate::data::mesh::Mesh;

/// One entry of models/models_info.json.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ModelInfo {
    /// Largest distance between two model points, mm.
    pub diameter: f64,
    /// Bounding box minimum x, mm.
    #[serde(default)]
    pub min_x: f64,
    /// Bounding box minimum y, mm.
    #[serde(default)]
    pub min_y: f64,
    /// Bounding box minimum z, mm.
    #[serde(default)]
    pub min_z: f64,
    /// Bounding box extent along x, mm.
    #[serde(default)]
    pub size_x: f64,
    /// Bounding box extent along y, mm.
    #[serde(default)]
    pub size_y: f64,
    /// Bounding box extent along z, mm.
    #[serde(default)]
    pub size_z: f64,
    /// 4x4 row-major model-frame transforms that leave the object looking the same.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub symmetries_discrete: Vec<[f64; 16]>,
    /// Axes of rotational symmetry.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub symmetries_continuous: Vec<ContinuousSymmetry>,
}

impl ModelInfo {
    /// Diameter and bounds of a mesh, no symmetries.
    pub fn from_mesh(mesh: &Mesh) -> Self {
        let (lo, hi) = mesh.bounds();
        let [lo, hi] = [lo, hi].map(|v| v.map(f64::from));
        Self {
            diameter: mesh.diameter(),
            min_x: lo[0],
            min_y: lo[1],
            min_z: lo[2],
            size_x: hi[0] - lo[0],
            size_y: hi[1] - lo[1],
            size_z: hi[2] - lo[2],
            ..Self::default()
        }
    }

    /// Whether ADD-S rather than ADD applies.
    pub fn is_symmetric(&self) -> bool {
        !self.symmetries_discrete.is_empty() || !self.symmetries_continuous.is_empty()
    }
}

/// A continuous symmetry: rotation about `axis` through `offset` (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContinuousSymmetry {
    /// Unit axis direction.
    pub axis: [f64; 3],
    /// A point on the axis, mm.
    pub offset: [f64; 3],
}

/// One entry of scene_camera.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraEntry {
    /// Intrinsics K, row-major.
    #[serde(rename = "cam_K")]
    pub cam_k: [f64; 9],
    /// Depth image units to mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_scale: Option<f64>,
}

/// One entry of an image's list in scene_gt.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtEntry {
    /// Object id.
    pub obj_id: u32,
    /// Model-to-camera rotation, row-major.
    #[serde(rename = "cam_R_m2c")]
    pub cam_r_m2c: [f64; 9],
    /// Model-to-camera translation, mm.
    pub cam_t_m2c: [f64; 3],
}

/// One entry of an image's list in scene_gt_info.json; boxes are `[x, y, w, h]`
/// in whole pixels, `[-1, -1, -1, -1]` where nothing is visible.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtInfo {
    /// Box of the full silhouette.
    pub bbox_obj: [i64; 4],
    /// Box of the visible part.
    pub bbox_visib: [i64; 4],
    /// Pixels of the full silhouette.
    pub px_count_all: u64,
    /// Silhouette pixels with valid depth.
    #[serde(default)]
    pub px_count_valid: u64,
    /// Visible pixels.
    pub px_count_visib: u64,
    /// px_count_visib / px_count_all.
    pub visib_fract: f64,
}

/// The dataset's camera.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Focal length x, px.
    pub fx: f64,
    /// Focal length y, px.
    pub fy: f64,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Depth image units to mm.
    #[serde(default = "one")]
    pub depth_scale: f64,
}

fn one() -> f64 {
    1.0
}
