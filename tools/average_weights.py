#!/usr/bin/env python3
"""Averages rope-gpu weights files of one network and object, tensor by
tensor (run by hand, not in CI; no dependencies):

    python3 tools/average_weights.py averaged.safetensors a.safetensors b.safetensors ...

Stochastic weight averaging (Izmailov et al., UAI 2018): checkpoints of one
run a few hundred steps apart, at a constant rate, bounce about one floor,
and their mean can lie nearer it than any of them. Whether it does is
measured, not assumed (weights/EXPERIMENTS.md, session 15: it helped at 2e-4 and
not at 4e-5). Batch-norm running statistics are averaged like the rest;
checkpoints this close differ little in them. The output keeps the last
input's metadata and records the inputs under `averaged_from`.
"""
import json
import os
import sys
from array import array

from widen_keypoint_heads import read, write

# What the weights mean: files that differ here are not one model's to average.
SAME = ("rope_config", "rope_object")


def main(dst, sources):
    tensors, metadata = read(sources[-1])
    shapes = {name: shape for name, (shape, _) in tensors.items()}
    total = {name: array("d", values) for name, (_, values) in tensors.items()}
    for path in sources[:-1]:
        other, theirs = read(path)
        if {name: shape for name, (shape, _) in other.items()} != shapes:
            sys.exit(f"{path}: its tensors differ from {sources[-1]}'s (another network?)")
        for key in SAME:
            if theirs.get(key) != metadata.get(key):
                sys.exit(f"{path}: its {key} differs from {sources[-1]}'s")
        for name, (_, values) in other.items():
            acc = total[name]
            for i, v in enumerate(values):
                acc[i] += v
    n = len(sources)
    averaged = {
        name: (shapes[name], array("f", (v / n for v in acc))) for name, acc in total.items()
    }
    metadata["averaged_from"] = json.dumps([os.path.basename(p) for p in sources])
    write(dst, averaged, metadata)
    print(f"{dst}: the mean of {n} files")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit("usage: average_weights.py OUT.safetensors IN.safetensors IN.safetensors...")
    main(sys.argv[1], sys.argv[2:])
