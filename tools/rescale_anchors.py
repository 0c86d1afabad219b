#!/usr/bin/env python3
"""Gives a rope-gpu weights or checkpoint file another RPN anchor size
without changing the boxes it proposes (run by hand, not in CI; no
dependencies):

    python3 tools/rescale_anchors.py weights/elbow.safetensors 80 elbow-a80.safetensors
    rope-gpu train --config elbow-a80.safetensors --init-weights elbow-a80.safetensors ...

Why: the spec's one anchor size, 32 network pixels, suits objects near that
size. A model run at a larger input scale sees its object larger (the elbow
at input scale 0.75: 55-114 px, median 79), so its best anchors overlap the
box by IoU 0.1-0.3: the RPN gets only the low-quality matches as positives
and must regress log-ratios of 1-1.5, and its box loss was 3-4x the 0.5
model's. Anchors near the object's size give it many IoU >= 0.7 positives.

The RPN predicts deltas relative to its anchors (box coder weights 1, 1, 1,
1): a box's centre is acx + dx * aw and its width aw * exp(dw). For an
anchor kx times wider (and ky times taller), dx / kx and dw - ln(kx) give
the same box, so the bbox_pred convolution's dx rows (weights and bias) are
divided by kx and its dw bias lowered by ln(kx), per anchor, with kx and ky
those of the rounded cell anchors as rope-gpu makes them. The config's
`rpn.anchor_sizes` becomes [SIZE]; every other tensor is copied byte for
byte.

A checkpoint's Adam moments of the dx rows are divided too, exp_avg by k
and exp_avg_sq by k^2: the RPN's loss is smooth-L1 of the delta minus its
target, both now divided by k, so in the loss's quadratic part (|error| <
1/9) the gradient of those rows is divided by k (in the linear part it is
unchanged: no rescaling is exact for both). The dw rows' error is the same
as before, and so are their moments.

Measured (weights/EXPERIMENTS.md, session 22): with 80 px anchors at input scale
0.75 the RPN's box loss fell to 0.03-0.04, but the box head's still rose at
the full rate, so the 0.75 detector's failure is not the anchors'.
"""
import json
import math
import struct
import sys

from widen_keypoint_heads import read, write

BBOX = "rpn.head.bbox_pred"


def cell_anchor_sides(size, ratios):
    """(width, height) of each cell anchor, ratio-major, rounded half to even
    like anchors.rs and torch.round."""
    sides = []
    size = f32(size)
    for ratio in ratios:
        h_ratio = f32(math.sqrt(f32(ratio)))
        w_ratio = f32(1.0 / h_ratio)
        w, h = f32(w_ratio * size), f32(h_ratio * size)
        sides.append((2 * round(f32(w / 2)), 2 * round(f32(h / 2))))
    return sides


def scale_centre_rows(values, per_channel, factors, power):
    """Divides the dx and dy channels' values (each channel `per_channel`
    long) by their factor to the `power`."""
    for channel, k in enumerate(factors):
        if channel % 4 < 2:  # dx, dy: relative to the anchor's side
            for i in range(channel * per_channel, (channel + 1) * per_channel):
                values[i] /= k**power


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def main(source, size, target):
    tensors, metadata = read(source)
    config = json.loads(metadata["rope_config"])
    rpn = config["rpn"]
    if len(rpn["anchor_sizes"]) != 1:
        sys.exit(f"{source}: {len(rpn['anchor_sizes'])} anchor sizes; this tool rescales one")
    old = cell_anchor_sides(rpn["anchor_sizes"][0], rpn["aspect_ratios"])
    new = cell_anchor_sides(size, rpn["aspect_ratios"])
    # per delta channel (anchor k, then dx, dy, dw, dh): the side it is relative to
    factors = [n[axis] / o[axis] for o, n in zip(old, new) for axis in (0, 1, 0, 1)]

    shape, weight = tensors[f"{BBOX}.weight"]
    rows = {"weight": len(weight) // shape[0], "bias": 1}
    for prefix, suffix, power in [("", "", 1), ("optimizer.", ".exp_avg", 1),
                                  ("optimizer.", ".exp_avg_sq", 2)]:
        for part, per_channel in rows.items():
            key = f"{prefix}{BBOX}.{part}{suffix}"
            if key in tensors:  # a weights file has no moments
                scale_centre_rows(tensors[key][1], per_channel, factors, power)
    bias = tensors[f"{BBOX}.bias"][1]
    for channel, k in enumerate(factors):
        if channel % 4 >= 2:  # dw, dh: log-ratios to the anchor's side
            bias[channel] -= math.log(k)

    rpn["anchor_sizes"] = [float(size)]
    metadata["rope_config"] = json.dumps(config, separators=(",", ":"))
    write(target, tensors, metadata)
    print(f"{target}: anchors {old} -> {new} (width, height per ratio)")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    try:
        size = float(sys.argv[2])
    except ValueError:
        size = math.nan
    if not size > 0 or math.isinf(size):
        sys.exit(f"{sys.argv[2]}: not an anchor size in pixels (a number > 0)")
    main(sys.argv[1], size, sys.argv[3])
