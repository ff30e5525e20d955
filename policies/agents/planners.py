"""``visual_planner`` (CEM over pick-and-places with the predictive model), ``visual_mpc`` (CEM over
low-level displacements, replanned after every one), ``perfect_mpc`` (the same with the simulator as its
model), ``perfect_planner`` (the visual planner with the
simulator as its model) and ``proposal_random`` (the planner's proposal without a model)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from policies.options import opt
from policies.planning.cem import CEMConfig
from policies.planning.high_level import HighLevelVisualPlanner, VisualPlannerConfig
from policies.planning.predictors import LearnedPredictor, Observation, PerfectPredictor
from policies.planning.samplers import ProposalConfig
from policies.registry import Decision, Policy, register

Cost = Literal["l1", "l2", "l1_tol", "l1_blur", "l1_goal"]


def episode_noise_seed(model_seed: int, episode_seed: int) -> int:
    """The seed of a learned model's noise for one episode: a function of the episode alone, so an episode's record
    does not depend on which episodes a worker ran before it (the harness's records are the same on any backend)."""
    return model_seed * 1_000_003 + episode_seed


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
    model_seed: int = opt(0, "seed of the model's noise (each episode reseeds it from this and its own seed)")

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

    def reset(self, env, seed):
        super().reset(env, seed)
        self.planner.predictor.generator.manual_seed(episode_noise_seed(self.opts.model_seed, seed))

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
class LowLevelMPCOptions(CEMOptions):
    samples: int = opt(200, "CEM candidates per iteration (M; visual foresight: 200)")
    elites: int = opt(10, "candidates the distribution is refitted on (K; visual foresight: 10)")
    max_iters: int = opt(3, "CEM iterations per decision (visual foresight: 3)")
    min_iters: int = opt(3, "CEM iterations at least per decision")
    min_improvement: float = opt(0.0, "see patience")
    nactions: int = opt(5, "distinct displacements per candidate (visual foresight: 5)")
    repeat: int = opt(3, "low-level steps each displacement is repeated (visual foresight: 3)")
    execute: int = opt(1, "low-level steps of the best plan executed before planning again (1: after every step)")
    z_close: float = opt(0.04, "autograsp: the gripper closes below this TCP height above the table (m)")
    full_cov: bool = opt(True, "refit a full covariance (visual foresight) instead of a diagonal one")
    warm_start: bool = opt(
        True, "centre each decision's first draw on the rest of the previous plan (visual foresight's reuse_action)"
    )
    cost: Cost = opt(
        "l1_goal",
        "image cost against the goal: l1, l2, l1_tol, l1_blur (l1 over several blurs) or l1_goal (l1_blur where the goal shows an object)",
    )
    tolerance: float = opt(0.05, "the dead zone of l1_tol (ignored by the other costs)")

    def mpc_config(self):
        from hl_tasks.low_level_sequences import SequenceConfig
        from policies.planning.low_level import VisualMPCConfig

        if not 1 <= self.execute <= self.nactions * self.repeat:
            raise ValueError(f"execute must be 1..nactions*repeat = {self.nactions * self.repeat}, got {self.execute}")
        return VisualMPCConfig(
            sequence=SequenceConfig(nactions=self.nactions, repeat=self.repeat, z_close=self.z_close),
            cem=self.cem(),
            cost=self.cost,
            cost_tolerance=self.tolerance if self.cost == "l1_tol" else None,
            full_covariance=self.full_cov,
        )


class _LowLevelMPCPolicy(Policy):
    """Shared by the two low-level MPCs: plan, execute ``execute`` steps of the plan, plan again.

    The gripper follows autograsp; as in visual foresight it reopens when the TCP is above the autograsp
    height holding nothing (a missed grasp)."""

    kind = "low_level"
    plans = True
    releases = False
    """True: a held object is released where doing nothing more costs no more than the best plan"""

    def reset(self, env, seed):
        super().reset(env, seed)
        self.queue: list[np.ndarray] = []
        self.next_mean: np.ndarray | None = None

    def _planning_state(self, obs, env) -> np.ndarray:
        from hl_tasks.executor import EMPTY_GAP
        from hl_tasks.low_level_sequences import close_height_base

        state = np.asarray(obs["state"], np.float64).copy()
        q = env.unwrapped.agent.robot.get_qpos().cpu().numpy()[0]
        self.holding = state[4] >= 0.5 and float(q[7] + q[8]) > EMPTY_GAP
        if state[4] >= 0.5 and not self.holding and state[2] >= close_height_base(self.mpc.cfg.sequence):
            state[4] = 0.0  # reopen after a missed grasp
        return state

    def act(self, obs, env) -> Decision:
        if self.queue:
            return Decision(self.queue.pop(0))
        state = self._planning_state(obs, env)
        self.observe(obs)
        mean = self.next_mean if self.opts.warm_start else None
        out = self.mpc.plan(state, obs["goal_rgb"], self.rng, stop_candidate=self.releases and self.holding, mean=mean)
        if out["stop"]:
            action = np.zeros(5)  # release in place
            self.next_mean = None
        else:
            action = out["actions"][0]
            self.queue = list(out["actions"][1 : self.opts.execute])
            self.next_mean = self.mpc.shifted(out["x"], self.opts.execute)
        return Decision(
            action,
            iterations=out["iterations"],
            plan_seconds=out["seconds"],
            info=dict(cost=out["cost"], stop_cost=out["stop_cost"], released=bool(out["stop"])),
        )

    def observe(self, obs) -> None:
        pass


@dataclass(frozen=True)
class VisualMPCOptions(LowLevelMPCOptions):
    ckpt: str = opt("babbling", "predictive model of low-level moves: a shipped name (babbling) or a checkpoint path")
    model_seed: int = opt(0, "seed of the model's noise (each episode reseeds it from this and its own seed)")
    retreat: bool = opt(
        False,
        "the model was trained on --policy foresight data: score the frame it predicts after each candidate and the "
        "retreat (arm-free, as the goal image), and release a held object where that costs no more than the best plan",
    )


@register("visual_mpc")
class VisualMPCPolicy(_LowLevelMPCPolicy):
    """Low-level visual MPC (visual foresight): CEM over 5 displacements each repeated 3 times, the
    gripper by autograsp, scored by the learned model's predicted last frame against the goal image."""

    Options = VisualMPCOptions

    def __init__(self, opts=None):
        super().__init__(opts)
        from policies.planning.low_level import LearnedLowLevelModel, LowLevelVisualMPC
        from policies.predictive.checkpoint import load_model

        o = self.opts
        model, _ = load_model(o.ckpt)
        self.checkpoints = [o.ckpt]
        self.model = LearnedLowLevelModel(model, seed=o.model_seed, retreat=o.retreat)
        self.mpc = LowLevelVisualMPC(self.model, o.mpc_config())
        self.releases = o.retreat

    def reset(self, env, seed):
        super().reset(env, seed)
        self.model.generator.manual_seed(episode_noise_seed(self.opts.model_seed, seed))

    def observe(self, obs) -> None:
        self.model.observe(obs["rgb"])


@register("perfect_mpc")
class PerfectMPCPolicy(_LowLevelMPCPolicy):
    """Low-level visual MPC with the simulator as its model (the planner's ceiling): every candidate runs
    from the saved state, then the retreat the goal image assumes (gripper open, arm at rest out of view),
    and that frame is scored against the goal. Holding the object, it releases it where doing nothing more
    costs no more than the best plan."""

    Options = LowLevelMPCOptions
    releases = True

    def reset(self, env, seed):
        super().reset(env, seed)
        if not hasattr(self, "mpc"):
            from policies.planning.low_level import LowLevelVisualMPC
            from policies.planning.sim_low_level import SimulatorLowLevelModel

            self.model = SimulatorLowLevelModel(env)
            self.mpc = LowLevelVisualMPC(self.model, self.opts.mpc_config())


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


__all__ = ["VisualPlannerPolicy", "PerfectPlannerPolicy", "PerfectMPCPolicy", "VisualMPCPolicy", "CEMOptions"]
