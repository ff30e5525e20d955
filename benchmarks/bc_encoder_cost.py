"""What an anchor's image encoder would cost here: training steps per second of the cube setting's plain CNN beside a
ResNet-18 (GroupNorm instead of BatchNorm, as Diffusion Policy uses it; robomimic's default image trunk), both at
batch 32 on one CPU thread, with Adam.

    python benchmarks/bc_encoder_cost.py [--steps 20] [--size 96] [--crop 84]

The plain CNN is the study's (``policies.bc.models.ImageCNN`` on the 96x96 RGB frame); the spatial soft-argmax encoder
(``policies.bc.models.KeypointCNN``, robomimic's SpatialSoftmax read-out on three small convolutions) sees the same
frame; the ResNet-18 sees the anchors' random crop (84 of 96 px). Prints each one's steps/s, parameters and the hours 40,000 steps would take.
"""

from __future__ import annotations

import argparse
import time

import torch
import torch.nn as nn


class Block(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__()
        self.c1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.n1 = nn.GroupNorm(cout // 16, cout)
        self.c2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.n2 = nn.GroupNorm(cout // 16, cout)
        self.skip = (
            nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.GroupNorm(cout // 16, cout))
            if stride != 1 or cin != cout
            else nn.Identity()
        )

    def forward(self, x):
        y = torch.relu(self.n1(self.c1(x)))
        return torch.relu(self.n2(self.c2(y)) + self.skip(x))


def resnet18(channels: int = 3, feature: int = 128) -> nn.Module:
    """ResNet-18's layout (64-128-256-512, two basic blocks each) with GroupNorm, global pooling, a linear layer."""
    layers = [nn.Conv2d(channels, 64, 7, 2, 3, bias=False), nn.GroupNorm(4, 64), nn.ReLU(), nn.MaxPool2d(3, 2, 1)]
    cin = 64
    for cout, stride in ((64, 1), (128, 2), (256, 2), (512, 2)):
        layers += [Block(cin, cout, stride), Block(cout, cout, 1)]
        cin = cout
    return nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(512, feature))


def steps_per_second(model: nn.Module, size: int, steps: int, batch: int = 32) -> float:
    head = nn.Sequential(nn.Linear(128, 64), nn.ReLU(), nn.Linear(64, 8))
    params = list(model.parameters()) + list(head.parameters())
    opt = torch.optim.Adam(params, lr=1e-3)
    x, y = torch.rand(batch, 3, size, size), torch.rand(batch, 8)
    for i in range(steps + 2):  # two warm-up steps
        if i == 2:
            t0 = time.perf_counter()
        loss = ((head(model(x)) - y) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return steps / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--crop", type=int, default=84)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    from policies.bc.models import ImageCNN, KeypointCNN, num_params

    for name, model, size in (
        ("plain CNN (the study's)", ImageCNN(3, args.size, 128), args.size),
        ("spatial soft-argmax CNN (robomimic's read-out)", KeypointCNN(3, args.size, 128), args.size),
        ("ResNet-18 + GroupNorm (the anchors')", resnet18(), args.crop),
    ):
        sps = steps_per_second(model, size, args.steps)
        print(
            f"{name}: {num_params(model):,} parameters, {sps:.2f} steps/s at {size} px, 40,000 steps = {40000 / sps / 3600:.1f} h"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
