#!/usr/bin/env python3
"""Widens the keypoint heads of a rope-gpu weights file without changing what
the model computes, so that a trained model can go on training with more
capacity where it lacks it (run by hand, not in CI; no dependencies).

    python3 tools/widen_keypoint_heads.py weights/elbow.safetensors 64 wide.safetensors
    rope-gpu train --config <the widened config> --init-weights wide.safetensors ...

Net2Net widening (Chen et al., ICLR 2016): each new channel of a head conv
copies an old channel (drawn at random, seed 0); the next layer's weights for
an old channel are split evenly between it and its copies, so every sum is
unchanged. The copies' incoming weights get 1% (of the layer's RMS) of
Gaussian noise: identical copies would get identical gradients and never part.
The ReLU between the convs is applied per channel, so the copies pass through
it as the original does. The output is the input's metadata with
`keypoints.width` set and `-heads<width>` added to the config's name; every
other tensor is copied byte for byte.
"""
import json
import math
import os
import random
import struct
import sys
from array import array

NOISE = 0.01


def read(path):
    try:
        with open(path, "rb") as f:
            blob = f.read()
        (size,) = struct.unpack("<Q", blob[:8])
        header = json.loads(blob[8 : 8 + size])
    except (OSError, struct.error, ValueError) as e:
        sys.exit(f"{path}: not a readable safetensors file: {e}")
    metadata = header.pop("__metadata__", {})
    if "rope_config" not in metadata:
        sys.exit(f"{path}: not a rope-gpu weights file (no rope_config in its metadata)")
    tensors = {}
    for name, entry in header.items():
        if entry["dtype"] != "F32":
            sys.exit(f"{path}: {name} is {entry['dtype']}, expected F32")
        start, end = entry["data_offsets"]
        values = array("f")
        values.frombytes(blob[8 + size + start : 8 + size + end])
        tensors[name] = (entry["shape"], values)
    return tensors, metadata


def write(path, tensors, metadata):
    header, chunks, offset = {"__metadata__": metadata}, [], 0
    for name in sorted(tensors):
        shape, values = tensors[name]
        data = values.tobytes()
        header[name] = {"dtype": "F32", "shape": shape, "data_offsets": [offset, offset + len(data)]}
        chunks.append(data)
        offset += len(data)
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    with open(path + ".tmp", "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + b"".join(chunks))
    os.replace(path + ".tmp", path)


def remap(shape, values, outputs, inputs, input_axis):
    """New tensor with new[o, i, ...] = old[outputs[o], inputs[i], ...] / copies of inputs[i];
    the output axis is the other one of the first two."""
    copies = [inputs.count(c) for c in range(max(inputs) + 1)]
    new_shape = list(shape)
    new_shape[1 - input_axis], new_shape[input_axis] = len(outputs), len(inputs)
    inner = math.prod(shape[2:])
    new = array("f")
    for a in range(new_shape[0]):
        for b in range(new_shape[1]):
            o, i = (a, b) if input_axis == 1 else (b, a)
            src = (outputs[o], inputs[i]) if input_axis == 1 else (inputs[i], outputs[o])
            start = (src[0] * shape[1] + src[1]) * inner
            scale = 1.0 / copies[inputs[i]]
            new.extend(v * scale for v in values[start : start + inner])
    return new_shape, new


def channel_map(old, new, rng):
    """The old channels, then `new - old` copies of channels drawn at random."""
    return list(range(old)) + [rng.randrange(old) for _ in range(new - old)]


def select(values, channels):
    """A per-channel vector (bias, batch norm) for the widened channels."""
    return ([len(channels)], array("f", (values[c] for c in channels)))


def copy_rows(shape, weight, outputs, inputs, rng):
    """`remap` of a layer's [out, in, ...] weights, the copied output rows
    noised so that they can part from their originals."""
    new_shape, new = remap(shape, weight, outputs, inputs, input_axis=1)
    rms = math.sqrt(sum(v * v for v in weight) / len(weight))
    per_output = len(new) // len(outputs)
    for j in range(shape[0] * per_output, len(new)):
        new[j] += rng.gauss(0.0, NOISE * rms)
    return new_shape, new


def save_widened(dst, tensors, metadata, config, suffix, what):
    """Writes the widened tensors with `config`, renamed: no longer the named
    config it was."""
    config["name"] = f"{config['name']}-{suffix}"
    metadata["rope_config"] = json.dumps(config, separators=(",", ":"))
    write(dst, tensors, metadata)
    print(f"{dst}: {what}")


def run(main, usage):
    """`main(SRC, WIDTH, DST)` from the command line."""
    if len(sys.argv) != 4:
        sys.exit(usage)
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])


def widen_head(tensors, head, width, rng):
    prefix = f"roi_heads.keypoint_head{head}."
    convs = sorted(
        {name[len(prefix) :].split(".")[0] for name in tensors if name.startswith(prefix)},
        key=lambda conv: int(conv.removeprefix("conv_fcn")),
    )
    inputs = list(range(tensors[prefix + convs[0] + ".weight"][0][1]))
    for conv in convs:
        shape, weight = tensors[prefix + conv + ".weight"]
        old = shape[0]
        if width < old:
            sys.exit(f"the heads are {old} wide already; widening to {width} would narrow them")
        outputs = channel_map(old, width, rng)
        tensors[prefix + conv + ".weight"] = copy_rows(shape, weight, outputs, inputs, rng)
        _, bias = tensors[prefix + conv + ".bias"]
        tensors[prefix + conv + ".bias"] = select(bias, outputs)
        inputs = outputs
    # ConvTranspose2d weights are [in, out, kh, kw]
    name = f"roi_heads.keypoint_predictor{head}.kps_score_lowres.weight"
    shape, weight = tensors[name]
    tensors[name] = remap(shape, weight, list(range(shape[1])), inputs, input_axis=0)


def main(src, width, dst):
    if sys.byteorder != "little":
        sys.exit("safetensors is little-endian and array('f') is native: run this on a little-endian machine")
    tensors, metadata = read(src)
    config = json.loads(metadata["rope_config"])
    rng = random.Random(0)
    heads = sorted({int(n.split(".")[1].removeprefix("keypoint_head")) for n in tensors if ".keypoint_head" in n})
    for head in heads:
        widen_head(tensors, head, width, rng)
    config["keypoints"]["width"] = width
    save_widened(dst, tensors, metadata, config, f"heads{width}", f"heads {heads} widened to {width} channels")


if __name__ == "__main__":
    run(main, __doc__)
