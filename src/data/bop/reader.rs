//! Reads a BOP dataset lazily: opening a split reads only its JSON files;
//! images and masks are decoded when a sample asks for them.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use image::{GrayImage, RgbImage};

use super::json::{CameraEntry, CameraInfo, GtEntry, GtInfo, ModelInfo};
use crate::data::camera::{k_from_flat, Mat3, Pose};
use crate::data::error::{DataError, Result};
use crate::data::files::{load_gray, load_rgb, read_bytes, read_json};
use crate::data::mesh::Mesh;

/// A BOP dataset root with its models' metadata.
#[derive(Debug, Clone)]
pub struct BopDataset {
    root: PathBuf,
    models_info: BTreeMap<u32, ModelInfo>,
}

/// Which annotations a split keeps; `None` keeps all.
#[derive(Debug, Clone, Default)]
pub struct Filter {
    /// Only annotations of this object.
    pub obj_id: Option<u32>,
    /// Only annotations whose visible fraction is in this range (needs
    /// scene_gt_info.json; an annotation without it is dropped).
    pub visib_fract: Option<RangeInclusive<f64>>,
    /// Only these image ids, in every scene (e.g. LINEMOD's training_range.txt).
    pub image_ids: Option<BTreeSet<u32>>,
    /// Only these scenes.
    pub scene_ids: Option<BTreeSet<u32>>,
}

/// One split (train, test, train_pbr, ...): its images and the annotations
/// that passed the filter.
#[derive(Debug, Clone)]
pub struct Split {
    /// The split's folder name.
    pub name: String,
    /// Images with at least one kept annotation, by scene then image id.
    pub images: Vec<ImageRecord>,
    /// Kept annotations, as (index into `images`, index into its annotations).
    pub instances: Vec<(usize, usize)>,
}

/// One image's metadata; nothing is decoded until asked.
#[derive(Debug, Clone)]
pub struct ImageRecord {
    /// Scene (or, in LINEMOD's train split, object) id.
    pub scene_id: u32,
    /// Image id as BOP keys it.
    pub im_id: u32,
    /// The scene folder.
    pub scene_dir: PathBuf,
    /// The rgb (or gray) image file.
    pub rgb_path: PathBuf,
    /// Camera intrinsics, row-major.
    pub k: Mat3,
    /// Depth scale from scene_camera.json, if given.
    pub depth_scale: Option<f64>,
    /// All of the image's annotations, in scene_gt order.
    pub annotations: Vec<Annotation>,
}

/// One ground-truth object instance of an image.
#[derive(Debug, Clone, PartialEq)]
pub struct Annotation {
    /// Position in the image's scene_gt list (the GTID of the mask files).
    pub gt_index: usize,
    /// Object id.
    pub obj_id: u32,
    /// Model-to-camera pose.
    pub pose: Pose,
    /// From scene_gt_info.json, where the scene has one.
    pub info: Option<GtInfo>,
}

impl BopDataset {
    /// Opens a dataset root; reads models/models_info.json if there is one.
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        if !root.is_dir() {
            return Err(DataError::invalid(&root, "dataset root is not a directory"));
        }
        let info_path = root.join("models").join("models_info.json");
        let models_info = if info_path.exists() {
            read_keyed(&info_path)?
        } else {
            BTreeMap::new()
        };
        Ok(Self { root, models_info })
    }

    /// The dataset root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// models_info.json by object id (empty if the dataset has no models).
    pub fn models_info(&self) -> &BTreeMap<u32, ModelInfo> {
        &self.models_info
    }

    /// `models/obj_{id:06}.ply`.
    pub fn model_path(&self, obj_id: u32) -> PathBuf {
        self.root
            .join("models")
            .join(format!("obj_{obj_id:06}.ply"))
    }

    /// Loads an object's model.
    pub fn load_model(&self, obj_id: u32) -> Result<Mesh> {
        Mesh::load(&self.model_path(obj_id))
    }

    /// camera.json, if the dataset has one.
    pub fn camera(&self) -> Result<Option<CameraInfo>> {
        let path = self.root.join("camera.json");
        path.exists().then(|| read_json(&path)).transpose()
    }

    /// Split folder names (every folder holding 6-digit scene folders), sorted.
    pub fn splits(&self) -> Result<Vec<String>> {
        let mut names = Vec::new();
        for dir in sub_dirs(&self.root)? {
            if !scene_dirs(&dir)?.is_empty() {
                names.extend(dir.file_name().and_then(|n| n.to_str()).map(String::from));
            }
        }
        names.sort();
        Ok(names)
    }

    /// Reads a split's scene JSON files and applies `filter`.
    pub fn split(&self, name: &str, filter: &Filter) -> Result<Split> {
        let dir = self.root.join(name);
        if !dir.is_dir() {
            return Err(DataError::invalid(&dir, "no such split folder"));
        }
        let mut split = Split {
            name: name.to_string(),
            images: Vec::new(),
            instances: Vec::new(),
        };
        for (scene_id, scene_dir) in scene_dirs(&dir)? {
            if filter
                .scene_ids
                .as_ref()
                .is_some_and(|s| !s.contains(&scene_id))
            {
                continue;
            }
            for image in read_scene(scene_id, &scene_dir)? {
                let keep = keep_annotations(&image, filter);
                if keep.is_empty() {
                    continue;
                }
                let index = split.images.len();
                split.instances.extend(keep.into_iter().map(|a| (index, a)));
                split.images.push(image);
            }
        }
        Ok(split)
    }
}

fn keep_annotations(image: &ImageRecord, filter: &Filter) -> Vec<usize> {
    if filter
        .image_ids
        .as_ref()
        .is_some_and(|ids| !ids.contains(&image.im_id))
    {
        return Vec::new();
    }
    let visible_enough = |a: &Annotation| match (&filter.visib_fract, &a.info) {
        (None, _) => true,
        (Some(range), Some(info)) => range.contains(&info.visib_fract),
        (Some(_), None) => false,
    };
    (0..image.annotations.len())
        .filter(|&i| {
            let a = &image.annotations[i];
            filter.obj_id.is_none_or(|id| id == a.obj_id) && visible_enough(a)
        })
        .collect()
}

impl Split {
    /// The image and annotation of instance `i`.
    pub fn instance(&self, i: usize) -> (&ImageRecord, &Annotation) {
        let (image, annotation) = self.instances[i];
        let image = &self.images[image];
        (image, &image.annotations[annotation])
    }
}

impl ImageRecord {
    /// Decodes the image as RGB (gray images are replicated).
    pub fn load_rgb(&self) -> Result<RgbImage> {
        load_rgb(&self.rgb_path)
    }

    /// `mask/` (or, if `visible`, `mask_visib/`) `{im_id:06}_{gt_index:06}.png`.
    pub fn mask_path(&self, gt_index: usize, visible: bool) -> PathBuf {
        let folder = if visible { "mask_visib" } else { "mask" };
        let name = format!("{:06}_{gt_index:06}.png", self.im_id);
        self.scene_dir.join(folder).join(name)
    }

    /// Decodes a mask (non-zero is inside).
    pub fn load_mask(&self, gt_index: usize, visible: bool) -> Result<GrayImage> {
        load_gray(&self.mask_path(gt_index, visible))
    }
}

/// Reads a list of image ids separated by whitespace or commas (LINEMOD's
/// training_range.txt / test_range.txt style).
pub fn read_id_list(path: &Path) -> Result<BTreeSet<u32>> {
    let bytes = read_bytes(path)?;
    let text = String::from_utf8_lossy(&bytes);
    text.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| {
            t.parse()
                .map_err(|_| DataError::invalid(path, format!("'{t}' is not an image id")))
        })
        .collect()
}

fn sub_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
    let mut dirs = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| DataError::io(dir, e))?.path();
        if path.is_dir() {
            dirs.push(path);
        }
    }
    dirs.sort();
    Ok(dirs)
}

fn scene_dirs(split_dir: &Path) -> Result<Vec<(u32, PathBuf)>> {
    let scene_id = |dir: &Path| {
        let name = dir.file_name()?.to_str()?;
        (name.len() == 6 && name.bytes().all(|b| b.is_ascii_digit()))
            .then(|| name.parse().ok())
            .flatten()
    };
    Ok(sub_dirs(split_dir)?
        .into_iter()
        .filter_map(|d| Some((scene_id(&d)?, d)))
        .collect())
}

fn read_keyed<T: serde::de::DeserializeOwned>(path: &Path) -> Result<BTreeMap<u32, T>> {
    // serde_json reads BOP's decimal-string keys as integers, and says so if one is not.
    read_json(path)
}

fn read_scene(scene_id: u32, dir: &Path) -> Result<Vec<ImageRecord>> {
    let cameras: BTreeMap<u32, CameraEntry> = read_keyed(&dir.join("scene_camera.json"))?;
    let gt_path = dir.join("scene_gt.json");
    let info_path = dir.join("scene_gt_info.json");
    let mut gts: BTreeMap<u32, Vec<GtEntry>> = optional(&gt_path)?;
    let mut infos: BTreeMap<u32, Vec<GtInfo>> = optional(&info_path)?;
    let (image_dir, ext) = image_layout(dir, cameras.keys().next().copied());
    let mut images = Vec::with_capacity(cameras.len());
    for (im_id, camera) in cameras {
        let gt = gts.remove(&im_id).unwrap_or_default();
        let info = infos.remove(&im_id);
        if info.as_ref().is_some_and(|info| info.len() != gt.len()) {
            let problem = format!("image {im_id} has a different count than in scene_gt.json");
            return Err(DataError::invalid(&info_path, problem));
        }
        let mut info = info.map(Vec::into_iter);
        let annotations = gt
            .into_iter()
            .enumerate()
            .map(|(gt_index, g)| Annotation {
                gt_index,
                obj_id: g.obj_id,
                pose: Pose::from_bop(&g.cam_r_m2c, &g.cam_t_m2c),
                info: info.as_mut().and_then(Iterator::next),
            })
            .collect();
        images.push(ImageRecord {
            scene_id,
            im_id,
            scene_dir: dir.to_path_buf(),
            rgb_path: image_dir.join(format!("{im_id:06}.{ext}")),
            k: k_from_flat(camera.cam_k),
            depth_scale: camera.depth_scale,
            annotations,
        });
    }
    Ok(images)
}

fn optional<T: serde::de::DeserializeOwned>(path: &Path) -> Result<BTreeMap<u32, T>> {
    if path.exists() {
        read_keyed(path)
    } else {
        Ok(BTreeMap::new())
    }
}

/// BOP scenes are uniform, so one image tells the folder and extension of all;
/// without a match the path is rgb/*.png and loading it names the missing file.
fn image_layout(scene: &Path, first: Option<u32>) -> (PathBuf, &'static str) {
    let candidates = ["rgb", "gray"]
        .into_iter()
        .flat_map(|d| ["png", "jpg", "jpeg"].map(|e| (d, e)));
    for (folder, ext) in candidates {
        let dir = scene.join(folder);
        if first.is_some_and(|id| dir.join(format!("{id:06}.{ext}")).exists()) {
            return (dir, ext);
        }
    }
    (scene.join("rgb"), "png")
}
