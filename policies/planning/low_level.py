"""Vanilla visual MPC (visual foresight): CEM over short sequences of low-level end-effector
displacements, scored by the predicted last frame against the goal; execute the first displacement and
replan after every one."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from hl_tasks.random_policies import BabblingConfig
from policies.planning.cem import CEMConfig, GaussianSampler, cem
from policies.planning.costs import make_cost
from policies.planning.predictors import to_tensor


@dataclass(frozen=True)
class VisualMPCConfig:
    horizon: int = 10
    cem: CEMConfig = field(
        default_factory=lambda: CEMConfig(samples=100, elites=10, max_iters=3, patience=1, min_improvement=0.01)
    )
    cost: str = "l1"
    """as ``VisualPlannerConfig.cost``: ``l1``, ``l2`` or ``l1_tol``"""
    cost_tolerance: float | None = None
    """the dead zone of ``l1_tol`` (None: its default)"""
    init_std_fraction: float = 0.5
    """initial standard deviation as a fraction of the largest babbling step"""


def step_limits() -> np.ndarray:
    b = BabblingConfig()
    return np.array([b.max_step_xy, b.max_step_xy, b.max_step_z, b.max_step_yaw])


class LowLevelVisualMPC:
    def __init__(self, model, cfg: VisualMPCConfig = VisualMPCConfig(), seed: int = 0):
        if model.kind != "svg":
            raise ValueError("visual MPC needs a sequence model (kind 'svg'), not a CVAE")
        self.model, self.cfg = model.eval(), cfg
        self.cost_fn = make_cost(cfg.cost, cfg.cost_tolerance)
        self.generator = torch.Generator().manual_seed(seed)

    def sampler(self, gripper: float) -> GaussianSampler:
        H, lim = self.cfg.horizon, step_limits()
        low = np.tile(np.r_[-lim, 0.0], H)
        high = np.tile(np.r_[lim, 1.0], H)
        mean = np.tile(np.r_[np.zeros(4), gripper], H)
        std = np.tile(np.r_[lim * self.cfg.init_std_fraction, 0.5], H)
        return GaussianSampler(mean=mean, std=std, low=low, high=high, min_std=np.tile(np.r_[lim * 0.05, 0.05], H))

    def plan(self, rgb: np.ndarray, state: np.ndarray, goal_rgb: np.ndarray, rng: np.random.Generator) -> dict:
        t0 = time.perf_counter()
        f0, goal = to_tensor(rgb), to_tensor(goal_rgb)
        s0 = torch.from_numpy(np.asarray(state, np.float32))
        H = self.cfg.horizon

        def cost(x: np.ndarray) -> np.ndarray:
            a = x.reshape(len(x), H, 5).copy()
            a[..., 4] = (a[..., 4] >= 0.5).astype(np.float64)
            n = len(a)
            pred = self.model.rollout(
                f0[None].expand(n, -1, -1, -1),
                s0[None].expand(n, -1),
                torch.from_numpy(a).float(),
                generator=self.generator,
                last_only=True,
            )
            return self.cost_fn(pred, goal).numpy()

        res = cem(cost, self.sampler(float(state[4])), self.cfg.cem, rng)
        seq = res.best.reshape(H, 5).copy()
        seq[:, 4] = (seq[:, 4] >= 0.5).astype(np.float64)
        return dict(
            action=seq[0],
            sequence=seq,
            cost=res.best_cost,
            iterations=res.iterations,
            seconds=time.perf_counter() - t0,
            history=res.history,
        )
