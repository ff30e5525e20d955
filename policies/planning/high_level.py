"""The visual planner of high-level actions: CEM over pick-and-places scored by predicted outcomes.

One ``plan`` is one re-planning step of the study's Algorithm 1: sample M pick-and-places, predict the
last frame of each (the decomposed action rolled out by the predictive model), cost = l1 to the goal
image, refit on the K cheapest, repeat; the cheapest candidate is returned with its prediction. The
caller executes it and plans anew from the new image (greedy), until success or ``max_steps``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from policies.planning.cem import CEMConfig, CEMResult, cem
from policies.planning.costs import make_cost
from policies.planning.predictors import Observation, to_tensor
from policies.planning.samplers import PickPlaceSampler, ProposalConfig


@dataclass(frozen=True)
class VisualPlannerConfig:
    cem: CEMConfig = field(
        default_factory=lambda: CEMConfig(samples=200, elites=10, max_iters=4, patience=1, min_improvement=0.02)
    )
    proposal: ProposalConfig = field(default_factory=ProposalConfig)
    use_proposal: bool = True
    """first CEM draw from the image-informed proposal (False: the workspace-wide Gaussian only)"""
    cost: str = "l1"
    """a key of ``policies.planning.costs.COSTS``: ``l1``, ``l2`` or ``l1_tol`` (l1 with a per-pixel dead zone)"""
    cost_tolerance: float | None = None
    """the dead zone of ``l1_tol`` (mean absolute RGB difference, 0..1; None: its default, 0.05)"""


@dataclass
class PlanOutcome:
    action: np.ndarray
    """(6,) the chosen pick-and-place (base frame)"""
    cost: float
    iterations: int
    seconds: float
    predicted: np.ndarray
    """(H, W, 3) uint8 predicted last frame of the chosen action"""
    cem: CEMResult
    candidates: int


class HighLevelVisualPlanner:
    def __init__(self, predictor, cfg: VisualPlannerConfig = VisualPlannerConfig()):
        self.predictor, self.cfg = predictor, cfg
        self.cost_fn = make_cost(cfg.cost, cfg.cost_tolerance)

    def plan(
        self, obs: Observation, goal_rgb: np.ndarray, rng: np.random.Generator, goal_depth_m: np.ndarray | None = None
    ) -> PlanOutcome:
        t0 = time.perf_counter()
        goal = to_tensor(goal_rgb)
        sampler = PickPlaceSampler(
            obs.rgb, obs.depth_m, goal_rgb, obs.camera, self.cfg.proposal, self.cfg.use_proposal, goal_depth_m=goal_depth_m
        )
        best_pred: dict = {}
        count = [0]

        def cost(x: np.ndarray) -> np.ndarray:
            pred = self.predictor.predict_last(obs, x)
            c = self.cost_fn(pred, goal).numpy()
            i = int(np.argmin(c))
            if c[i] < best_pred.get("cost", np.inf):
                best_pred.update(cost=float(c[i]), frame=pred[i])
            count[0] += len(x)
            return c

        res = cem(cost, sampler, self.cfg.cem, rng)
        frame = (best_pred["frame"].permute(1, 2, 0).clamp(0, 1).numpy() * 255).round().astype(np.uint8)
        return PlanOutcome(
            action=res.best,
            cost=res.best_cost,
            iterations=res.iterations,
            seconds=time.perf_counter() - t0,
            predicted=frame,
            cem=res,
            candidates=count[0],
        )


def current_cost(obs_rgb: np.ndarray, goal_rgb: np.ndarray, cost: str = "l1", tolerance: float | None = None) -> float:
    """The cost of doing nothing (the current image against the goal)."""
    return float(make_cost(cost, tolerance)(to_tensor(obs_rgb)[None], to_tensor(goal_rgb))[0])


__all__ = ["HighLevelVisualPlanner", "VisualPlannerConfig", "PlanOutcome", "current_cost"]
