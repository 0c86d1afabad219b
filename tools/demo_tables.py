#!/usr/bin/env python3
"""Prints weights/README.md's demo tables of one weights file.

    python3 tools/demo_tables.py runs/mugdemo38

reads the `rope-gpu demo --out` folders PREFIX-20, PREFIX-100 and
PREFIX-300 (`demo --images N`) and PREFIX-300u (`demo --images 300
--pose uncertainty`), each with eval_clean/ and eval_occluded/, and
prints the two tables weights/README.md gives a shipped file (every set's
measures; the spec pose against the uncertainty-weighted one), then the
network's time per image. The tables are read from the reports, never
typed from another script's output: "head 1" is the report's landmark
source "head 1 (all landmarks)", "filtered" its "filtered (--pose spec)".
"""
import json
import sys

from compare_evals import landmark_sources

SIZES = (20, 100, 300)
KINDS = ("clean", "occluded")


def report(folder, kind):
    path = f"{folder}/eval_{kind}/eval.json"
    try:
        with open(path) as f:
            j = json.load(f)
    except OSError as e:
        sys.exit(f"{path}: cannot read ({e.strerror}); make it with rope-gpu demo --out {folder}")
    except json.JSONDecodeError as e:
        sys.exit(f"{path}: not JSON ({e})")
    missing = {"head 1", "filtered"} - landmark_sources(j).keys()
    if missing:
        sys.exit(f"{path}: no landmark source {sorted(missing)[0]!r} in its report")
    return j


def percent(value):
    """A rate as the tables print it: whole numbers without decimals."""
    return f"{value:.0f}%" if value == round(value) else f"{value:.1f}%"


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: python3 tools/demo_tables.py PREFIX (the folders PREFIX-20, -100, -300, -300u)")
    prefix = sys.argv[1]
    folders = [f"{prefix}-{size}" for size in SIZES] + [f"{prefix}-300u"]
    reports = {(folder, kind): report(folder, kind) for folder in folders for kind in KINDS}
    print("| test set | images | detected (IoU >= 0.5) | ADD(-S) | ADD-S | AUC ADD(-S) | AUC ADD-S "
          "| landmark residual r (px), head 1 / filtered |")
    print("|---|---|---|---|---|---|---|---|")
    for size in SIZES:
        digits = 2 if size == 300 else 1
        for kind in KINDS:
            j = reports[(f"{prefix}-{size}", kind)]
            a = j["summary"]["average"]
            source = landmark_sources(j)
            label = "occluded (visible 30-80%)" if kind == "occluded" and size == 20 else kind
            print(f"| {label} | {size} | {percent(j['detected_percent'])} "
                  f"({percent(j['detected_iou50_percent'])}) "
                  f"| {a['add_or_add_s']:.{digits}f}% | {a['add_s']:.{digits}f}% "
                  f"| {a['auc_add_or_add_s']:.2f} | {a['auc_add_s']:.2f} "
                  f"| {source['head 1']['mean_residual_px']:.2f} / "
                  f"{source['filtered']['mean_residual_px']:.2f} |")
    print()
    print("| test set | pose | ADD(-S) | ADD-S | AUC ADD(-S) | AUC ADD-S | 2D projection (5 px) | 5 cm 5 deg |")
    print("|---|---|---|---|---|---|---|---|")
    for kind in KINDS:
        for folder in (f"{prefix}-300", f"{prefix}-300u"):
            j = reports[(folder, kind)]
            a = j["summary"]["average"]
            print(f"| {kind} | {j['pose_method']} | {a['add_or_add_s']:.2f}% | {a['add_s']:.2f}% "
                  f"| {a['auc_add_or_add_s']:.2f} | {a['auc_add_s']:.2f} "
                  f"| {a['projection_2d']:.2f}% | {a['rotation_translation']:.2f}% |")
    print()
    for folder in (f"{prefix}-100", f"{prefix}-300", f"{prefix}-300u"):
        ms = [reports[(folder, kind)]["timings_ms"]["network"] for kind in KINDS]
        print(f"{folder}: network {ms[0]:.1f} ms per image clean, {ms[1]:.1f} occluded")


if __name__ == "__main__":
    main()
