#!/usr/bin/env python3
"""Converts HRNet's ImageNet checkpoint into rope-gpu backbone weights
(run by hand, not in CI).

    pip install torch safetensors
    python3 tools/convert_hrnet_imagenet.py hrnetv2_w32_imagenet_pretrained.pth hrnet_w32_imagenet.safetensors
    rope-gpu train --config faithful --pretrained-backbone hrnet_w32_imagenet.safetensors ...

The input is the state dict of HRNet-Image-Classification's cls_hrnet.py
(hrnetv2_w32_imagenet_pretrained.pth for ROPE's HRNet-W32). rope-gpu's
backbone keeps HRNet's names, so the mapping is a prefix:
`conv1.weight` -> `backbone.conv1.weight`, `layer1.0.downsample.1.running_var`
-> `backbone.layer1.0.downsample.1.running_var`,
`stage2.0.fuse_layers.1.0.0.0.weight` -> `backbone.stage2.0.fuse_layers.1.0.0.0.weight`.
Dropped:
- the classification head: incre_modules, downsamp_modules, final_layer,
  classifier;
- the last module's fusions into the lower-resolution branches
  (stage4.2.fuse_layers.1-3): only the head reads them, and ROPE's backbone
  (pose HRNet) keeps only the highest-resolution output there;
- batch norm's num_batches_tracked (int64; rope-gpu's momentum is fixed).
Everything else is written as float32; the metadata says what the file is.
"""
import re
import sys
from pathlib import Path

import torch
from safetensors.torch import save_file

HEAD = ("incre_modules.", "downsamp_modules.", "final_layer.", "classifier.")
FUSION = re.compile(r"stage(\d+)\.(\d+)\.fuse_layers\.(\d+)\.")


def convert(state):
    """Our names and float32 tensors of the backbone of a cls_hrnet state dict."""
    fusions = [FUSION.match(name) for name in state]
    last = max((int(m[1]), int(m[2])) for m in fusions if m)

    def unused(name, fusion):
        lower = fusion and (int(fusion[1]), int(fusion[2])) == last and fusion[3] != "0"
        return name.startswith(HEAD) or name.endswith(".num_batches_tracked") or lower

    return {
        "backbone." + name: tensor.float().contiguous()
        for (name, tensor), fusion in zip(state.items(), fusions)
        if not unused(name, fusion)
    }


def main(src, dst):
    state = torch.load(src, map_location="cpu")
    tensors = convert(state)
    width = tensors["backbone.transition1.0.0.weight"].shape[0]
    save_file(
        tensors,
        dst,
        metadata={
            "format": "rope-gpu backbone",
            "backbone": f"HRNet-W{width}",
            "source": Path(src).name,
            "names": "backbone. + cls_hrnet.py's state-dict names, classification head dropped",
        },
    )
    print(f"{dst}: HRNet-W{width}, {len(tensors)} tensors ({len(state) - len(tensors)} dropped)")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
