"""Transporter examples from hl-tasks demonstrations: the heightmap of I_0 (and of the goal image),
the demonstrated pick and place as grid pixels and rotation bins, and random SE(2) augmentation."""

from __future__ import annotations

import math

import numpy as np
import torch

from demos.reader import episode_paths, read_episode
from hl_tasks import geometry as G
from transporter_baseline.config import TransporterConfig
from transporter_baseline.model import pick_bin, place_bin, preprocess
from transporter_baseline.networks import rotate


def camera_of(ep) -> G.CameraGeometry:
    cam = ep.meta.get("camera")
    if cam is None:
        return G.CameraGeometry.scene_camera(ep.image_size)
    return G.CameraGeometry(ep.image_size, ep.image_size, np.asarray(cam["K"]), np.asarray(cam["extrinsic"]))


def observation_tensor(rgb: np.ndarray, depth_m: np.ndarray, cam: G.CameraGeometry, grid: G.WorkspaceGrid) -> torch.Tensor:
    hm, cm = grid.heightmap(rgb, depth_m, cam)
    return preprocess(cm, hm)


class TransporterDataset:
    """Every successful demo with a pick-and-place action (``only_success``; teleop demos included)."""

    def __init__(self, dirs: str | list[str], cfg: TransporterConfig, only_success: bool = True, max_episodes: int = 0):
        dirs = [dirs] if isinstance(dirs, str) else list(dirs)
        self.cfg, self.grid = cfg, G.WorkspaceGrid(cfg.grid)
        xs, goals, labels, self.indices, self.skipped = [], [], [], [], []
        self.origins: list[tuple[str, str, int]] = []
        """(dataset folder, env id, seed) of each demo (a checkpoint card's training data)"""
        for d in dirs:
            for p in episode_paths(d):
                ep = read_episode(p)
                a = ep.hl.get("action_base")
                if (only_success and not ep.success) or a is None or not np.all(np.isfinite(a)):
                    self.skipped.append(p)
                    continue
                cam = camera_of(ep)
                xs.append(observation_tensor(ep.hl["rgb"][0], G.depth_to_meters(ep.hl["depth"][0]), cam, self.grid))
                goals.append(observation_tensor(ep.hl["goal_rgb"], G.depth_to_meters(ep.hl["goal_depth"]), cam, self.grid))
                labels.append(self.labels(a))
                self.indices.append(ep.episode_index)
                self.origins.append((d, ep.env_id, ep.seed))
                if max_episodes and len(xs) >= max_episodes:
                    break
            if max_episodes and len(xs) >= max_episodes:
                break
        if not xs:
            raise ValueError(f"no usable demonstrations in {dirs} ({len(self.skipped)} skipped)")
        self.x, self.goal = torch.stack(xs), torch.stack(goals)
        self.pick_rc = torch.tensor([l[0] for l in labels], dtype=torch.long)
        self.pick_theta = torch.tensor([l[1] for l in labels], dtype=torch.float32)
        self.place_rc = torch.tensor([l[2] for l in labels], dtype=torch.long)
        self.rel_theta = torch.tensor([l[3] for l in labels], dtype=torch.float32)

    def labels(self, a: np.ndarray):
        n = self.cfg.grid
        prc = np.clip(np.floor(self.grid.base_to_pixel(a[:2])).astype(int), 0, n - 1)
        qrc = np.clip(np.floor(self.grid.base_to_pixel(a[3:5])).astype(int), 0, n - 1)
        return prc.tolist(), float(a[2]), qrc.tolist(), float(a[5] - a[2])

    def __len__(self) -> int:
        return len(self.x)

    def batch(self, ids, rng: np.random.Generator | None = None, augment: bool = False) -> dict:
        ids = list(ids)
        x, goal = self.x[ids].clone(), self.goal[ids].clone()
        prc, qrc = self.pick_rc[ids].clone(), self.place_rc[ids].clone()
        pth, rel = self.pick_theta[ids].clone(), self.rel_theta[ids]
        if augment:
            x, goal, prc, qrc, pth = self._augment(x, goal, prc, qrc, pth, rng)
        R1, R2 = self.cfg.pick_rotations, self.cfg.place_rotations
        return dict(
            x=x,
            goal=goal if self.cfg.goal_conditioned else None,
            pick_rc=prc,
            place_rc=qrc,
            pick_bin=torch.tensor([pick_bin(float(t), R1) for t in pth]),
            place_bin=torch.tensor([place_bin(float(t), R2) for t in rel]),
        )

    def _augment(self, x, goal, prc, qrc, pth, rng, tries: int = 20):
        """A random rotation about the grid centre and an integer shift per example, labels moved with
        the image (pick yaw turned by the same angle; the relative place yaw is unchanged)."""
        n = self.cfg.grid
        B = len(x)
        phis, shifts = np.zeros(B), np.zeros((B, 2), int)
        for b in range(B):
            for _ in range(tries):
                phi = rng.uniform(0, 2 * math.pi)
                sh = rng.integers(-n // 8, n // 8 + 1, 2)
                p = rotate_pixels(prc[b].numpy() + 0.5, phi, n) + sh
                q = rotate_pixels(qrc[b].numpy() + 0.5, phi, n) + sh
                if np.all((p >= 0) & (p < n) & (q >= 0) & (q < n)):
                    phis[b], shifts[b] = phi, sh
                    break
        a = torch.tensor(phis, dtype=torch.float32)
        x, goal = shift(rotate(x, a), shifts), shift(rotate(goal, a), shifts)
        prc = torch.from_numpy(
            np.floor(np.stack([rotate_pixels(prc[b].numpy() + 0.5, phis[b], n) for b in range(B)]) + shifts).astype(np.int64)
        )
        qrc = torch.from_numpy(
            np.floor(np.stack([rotate_pixels(qrc[b].numpy() + 0.5, phis[b], n) for b in range(B)]) + shifts).astype(np.int64)
        )
        return x, goal, prc.clamp(0, n - 1), qrc.clamp(0, n - 1), pth + a


def rotate_pixels(rc: np.ndarray, phi: float, n: int) -> np.ndarray:
    """Where ``networks.rotate(x, phi)`` (about the centre) moves continuous (row, col) ``rc``."""
    c = n / 2
    d = np.asarray(rc, dtype=np.float64) - c
    cs, sn = math.cos(phi), math.sin(phi)
    return np.array([d[0] * cs - d[1] * sn, d[0] * sn + d[1] * cs]) + c


def shift(x: torch.Tensor, shifts: np.ndarray) -> torch.Tensor:
    """Shift each image (N, C, H, W) by integer (rows, cols), zero fill."""
    out = torch.zeros_like(x)
    H, W = x.shape[-2:]
    for b, (dr, dc) in enumerate(shifts):
        dr, dc = int(dr), int(dc)
        rs, re = max(0, dr), min(H, H + dr)
        cs, ce = max(0, dc), min(W, W + dc)
        out[b, :, rs:re, cs:ce] = x[b, :, rs - dr : re - dr, cs - dc : ce - dc]
    return out
