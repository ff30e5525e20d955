"""``gqcnn``: picks with the GQ-CNN grasp planner, places with the task's oracle place (only picking is judged)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hl_tasks import geometry as G
from policies.agents.planners import CEMOptions
from policies.options import opt
from policies.registry import Decision, Policy, register


@dataclass(frozen=True)
class GQCNNOptions(CEMOptions):
    ckpt: str = opt("gqcnn", "grasp quality CNN: the shipped gqcnn or a checkpoint path")
    elites: int = opt(20, "grasps the mixture is refitted on")
    max_iters: int = opt(3, "CEM iterations")
    patience: int = opt(3, "stop once the best quality improved by less than min_improvement this many iterations in a row")
    min_improvement: float = opt(0.0, "see patience")


@register("gqcnn")
class GQCNNPolicy(Policy):
    """Dex-Net 2.0-style grasping: CEM over antipodal grasps of the depth image scored by the GQ-CNN.

    The grasp comes from the depth image alone (the view camera at ``GRASP_IMAGE_SIZE``); the place is
    the oracle's, shifted by the grasp's offset from the target's centre so that the target lands where
    the oracle would put it had the grasp been on the target.
    """

    plans = True
    env_kwargs = dict(view_camera_size=G.GRASP_IMAGE_SIZE)

    Options = GQCNNOptions

    def __init__(self, opts=None):
        super().__init__(opts)
        from policies.gqcnn.network import load_model
        from policies.planning.grasp_planner import GraspPlanner, GraspPlannerConfig

        self.model, _ = load_model(self.opts.ckpt)
        self.checkpoints = [self.opts.ckpt]
        self.planner = GraspPlanner(self.model, replace(GraspPlannerConfig(), cem=self.opts.cem()))

    def act(self, obs, env) -> Decision:
        from hl_tasks.oracles import oracle_action
        from policies.gqcnn.grasps import grasp_to_base
        from policies.gqcnn.scenes import grasp_depth_image

        depth, cam = grasp_depth_image(env)
        plan = self.planner.plan(depth, cam, self.rng)
        tcp, yaw = grasp_to_base(plan.grasp, cam)
        u = env.unwrapped
        oracle = oracle_action(env)
        target = u.objects[u.target_kind(0)]
        obj_xy = G.world_to_base(target.pose.p[0].cpu().numpy())[:2]
        turn = float(G.wrap_half_pi(oracle.place_theta - oracle.pick_theta))
        c, s = np.cos(turn), np.sin(turn)
        off = tcp[:2] - obj_xy
        place = oracle.place_xy + np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
        a = np.array([tcp[0], tcp[1], yaw, place[0], place[1], yaw + turn])
        return Decision(
            a,
            iterations=plan.iterations,
            plan_seconds=plan.seconds,
            pick_z=float(tcp[2]),
            info=dict(quality=plan.quality, grasp=plan.grasp.to_array().tolist(), quality_history=plan.history),
        )
