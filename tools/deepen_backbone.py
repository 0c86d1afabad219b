#!/usr/bin/env python3
"""Adds a stage to the backbone of a training checkpoint without changing what
the model computes (run by hand, not in CI; no dependencies):

    python3 tools/deepen_backbone.py CHECKPOINT RUN_LOG NEW_DIR
    rope-gpu train --config NEW_DIR/config.json --resume --out NEW_DIR ...

The new stage has one more branch, at half the resolution and twice the
width of the last, and one module of one BasicBlock per branch: HRNet's next
stage, which gives the heads' map a wider receptive field. NEW_DIR is a
branch of the run as tools/branch_run.py makes one, so the deepened run and
its parent train on the same batches and their logs compare step by step.

What is new starts at zero where it adds into an existing stream: the last
batch norm of each new block and of each new fusion path has gamma 0 (beta
is 0), so each block gives its input back (relu of a non-negative map) and
each fusion adds nothing. The new branch's transition and every new
convolution start as the model's own initialisation would (normal, std
0.001; batch norm 1, 0). New parameters get zero Adam moments and a step
count of 0, so Adam treats them as fresh; everything else is kept byte for
byte.
"""
import json
import random
import sys
from array import array

from branch_run import branch

CONV_STD = 0.001


class Grower:
    def __init__(self, tensors, steps, rng):
        self.tensors, self.steps, self.rng = tensors, steps, rng

    def param(self, name, shape, values):
        if name in self.tensors:
            sys.exit(f"{name} exists already: the checkpoint is not the stage's predecessor")
        self.tensors[name] = (shape, values)
        count = len(values)
        for moment in ("exp_avg", "exp_avg_sq"):
            self.tensors[f"optimizer.{name}.{moment}"] = (shape, array("f", bytes(4 * count)))
        self.steps[name] = 0

    def conv(self, name, outputs, inputs, k):
        values = array("f", (self.rng.gauss(0.0, CONV_STD) for _ in range(outputs * inputs * k * k)))
        self.param(name + ".weight", [outputs, inputs, k, k], values)

    def batch_norm(self, name, channels, gamma):
        self.param(name + ".weight", [channels], array("f", [gamma] * channels))
        self.param(name + ".bias", [channels], array("f", [0.0] * channels))
        self.tensors[name + ".running_mean"] = ([channels], array("f", [0.0] * channels))
        self.tensors[name + ".running_var"] = ([channels], array("f", [1.0] * channels))

    def conv_bn(self, name, outputs, inputs, k, gamma=1.0):
        """torch's Sequential(conv, bn) at `name`.0, `name`.1."""
        self.conv(name + ".0", outputs, inputs, k)
        self.batch_norm(name + ".1", outputs, gamma)

    def basic_block(self, name, width):
        self.conv(name + ".conv1", width, width, 3)
        self.batch_norm(name + ".bn1", width, 1.0)
        self.conv(name + ".conv2", width, width, 3)
        self.batch_norm(name + ".bn2", width, 0.0)

    def fusion(self, name, widths, i, j):
        """Branch j into output i (hrnet.rs `Fuse`), its last batch norm at 0."""
        if j > i:
            self.conv_bn(name, widths[i], widths[j], 1, gamma=0.0)
            return
        for t in range(i - j):
            last = t + 1 == i - j
            out = widths[i] if last else widths[j]
            self.conv_bn(f"{name}.{t}", out, widths[j], 3, gamma=0.0 if last else 1.0)


def adam_steps_by_name(tensors, metadata):
    """The checkpoint's Adam step counts by parameter name. An older
    checkpoint lists them in the model's parameter order, which only rope-gpu
    knows; that list is usable here only when every count is the same."""
    steps = json.loads(metadata["adam_steps"])
    if isinstance(steps, dict):
        return steps
    if len(set(steps)) != 1:
        sys.exit("Adam step counts differ between parameters and are listed by order: "
                 "resume the run once with the current rope-gpu to save them by name")
    params = [n[len("optimizer."):-len(".exp_avg")] for n in tensors
              if n.startswith("optimizer.") and n.endswith(".exp_avg")]
    return {name: steps[0] for name in params}


def deepen(tensors, metadata, config):
    stages = config["backbone"]["stages"]
    if not stages:
        sys.exit("the backbone has no stage to follow")
    old = stages[-1]["widths"]
    widths = old + [2 * old[-1]]
    steps = adam_steps_by_name(tensors, metadata)
    grow = Grower(tensors, steps, random.Random(0))
    # the old last stage's last module now feeds every branch, not only the first
    last = f"backbone.stage{len(stages) + 1}.{stages[-1]['modules'] - 1}.fuse_layers"
    for i in range(1, len(old)):
        for j in range(len(old)):
            if j != i:
                grow.fusion(f"{last}.{i}.{j}", old, i, j)
    new = len(stages) + 2
    grow.conv_bn(f"backbone.transition{new - 1}.{len(old)}.0", widths[-1], old[-1], 3)
    for b, w in enumerate(widths):
        grow.basic_block(f"backbone.stage{new}.0.branches.{b}.0", w)
    for j in range(1, len(widths)):
        grow.fusion(f"backbone.stage{new}.0.fuse_layers.0.{j}", widths, 0, j)
    stages.append({"modules": 1, "blocks": 1, "widths": widths})
    config["name"] += f"-stage{new}"
    metadata["adam_steps"] = json.dumps(steps, separators=(",", ":"))


def main(checkpoint, run_log, new_dir):
    step = branch(checkpoint, run_log, new_dir, deepen)
    print(f"{new_dir}: step {step} of {checkpoint}, one stage deeper")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
