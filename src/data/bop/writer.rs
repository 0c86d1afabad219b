//! Writes a BOP dataset that the reader (and the BOP toolkit) loads back:
//! camera.json, models with models_info.json, and per scene the rgb images,
//! masks and scene_camera / scene_gt / scene_gt_info JSON files.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use image::{GrayImage, RgbImage};

use super::json::{CameraEntry, CameraInfo, GtEntry, GtInfo, ModelInfo};
use crate::data::camera::{k_flat, Mat3, Pose};
use crate::data::error::{DataError, Result};
use crate::data::files::{save_image, write_json};
use crate::data::mesh::{write_ply, Mesh};

/// Writes into a dataset root (created if missing).
#[derive(Debug, Clone)]
pub struct BopWriter {
    root: PathBuf,
}

/// One image to write and its annotations, in scene_gt order.
#[derive(Debug, Clone)]
pub struct Frame<'a> {
    /// Image id.
    pub im_id: u32,
    /// The image.
    pub rgb: &'a RgbImage,
    /// Intrinsics, row-major.
    pub k: Mat3,
    /// Annotations, their order gives the GT indices of the mask files.
    pub annotations: Vec<FrameAnnotation<'a>>,
}

/// One object instance of a [`Frame`].
#[derive(Debug, Clone)]
pub struct FrameAnnotation<'a> {
    /// Object id.
    pub obj_id: u32,
    /// Model-to-camera pose.
    pub pose: Pose,
    /// Box, pixel counts, visible fraction (see [`gt_info_from_masks`]).
    pub info: GtInfo,
    /// Full silhouette (non-zero inside), written to mask/.
    pub mask: Option<&'a GrayImage>,
    /// Visible part of the silhouette, written to mask_visib/.
    pub mask_visib: Option<&'a GrayImage>,
}

/// Collects one scene; [`SceneWriter::write_frame`] may be called from many
/// threads at once, [`SceneWriter::finish`] writes the JSON files.
#[derive(Debug)]
pub struct SceneWriter {
    dir: PathBuf,
    image_ext: &'static str,
    entries: Mutex<BTreeMap<u32, SceneEntry>>,
}

#[derive(Debug)]
struct SceneEntry {
    camera: CameraEntry,
    gt: Vec<GtEntry>,
    info: Vec<GtInfo>,
}

impl BopWriter {
    /// Creates the root folder if needed.
    pub fn create(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        fs::create_dir_all(&root).map_err(|e| DataError::io(&root, e))?;
        Ok(Self { root })
    }

    /// The dataset root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Writes camera.json.
    pub fn write_camera(&self, camera: &CameraInfo) -> Result<()> {
        write_json(&self.root.join("camera.json"), camera)
    }

    /// Writes models/obj_{id:06}.ply (binary, with its texture copied beside it)
    /// and models/models_info.json for all the given objects.
    pub fn write_models(&self, models: &[(u32, &Mesh, &ModelInfo)]) -> Result<()> {
        let dir = self.root.join("models");
        let mut infos = BTreeMap::new();
        for &(obj_id, mesh, info) in models {
            write_ply(&dir.join(format!("obj_{obj_id:06}.ply")), mesh)?;
            if let Some(texture) = &mesh.texture {
                let name = texture.file_name().unwrap_or_default();
                fs::copy(texture, dir.join(name)).map_err(|e| DataError::io(texture, e))?;
            }
            infos.insert(obj_id, info);
        }
        write_json(&dir.join("models_info.json"), &infos)
    }

    /// Starts scene `scene_id` of `split`; images are written as `image_ext`
    /// ("png" or "jpg").
    pub fn scene(
        &self,
        split: &str,
        scene_id: u32,
        image_ext: &'static str,
    ) -> Result<SceneWriter> {
        let dir = self.root.join(split).join(format!("{scene_id:06}"));
        fs::create_dir_all(&dir).map_err(|e| DataError::io(&dir, e))?;
        Ok(SceneWriter {
            dir,
            image_ext,
            entries: Mutex::new(BTreeMap::new()),
        })
    }
}

impl SceneWriter {
    /// Writes the frame's image and masks and records its JSON entries.
    pub fn write_frame(&self, frame: &Frame) -> Result<()> {
        let name = format!("{:06}", frame.im_id);
        save_image(
            &self
                .dir
                .join("rgb")
                .join(format!("{name}.{}", self.image_ext)),
            frame.rgb,
        )?;
        for (gt_index, a) in frame.annotations.iter().enumerate() {
            let masks = [("mask", a.mask), ("mask_visib", a.mask_visib)];
            for (folder, mask) in masks {
                if let Some(mask) = mask {
                    let path = self
                        .dir
                        .join(folder)
                        .join(format!("{name}_{gt_index:06}.png"));
                    save_image(&path, &binarise(mask))?;
                }
            }
        }
        let entry = SceneEntry {
            camera: CameraEntry {
                cam_k: k_flat(&frame.k),
                depth_scale: None,
            },
            gt: frame
                .annotations
                .iter()
                .map(|a| GtEntry {
                    obj_id: a.obj_id,
                    cam_r_m2c: a.pose.to_bop().0,
                    cam_t_m2c: a.pose.to_bop().1,
                })
                .collect(),
            info: frame.annotations.iter().map(|a| a.info.clone()).collect(),
        };
        let mut entries = self
            .entries
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        entries.insert(frame.im_id, entry);
        Ok(())
    }

    /// Writes scene_camera.json, scene_gt.json and scene_gt_info.json.
    pub fn finish(self) -> Result<()> {
        let entries = self
            .entries
            .into_inner()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let camera: BTreeMap<u32, _> = entries.iter().map(|(&id, e)| (id, &e.camera)).collect();
        let gt: BTreeMap<u32, _> = entries.iter().map(|(&id, e)| (id, &e.gt)).collect();
        let info: BTreeMap<u32, _> = entries.iter().map(|(&id, e)| (id, &e.info)).collect();
        write_json(&self.dir.join("scene_camera.json"), &camera)?;
        write_json(&self.dir.join("scene_gt.json"), &gt)?;
        write_json(&self.dir.join("scene_gt_info.json"), &info)
    }
}

fn binarise(mask: &GrayImage) -> GrayImage {
    GrayImage::from_fn(mask.width(), mask.height(), |x, y| {
        image::Luma([if mask.get_pixel(x, y)[0] > 0 { 255 } else { 0 }])
    })
}

/// scene_gt_info entry from a full and a visible silhouette (non-zero inside).
/// Pixels outside the image are not seen, so bbox_obj is clipped to it.
pub fn gt_info_from_masks(mask: &GrayImage, mask_visib: &GrayImage) -> GtInfo {
    let (bbox_obj, px_count_all) = box_and_count(mask);
    let (bbox_visib, px_count_visib) = box_and_count(mask_visib);
    GtInfo {
        bbox_obj,
        bbox_visib,
        px_count_all,
        px_count_valid: px_count_all,
        px_count_visib,
        visib_fract: if px_count_all > 0 {
            px_count_visib as f64 / px_count_all as f64
        } else {
            0.0
        },
    }
}

fn box_and_count(mask: &GrayImage) -> ([i64; 4], u64) {
    let mut count = 0;
    let (mut lo, mut hi) = ([i64::MAX; 2], [i64::MIN; 2]);
    for (x, y, p) in mask.enumerate_pixels() {
        if p[0] > 0 {
            count += 1;
            let (x, y) = (x as i64, y as i64);
            lo = [lo[0].min(x), lo[1].min(y)];
            hi = [hi[0].max(x), hi[1].max(y)];
        }
    }
    if count == 0 {
        return ([-1; 4], 0);
    }
    ([lo[0], lo[1], hi[0] - lo[0] + 1, hi[1] - lo[1] + 1], count)
}
