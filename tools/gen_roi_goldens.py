#!/usr/bin/env python3
"""Writes the torchvision / PyTorch goldens of roi_align and bicubic resize
(run by hand, not in CI).

    pip install torch torchvision safetensors numpy
    python3 tools/gen_roi_goldens.py

kernels_test/golden/roi_align.safetensors, per case: features `x`, boxes
(batch_index, x1, y1, x2, y2), output `y`, upstream gradient `g`, features'
gradient `dx`, `params` int64 (ph, pw, sampling_ratio, aligned) and `scale`.
kernels_test/golden/bicubic.safetensors, per case: `x`, `y` and `params`
int64 (oh, ow). All float32, from torchvision.ops.roi_align and
F.interpolate(mode="bicubic", align_corners=False) on the CPU.
"""
import pathlib

import torch
import torch.nn.functional as F
import torchvision
from safetensors.torch import save_file
from torchvision.ops import roi_align

OUT = pathlib.Path(__file__).resolve().parent.parent / "kernels_test" / "golden"
torch.manual_seed(11)


def leaf(*shape):
    return (torch.rand(*shape) * 2 - 1).requires_grad_(True)


def boxes(n, h, w, scale, extra):
    """Image-space boxes over an h x w feature map: inside, crossing each
    border, wholly outside, empty, inverted, the full map, and `extra` random."""
    ih, iw = h / scale, w / scale
    fixed = [
        [0, 0.1 * iw, 0.2 * ih, 0.7 * iw, 0.6 * ih],
        [0, -0.3 * iw, -0.2 * ih, 0.3 * iw, 0.4 * ih],
        [n - 1, 0.6 * iw, 0.5 * ih, 1.4 * iw, 1.3 * ih],
        [n - 1, 1.5 * iw, 1.5 * ih, 2.0 * iw, 2.2 * ih],
        [0, 0.5 * iw, 0.5 * ih, 0.5 * iw, 0.5 * ih],
        [n - 1, 0.3 * iw, 0.4 * ih, 0.33 * iw, 0.45 * ih],
        [0, 0.6 * iw, 0.1 * ih, 0.2 * iw, 0.5 * ih],
        [n - 1, 0.0, 0.0, iw, ih],
    ]
    b = torch.tensor(fixed, dtype=torch.float32)
    r = torch.rand(extra, 4) * torch.tensor([iw, ih, iw, ih]) * 1.2 - 0.1 * torch.tensor([iw, ih, iw, ih])
    lo, hi = torch.minimum(r[:, :2], r[:, 2:]), torch.maximum(r[:, :2], r[:, 2:])
    idx = torch.randint(0, n, (extra, 1)).float()
    return torch.cat([b, torch.cat([idx, lo, hi], 1)])


def roi_goldens():
    out = {}
    # (n, c, h, w, ph, pw, scale, sampling_ratio, aligned)
    cases = [
        (2, 3, 9, 11, 7, 7, 0.5, 2, False),  # ROPE's box head, smaller
        (2, 3, 9, 11, 7, 7, 0.5, 0, False),
        (1, 2, 13, 10, 6, 5, 0.25, 2, True),  # ROPE's keypoint head, smaller
        (3, 2, 8, 7, 4, 6, 1.0, 0, True),
        (1, 1, 5, 6, 3, 3, 0.25, 3, False),
    ]
    for i, (n, c, h, w, ph, pw, scale, sr, aligned) in enumerate(cases):
        x = leaf(n, c, h, w)
        b = boxes(n, h, w, scale, 5)
        y = roi_align(x, b, (ph, pw), scale, sr, aligned)
        g = torch.rand_like(y) * 2 - 1
        y.backward(g)
        k = f"case{i}"
        out.update({f"{k}.x": x, f"{k}.boxes": b, f"{k}.y": y, f"{k}.g": g, f"{k}.dx": x.grad,
                    f"{k}.params": torch.tensor([ph, pw, sr, int(aligned)], dtype=torch.int64),
                    f"{k}.scale": torch.tensor([scale], dtype=torch.float32)})
    return out


def bicubic_goldens():
    out = {}
    cases = [(2, 3, 7, 7, 14, 14), (1, 2, 5, 3, 13, 7), (2, 1, 9, 11, 4, 5),
             (1, 3, 6, 4, 3, 9), (1, 1, 4, 5, 1, 1), (1, 2, 1, 1, 3, 4), (1, 1, 28, 28, 112, 112)]
    for i, (n, c, h, w, oh, ow) in enumerate(cases):
        x = torch.rand(n, c, h, w) * 2 - 1
        k = f"case{i}"
        out.update({f"{k}.x": x, f"{k}.y": F.interpolate(x, size=(oh, ow), mode="bicubic", align_corners=False),
                    f"{k}.params": torch.tensor([oh, ow], dtype=torch.int64)})
    return out


def save(name, tensors):
    tensors = {k: v.detach().contiguous() for k, v in tensors.items()}
    save_file(tensors, OUT / f"{name}.safetensors",
              metadata={"generator": "tools/gen_roi_goldens.py", "torch": torch.__version__,
                        "torchvision": torchvision.__version__})


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    save("roi_align", roi_goldens())
    save("bicubic", bicubic_goldens())
    print("wrote roi_align.safetensors, bicubic.safetensors")
