#!/usr/bin/env python3
"""Writes src/geometry/golden/pnp_opencv.json: synthetic LINEMOD-like PnP inputs with
OpenCV's answers (solvePnPRansac defaults, solvePnP EPNP / ITERATIVE / P3P / AP3P), for the
Rust test in src/geometry/pnp/opencv_golden.rs.

Run by hand (not in CI), from the repository root:
    pip install opencv-python-headless==4.10.0.84 numpy
    python3 tools/gen_pnp_goldens.py
"""

import json
import pathlib

import cv2
import numpy as np

K = np.array([[572.4114, 0.0, 325.2611], [0.0, 573.57043, 242.04899], [0.0, 0.0, 1.0]])
OUT = pathlib.Path(__file__).resolve().parent.parent / "src/geometry/golden/pnp_opencv.json"


def scene(rng, points, noise_px, outliers):
    """Landmarks in a 100-300 mm box, seen from 500-1200 mm; outliers moved 30-200 px."""
    half = rng.uniform(50, 150, size=3)
    model = rng.uniform(-half, half, size=(points, 3))
    axis = rng.normal(size=3)
    rvec = axis / np.linalg.norm(axis) * rng.uniform(0, np.pi)
    depth = rng.uniform(500, 1200)
    pixel = np.array([rng.uniform(150, 490), rng.uniform(120, 360), 1.0])
    tvec = np.linalg.solve(K, pixel) * depth
    image, _ = cv2.projectPoints(model, rvec, tvec, K, None)
    image = image.reshape(-1, 2) + rng.normal(scale=noise_px, size=(points, 2))
    for i in range(outliers):
        direction = rng.normal(size=2)
        image[i] += direction / np.linalg.norm(direction) * rng.uniform(30, 200)
    return model, image, rvec, tvec


def case(method, noise_px, model, image, rvec_true, tvec_true):
    if method == "ransac":
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(model, image, K, None)
        inliers = [] if inliers is None else sorted(int(i) for i in inliers.ravel())
    else:
        flag = {
            "epnp": cv2.SOLVEPNP_EPNP,
            "iterative": cv2.SOLVEPNP_ITERATIVE,
            "p3p": cv2.SOLVEPNP_P3P,
            "ap3p": cv2.SOLVEPNP_AP3P,
        }[method]
        ok, rvec, tvec = cv2.solvePnP(model, image, K, None, flags=flag)
        inliers = list(range(len(model)))
    return {
        "method": method,
        "noise_px": noise_px,
        "object_points": model.tolist(),
        "image_points": image.tolist(),
        "true_rvec": rvec_true.tolist(),
        "true_tvec": tvec_true.tolist(),
        "ok": bool(ok),
        "rvec": np.asarray(rvec).ravel().tolist(),
        "tvec": np.asarray(tvec).ravel().tolist(),
        "inliers": inliers,
    }


def main():
    rng = np.random.default_rng(20220104)
    plan = [
        ("ransac", 11, 1.0, 0, 6),
        ("ransac", 11, 1.0, 3, 6),
        ("epnp", 11, 0.0, 0, 2),
        ("epnp", 11, 1.0, 0, 4),
        ("epnp", 5, 0.0, 0, 2),
        ("epnp", 5, 1.0, 0, 4),
        ("iterative", 11, 1.0, 0, 4),
        ("p3p", 4, 0.0, 0, 3),
        ("p3p", 4, 1.0, 0, 3),
        ("ap3p", 4, 0.0, 0, 3),
        ("ap3p", 4, 1.0, 0, 3),
    ]
    cases = []
    for method, points, noise, outliers, count in plan:
        for _ in range(count):
            model, image, rvec, tvec = scene(rng, points, noise, outliers)
            # Round once so that Rust sees exactly the inputs OpenCV saw.
            model, image = model.round(6), image.round(6)
            cases.append(case(method, noise, model, image, rvec, tvec))
    golden = {"opencv": cv2.__version__, "camera_k": K.ravel().tolist(), "cases": cases}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(golden, indent=1) + "\n")
    print(f"wrote {len(cases)} cases to {OUT} ({OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
