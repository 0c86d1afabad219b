#!/usr/bin/env python3
"""Averages rope-gpu weights files of one network, tensor by tensor (run by
hand, not in CI; no dependencies):

    python3 tools/average_weights.py averaged.safetensors a.safetensors b.safetensors ...

Checkpoints taken along the annealed end of one run sit in one basin, and
their mean lies nearer its floor than any of them (stochastic weight
averaging, Izmailov et al., UAI 2018). Batch-norm running statistics are
averaged like the rest: taken a few hundred steps apart, at a low rate, they
differ little. The output keeps the last input's metadata and records the
inputs under `averaged_from`.
"""
import json
import os
import sys
from array import array

from widen_keypoint_heads import read, write


def main(dst, sources):
    tensors, metadata = read(sources[-1])
    total = {name: array("d", values) for name, (_, values) in tensors.items()}
    for path in sources[:-1]:
        other, _ = read(path)
        if {n: s for n, (s, _) in other.items()} != {n: s for n, (s, _) in tensors.items()}:
            sys.exit(f"{path}: its tensors differ from {sources[-1]}'s (another network?)")
        for name, (_, values) in other.items():
            acc = total[name]
            for i, v in enumerate(values):
                acc[i] += v
    n = len(sources)
    averaged = {
        name: (tensors[name][0], array("f", (v / n for v in acc))) for name, acc in total.items()
    }
    metadata["averaged_from"] = json.dumps([os.path.basename(p) for p in sources])
    write(dst, averaged, metadata)
    print(f"{dst}: the mean of {n} files")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit("usage: average_weights.py OUT.safetensors IN.safetensors IN.safetensors...")
    main(sys.argv[1], sys.argv[2:])
