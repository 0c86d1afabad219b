#!/usr/bin/env python3
"""Summarises a training log (train_log.jsonl of a `rope-gpu train --out` folder).

    python3 tools/train_log_summary.py runs/elbow13/train_log.jsonl [WINDOW [PARENT_LOG]]

Prints the mean of every loss part over windows of WINDOW steps (default
500), then each validation, then the steps' wall time (logs of session 38
on carry it): the median and 5th-95th percentile of a step, the total,
and the pauses in it (a step over 10x the median: a stopped run, or a
machine busy with something else) in a total of their own. Single steps
are too noisy to compare runs by (batches of 4 images); window means are
what weights/EXPERIMENTS.md quotes.
The columns are the loss parts the log has (an mv1 / mv2 run has one
keypoint head).

With PARENT_LOG, the log of the run this one branched from
(tools/branch_run.py), the means are of this run's loss minus the
parent's, over the steps both ran after the branch: the two saw the same
batches there, so the difference is far less noisy than either run's loss.
"""
import json
import sys

PARTS = ["keypoint_1", "keypoint_2", "keypoint_3", "box_classifier", "box_regression",
         "rpn_objectness", "rpn_box", "loss"]
USAGE = ("usage: python3 tools/train_log_summary.py TRAIN_LOG.jsonl "
         "[WINDOW, a whole number of steps > 0 [PARENT_LOG.jsonl]]")


def read(path):
    steps, validations = {}, {}
    try:
        with open(path) as f:
            for number, line in enumerate(f, 1):
                try:
                    row = json.loads(line)
                except json.JSONDecodeError as e:
                    sys.exit(f"{path}:{number}: not a JSON line ({e})")
                if "validation" in row:
                    validations[row["step"]] = row["validation"]
                elif "step" in row:
                    steps[row["step"]] = row
    except OSError as e:
        sys.exit(f"{path}: cannot read ({e.strerror})")
    return steps, validations


def main():
    if len(sys.argv) not in (2, 3, 4):
        sys.exit(USAGE)
    window = sys.argv[2] if len(sys.argv) >= 3 else "500"
    if not window.isdigit() or int(window) == 0:
        sys.exit(f"window {window!r}: {USAGE}")
    window = int(window)
    steps, validations = read(sys.argv[1])
    if len(sys.argv) == 4:
        parent, _ = read(sys.argv[3])
        # the steps before the branch are the parent's own lines, copied
        steps = {s: {k: v - parent[s][k] if k in PARTS else v for k, v in row.items()}
                 for s, row in steps.items() if s in parent and row != parent[s]}
    if not steps:
        sys.exit(f"{sys.argv[1]}: no training steps logged" + (" after the branch" if len(sys.argv) == 4 else ""))
    parts = [p for p in PARTS if all(p in row for row in steps.values())]
    print("steps".ljust(13) + "".join(p.rjust(15) for p in parts + ["lr"]))
    for start in range(0, max(steps) + 1, window):
        rows = [steps[s] for s in range(start, start + window) if s in steps]
        if rows:
            means = [sum(r[p] for r in rows) / len(rows) for p in parts]
            label = f"{start}-{start + len(rows) - 1}"
            print(label.ljust(13) + "".join(f"{m:15.4f}" for m in means) + f"{rows[-1]['lr']:15.2e}")
    for step, v in sorted(validations.items()):
        print(f"validation at step {step}: {v['landmark_error_px']:.2f} px, "
              f"detected {100 * v['detection_rate']:.1f}% of {v['images']} images")
    print_step_times(steps)


def print_step_times(steps):
    timed = {s: row["step_s"] for s, row in steps.items() if "step_s" in row}
    if not timed:
        print("step times: none logged (logs before session 38 have only images_per_s)")
        return
    ordered = sorted(timed.values())
    median = ordered[len(ordered) // 2]
    pauses = {s: t for s, t in sorted(timed.items()) if t > 10 * median}
    running = [t for t in ordered if t <= 10 * median]

    def percentile(p):
        return running[round(p * (len(running) - 1))]

    line = (f"step times of {len(timed)} steps: median {median:.2f} s, 5th-95th percentile "
            f"{percentile(0.05):.2f}-{percentile(0.95):.2f} s, {sum(running) / 60:.1f} min of steps")
    if pauses:
        listed = ", ".join(f"step {s}: {t:.0f} s" for s, t in pauses.items())
        line += f" and {sum(pauses.values()) / 60:.1f} min of pauses ({listed})"
    print(line)


if __name__ == "__main__":
    main()
