//! The RPN stage that training and inference share: the head on the feature
//! map, one readback of its outputs, and each image's proposals decoded on
//! the CPU with the training or the test top-n.

use crate::autograd::Var;
use crate::error::Result;
use crate::geometry::boxes::BoxXyxy;
use crate::model::input::NetworkInput;
use crate::model::proposals::{rpn_head_layout, rpn_proposals, ProposalConfig};
use crate::model::rope::Rope;

/// The RPN's outputs on a batch and what was decoded from them.
pub(crate) struct RpnPass {
    /// [N, A, h, w] objectness logits and [N, 4A, h, w] deltas.
    pub objectness: Var,
    pub deltas: Var,
    /// The map's anchors, location-major, a location's anchors innermost.
    pub anchors: Vec<BoxXyxy>,
    /// Per image, its proposals in network pixels.
    pub proposals: Vec<Vec<BoxXyxy>>,
}

impl RpnPass {
    pub fn anchors_per_location(&self) -> usize {
        self.objectness.shape()[1]
    }
}

/// A box tagged with its image, as RoIAlign takes it.
pub(crate) fn indexed(image: usize, b: &BoxXyxy) -> [f32; 5] {
    [image as f32, b[0], b[1], b[2], b[3]]
}

impl Rope {
    pub(crate) fn rpn_pass(
        &self,
        features: &Var,
        input: &NetworkInput,
        training: bool,
    ) -> Result<RpnPass> {
        let [n, _, h, w] = features.value().dims4("rpn")?;
        let [_, _, ih, iw] = input.pixels.dims4("rpn")?;
        let anchors = self.anchors.grid_anchors(h, w, ih / h, iw / w);
        let a = self.anchors.anchors_per_location();
        let (objectness, deltas) = self.rpn.forward(features)?;
        let (obj_host, deltas_host) = (objectness.value().to_vec()?, deltas.value().to_vec()?);
        let rpn = &self.config.rpn;
        let cfg = if training {
            ProposalConfig {
                pre_nms_top_n: rpn.pre_nms_train,
                post_nms_top_n: rpn.post_nms_train,
                ..ProposalConfig::train()
            }
        } else {
            ProposalConfig {
                pre_nms_top_n: rpn.pre_nms_test,
                post_nms_top_n: rpn.post_nms_test,
                ..ProposalConfig::test()
            }
        };
        let plane = a * h * w;
        let proposals = (0..n)
            .map(|i| {
                let (scores, image_deltas) = rpn_head_layout(
                    &obj_host[i * plane..(i + 1) * plane],
                    &deltas_host[i * 4 * plane..(i + 1) * 4 * plane],
                    a,
                    h,
                    w,
                );
                let size = (input.sizes[i].0 as f32, input.sizes[i].1 as f32);
                rpn_proposals(&scores, &image_deltas, &anchors, size, &cfg)
                    .into_iter()
                    .map(|(b, _)| b)
                    .collect()
            })
            .collect();
        Ok(RpnPass {
            objectness,
            deltas,
            anchors,
            proposals,
        })
    }
}
