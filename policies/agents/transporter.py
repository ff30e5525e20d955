"""``transporter`` and ``transporter_goal``: the Transporter networks as pick-and-place policies
(heightmap of the current image, and of the goal image for the goal-conditioned variant)."""

from __future__ import annotations

from dataclasses import dataclass

from hl_tasks import geometry as G
from policies.options import opt
from policies.registry import Decision, Policy, register


@dataclass(frozen=True)
class TransporterOptions:
    ckpt: str = opt("transporter", "Transporter checkpoint: a shipped name or a path")


@dataclass(frozen=True)
class GoalTransporterOptions:
    ckpt: str = opt("transporter_goal", "goal-conditioned Transporter checkpoint: a shipped name or a path")


class _TransporterPolicy(Policy):
    def __init__(self, opts=None):
        super().__init__(opts)
        from transporter_baseline.checkpoint import load

        self.model, _ = load(self.opts.ckpt)
        self.checkpoints = [self.opts.ckpt]
        self.grid = G.WorkspaceGrid(self.model.cfg.grid)

    def act(self, obs, env) -> Decision:
        import time

        from transporter_baseline.data import observation_tensor
        from transporter_baseline.model import action_from_prediction

        t0 = time.perf_counter()
        cam = obs["camera"]
        x = observation_tensor(obs["rgb"], obs["depth"], cam, self.grid)
        goal = observation_tensor(obs["goal_rgb"], obs["goal_depth"], cam, self.grid) if self.model.cfg.goal_conditioned else None
        pred = self.model.act(x, goal)
        return Decision(action_from_prediction(pred, self.model.cfg, self.grid), plan_seconds=time.perf_counter() - t0, info=pred)


@register("transporter")
class TransporterPolicy(_TransporterPolicy):
    """The Transporter network (Zeng et al. 2020): pick and place from the current heightmap."""

    Options = TransporterOptions


@register("transporter_goal")
class GoalTransporterPolicy(_TransporterPolicy):
    """The goal-conditioned Transporter (goal-split, Seita et al. 2021): the goal heightmap fused in."""

    Options = GoalTransporterOptions
