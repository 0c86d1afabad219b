//! The BOP dataset layout (shared/reference/BOP-FORMAT.md): reader and writer.

mod json;
mod reader;
mod writer;

pub use json::{CameraEntry, CameraInfo, ContinuousSymmetry, GtEntry, GtInfo, ModelInfo};
pub use reader::{read_id_list, Annotation, BopDataset, Filter, ImageRecord, Split};
pub use writer::{gt_info_from_masks, BopWriter, Frame, FrameAnnotation, SceneWriter};
