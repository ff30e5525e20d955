"""Vanilla visual MPC (visual foresight, Ebert et al. 2018): CEM over short sequences of low-level
end-effector displacements, scored by the frame a model predicts at their end against the goal image;
the first action is executed, then the planner plans again.

The sequences are visual foresight's (``hl_tasks.low_level_sequences``: 5 displacements each repeated 3 times, the
gripper by autograsp), the CEM refits a full covariance, and the model is either the learned low-level
predictor (``LearnedLowLevelModel``, the ``babbling`` checkpoint) or the simulator itself
(``policies.planning.sim_low_level.SimulatorLowLevelModel``, the ``perfect_mpc`` control).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import torch

from hl_tasks.low_level_sequences import SequenceConfig, expand, step_limits, with_retreat
from policies.planning.cem import CEMConfig, FullCovarianceSampler, GaussianSampler, cem
from policies.planning.costs import make_cost
from policies.planning.predictors import to_tensor


class LowLevelModel(Protocol):
    def last_frames(self, state: np.ndarray, actions: np.ndarray) -> torch.Tensor:
        """(N, horizon, 5) low-level actions from the commanded ``state`` -> the (N, 3, H, W) frames scored."""
        ...


class LearnedLowLevelModel:
    """A low-level sequence model (kind ``svg``) predicting the last frame from the current one; with
    ``retreat`` (a model trained on ``foresight`` data), the frame after each candidate and the retreat."""

    def __init__(self, model, seed: int = 0, retreat: bool = False):
        if model.kind != "svg":
            raise ValueError("visual MPC needs a sequence model (kind 'svg'), not a CVAE")
        self.model = model.eval()
        self.generator = torch.Generator().manual_seed(seed)
        self.frame: torch.Tensor | None = None
        self.retreat = retreat

    def observe(self, rgb: np.ndarray) -> None:
        self.frame = to_tensor(rgb)

    def last_frames(self, state: np.ndarray, actions: np.ndarray) -> torch.Tensor:
        if self.frame is None:
            raise RuntimeError("observe() the current frame before predicting from it")
        if self.retreat:
            actions = with_retreat(state, actions)
        n = len(actions)
        s0 = torch.from_numpy(np.asarray(state, np.float32))
        with torch.no_grad():
            return self.model.rollout(
                self.frame[None].expand(n, -1, -1, -1),
                s0[None].expand(n, -1),
                torch.from_numpy(np.asarray(actions)).float(),
                generator=self.generator,
                last_only=True,
            )


@dataclass(frozen=True)
class VisualMPCConfig:
    sequence: SequenceConfig = field(default_factory=SequenceConfig)
    cem: CEMConfig = field(
        default_factory=lambda: CEMConfig(samples=200, elites=10, max_iters=3, min_iters=3, patience=1, min_improvement=0.0)
    )
    """visual foresight: 200 samples, 10 elites, 3 iterations"""
    cost: str = "l1_goal"
    cost_tolerance: float | None = None
    """the dead zone of ``l1_tol`` (None: its default)"""
    full_covariance: bool = True
    """refit a full covariance (visual foresight) instead of a diagonal one"""


class LowLevelVisualMPC:
    def __init__(self, model: LowLevelModel, cfg: VisualMPCConfig = VisualMPCConfig()):
        self.model, self.cfg = model, cfg
        self.cost_fn = make_cost(cfg.cost, cfg.cost_tolerance)

    def sampler(self, mean: np.ndarray | None = None):
        """The first CEM draw: centred on ``mean`` (a warm start) or on no motion, the initial spread."""
        sq = self.cfg.sequence
        lim = np.tile(step_limits(), sq.nactions)
        std = lim * sq.init_std_fraction
        mean = np.zeros(sq.dim) if mean is None else np.clip(np.asarray(mean, np.float64), -lim, lim)
        if self.cfg.full_covariance:
            return FullCovarianceSampler(mean=mean, cov=np.diag(std**2), low=-lim, high=lim, min_std=lim * 0.02)
        return GaussianSampler(mean=mean, std=std, low=-lim, high=lim, min_std=lim * 0.02)

    def shifted(self, x: np.ndarray, executed_steps: int) -> np.ndarray:
        """The rest of plan ``x`` after ``executed_steps`` low-level steps, padded with no motion: the next
        decision's first mean (visual foresight's ``reuse_action``). Whole repeated actions only."""
        k = 4 * (executed_steps // self.cfg.sequence.repeat)
        return np.r_[x[k:], np.zeros(k)]

    def score(self, state: np.ndarray, x: np.ndarray, goal: torch.Tensor) -> np.ndarray:
        frames = self.model.last_frames(state, expand(x, state, self.cfg.sequence))
        return self.cost_fn(frames, goal).numpy()

    def plan(
        self,
        state: np.ndarray,
        goal_rgb: np.ndarray,
        rng: np.random.Generator,
        stop_candidate: bool = False,
        mean: np.ndarray | None = None,
    ) -> dict:
        """The best candidate's low-level actions (horizon, 5) from the commanded ``state`` (and the
        candidate itself, ``x``); ``mean`` centres the first draw (a warm start).

        ``stop_candidate``: also score doing nothing more (the empty candidate, which with the simulator
        model is "release here and retreat"); ``stop`` says it costs no more than the best candidate."""
        t0 = time.perf_counter()
        goal = to_tensor(goal_rgb)
        res = cem(lambda x: self.score(state, x, goal), self.sampler(mean), self.cfg.cem, rng)
        stop_cost = float(self.score(state, np.zeros((1, self.cfg.sequence.dim)), goal)[0]) if stop_candidate else np.inf
        return dict(
            x=res.best,
            actions=expand(res.best[None], state, self.cfg.sequence)[0],
            cost=res.best_cost,
            stop=stop_cost <= res.best_cost,
            stop_cost=stop_cost,
            iterations=res.iterations,
            seconds=time.perf_counter() - t0,
            history=res.history,
        )


__all__ = ["LearnedLowLevelModel", "LowLevelModel", "LowLevelVisualMPC", "VisualMPCConfig"]
