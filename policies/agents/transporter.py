"""``transporter`` and ``transporter_goal``: the Transporter networks as pick-and-place policies
(heightmap of the current image, and of the goal image for the goal-conditioned variant)."""

from __future__ import annotations

from hl_tasks import geometry as G
from policies.registry import Decision, Policy, register


class _TransporterPolicy(Policy):
    default_ckpt = ""

    def __init__(self, **options):
        super().__init__(**options)
        from transporter_baseline.checkpoint import load

        self.model, _ = load(options.get("ckpt", self.default_ckpt))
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
    """Option ``ckpt`` (default: the shipped ``transporter``)."""

    default_ckpt = "transporter"


@register("transporter_goal")
class GoalTransporterPolicy(_TransporterPolicy):
    """Option ``ckpt`` (default: the shipped ``transporter_goal``)."""

    default_ckpt = "transporter_goal"
