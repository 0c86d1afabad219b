#!/usr/bin/env python3
"""Widens the backbone's highest-resolution branch, the one whose output every
head reads, without changing what the model computes (run by hand, not in CI;
no dependencies; a two-stage backbone with one module per stage, as `cpu`).

    python3 tools/widen_backbone_output.py weights/elbow.safetensors 32 wide.safetensors
    rope-gpu train --config <the widened config> --init-weights wide.safetensors ...

Net2Net widening, as tools/widen_keypoint_heads.py does it for the heads.
The branch's residual stream keeps one channel map from the transition that
makes it to the heads that read it, since the blocks add it to itself; each
block's inner channels and the RPN's conv get maps of their own. A copied
channel copies its batch norm too, and the layers reading it split their
weights between the copies.
"""
import json
import random
import sys

from widen_keypoint_heads import channel_map, copy_rows, read, run, save_widened, select


class Widener:
    def __init__(self, tensors, rng):
        self.tensors, self.rng = tensors, rng

    def conv(self, name, outputs=None, inputs=None):
        """Rows copied by `outputs` (the copies noised), columns split by `inputs`."""
        shape, weight = self.tensors[name + ".weight"]
        outputs = outputs or list(range(shape[0]))
        inputs = inputs or list(range(shape[1]))
        self.tensors[name + ".weight"] = copy_rows(shape, weight, outputs, inputs, self.rng)
        if name + ".bias" in self.tensors:
            self.vector(name + ".bias", outputs)

    def vector(self, name, channels):
        self.tensors[name] = select(self.tensors[name][1], channels)

    def batch_norm(self, name, channels):
        for part in ("weight", "bias", "running_mean", "running_var"):
            self.vector(f"{name}.{part}", channels)

    def linear_over_map(self, name, channels, cells):
        """A linear layer reading a flattened [channels, cells] RoI map."""
        inputs = [c * cells + p for c in channels for p in range(cells)]
        self.conv(name, inputs=inputs)


def main(src, width, dst):
    tensors, metadata = read(src)
    config = json.loads(metadata["rope_config"])
    stages = config["backbone"]["stages"]
    if len(stages) != 2 or any(s["modules"] != 1 or s["blocks"] != 1 for s in stages):
        sys.exit(f"{src}: only two stages of one module with one block each are handled")
    old = stages[0]["widths"][0]
    if width <= old:
        sys.exit(f"the branch is {old} wide already; {width} would not widen it")
    rng = random.Random(0)
    w = Widener(tensors, rng)
    stream = channel_map(old, width, rng)
    w.conv("backbone.transition1.0.0", outputs=stream)
    w.batch_norm("backbone.transition1.0.1", stream)
    for stage, lower in (("stage2", [1]), ("stage3", [1, 2])):
        block = f"backbone.{stage}.0.branches.0.0"
        inner = channel_map(old, width, rng)
        w.conv(block + ".conv1", outputs=inner, inputs=stream)
        w.batch_norm(block + ".bn1", inner)
        w.conv(block + ".conv2", outputs=stream, inputs=inner)
        w.batch_norm(block + ".bn2", stream)
        for branch in lower:
            fuse = f"backbone.{stage}.0.fuse_layers.0.{branch}"
            w.conv(fuse + ".0", outputs=stream)
            w.batch_norm(fuse + ".1", stream)
    w.conv("backbone.stage2.0.fuse_layers.1.0.0.0", inputs=stream)
    rpn = channel_map(old, width, rng)
    w.conv("rpn.head.conv", outputs=rpn, inputs=stream)
    w.conv("rpn.head.cls_logits", inputs=rpn)
    w.conv("rpn.head.bbox_pred", inputs=rpn)
    w.linear_over_map("roi_heads.box_head.fc6", stream, 7 * 7)
    heads = sorted({n.split(".")[1] for n in tensors if ".keypoint_head" in n})
    for head in heads:
        w.conv(f"roi_heads.{head}.conv_fcn1", inputs=stream)
    for s in stages:
        s["widths"][0] = width
    what = f"the highest-resolution branch widened from {old} to {width} channels"
    save_widened(dst, tensors, metadata, config, f"out{width}", what)


if __name__ == "__main__":
    run(main, __doc__)
