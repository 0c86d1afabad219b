#!/usr/bin/env python3
"""Branches a training run at one of its checkpoints, optionally with other
config settings (run by hand, not in CI; no dependencies):

    python3 tools/branch_run.py CHECKPOINT RUN_LOG NEW_DIR [KEY=VALUE ...]
    # e.g. the long run at step 4000, its input scale raised to 0.75:
    python3 tools/branch_run.py runs/elbow20/at-4000.safetensors runs/elbow20/train_log.jsonl \
        runs/elbow20s75 input_scale=0.75

NEW_DIR gets the checkpoint, the run's log (a resumed run keeps only its
steps before the checkpoint's) and `config.json`, the checkpoint's config with
the settings changed. `rope-gpu train --config NEW_DIR/config.json --resume
--out NEW_DIR`, with the parent run's seed, steps and rate, then goes on from
the checkpoint's weights, optimiser state and step on the same batches: the
branch and its parent differ only in the changed settings, so their logs
compare step by step. A setting is a top-level key of the config, its value
JSON (input_scale=0.75, or a whole section such as rpn={...}); only settings
that leave every parameter's shape alone keep the checkpoint loadable.
"""
import json
import os
import shutil
import sys

from widen_keypoint_heads import read, write


def branch(checkpoint, run_log, new_dir, edit):
    """NEW_DIR from `checkpoint` and its run's log, `edit(tensors, metadata,
    config)` applied first; returns the checkpoint's step."""
    tensors, metadata = read(checkpoint)
    config = json.loads(metadata["rope_config"])
    edit(tensors, metadata, config)
    metadata["rope_config"] = json.dumps(config, separators=(",", ":"))
    os.makedirs(new_dir, exist_ok=True)
    write(os.path.join(new_dir, "checkpoint.safetensors"), tensors, metadata)
    shutil.copyfile(run_log, os.path.join(new_dir, "train_log.jsonl"))
    with open(os.path.join(new_dir, "config.json"), "w") as f:
        json.dump(config, f, indent=1)
    return metadata.get("step")


def main(checkpoint, run_log, new_dir, settings):
    def change(tensors, metadata, config):
        for setting in settings:
            key, sep, value = setting.partition("=")
            if not sep or key not in config:
                sys.exit(f"{setting}: not KEY=VALUE with KEY one of {sorted(config)}")
            try:
                config[key] = json.loads(value)
            except ValueError as e:
                sys.exit(f"{setting}: the value is not JSON: {e}")

    step = branch(checkpoint, run_log, new_dir, change)
    print(f"{new_dir}: step {step} of {checkpoint}, with {settings}")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:])
