//! The ROPE network: HRNet backbone, RPN, box head and the keypoint heads
//! (three, or one for the MV1 / MV2 ablations) on one stride-4 feature map.
//! Parameters are named as torchvision's Keypoint R-CNN with ROPE's heads
//! numbered (`roi_heads.keypoint_head1.conv_fcn1.weight`, ...).

use std::collections::BTreeMap;
use std::path::Path;

use crate::autograd::Var;
use crate::error::Result;
use crate::geometry::anchors::AnchorGenerator;
use crate::gpu::Gpu;
use crate::model::config::{RopeConfig, Variant};
use crate::model::heads::{BoxHead, KeypointHead, RpnHead};
use crate::model::hrnet::Hrnet;
use crate::nn::{self, join, Entry, InitRng, Module};
use crate::ops::roi_align::RoiAlignSpec;

/// Backbone output stride.
pub const STRIDE: usize = 4;

/// Metadata key of the config in a weights file.
pub const CONFIG_KEY: &str = "rope_config";

/// RoIAlign of the box head: 7x7, not aligned (ROPE-SPEC section 1).
pub const BOX_POOL: RoiAlignSpec = RoiAlignSpec {
    output: [7, 7],
    spatial_scale: 1.0 / STRIDE as f32,
    sampling_ratio: 2,
    aligned: false,
};

/// RoIAlign of the keypoint heads: 28x28, aligned.
pub const KEYPOINT_POOL: RoiAlignSpec = RoiAlignSpec {
    output: [28, 28],
    spatial_scale: 1.0 / STRIDE as f32,
    sampling_ratio: 2,
    aligned: true,
};

pub struct Rope {
    pub config: RopeConfig,
    /// Whether the losses run the backbone's batch norm on its running
    /// statistics, left as they are, as at test time (ours; the spec trains
    /// on the batch's): what training crops need, whose statistics are not a
    /// whole image's. Its scales and shifts still train.
    pub frozen_batch_norm: bool,
    pub(crate) gpu: Gpu,
    pub(crate) backbone: Hrnet,
    pub(crate) rpn: RpnHead,
    pub(crate) box_head: BoxHead,
    pub(crate) keypoint_heads: Vec<KeypointHead>,
    pub(crate) anchors: AnchorGenerator,
}

impl Rope {
    /// A freshly initialised network (seeded).
    pub fn new(gpu: &Gpu, config: &RopeConfig, seed: u64) -> Result<Self> {
        let mut rng = InitRng::new(seed);
        let backbone = Hrnet::new(gpu, &config.backbone, &mut rng)?;
        let channels = config.backbone.out_channels();
        let anchors = AnchorGenerator {
            sizes: config.rpn.anchor_sizes.clone(),
            aspect_ratios: config.rpn.aspect_ratios.clone(),
        };
        let rpn = RpnHead::new(gpu, channels, anchors.anchors_per_location(), &mut rng)?;
        let [ph, pw] = BOX_POOL.output;
        let box_head = BoxHead::new(
            gpu,
            channels * ph * pw,
            config.box_head.representation,
            &mut rng,
        )?;
        let k = &config.keypoints;
        let keypoint_heads = (0..config.variant.heads())
            .map(|_| KeypointHead::new(gpu, channels, k.width, k.convs, k.landmarks, &mut rng))
            .collect::<Result<Vec<_>>>()?;
        Ok(Rope {
            config: config.clone(),
            frozen_batch_norm: false,
            gpu: gpu.clone(),
            backbone,
            rpn,
            box_head,
            keypoint_heads,
            anchors,
        })
    }

    /// The stride-4 feature map of a [N, 3, H, W] input.
    pub fn features(&self, input: &Var, training: bool) -> Result<Var> {
        self.backbone.forward(input, training)
    }

    /// Writes the weights with the config and `extra` in the metadata.
    pub fn save(&self, path: &Path, extra: &BTreeMap<String, String>) -> Result<()> {
        let mut metadata = extra.clone();
        metadata.insert(CONFIG_KEY.into(), self.config.to_json());
        nn::save(path, self, &metadata)
    }

    /// A network built from the config stored in a weights file, with its
    /// weights; also returns the file's metadata.
    pub fn load(gpu: &Gpu, path: &Path) -> Result<(Self, BTreeMap<String, String>)> {
        let state = nn::load(path)?;
        let config = RopeConfig::from_metadata(path, &state.metadata)?;
        let model = Rope::new(gpu, &config, 0)?;
        state.apply(&model)?;
        Ok((model, state.metadata))
    }

    /// This network as `variant`, keeping its first `variant.heads()`
    /// keypoint heads: the ablations (MV1, MV2) can start from a full model's
    /// backbone, detector and sigma-1.5 head. None when `variant` needs more
    /// heads than this network has.
    pub fn into_variant(mut self, variant: Variant) -> Option<Self> {
        if variant.heads() > self.keypoint_heads.len() {
            return None;
        }
        self.keypoint_heads.truncate(variant.heads());
        self.config.variant = variant;
        Some(self)
    }
}

impl Module for Rope {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        self.backbone.visit(&join(prefix, "backbone"), f);
        self.rpn.visit(&join(prefix, "rpn.head"), f);
        self.box_head.visit(&join(prefix, "roi_heads"), f);
        for (i, head) in self.keypoint_heads.iter().enumerate() {
            head.visit(
                &join(prefix, &format!("roi_heads.keypoint_head{}", i + 1)),
                f,
            );
        }
    }
}
