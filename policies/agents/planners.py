"""``visual_planner`` (CEM over pick-and-places with the predictive model), ``visual_mpc`` (CEM over
low-level displacements, replanned after every one), ``perfect_planner`` (the visual planner with the
simulator as its model) and ``proposal_random`` (the planner's proposal without a model)."""

from __future__ import annotations

from dataclasses import replace


from policies.planning.cem import CEMConfig
from policies.planning.high_level import HighLevelVisualPlanner, VisualPlannerConfig
from policies.planning.predictors import LearnedPredictor, Observation, PerfectPredictor
from policies.planning.samplers import ProposalConfig
from policies.registry import Decision, Policy, register


def _observation(obs: dict) -> Observation:
    return Observation(obs["rgb"], obs["depth"], obs["camera"])


def _cem_config(options: dict, base: CEMConfig) -> CEMConfig:
    keys = {"samples": int, "elites": int, "max_iters": int, "min_iters": int, "patience": int, "min_improvement": float,
            "cost_threshold": float}
    return replace(base, **{k: t(options[k]) for k, t in keys.items() if k in options})


def _proposal_config(options: dict, base: ProposalConfig) -> ProposalConfig:
    return replace(base, snap_picks=bool(int(options.get("snap", 0))), snap_margin=float(options.get("snap_margin", 0.0)))


def _cost_options(options: dict, base) -> dict:
    """``cost`` and ``tolerance`` options as the config fields of either planner (``cost``, ``cost_tolerance``)."""
    tol = options.get("tolerance")
    return dict(cost=options.get("cost", base.cost), cost_tolerance=None if tol is None else float(tol))


def _planner_config(options: dict, base: VisualPlannerConfig) -> VisualPlannerConfig:
    return replace(base, cem=_cem_config(options, base.cem), use_proposal=bool(int(options.get("proposal", 1))),
                   proposal=_proposal_config(options, base.proposal), **_cost_options(options, base))


@register("visual_planner")
class VisualPlannerPolicy(Policy):
    """Options: ``ckpt`` (default: the shipped ``predictive``), CEM sizes (``samples``, ``elites``,
    ``max_iters``, ...), ``proposal`` (1: image-informed first draw, 0: workspace Gaussian only), ``snap``
    (1: picks moved onto the graspable objects' grasp lines, ``ProposalConfig.snap_picks``; default 0), ``snap_margin``
    (m: picks that far beside such an object snap to it too, ``ProposalConfig.snap_margin``; default 0), ``cost``
    (``l1``, ``l2`` or ``l1_tol``, ``VisualPlannerConfig.cost``; default ``l1``) and ``tolerance`` (the dead zone
    of ``l1_tol``)."""

    plans = True

    def __init__(self, **options):
        super().__init__(**options)
        from policies.predictive.checkpoint import load_model

        self.model, _ = load_model(options.get("ckpt", "predictive"))
        self.cfg = _planner_config(options, VisualPlannerConfig())
        self.planner = HighLevelVisualPlanner(LearnedPredictor(self.model, seed=int(options.get("model_seed", 0))), self.cfg)

    def act(self, obs, env) -> Decision:
        out = self.planner.plan(_observation(obs), obs["goal_rgb"], self.rng, goal_depth_m=obs.get("goal_depth"))
        return Decision(out.action, iterations=out.iterations, plan_seconds=out.seconds, predicted=out.predicted,
                        info=dict(cost=out.cost, cem_history=out.cem.history, stop_reason=out.cem.stop_reason))


@register("visual_mpc")
class VisualMPCPolicy(Policy):
    """Options: ``ckpt`` (default: the shipped ``babbling`` model), ``horizon`` (10), CEM sizes, ``cost`` and
    ``tolerance`` as for ``visual_planner``."""

    kind = "low_level"
    plans = True

    def __init__(self, **options):
        super().__init__(**options)
        from policies.planning.low_level import LowLevelVisualMPC, VisualMPCConfig
        from policies.predictive.checkpoint import load_model

        model, _ = load_model(options.get("ckpt", "babbling"))
        base = VisualMPCConfig()
        cfg = replace(base, horizon=int(options.get("horizon", base.horizon)), cem=_cem_config(options, base.cem),
                      **_cost_options(options, base))
        self.mpc = LowLevelVisualMPC(model, cfg, seed=int(options.get("model_seed", 0)))

    def act(self, obs, env) -> Decision:
        out = self.mpc.plan(obs["rgb"], obs["state"], obs["goal_rgb"], self.rng)
        return Decision(out["action"], iterations=out["iterations"], plan_seconds=out["seconds"], info=dict(cost=out["cost"]))


@register("proposal_random")
class ProposalRandomPolicy(Policy):
    """The visual planner's first CEM draw with no model: one pick-and-place from the image-informed
    proposal, uniformly at random. It measures how much of the planner's success the proposal alone
    explains (the model's contribution is the difference). Option ``snap`` as for ``visual_planner``."""

    def act(self, obs, env) -> Decision:
        from policies.planning.samplers import PickPlaceSampler

        s = PickPlaceSampler(obs["rgb"], obs["depth"], obs["goal_rgb"], obs["camera"], _proposal_config(self.options, ProposalConfig()),
                             goal_depth_m=obs.get("goal_depth"))
        return Decision(s.sample(1, self.rng)[0])


@register("perfect_planner")
class PerfectPlannerPolicy(Policy):
    """The visual planner whose "model" executes every candidate in the simulator (slow: use small
    ``samples``); its failures are planner failures, not model errors."""

    plans = True

    def reset(self, env, seed):
        super().reset(env, seed)
        if not hasattr(self, "planner"):
            base = VisualPlannerConfig(cem=CEMConfig(samples=12, elites=3, max_iters=2))
            cfg = replace(base, cem=_cem_config(self.options, base.cem))
            self.planner = HighLevelVisualPlanner(PerfectPredictor(env), cfg)

    def act(self, obs, env) -> Decision:
        out = self.planner.plan(_observation(obs), obs["goal_rgb"], self.rng, goal_depth_m=obs.get("goal_depth"))
        return Decision(out.action, iterations=out.iterations, plan_seconds=out.seconds, predicted=out.predicted,
                        info=dict(cost=out.cost, cem_history=out.cem.history))


__all__ = ["VisualPlannerPolicy", "PerfectPlannerPolicy"]
