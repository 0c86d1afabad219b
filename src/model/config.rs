//! The whole network's shape and its training-time sampling, as one value that
//! a weights file stores in its metadata (so weights are self-describing) and
//! `--config FILE` reads as JSON.

use serde::{Deserialize, Serialize};

use crate::model::hrnet::{HrnetConfig, StageConfig};
use crate::model::rope::CONFIG_KEY;

/// Which of the paper's models: the full ROPE or one of its ablations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// Three heads (sigma 1.5 / 3 / 8) and OBA.
    Full,
    /// Only the sigma-1.5 head, OBA on.
    Mv1,
    /// MV1 without OBA.
    Mv2,
}

impl Variant {
    /// Keypoint heads trained and kept.
    pub fn heads(self) -> usize {
        match self {
            Variant::Full => 3,
            Variant::Mv1 | Variant::Mv2 => 1,
        }
    }

    /// Whether batches get their occlude-and-blackout copies.
    pub fn oba(self) -> bool {
        self != Variant::Mv2
    }
}

/// The region proposal network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RpnConfig {
    /// Anchor sides in network-input pixels (the spec's effective set: 32).
    pub anchor_sizes: Vec<f32>,
    /// Height over width.
    pub aspect_ratios: Vec<f32>,
    /// Anchors sampled per image for the losses, and the positive share.
    pub batch_per_image: usize,
    pub positive_fraction: f32,
    pub pre_nms_train: usize,
    pub post_nms_train: usize,
    pub pre_nms_test: usize,
    pub post_nms_test: usize,
}

/// The box head: RoIAlign 7x7, a two-layer MLP, class logits and deltas.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoxHeadConfig {
    /// Width of both MLP layers (1024 in the paper).
    pub representation: usize,
    /// RoIs sampled per training image, and the positive share.
    pub batch_per_image: usize,
    pub positive_fraction: f32,
}

/// The three keypoint heads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeypointConfig {
    /// 3x3 conv + ReLU layers per head (8) and their width (64).
    pub convs: usize,
    pub width: usize,
    pub landmarks: usize,
    /// At most this many positive RoIs per training image go to the heads
    /// (None: all of them, as torchvision).
    pub rois_per_image: Option<usize>,
}

/// The ROPE network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RopeConfig {
    /// "faithful", "cpu", "tiny", or a user's name.
    pub name: String,
    /// Images are resized by this factor before the network (1 in the paper);
    /// outputs are mapped back to the original pixels.
    pub input_scale: f64,
    pub backbone: HrnetConfig,
    pub rpn: RpnConfig,
    pub box_head: BoxHeadConfig,
    pub keypoints: KeypointConfig,
    pub variant: Variant,
}

fn stage(modules: usize, blocks: usize, widths: &[usize]) -> StageConfig {
    StageConfig {
        modules,
        blocks,
        widths: widths.to_vec(),
    }
}

impl RopeConfig {
    /// This config with `run`'s name, input scale, and sampling and NMS
    /// sizes, none of which a parameter depends on: what a model read with
    /// this config may go on training as. Everything else (shapes, anchors,
    /// variant, and any field added later) stays this config's.
    pub fn with_settings_of(&self, run: &RopeConfig) -> RopeConfig {
        let mut c = self.clone();
        c.name.clone_from(&run.name);
        c.input_scale = run.input_scale;
        let (rpn, theirs) = (&mut c.rpn, &run.rpn);
        rpn.batch_per_image = theirs.batch_per_image;
        rpn.positive_fraction = theirs.positive_fraction;
        rpn.pre_nms_train = theirs.pre_nms_train;
        rpn.post_nms_train = theirs.post_nms_train;
        rpn.pre_nms_test = theirs.pre_nms_test;
        rpn.post_nms_test = theirs.post_nms_test;
        c.box_head.batch_per_image = run.box_head.batch_per_image;
        c.box_head.positive_fraction = run.box_head.positive_fraction;
        c.keypoints.rois_per_image = run.keypoints.rois_per_image;
        c
    }

    /// The paper's network (ROPE-SPEC section 1).
    pub fn faithful() -> Self {
        RopeConfig {
            name: "faithful".into(),
            input_scale: 1.0,
            backbone: HrnetConfig::w32(),
            rpn: RpnConfig {
                anchor_sizes: vec![32.0],
                aspect_ratios: vec![0.5, 1.0, 2.0],
                batch_per_image: 256,
                positive_fraction: 0.5,
                pre_nms_train: 2000,
                post_nms_train: 2000,
                pre_nms_test: 1000,
                post_nms_test: 1000,
            },
            box_head: BoxHeadConfig {
                representation: 1024,
                batch_per_image: 512,
                positive_fraction: 0.25,
            },
            keypoints: KeypointConfig {
                convs: 8,
                width: 64,
                landmarks: 11,
                rois_per_image: None,
            },
            variant: Variant::Full,
        }
    }

    /// Sized to train on lavapipe with 2 CPU cores: half-resolution input,
    /// a narrow two-stage HRNet with one block per branch, a 256-wide box
    /// MLP, 4-conv 32-wide heads and at most 2 keypoint RoIs per image.
    /// Everything else as the paper.
    pub fn cpu() -> Self {
        let mut c = Self::faithful();
        c.name = "cpu".into();
        c.input_scale = 0.5;
        c.backbone = HrnetConfig {
            stem_width: 16,
            layer1_blocks: 1,
            layer1_planes: 16,
            stages: vec![stage(1, 1, &[16, 32]), stage(1, 1, &[16, 32, 64])],
        };
        c.rpn.pre_nms_train = 600;
        c.rpn.post_nms_train = 300;
        c.rpn.pre_nms_test = 300;
        c.rpn.post_nms_test = 100;
        c.box_head = BoxHeadConfig {
            representation: 256,
            batch_per_image: 32,
            positive_fraction: 0.25,
        };
        c.keypoints = KeypointConfig {
            convs: 4,
            width: 32,
            landmarks: 11,
            rois_per_image: Some(2),
        };
        c
    }

    /// A few channels everywhere: for gradient checks and fast tests.
    pub fn tiny() -> Self {
        let mut c = Self::cpu();
        c.name = "tiny".into();
        c.backbone = HrnetConfig {
            stem_width: 4,
            layer1_blocks: 1,
            layer1_planes: 2,
            stages: vec![stage(1, 1, &[4, 8])],
        };
        c.box_head.representation = 16;
        c.box_head.batch_per_image = 16;
        c.keypoints.convs = 2;
        c.keypoints.width = 4;
        c.keypoints.rois_per_image = Some(2);
        c
    }

    /// The config stored in the metadata of the weights or checkpoint file `path`.
    pub fn from_metadata(
        path: &std::path::Path,
        metadata: &std::collections::BTreeMap<String, String>,
    ) -> crate::error::Result<Self> {
        let bad = |msg: String| crate::Error::File {
            path: path.into(),
            msg,
        };
        let json = metadata.get(CONFIG_KEY).ok_or_else(|| {
            bad(format!(
                "no '{CONFIG_KEY}' in the metadata: not a rope-gpu weights file"
            ))
        })?;
        Self::from_json(json).map_err(bad)
    }

    /// A named config, a JSON file, or the config stored in a weights or
    /// checkpoint file (`.safetensors`): the run's settings a file was
    /// trained with, its input scale among them.
    pub fn named_or_file(name: &str) -> crate::error::Result<Self> {
        match name {
            "faithful" => Ok(Self::faithful()),
            "cpu" => Ok(Self::cpu()),
            "tiny" => Ok(Self::tiny()),
            path if path.ends_with(".safetensors") => {
                let path = std::path::Path::new(path);
                Self::from_metadata(path, &crate::nn::load(path)?.metadata)
            }
            path => {
                let path = std::path::Path::new(path);
                let text = std::fs::read_to_string(path).map_err(|e| crate::Error::File {
                    path: path.into(),
                    msg: format!(
                        "not a config name (faithful, cpu, tiny) nor a readable file: {e}"
                    ),
                })?;
                Self::from_json(&text).map_err(|msg| crate::Error::File {
                    path: path.into(),
                    msg,
                })
            }
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a config serialises")
    }

    pub fn from_json(text: &str) -> std::result::Result<Self, String> {
        serde_json::from_str(text).map_err(|e| format!("not a ROPE config: {e}"))
    }
}
