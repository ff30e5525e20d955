"""``gqcnn``: picks with the GQ-CNN grasp planner, places with the task's oracle place (only picking is judged)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hl_tasks import geometry as G
from policies.registry import Decision, Policy, register


@register("gqcnn")
class GQCNNPolicy(Policy):
    """Options: ``ckpt`` (default: the shipped ``gqcnn``), ``samples``, ``elites``, ``max_iters`` (CEM).

    The grasp comes from the depth image alone (the view camera at ``GRASP_IMAGE_SIZE``); the place is
    the oracle's, shifted by the grasp's offset from the target's centre so that the target lands where
    the oracle would put it had the grasp been on the target.
    """

    plans = True
    env_kwargs = dict(view_camera_size=G.GRASP_IMAGE_SIZE)

    def __init__(self, **options):
        super().__init__(**options)
        from policies.agents.planners import _cem_config
        from policies.gqcnn.network import load_model
        from policies.gqcnn.policy import GraspPlanner, GraspPlannerConfig

        self.model, _ = load_model(options.get("ckpt", "gqcnn"))
        base = GraspPlannerConfig()
        self.planner = GraspPlanner(self.model, replace(base, cem=_cem_config(options, base.cem)))

    def act(self, obs, env) -> Decision:
        from hl_tasks.oracles import oracle_action
        from policies.gqcnn.generate import grasp_depth_image
        from policies.gqcnn.grasps import grasp_to_base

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
        return Decision(a, iterations=plan.iterations, plan_seconds=plan.seconds, pick_z=float(tcp[2]),
                        info=dict(quality=plan.quality, grasp=plan.grasp.to_array().tolist(), quality_history=plan.history))
