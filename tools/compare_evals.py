#!/usr/bin/env python3
"""Is one weights file's AUC ADD(-S) ahead of another's by more than the test set's noise?

    python3 tools/compare_evals.py EVAL_A EVAL_B [EVAL_A EVAL_B ...]

Each pair is two `rope-gpu eval --out` folders of the same images. From their
eval.json's per-image ADD(-S) errors (null, a failure, where eval found no
detection or pose) it gives eval's AUC (0-100 mm, 51 thresholds) and a paired
bootstrap: 2000 resamples of the images, the same images for both files, give
a 95% interval for B - A. With several pairs the images of each set are
resampled apart and the interval is also given for the sum, the score by which
weights/README chooses files. Each file's cell of weights/README's choice
tables is printed under its pair, read from the same eval.json.

Deterministic: each set's resamples are seeded by its path, so a set's
interval does not depend on the other pairs given.
"""
import bisect
import json
import math
import os
import random
import sys

RESAMPLES = 2000


def fail(message):
    sys.exit(f"compare_evals: {message}")


def landmark_sources(report):
    """eval.json's landmark sources by the name before their note: "head 1",
    "head 2", "filtered", "weighted"."""
    return {s["source"].split(" (")[0]: s for s in report["landmark_sources"]}


def cell(report):
    """ADD(-S) spec / weighted pose, ADD-S, AUC ADD(-S) / ADD-S, head-1 / filtered
    landmark error, boxes at IoU >= 0.5: a cell of weights/README's choice tables.
    ADD-S and the AUCs are of the pose the eval ran (named when not the spec's)."""
    pose = report["summary"]["average"]
    source = landmark_sources(report)
    method = "" if report["pose_method"] == "spec" else f" (--pose {report['pose_method']})"
    return (f"{source['filtered']['add_or_add_s']:.1f}% / "
            f"{source['weighted']['add_or_add_s']:.1f}%, "
            f"{pose['add_s']:.1f}%, {pose['auc_add_or_add_s']:.2f} / {pose['auc_add_s']:.2f}"
            f"{method}, {source['head 1']['mean_residual_px']:.2f} / "
            f"{source['filtered']['mean_residual_px']:.2f} px; "
            f"IoU >= 0.5 {report['detected_iou50_percent']:.1f}%")


def read_eval(eval_dir):
    """eval.json's test set, its AUC settings, the error per (scene, image) and its cell."""
    path = os.path.join(eval_dir, "eval.json")
    try:
        with open(path) as f:
            report = json.load(f)
    except (OSError, ValueError) as e:
        fail(f"{path}: {e}")
    if "per_image" not in report:
        fail(f"{path}: no per-image errors (written by an older rope-gpu): run eval again")
    try:
        config = report["summary"]["config"]
        errors = {(e["scene_id"], e["im_id"]): e["add_or_add_s_mm"] for e in report["per_image"]}
        test_set = (report["data"], report["obj_id"])
        settings = (config["auc_max_mm"], config["auc_steps"])
        table_cell = cell(report)
    except (KeyError, TypeError) as e:
        fail(f"{path}: not an eval report ({e!r})")
    if not errors:
        fail(f"{path}: no images")
    errors = {i: math.inf if e is None else e for i, e in errors.items()}
    return test_set, settings, errors, table_cell


def auc(errors, max_mm, steps):
    """eval's AUC (src/eval/auc.rs): accuracy (errors strictly below t) by trapezoids, 0..100."""
    ranked = sorted(errors)
    curve = [bisect.bisect_left(ranked, max_mm * k / (steps - 1)) / len(ranked)
             for k in range(steps)]
    return 100.0 * sum((a + b) / 2 for a, b in zip(curve, curve[1:])) / (steps - 1)


def interval(differences):
    ranked = sorted(differences)
    low, high = ranked[int(0.025 * len(ranked))], ranked[int(0.975 * len(ranked)) - 1]
    below = sum(d <= 0 for d in ranked) / len(ranked)
    return f"95% interval [{low:+.2f}, {high:+.2f}], B <= A in {100 * below:.1f}% of resamples"


def main(argv):
    if len(argv) < 2 or len(argv) % 2:
        fail("usage: compare_evals.py EVAL_A EVAL_B [EVAL_A EVAL_B ...]")
    sums = [0.0] * RESAMPLES
    total = 0.0
    for a, b in zip(argv[0::2], argv[1::2]):
        (set_a, settings, by_image_a, cell_a), (set_b, settings_b, by_image_b, cell_b) = \
            read_eval(a), read_eval(b)
        if set_a != set_b or settings != settings_b or by_image_a.keys() != by_image_b.keys():
            fail(f"{a} and {b} did not score the same images of one object the same way")
        images = sorted(by_image_a)
        ea, eb = [by_image_a[i] for i in images], [by_image_b[i] for i in images]
        rng, n, differences = random.Random(os.path.normpath(set_a[0])), len(images), []
        for k in range(RESAMPLES):
            chosen = [rng.randrange(n) for _ in range(n)]
            d = auc([eb[i] for i in chosen], *settings) - auc([ea[i] for i in chosen], *settings)
            differences.append(d)
            sums[k] += d
        auc_a, auc_b = auc(ea, *settings), auc(eb, *settings)
        total += auc_b - auc_a
        print(f"{set_a[0]} ({n} images): A {auc_a:.2f}, B {auc_b:.2f}, "
              f"B - A {auc_b - auc_a:+.2f}, {interval(differences)}")
        print(f"  A: {cell_a}\n  B: {cell_b}")
    if len(argv) > 2:
        print(f"sum: B - A {total:+.2f}, {interval(sums)}")


if __name__ == "__main__":
    main(sys.argv[1:])
