"""The grasp-quality CNN (Dex-Net 2.0's layer pattern) and its checkpoints.

Image stream: 7x7 and 5x5 convolutions (64 channels), 2x2 max pool, two 3x3 convolutions (64), 2x2
max pool, then one more 2x2 max pool (ours: keeps the first fully connected layer at 1M weights so the
shipped checkpoint stays a few MB; Dex-Net flattens 16x16x64) and a fully connected layer of 1024.
Gripper-depth stream: one fully connected layer of 16. Merged by a fully connected layer of 1024 and a
two-way output (softmax over fail / success). Inputs are normalised with the training set's statistics,
which travel with the weights in ``state_dict`` buffers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from hl_tasks import geometry as G
from policies.train.checkpoint_io import load_typed


@dataclass(frozen=True)
class GQCNNConfig:
    crop_size: int = G.GRASP_CROP_SIZE
    channels: int = 64
    fc: int = 1024
    depth_fc: int = 16
    extra_pool: bool = True

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "GQCNNConfig":
        return cls(**d)


PRESETS = {
    "dexnet": GQCNNConfig(),
    "tiny": GQCNNConfig(channels=8, fc=32, depth_fc=4),
}


class GQCNN(nn.Module):
    kind = "gqcnn"

    def __init__(self, cfg: GQCNNConfig = GQCNNConfig()):
        super().__init__()
        self.cfg = cfg
        c = cfg.channels
        self.conv1_1 = nn.Conv2d(1, c, 7, padding=3)
        self.conv1_2 = nn.Conv2d(c, c, 5, padding=2)
        self.conv2_1 = nn.Conv2d(c, c, 3, padding=1)
        self.conv2_2 = nn.Conv2d(c, c, 3, padding=1)
        side = cfg.crop_size // (8 if cfg.extra_pool else 4)
        self.fc3 = nn.Linear(c * side * side, cfg.fc)
        self.pc1 = nn.Linear(1, cfg.depth_fc)
        self.fc4 = nn.Linear(cfg.fc + cfg.depth_fc, cfg.fc)
        self.fc5 = nn.Linear(cfg.fc, 2)
        # per-dataset normalisation (set by the trainer, saved with the weights)
        self.register_buffer("im_mean", torch.zeros(()))
        self.register_buffer("im_std", torch.ones(()))
        self.register_buffer("depth_mean", torch.zeros(()))
        self.register_buffer("depth_std", torch.ones(()))

    def set_normalization(self, im_mean: float, im_std: float, depth_mean: float, depth_std: float) -> None:
        for name, v in (("im_mean", im_mean), ("im_std", im_std), ("depth_mean", depth_mean), ("depth_std", depth_std)):
            getattr(self, name).fill_(float(v))

    def forward(self, crops: torch.Tensor, gripper_depth: torch.Tensor) -> torch.Tensor:
        """Logits (n, 2) of crops (n, S, S) or (n, 1, S, S) in metres and gripper depths (n,) in metres."""
        if crops.dim() == 3:
            crops = crops[:, None]
        x = (crops - self.im_mean) / self.im_std
        d = ((gripper_depth.reshape(-1, 1) - self.depth_mean) / self.depth_std).to(x.dtype)
        x = F.relu(self.conv1_1(x))
        x = F.max_pool2d(F.relu(self.conv1_2(x)), 2)
        x = F.relu(self.conv2_1(x))
        x = F.max_pool2d(F.relu(self.conv2_2(x)), 2)
        if self.cfg.extra_pool:
            x = F.max_pool2d(x, 2)
        x = F.relu(self.fc3(x.flatten(1)))
        z = F.relu(self.fc4(torch.cat([x, F.relu(self.pc1(d))], 1)))
        return self.fc5(z)

    @torch.no_grad()
    def quality(self, crops: torch.Tensor, gripper_depth: torch.Tensor, batch: int = 256) -> torch.Tensor:
        """Probability of success (n,)."""
        out = [F.softmax(self(crops[i : i + batch], gripper_depth[i : i + batch]), -1)[:, 1] for i in range(0, len(crops), batch)]
        return torch.cat(out) if out else torch.zeros(0)


def load_model(name_or_path: str = "gqcnn") -> tuple[GQCNN, dict]:
    """A GQ-CNN from a checkpoint path or the shipped name ``gqcnn`` (weights may be stored as float16)."""
    return load_typed(name_or_path, GQCNN, GQCNNConfig, "hl-tasks GQ-CNN")
