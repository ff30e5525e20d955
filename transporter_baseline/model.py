"""The Transporter network (Zeng et al. 2020) and its goal-conditioned variant (goal-split, Seita et
al. 2021): pick = argmax of the attention scores over (yaw, pixel); place = argmax of the transport
scores over (relative yaw, pixel) given the pick. Trained with softmax cross-entropy against the
demonstrated pick and place.

Angle conventions (grid frame of ``hl_tasks.geometry.WorkspaceGrid``; ``networks.rotate(x, a)`` turns
image content by +a): pick bin ``i`` means gripper yaw ``-i * pi / R_pick`` (the rotation that brings
the grasp to the canonical yaw 0), place bin ``j`` means place yaw = pick yaw + ``j * 2 pi / R_place``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from hl_tasks import geometry as G
from transporter_baseline.config import TransporterConfig
from transporter_baseline.networks import IN_CHANNELS, Attention, Transport

HEIGHT_SCALE = 0.05  # m
COLOR_SCALE = 0.25


def preprocess(cmap: np.ndarray, hmap: np.ndarray) -> torch.Tensor:
    """Grid colours (H, W, 3) uint8 and heights (H, W) m -> (4, H, W): colour minus the median colour
    (the table), and height, scaled; the empty table is zero."""
    c = cmap.astype(np.float32) / 255.0
    c = (c - np.median(c.reshape(-1, 3), axis=0)) / COLOR_SCALE
    x = np.concatenate([c, (hmap.astype(np.float32) / HEIGHT_SCALE)[..., None]], -1)
    return torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))


def pick_bin(yaw: float, R: int) -> int:
    return int(np.round(-float(G.wrap_half_pi(yaw)) / (math.pi / R))) % R


def pick_yaw(bin_: int, R: int) -> float:
    return float(G.wrap_half_pi(-bin_ * math.pi / R))


def place_bin(rel_yaw: float, R: int) -> int:
    return int(np.round(float(rel_yaw) / (2 * math.pi / R))) % R


def place_rel_yaw(bin_: int, R: int) -> float:
    a = bin_ * 2 * math.pi / R
    return float((a + math.pi) % (2 * math.pi) - math.pi)


class Transporter(nn.Module):
    kind = "transporter"

    def __init__(self, cfg: TransporterConfig):
        super().__init__()
        self.cfg = cfg
        g = cfg.goal_conditioned
        self.attention = Attention(cfg, IN_CHANNELS, goal=g)
        self.transport = Transport(cfg, IN_CHANNELS, goal=g)

    def pick_logits(self, x, goal=None):
        return self.attention(x, goal)

    def place_logits(self, x, pick_rc, goal=None):
        return self.transport(x, pick_rc, goal)

    def loss(self, batch: dict) -> dict:
        """Cross-entropy of the demonstrated pick (bin, row, col) and place (bin, row, col)."""
        x, goal = batch["x"], batch.get("goal")
        B, _, H, W = x.shape
        pl = self.pick_logits(x, goal).flatten(1)
        t_pick = (batch["pick_bin"] * H + batch["pick_rc"][:, 0]) * W + batch["pick_rc"][:, 1]
        ql = self.place_logits(x, batch["pick_rc"], goal).flatten(1)
        t_place = (batch["place_bin"] * H + batch["place_rc"][:, 0]) * W + batch["place_rc"][:, 1]
        lp, lq = F.cross_entropy(pl, t_pick), F.cross_entropy(ql, t_place)
        with torch.no_grad():

            def rc_err(logits, R, target_rc):
                idx = logits.argmax(1)
                rc = torch.stack([(idx // W) % H, idx % W], 1)
                return (rc - target_rc).float().norm(dim=1)

            pe = rc_err(pl, self.cfg.pick_rotations, batch["pick_rc"])
            qe = rc_err(ql, self.cfg.place_rotations, batch["place_rc"])
        return dict(loss=lp + lq, pick_loss=lp, place_loss=lq, pick_px_err=pe.mean(), place_px_err=qe.mean())

    @torch.no_grad()
    def act(self, x: torch.Tensor, goal: torch.Tensor | None = None) -> dict:
        """One sample (4, H, W) -> pick (row, col, bin) and place (row, col, bin) at the argmaxes."""
        x = x[None]
        goal = goal[None] if goal is not None else None
        H, W = x.shape[-2:]
        pl = self.pick_logits(x, goal)[0]
        i = int(pl.flatten().argmax())
        pb, pr, pc = i // (H * W), (i // W) % H, i % W
        ql = self.place_logits(x, torch.tensor([[pr, pc]]), goal)[0]
        j = int(ql.flatten().argmax())
        qb, qr, qc = j // (H * W), (j // W) % H, j % W
        return dict(pick=(pr, pc, pb), place=(qr, qc, qb), pick_score=float(pl.max()), place_score=float(ql.max()))


def action_from_prediction(pred: dict, cfg: TransporterConfig, grid: G.WorkspaceGrid) -> np.ndarray:
    """The argmaxes as a base-frame pick-and-place (6,)."""
    (pr, pc, pb), (qr, qc, qb) = pred["pick"], pred["place"]
    pxy = grid.pixel_to_base(np.array([pr, pc]))
    qxy = grid.pixel_to_base(np.array([qr, qc]))
    py = pick_yaw(pb, cfg.pick_rotations)
    qy = py + place_rel_yaw(qb, cfg.place_rotations)
    return np.array([pxy[0], pxy[1], py, qxy[0], qxy[1], qy])
