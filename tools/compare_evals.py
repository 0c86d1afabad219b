#!/usr/bin/env python3
"""Is one weights file's AUC ADD ahead of another's by more than the test set's noise?

    python3 tools/compare_evals.py EVAL_A EVAL_B [EVAL_A EVAL_B ...]

Each pair is two `rope-gpu eval --out` folders of one test set, run from this
directory (their eval.json names the set by the path eval was given). From
their results_bop.csv it computes every image's ADD error (a missed image or a
non-finite pose counts as a failure, as eval counts it) and the AUC eval
reports (0-100 mm, 51 thresholds), then a paired bootstrap: 2000 resamples of
the images, the same images for both files, give a 95% interval for B - A.
With several pairs the images of each set are resampled apart and the
interval is also given for the sum, the score by which weights/README
chooses files.

Only for asymmetric objects (ADD, not ADD-S): it refuses a models_info.json
that declares symmetries, and an eval run on part of the set (--visib,
--scenes, --limit). Deterministic: each set's resamples are seeded by its
path, so a set's interval does not depend on the other pairs given.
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
    """The x, y, z of every vertex of a binary little-endian PLY whose first element is
    the vertices (what synth and BOP write)."""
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
    elements = [line.split() for line in header if line.startswith("element ")]
    if not elements or elements[0][1] != "vertex" or len(elements[0]) != 3:
        fail(f"{path}: the first element is not the vertices")
    count, props, in_vertex = int(elements[0][2]), [], False
    for line in header:
        words = line.split()
        if words[:1] == ["element"]:
            in_vertex = words[1] == "vertex"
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


def field(record, key, where):
    if key not in record:
        fail(f"{where}: no '{key}'")
    return record[key]


def estimates_of(eval_dir, obj):
    """(scene, image) -> (R, t) of the object, from eval's results_bop.csv."""
    csv = os.path.join(eval_dir, "results_bop.csv")
    try:
        lines = open(csv).read().splitlines()
    except OSError as e:
        fail(f"{csv}: {e}")
    if not lines or lines[0] != "scene_id,im_id,obj_id,score,R,t,time":
        fail(f"{csv}: not a BOP results CSV (header)")
    estimates = {}
    for number, line in enumerate(lines[1:], start=2):
        fields = line.split(",")
        try:
            scene, image, obj_id = (int(v) for v in fields[:3])
            rotation = [float(v) for v in fields[4].split()]
            translation = [float(v) for v in fields[5].split()]
        except (ValueError, IndexError):
            fail(f"{csv}:{number}: not a BOP result row")
        if len(rotation) != 9 or len(translation) != 3:
            fail(f"{csv}:{number}: R needs 9 numbers and t 3")
        if obj_id == obj and all(map(math.isfinite, rotation + translation)):
            estimates[(scene, image)] = (rotation, translation)
    return estimates


def add_errors(eval_dir):
    """The test set's path, and the ADD error (mm) per image in (scene, image) order."""
    where = os.path.join(eval_dir, "eval.json")
    report = read_json(where)
    data_dir, split, obj = (field(report, k, where) for k in ("data", "split", "obj_id"))
    if report.get("visib_fract") is not None:
        fail(f"{where}: eval ran on part of the set (--visib)")
    info_path = os.path.join(data_dir, "models", "models_info.json")
    info = read_json(info_path).get(str(obj))
    if info is None:
        fail(f"{info_path}: no object {obj}")
    if info.get("symmetries_discrete") or info.get("symmetries_continuous"):
        fail(f"object {obj} is symmetric: its score uses ADD-S, which this tool does not compute")
    points = ply_vertices(os.path.join(data_dir, "models", f"obj_{obj:06d}.ply"))
    estimates = estimates_of(eval_dir, obj)

    errors = []
    split_dir = os.path.join(data_dir, split)
    try:
        scenes = sorted(d for d in os.listdir(split_dir) if d.isdigit())
    except OSError as e:
        fail(f"{split_dir}: {e}")
    for scene in scenes:
        truth_path = os.path.join(split_dir, scene, "scene_gt.json")
        truth = read_json(truth_path)
        for image in sorted(truth, key=int):
            gt = next((g for g in truth[image] if g.get("obj_id") == obj), None)
            if gt is None:
                continue
            pose = (field(gt, "cam_R_m2c", truth_path), field(gt, "cam_t_m2c", truth_path))
            estimate = estimates.get((int(scene), int(image)))
            errors.append(math.inf if estimate is None else add(points, estimate, pose))
    if len(errors) != field(report, "images", where):
        fail(f"{where}: eval scored {report['images']} images, {split_dir} shows object "
             f"{obj} in {len(errors)} (--scenes or --limit?)")
    return data_dir, errors


def add(points, estimate, truth):
    """Mean distance between the model's points under the two poses (R row-major)."""
    (rotation, translation), (rotation_gt, translation_gt) = estimate, truth
    dr = [a - b for a, b in zip(rotation, rotation_gt)]
    dt = [a - b for a, b in zip(translation, translation_gt)]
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
    if len(argv) < 2 or len(argv) % 2:
        fail("usage: compare_evals.py EVAL_A EVAL_B [EVAL_A EVAL_B ...]")
    sums = [0.0] * RESAMPLES
    total = 0.0
    for a, b in zip(argv[0::2], argv[1::2]):
        (data_a, ea), (data_b, eb) = add_errors(a), add_errors(b)
        if os.path.normpath(data_a) != os.path.normpath(data_b):
            fail(f"{a} scored {data_a}, {b} scored {data_b}: not the same test set")
        rng, n, differences = random.Random(os.path.normpath(data_a)), len(ea), []
        for k in range(RESAMPLES):
            chosen = [rng.randrange(n) for _ in range(n)]
            d = auc([eb[i] for i in chosen]) - auc([ea[i] for i in chosen])
            differences.append(d)
            sums[k] += d
        total += auc(eb) - auc(ea)
        print(f"{data_a} ({n} images): A {auc(ea):.2f}, B {auc(eb):.2f}, "
              f"B - A {auc(eb) - auc(ea):+.2f}, {interval(differences)}")
    if len(argv) > 2:
        print(f"sum: B - A {total:+.2f}, {interval(sums)}")


if __name__ == "__main__":
    main(sys.argv[1:])
