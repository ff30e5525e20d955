"""``visual_planner`` (CEM over pick-and-places with the predictive model), ``visual_mpc`` (CEM over
low-level displacements, replanned after every one), ``perfect_planner`` (the visual planner with the
simulator as its model) and ``proposal_random`` (the planner's proposal without a model)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from policies.options import opt
from policies.planning.cem import CEMConfig
from policies.planning.high_level import HighLevelVisualPlanner, VisualPlannerConfig
from policies.planning.predictors import LearnedPredictor, Observation, PerfectPredictor
from policies.planning.samplers import ProposalConfig
from policies.registry import Decision, Policy, register

Cost = Literal["l1", "l2", "l1_tol"]


def _observation(obs: dict) -> Observation:
    return Observation(obs["rgb"], obs["depth"], obs["camera"])


@dataclass(frozen=True)
class CEMOptions:
    samples: int = opt(100, "CEM candidates per iteration (M)")
    elites: int = opt(10, "candidates the distribution is refitted on (K)")
    max_iters: int = opt(4, "CEM iterations at most per decision")
    min_iters: int = opt(1, "CEM iterations at least per decision")
    patience: int = opt(1, "stop once the best cost improved by less than min_improvement this many iterations in a row")
    min_improvement: float = opt(0.02, "see patience")
    cost_threshold: float = opt(0.0, "stop as soon as the best cost is at most this (0: never)")

    def cem(self) -> CEMConfig:
        return CEMConfig(
            samples=self.samples,
            elites=self.elites,
            max_iters=self.max_iters,
            min_iters=self.min_iters,
            patience=self.patience,
            min_improvement=self.min_improvement,
            cost_threshold=self.cost_threshold,
        )


@dataclass(frozen=True)
class VisualPlannerOptions(CEMOptions):
    ckpt: str = opt("predictive", "predictive model: a shipped name (predictive, cvae) or a checkpoint path")
    proposal: bool = opt(True, "first CEM draw from the image-informed proposal (False: the workspace Gaussian only)")
    snap: bool = opt(True, "picks moved onto the graspable objects' grasp lines (ProposalConfig.snap_picks)")
    snap_margin: float = opt(0.0, "metres: picks that far beside such an object snap to it too")
    cost: Cost = opt("l1_tol", "image cost against the goal: l1, l2, or l1_tol (l1 with a per-pixel dead zone)")
    tolerance: float = opt(0.05, "the dead zone of l1_tol (mean absolute RGB difference, 0..1)")
    model_seed: int = opt(0, "seed of the model's noise")

    def proposal_config(self) -> ProposalConfig:
        return replace(ProposalConfig(), snap_picks=self.snap, snap_margin=self.snap_margin)

    def planner_config(self) -> VisualPlannerConfig:
        return replace(
            VisualPlannerConfig(),
            cem=self.cem(),
            use_proposal=self.proposal,
            proposal=self.proposal_config(),
            cost=self.cost,
            cost_tolerance=self.tolerance,
        )


@register("visual_planner")
class VisualPlannerPolicy(Policy):
    """The visual predictive planner: CEM over pick-and-places scored by the predicted last frame's cost
    against the goal image. Defaults are Table 5's settings (100 samples, snapped picks, ``l1_tol`` 0.05)."""

    Options = VisualPlannerOptions
    plans = True

    def __init__(self, opts=None):
        super().__init__(opts)
        from policies.predictive.checkpoint import load_model

        o = self.opts
        self.model, _ = load_model(o.ckpt)
        self.checkpoints = [o.ckpt]
        self.cfg = o.planner_config()
        self.planner = HighLevelVisualPlanner(LearnedPredictor(self.model, seed=o.model_seed), self.cfg)

    def act(self, obs, env) -> Decision:
        out = self.planner.plan(_observation(obs), obs["goal_rgb"], self.rng, goal_depth_m=obs.get("goal_depth"))
        return Decision(
            out.action,
            iterations=out.iterations,
            plan_seconds=out.seconds,
            predicted=out.predicted,
            info=dict(cost=out.cost, cem_history=out.cem.history, stop_reason=out.cem.stop_reason),
        )


@dataclass(frozen=True)
class VisualMPCOptions(CEMOptions):
    samples: int = opt(64, "CEM candidates per iteration (M)")
    max_iters: int = opt(3, "CEM iterations at most per decision")
    min_improvement: float = opt(0.01, "see patience")
    ckpt: str = opt("babbling", "predictive model of low-level moves: a shipped name (babbling) or a checkpoint path")
    horizon: int = opt(10, "low-level steps planned ahead")
    cost: Cost = opt("l1_tol", "image cost against the goal: l1, l2, or l1_tol")
    tolerance: float = opt(0.05, "the dead zone of l1_tol")
    model_seed: int = opt(0, "seed of the model's noise")


@register("visual_mpc")
class VisualMPCPolicy(Policy):
    """Low-level visual MPC: CEM over sequences of small end-effector moves with the babbling model, the first
    move executed, then re-planned."""

    Options = VisualMPCOptions
    kind = "low_level"
    plans = True

    def __init__(self, opts=None):
        super().__init__(opts)
        from policies.planning.low_level import LowLevelVisualMPC, VisualMPCConfig
        from policies.predictive.checkpoint import load_model

        o = self.opts
        model, _ = load_model(o.ckpt)
        self.checkpoints = [o.ckpt]
        cfg = replace(VisualMPCConfig(), horizon=o.horizon, cem=o.cem(), cost=o.cost, cost_tolerance=o.tolerance)
        self.mpc = LowLevelVisualMPC(model, cfg, seed=o.model_seed)

    def act(self, obs, env) -> Decision:
        out = self.mpc.plan(obs["rgb"], obs["state"], obs["goal_rgb"], self.rng)
        return Decision(out["action"], iterations=out["iterations"], plan_seconds=out["seconds"], info=dict(cost=out["cost"]))


@dataclass(frozen=True)
class ProposalOptions:
    snap: bool = opt(True, "picks moved onto the graspable objects' grasp lines, as the visual planner's")
    snap_margin: float = opt(0.0, "metres: picks that far beside such an object snap to it too")


@register("proposal_random")
class ProposalRandomPolicy(Policy):
    """The visual planner's first CEM draw with no model: one pick-and-place from the image-informed
    proposal, uniformly at random. It measures how much of the planner's success the proposal alone
    explains (the model's contribution is the difference)."""

    Options = ProposalOptions

    def act(self, obs, env) -> Decision:
        from policies.planning.samplers import PickPlaceSampler

        cfg = replace(ProposalConfig(), snap_picks=self.opts.snap, snap_margin=self.opts.snap_margin)
        s = PickPlaceSampler(obs["rgb"], obs["depth"], obs["goal_rgb"], obs["camera"], cfg, goal_depth_m=obs.get("goal_depth"))
        return Decision(s.sample(1, self.rng)[0])


@dataclass(frozen=True)
class PerfectPlannerOptions(CEMOptions):
    samples: int = opt(12, "CEM candidates per iteration (each is executed in the simulator: keep it small)")
    elites: int = opt(3, "candidates the distribution is refitted on (K)")
    max_iters: int = opt(2, "CEM iterations at most per decision")


@register("perfect_planner")
class PerfectPlannerPolicy(Policy):
    """The visual planner whose "model" executes every candidate in the simulator (slow: use small
    ``samples``); its failures are planner failures, not model errors."""

    Options = PerfectPlannerOptions
    plans = True

    def reset(self, env, seed):
        super().reset(env, seed)
        if not hasattr(self, "planner"):
            cfg = replace(VisualPlannerConfig(), cem=self.opts.cem())
            self.planner = HighLevelVisualPlanner(PerfectPredictor(env), cfg)

    def act(self, obs, env) -> Decision:
        out = self.planner.plan(_observation(obs), obs["goal_rgb"], self.rng, goal_depth_m=obs.get("goal_depth"))
        return Decision(
            out.action,
            iterations=out.iterations,
            plan_seconds=out.seconds,
            predicted=out.predicted,
            info=dict(cost=out.cost, cem_history=out.cem.history),
        )


__all__ = ["VisualPlannerPolicy", "PerfectPlannerPolicy", "CEMOptions"]
