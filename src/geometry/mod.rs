//! Plain CPU geometry: camera model and poses, boxes and anchors, landmark sampling and
//! filtering, PnP. Millimetres and pixels throughout; BOP's conventions (BOP-FORMAT.md).

pub mod anchors;
pub mod box_coder;
pub mod boxes;
pub mod camera;
pub mod fps;
pub mod landmark_filter;
pub mod pnp;
pub mod pose;

pub use anchors::AnchorGenerator;
pub use box_coder::BoxCoder;
pub use boxes::{box_area, box_iou, clip_to_image, iou, nms, BoxXyxy};
pub use camera::{CameraError, Intrinsics};
pub use fps::{farthest_point_sampling, FpsError, DEFAULT_LANDMARK_COUNT};
pub use landmark_filter::LandmarkFilter;
pub use nalgebra::{Matrix3, Vector2, Vector3};
pub use pnp::{
    refine_lm_weighted, refine_pnp_weighted, solve_pnp, PnpError, PnpSolution, RansacParams,
    Weighting,
};
pub use pose::Pose;
