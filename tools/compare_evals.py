#!/usr/bin/env python3
"""Is one weights file's AUC ADD ahead of another's by more than the test set's noise?

    python3 tools/compare_evals.py DATA EVAL_A EVAL_B [DATA EVAL_A EVAL_B ...]

Each triple is a BOP test set (`synth --out DATA`) and two `rope-gpu eval --out`
folders of it. From their results_bop.csv it computes every image's ADD error
(a missed image counts as a failure, as eval counts it) and the AUC eval reports
(0-100 mm, 51 thresholds), then a paired bootstrap: 2000 resamples of the
images, the same images for both files, give a 95% interval for B - A. With
several triples the images of each set are resampled apart and the interval is
also given for the sum, the score by which weights/README chooses files.

Only for asymmetric objects (ADD, not ADD-S): it refuses a models_info.json
that declares symmetries. Deterministic: the resamples are seeded.
"""
import bisect
import json
import math
import os
import random
import struct
import sys

RESAMPLES = 2000
AUC_MAX_MM = 100.0
AUC_STEPS = 51

PLY_TYPES = {"char": "b", "uchar": "B", "short": "h", "ushort": "H", "int": "i",
             "uint": "I", "float": "f", "double": "d", "int8": "b", "uint8": "B",
             "int16": "h", "uint16": "H", "int32": "i", "uint32": "I",
             "float32": "f", "float64": "d"}


def fail(message):
    sys.exit(f"compare_evals: {message}")


def read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        fail(f"{path}: {e}")


def ply_vertices(path):
    """The x, y, z of every vertex of a binary little-endian PLY (what synth writes)."""
    try:
        data = open(path, "rb").read()
    except OSError as e:
        fail(f"{path}: {e}")
    end = data.find(b"end_header\n")
    if end < 0:
        fail(f"{path}: no PLY header")
    header = data[:end].decode("ascii", "replace").split("\n")
    if "format binary_little_endian 1.0" not in header:
        fail(f"{path}: only binary little-endian PLY is read")
    count, props, in_vertex = 0, [], False
    for line in header:
        words = line.split()
        if words[:1] == ["element"]:
            in_vertex = words[1] == "vertex"
            if in_vertex:
                count = int(words[2])
        elif words[:1] == ["property"] and in_vertex:
            if words[1] == "list" or words[1] not in PLY_TYPES:
                fail(f"{path}: unsupported vertex property '{line}'")
            props.append((words[2], PLY_TYPES[words[1]]))
    layout = "<" + "".join(t for _, t in props)
    names = [n for n, _ in props]
    if not {"x", "y", "z"} <= set(names):
        fail(f"{path}: vertices lack x, y or z")
    xyz = [names.index(c) for c in "xyz"]
    stride, start = struct.calcsize(layout), end + len(b"end_header\n")
    if len(data) < start + stride * count:
        fail(f"{path}: truncated ({count} vertices declared)")
    rows = struct.iter_unpack(layout, data[start:start + stride * count])
    return [tuple(row[i] for i in xyz) for row in rows]


def add_errors(data_dir, eval_dir):
    """ADD error (mm) per test image, in a fixed order: (scene, image) sorted."""
    report = read_json(os.path.join(eval_dir, "eval.json"))
    obj = report["obj_id"]
    info = read_json(os.path.join(data_dir, "models", "models_info.json")).get(str(obj))
    if info is None:
        fail(f"{data_dir}/models/models_info.json: no object {obj}")
    if info.get("symmetries_discrete") or info.get("symmetries_continuous"):
        fail(f"object {obj} is symmetric: its score uses ADD-S, which this tool does not compute")
    points = ply_vertices(os.path.join(data_dir, "models", f"obj_{obj:06d}.ply"))

    estimates = {}
    csv = os.path.join(eval_dir, "results_bop.csv")
    try:
        lines = open(csv).read().splitlines()[1:]
    except OSError as e:
        fail(f"{csv}: {e}")
    for number, line in enumerate(lines, start=2):
        fields = line.split(",")
        try:
            scene, image, obj_id = (int(v) for v in fields[:3])
            rotation = [float(v) for v in fields[4].split()]
            translation = [float(v) for v in fields[5].split()]
        except (ValueError, IndexError):
            fail(f"{csv}:{number}: not a BOP result row")
        if obj_id == obj and len(rotation) == 9 and len(translation) == 3:
            estimates[(scene, image)] = (rotation, translation)

    errors = []
    test = os.path.join(data_dir, "test")
    for scene_dir in sorted(os.listdir(test)):
        truth = read_json(os.path.join(test, scene_dir, "scene_gt.json"))
        for image in sorted(truth, key=int):
            gt = next((g for g in truth[image] if g["obj_id"] == obj), None)
            if gt is None:
                continue
            estimate = estimates.get((int(scene_dir), int(image)))
            errors.append(math.inf if estimate is None else add(points, estimate, gt))
    if not errors:
        fail(f"{data_dir}: no test image shows object {obj}")
    return errors


def add(points, estimate, gt):
    rotation, translation = estimate
    dr = [a - b for a, b in zip(rotation, gt["cam_R_m2c"])]
    dt = [a - b for a, b in zip(translation, gt["cam_t_m2c"])]
    total = 0.0
    for x, y, z in points:
        total += math.sqrt(sum((dr[3 * r] * x + dr[3 * r + 1] * y + dr[3 * r + 2] * z + dt[r]) ** 2
                               for r in range(3)))
    return total / len(points)


def auc(errors):
    """eval's AUC: accuracy (errors strictly below t) integrated by trapezoids, 0..100."""
    ranked = sorted(errors)
    curve = [bisect.bisect_left(ranked, AUC_MAX_MM * k / (AUC_STEPS - 1)) / len(ranked)
             for k in range(AUC_STEPS)]
    return 100.0 * sum((a + b) / 2 for a, b in zip(curve, curve[1:])) / (AUC_STEPS - 1)


def interval(differences):
    ranked = sorted(differences)
    low, high = ranked[int(0.025 * len(ranked))], ranked[int(0.975 * len(ranked)) - 1]
    below = sum(d <= 0 for d in ranked) / len(ranked)
    return f"95% interval [{low:+.2f}, {high:+.2f}], B <= A in {100 * below:.1f}% of resamples"


def main(argv):
    if len(argv) < 3 or len(argv) % 3:
        fail("usage: compare_evals.py DATA EVAL_A EVAL_B [DATA EVAL_A EVAL_B ...]")
    sets = []
    for data_dir, a, b in zip(argv[0::3], argv[1::3], argv[2::3]):
        ea, eb = add_errors(data_dir, a), add_errors(data_dir, b)
        sets.append((data_dir, ea, eb))
    rng = random.Random(0)
    sums = [0.0] * RESAMPLES
    for data_dir, ea, eb in sets:
        n, differences = len(ea), []
        for k in range(RESAMPLES):
            chosen = [rng.randrange(n) for _ in range(n)]
            d = auc([eb[i] for i in chosen]) - auc([ea[i] for i in chosen])
            differences.append(d)
            sums[k] += d
        print(f"{data_dir} ({n} images): A {auc(ea):.2f}, B {auc(eb):.2f}, "
              f"B - A {auc(eb) - auc(ea):+.2f}, {interval(differences)}")
    if len(sets) > 1:
        total = sum(auc(eb) - auc(ea) for _, ea, eb in sets)
        print(f"sum: B - A {total:+.2f}, {interval(sums)}")


if __name__ == "__main__":
    main(sys.argv[1:])
