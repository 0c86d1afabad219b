#!/usr/bin/env python3
"""Writes the PyTorch goldens of ROPE's losses and optimiser (run by hand, not in CI).

    pip install torch safetensors numpy
    python3 tools/gen_loss_goldens.py

- jsd.safetensors: per case the logits, targets, mask (f32, 1 = valid), the
  loss and the logits' gradient, computed as dsntnn does (flat softmax over
  H*W, JSD with eps 1e-24 inside the logs, natural log) and ROPE reduces it
  (plain mean over the valid (RoI, landmark) maps).
- adam.safetensors: torch.optim.Adam, lr 2e-4, betas (0.9, 0.999), eps 1e-8,
  without and with weight decay: per case the initial parameter, then per
  step the gradient, the parameter and both moments after the step.
All float32.
"""
import pathlib

import torch
from safetensors.torch import save_file

OUT = pathlib.Path(__file__).resolve().parent.parent / "kernels_test" / "golden"
torch.manual_seed(11)
torch.set_default_dtype(torch.float32)
EPS = 1e-24


def flat_softmax(x):
    n, c, h, w = x.shape
    return torch.softmax(x.reshape(n, c, h * w), -1).reshape(n, c, h, w)


def kl(p, q):
    return (p * ((p + EPS).log() - (q + EPS).log())).sum(-1).sum(-1)


def js(p, q):
    m = 0.5 * (p + q)
    return 0.5 * kl(p, m) + 0.5 * kl(q, m)


def gauss_targets(n, c, h, w, sigma):
    """ROPE's targets: separable Gaussians over cell centres, normalised."""
    mu_x = torch.randint(0, w, (n, c, 1, 1)) + 0.5
    mu_y = torch.randint(0, h, (n, c, 1, 1)) + 0.5
    xs = torch.arange(w).view(1, 1, 1, w) + 0.5
    ys = torch.arange(h).view(1, 1, h, 1) + 0.5
    g = torch.exp(-((xs - mu_x) ** 2 + (ys - mu_y) ** 2) / (2 * sigma ** 2))
    return g / (g.sum((-1, -2), keepdim=True) + EPS)


def jsd():
    out = {}
    # (n, c, h, w, sigma, mask); sigma None: random (non-Gaussian) distributions
    cases = [
        (2, 3, 7, 9, None, [1, 0, 1, 1, 1, 0]),
        (1, 1, 112, 112, 1.5, [1]),
        (3, 2, 28, 28, 3.0, [0, 1, 1, 0, 1, 1]),
    ]
    for i, (n, c, h, w, sigma, mask) in enumerate(cases):
        logits = (torch.randn(n, c, h, w) * 3).requires_grad_(True)
        if sigma is None:
            t = torch.rand(n, c, h, w)
            targets = t / t.sum((-1, -2), keepdim=True)
        else:
            targets = gauss_targets(n, c, h, w, sigma)
        valid = torch.tensor(mask, dtype=torch.bool).view(n, c)
        loss = js(flat_softmax(logits), targets)[valid].mean()
        loss.backward()
        k = f"case{i}"
        out.update({f"{k}.logits": logits, f"{k}.targets": targets,
                    f"{k}.mask": valid.float(), f"{k}.loss": loss.reshape(1),
                    f"{k}.dlogits": logits.grad})
    return out


STEPS = 3


def adam():
    out = {}
    for i, weight_decay in enumerate([0.0, 0.01]):
        param = torch.nn.Parameter(torch.rand(5, 7) * 2 - 1)
        k = f"case{i}"
        out[f"{k}.param"] = param.detach().clone()
        out[f"{k}.weight_decay"] = torch.tensor([weight_decay])
        opt = torch.optim.Adam([param], lr=2e-4, betas=(0.9, 0.999), eps=1e-8,
                               weight_decay=weight_decay)
        for s in range(STEPS):
            # small gradients too, where eps and the bias correction matter
            param.grad = (torch.rand(5, 7) * 2 - 1) * 10.0 ** -(2 * s)
            opt.step()
            state = opt.state[param]
            out.update({f"{k}.step{s}.grad": param.grad.clone(),
                        f"{k}.step{s}.param": param.detach().clone(),
                        f"{k}.step{s}.m": state["exp_avg"].clone(),
                        f"{k}.step{s}.v": state["exp_avg_sq"].clone()})
    return out


def save(name, tensors):
    tensors = {k: v.detach().contiguous() for k, v in tensors.items()}
    save_file(tensors, OUT / f"{name}.safetensors",
              metadata={"generator": "tools/gen_loss_goldens.py", "torch": torch.__version__})


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    save("jsd", jsd())
    save("adam", adam())
    print("wrote jsd.safetensors, adam.safetensors")
