#!/usr/bin/env python3
"""Writes the PyTorch goldens of the kernel suite (run by hand, not in CI).

    pip install torch safetensors numpy
    python3 tools/gen_torch_goldens.py

Each file under kernels_test/golden/ holds, per case, the inputs, the outputs
and the gradients for a fixed upstream gradient `g`, all float32, plus a
`<case>.params` int64 tensor with the op's arguments.
"""
import pathlib

import torch
import torch.nn.functional as F
from safetensors.torch import save_file

OUT = pathlib.Path(__file__).resolve().parent.parent / "kernels_test" / "golden"
torch.manual_seed(7)
torch.set_default_dtype(torch.float32)


def leaf(*shape):
    return (torch.rand(*shape) * 2 - 1).requires_grad_(True)


def conv_transpose2d():
    out = {}
    # (n, cin, h, w, cout, k, stride, pad, output_padding, dilation)
    cases = [
        (2, 8, 7, 7, 11, 4, 2, 1, 0, 1),  # ROPE's keypoint deconvolution, narrower
        (1, 3, 5, 4, 2, 3, 2, 1, 1, 1),
        (2, 2, 4, 6, 3, 3, 1, 0, 0, 2),
        (1, 4, 3, 3, 5, 5, 3, 2, 2, 1),
    ]
    for i, (n, cin, h, w, cout, k, s, p, op, d) in enumerate(cases):
        x, wt, b = leaf(n, cin, h, w), leaf(cin, cout, k, k), leaf(cout)
        y = F.conv_transpose2d(x, wt, b, stride=s, padding=p, output_padding=op, dilation=d)
        g = torch.rand_like(y) * 2 - 1
        y.backward(g)
        c = f"case{i}"
        out.update({f"{c}.x": x, f"{c}.w": wt, f"{c}.b": b, f"{c}.y": y, f"{c}.g": g,
                    f"{c}.dx": x.grad, f"{c}.dw": wt.grad, f"{c}.db": b.grad,
                    f"{c}.params": torch.tensor([s, p, op, d], dtype=torch.int64)})
    return out


def bilinear():
    out = {}
    cases = [(2, 3, 56 // 8, 56 // 8, 112 // 8, 112 // 8), (1, 2, 5, 3, 13, 7), (2, 1, 9, 11, 4, 5), (1, 1, 3, 4, 3, 4)]
    for i, (n, c, h, w, oh, ow) in enumerate(cases):
        x = leaf(n, c, h, w)
        y = F.interpolate(x, size=(oh, ow), mode="bilinear", align_corners=False)
        g = torch.rand_like(y) * 2 - 1
        y.backward(g)
        k = f"case{i}"
        out.update({f"{k}.x": x, f"{k}.y": y, f"{k}.g": g, f"{k}.dx": x.grad,
                    f"{k}.params": torch.tensor([oh, ow], dtype=torch.int64)})
    # ROPE's keypoint head: scale_factor=2 (torch passes the scale, not the sizes)
    x = leaf(1, 3, 7, 5)
    y = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
    g = torch.rand_like(y) * 2 - 1
    y.backward(g)
    out.update({"case4.x": x, "case4.y": y, "case4.g": g, "case4.dx": x.grad,
                "case4.params": torch.tensor([14, 10], dtype=torch.int64)})
    return out


def batch_norm():
    out = {}
    for i, shape in enumerate([(2, 3, 5, 7), (4, 2, 1, 3)]):
        c = shape[1]
        bn = torch.nn.BatchNorm2d(c, eps=1e-5, momentum=0.1)
        with torch.no_grad():
            bn.weight.copy_(torch.rand(c) + 0.5)
            bn.bias.copy_(torch.rand(c) - 0.5)
            bn.running_mean.copy_(torch.rand(c) - 0.5)
            bn.running_var.copy_(torch.rand(c) + 0.5)
        k = f"case{i}"
        out[f"{k}.gamma"] = bn.weight.detach().clone()
        out[f"{k}.beta"] = bn.bias.detach().clone()
        out[f"{k}.running_mean_before"] = bn.running_mean.clone()
        out[f"{k}.running_var_before"] = bn.running_var.clone()
        x = (torch.rand(*shape) * 4 - 1).requires_grad_(True)
        bn.train()
        y = bn(x)
        g = torch.rand_like(y) * 2 - 1
        y.backward(g)
        out.update({f"{k}.x": x, f"{k}.y_train": y, f"{k}.g": g, f"{k}.dx": x.grad,
                    f"{k}.dgamma": bn.weight.grad, f"{k}.dbeta": bn.bias.grad,
                    f"{k}.running_mean_after": bn.running_mean.clone(),
                    f"{k}.running_var_after": bn.running_var.clone()})
        bn.eval()
        with torch.no_grad():
            out[f"{k}.y_eval"] = bn(x)
    return out


def save(name, tensors):
    tensors = {k: v.detach().contiguous() for k, v in tensors.items()}
    save_file(tensors, OUT / f"{name}.safetensors", metadata={"generator": "tools/gen_torch_goldens.py", "torch": torch.__version__})


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    save("conv_transpose2d", conv_transpose2d())
    save("bilinear", bilinear())
    save("batch_norm", batch_norm())
    print("wrote", sorted(p.name for p in OUT.iterdir()))
