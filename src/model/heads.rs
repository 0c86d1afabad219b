//! The detector's heads on the stride-4 feature map, named as torchvision's
//! Keypoint R-CNN (`rpn.head.*`, `roi_heads.box_head.*`, ...), with its
//! initialisations. Only the layers live here; targets and losses are in
//! `losses.rs`.

use crate::autograd::Var;
use crate::error::Result;
use crate::gpu::Gpu;
use crate::nn::{join, Conv2d, ConvTranspose2d, Entry, Init, InitRng, Linear, Module};
use crate::ops::conv2d::{ConvSpec, ConvTransposeSpec};

/// 3x3 conv + ReLU, then 1x1 convs to objectness logits and box deltas per anchor.
pub struct RpnHead {
    conv: Conv2d,
    cls_logits: Conv2d,
    bbox_pred: Conv2d,
}

impl RpnHead {
    pub fn new(gpu: &Gpu, channels: usize, anchors: usize, rng: &mut InitRng) -> Result<Self> {
        let init = Init::Normal { std: 0.01 };
        let conv = |cout, k, rng: &mut InitRng| {
            let spec = ConvSpec::new(1, k / 2);
            Conv2d::new(gpu, [channels, cout], k, spec, init, Some(Init::Zeros), rng)
        };
        Ok(RpnHead {
            conv: conv(channels, 3, rng)?,
            cls_logits: conv(anchors, 1, rng)?,
            bbox_pred: conv(4 * anchors, 1, rng)?,
        })
    }

    /// [N, C, h, w] -> objectness [N, A, h, w] and deltas [N, 4A, h, w].
    pub fn forward(&self, features: &Var) -> Result<(Var, Var)> {
        let t = self.conv.forward(features)?.relu()?;
        Ok((self.cls_logits.forward(&t)?, self.bbox_pred.forward(&t)?))
    }
}

impl Module for RpnHead {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        self.conv.visit(&join(prefix, "conv"), f);
        self.cls_logits.visit(&join(prefix, "cls_logits"), f);
        self.bbox_pred.visit(&join(prefix, "bbox_pred"), f);
    }
}

/// Flattened 7x7 RoI features -> MLP -> 2 class logits and 2 x 4 deltas.
pub struct BoxHead {
    fc6: Linear,
    fc7: Linear,
    cls_score: Linear,
    bbox_pred: Linear,
}

impl BoxHead {
    pub fn new(gpu: &Gpu, inputs: usize, width: usize, rng: &mut InitRng) -> Result<Self> {
        Ok(BoxHead {
            fc6: Linear::new(gpu, inputs, width, true, rng)?,
            fc7: Linear::new(gpu, width, width, true, rng)?,
            cls_score: Linear::new(gpu, width, 2, true, rng)?,
            bbox_pred: Linear::new(gpu, width, 8, true, rng)?,
        })
    }

    /// [R, C, 7, 7] -> class logits [R, 2], deltas [R, 8].
    pub fn forward(&self, pooled: &Var) -> Result<(Var, Var)> {
        let x = self.fc6.forward(&pooled.flatten(1)?)?.relu()?;
        let x = self.fc7.forward(&x)?.relu()?;
        Ok((self.cls_score.forward(&x)?, self.bbox_pred.forward(&x)?))
    }
}

impl Module for BoxHead {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        self.fc6.visit(&join(prefix, "box_head.fc6"), f);
        self.fc7.visit(&join(prefix, "box_head.fc7"), f);
        self.cls_score
            .visit(&join(prefix, "box_predictor.cls_score"), f);
        self.bbox_pred
            .visit(&join(prefix, "box_predictor.bbox_pred"), f);
    }
}

/// One keypoint head: 3x3 conv + ReLU layers, a k4 s2 transposed conv to the
/// landmark maps, bilinear x2: [R, C, 28, 28] -> [R, L, 112, 112] logits.
pub struct KeypointHead {
    convs: Vec<Conv2d>,
    predictor: ConvTranspose2d,
}

impl KeypointHead {
    pub fn new(
        gpu: &Gpu,
        channels: usize,
        width: usize,
        layers: usize,
        landmarks: usize,
        rng: &mut InitRng,
    ) -> Result<Self> {
        let init = Init::KaimingNormalFanOut;
        let convs = (0..layers)
            .map(|i| {
                let cin = if i == 0 { channels } else { width };
                Conv2d::new(
                    gpu,
                    [cin, width],
                    3,
                    ConvSpec::new(1, 1),
                    init,
                    Some(Init::Zeros),
                    rng,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let spec = ConvTransposeSpec {
            conv: ConvSpec::new(2, 1),
            output_padding: [0, 0],
        };
        let predictor = ConvTranspose2d::new(
            gpu,
            [width, landmarks],
            4,
            spec,
            init,
            Some(Init::Zeros),
            rng,
        )?;
        Ok(KeypointHead { convs, predictor })
    }

    pub fn forward(&self, pooled: &Var) -> Result<Var> {
        let mut x = pooled.clone();
        for conv in &self.convs {
            x = conv.forward(&x)?.relu()?;
        }
        let low = self.predictor.forward(&x)?;
        let [h, w] = [low.shape()[2], low.shape()[3]];
        low.bilinear([2 * h, 2 * w])
    }
}

impl Module for KeypointHead {
    /// `prefix` is the head's own (`roi_heads.keypoint_head1`); the predictor
    /// goes beside it as torchvision's `keypoint_predictor.kps_score_lowres`.
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        for (i, conv) in self.convs.iter().enumerate() {
            conv.visit(&join(prefix, &format!("conv_fcn{}", i + 1)), f);
        }
        let predictor = prefix.replace("keypoint_head", "keypoint_predictor");
        self.predictor
            .visit(&join(&predictor, "kps_score_lowres"), f);
    }
}
