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
    mask: bool = opt(
        False,
        "restrict the grasps to the target, as Dex-Net's policy does with a segmentation mask: the mask is built from"
        " the current and the goal depth image alone (policies.gqcnn.target_mask); False: the study's protocol",
    )


@register("gqcnn")
class GQCNNPolicy(Policy):
    """Dex-Net 2.0-style grasping: CEM over antipodal grasps of the depth image scored by the GQ-CNN.

    The grasp comes from the depth image alone (the view camera at ``GRASP_IMAGE_SIZE``), with ``mask`` only from
    candidates on the target's mask (built from the current and goal depth images); the place is the oracle's,
    shifted by the grasp's offset from the target's centre so that the target lands where the oracle would put it
    had the grasp been on the target. Each decision records the best GQ-CNN quality of a first antipodal draw on the
    target's mask and off it (``info['quality_on_target']``, ``info['quality_off_target']``): the per-object scores.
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
        from policies.gqcnn.grasps import grasp_to_base, sample_antipodal
        from policies.gqcnn.scenes import grasp_depth_image
        from policies.gqcnn.target_mask import in_mask, target_mask

        depth, cam = grasp_depth_image(env)
        mask = target_mask(obs["depth"], obs["goal_depth"], obs["camera"], cam)
        probe = sample_antipodal(depth, cam, self.opts.samples, np.random.default_rng(0), self.planner.cfg.antipodal)
        q = self.planner.score(depth, probe) if len(probe) else np.zeros(0)
        on = in_mask(mask, probe) if len(probe) else np.zeros(0, bool)
        scores = dict(
            quality_on_target=float(q[on].max()) if on.any() else None,
            quality_off_target=float(q[~on].max()) if (~on).any() else None,
            mask_pixels=int(mask.sum()),
        )
        plan = self.planner.plan(depth, cam, self.rng, mask=mask if self.opts.mask else None)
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
            info=dict(
                quality=plan.quality,
                grasp=plan.grasp.to_array().tolist(),
                quality_history=plan.history,
                on_target=bool(in_mask(mask, plan.grasp.to_array()[None])[0]),
                **scores,
            ),
        )
