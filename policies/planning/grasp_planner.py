"""Grasp planning with the GQ-CNN: antipodal candidates refined by the cross-entropy method.

The first population is drawn by the antipodal sampler on the depth image; every later one from a
Gaussian mixture fitted to the elites over ``(u, v, phi, depth)`` (k-means on the centres, then one
diagonal Gaussian per cluster; the angle is wrapped modulo pi). The cost of a candidate is minus its
GQ-CNN success probability, so ``policies.planning.cem`` runs the loop and counts the iterations.

With a target ``mask`` (``policies.gqcnn.target_mask``) every population is drawn on it, as Dex-Net's policy does
with a segmentation mask: the antipodal draw keeps the grasps centred on the mask, the mixture's samples off it are
drawn again, and a grasp still off it costs more than any grasp on it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from hl_tasks import geometry as G
from policies.gqcnn.grasps import (
    AntipodalConfig,
    Grasp2D,
    aligned_crops,
    sample_antipodal,
    sample_on_objects,
    table_depth,
    wrap_angle,
)
from policies.gqcnn.network import GQCNN
from policies.gqcnn.target_mask import in_mask
from policies.planning.cem import CEMConfig, cem


@dataclass(frozen=True)
class GraspPlannerConfig:
    cem: CEMConfig = field(
        default_factory=lambda: CEMConfig(samples=100, elites=20, max_iters=3, patience=3, min_improvement=0.0)
    )
    components: int = 3
    """Gaussians in the mixture refitted on the elites"""
    min_std: tuple[float, float, float, float] = (0.5, 0.05, 0.0, 0.002)
    antipodal: AntipodalConfig = field(default_factory=lambda: AntipodalConfig(perturb_prob=0.0))


@dataclass
class GraspPlan:
    grasp: Grasp2D
    quality: float
    iterations: int
    seconds: float
    history: list[float]


class MixtureSampler:
    """First call: antipodal grasps of the image; then a Gaussian mixture refitted on the elites."""

    def __init__(self, depth_m: np.ndarray, cam: G.CameraGeometry, cfg: GraspPlannerConfig, mask: np.ndarray | None = None):
        self.depth, self.cam, self.cfg = depth_m, cam, cfg
        self.mask = mask if mask is not None and mask.any() else None
        self.components: list[tuple[np.ndarray, np.ndarray, float]] = []
        h, w = depth_m.shape
        self.low = np.array([0.5, 0.5, -np.pi / 2, float(depth_m[depth_m > 0].min()) if (depth_m > 0).any() else 0.0])
        self.high = np.array([w - 0.5, h - 0.5, np.pi / 2, table_depth(cam) - cfg.antipodal.min_tcp_height])

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if self.mask is None:
            return self._draw(n, rng)
        out = np.zeros((0, 4))
        for _ in range(10):  # keep the grasps on the mask; draw again for the rest
            g = self._draw(4 * n if not self.components else n, rng)
            out = np.concatenate([out, g[in_mask(self.mask, g)]])[:n]
            if len(out) == n:
                return out
        if not self.components and len(out) < n:  # few antipodal pairs on the target: centres on the mask itself
            vv, uu = np.nonzero(self.mask)
            k = rng.integers(len(uu), size=n - len(out))
            extra = rng.uniform(self.low, self.high, (n - len(out), 4))
            extra[:, 0], extra[:, 1] = uu[k] + 0.5, vv[k] + 0.5
            out = np.concatenate([out, extra])
        if len(out) < n:
            out = np.concatenate([out, self._draw(n - len(out), rng)])  # scored as off the mask by the planner
        return out

    def _draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if not self.components:
            g = sample_antipodal(self.depth, self.cam, n, rng, self.cfg.antipodal)
            if len(g) < n:  # few or no antipodal pairs (e.g. nothing on the table): fill with grasps on objects
                extra = sample_on_objects(self.depth, self.cam, n - len(g), rng, self.cfg.antipodal)
                g = np.concatenate([g, extra]) if len(extra) else g
            if len(g) < n:  # an empty table: uniform over the image
                k = n - len(g)
                g = np.concatenate([g, rng.uniform(self.low, self.high, (k, 4))])
            return g
        w = np.array([c[2] for c in self.components])
        which = rng.choice(len(self.components), size=n, p=w / w.sum())
        x = np.stack([self.components[i][0] + rng.standard_normal(4) * self.components[i][1] for i in which])
        x[:, 2] = wrap_angle(x[:, 2])
        return np.clip(x, self.low, self.high)

    def refit(self, elites: np.ndarray) -> None:
        k = min(self.cfg.components, len(elites))
        labels = _kmeans(elites[:, :2], k)
        comps = []
        for j in range(k):
            e = elites[labels == j]
            if len(e) == 0:
                continue
            mean = e.mean(0)
            # circular mean of the angle (period pi)
            mean[2] = 0.5 * np.arctan2(np.sin(2 * e[:, 2]).mean(), np.cos(2 * e[:, 2]).mean())
            dphi = wrap_angle(e[:, 2] - mean[2])
            std = e.std(0)
            std[2] = np.sqrt((dphi**2).mean())
            comps.append((mean, np.maximum(std, self.cfg.min_std), float(len(e))))
        self.components = comps


def _kmeans(x: np.ndarray, k: int, iters: int = 10) -> np.ndarray:
    c = x[np.linspace(0, len(x) - 1, k).astype(int)].copy()  # elites arrive sorted by cost: seeds spread over them
    lab = np.zeros(len(x), int)
    for _ in range(iters):
        lab = np.argmin(((x[:, None] - c[None]) ** 2).sum(-1), 1)
        for j in range(k):
            if (lab == j).any():
                c[j] = x[lab == j].mean(0)
    return lab


class GraspPlanner:
    def __init__(self, model: GQCNN, cfg: GraspPlannerConfig = GraspPlannerConfig()):
        self.model, self.cfg = model, cfg

    def score(self, depth_m: np.ndarray, grasps: np.ndarray) -> np.ndarray:
        crops = torch.as_tensor(aligned_crops(depth_m, grasps, self.model.cfg.crop_size))
        q = self.model.quality(crops, torch.as_tensor(grasps[:, 3], dtype=torch.float32))
        return q.numpy().astype(np.float64)

    def plan(
        self, depth_m: np.ndarray, cam: G.CameraGeometry, rng: np.random.Generator, mask: np.ndarray | None = None
    ) -> GraspPlan:
        """The best grasp of the depth image; with ``mask`` (grasp-image pixels), the best grasp centred on it."""
        t0 = time.perf_counter()
        sampler = MixtureSampler(np.asarray(depth_m, np.float32), cam, self.cfg, mask)

        def cost(g: np.ndarray) -> np.ndarray:
            c = -self.score(sampler.depth, g)
            if sampler.mask is not None:
                c[~in_mask(sampler.mask, g)] = 1.0  # worse than any grasp on the mask (qualities are in [0, 1])
            return c

        res = cem(cost, sampler, self.cfg.cem, rng)
        return GraspPlan(
            Grasp2D.from_array(res.best), -res.best_cost, res.iterations, time.perf_counter() - t0, [-h for h in res.history]
        )
