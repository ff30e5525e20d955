"""HLRelocate-v1: move a sponge or a toy football to a goal position on the table."""

from __future__ import annotations

import numpy as np
import torch
from mani_skill.utils.registration import register_env

from hl_tasks import geometry as G
from hl_tasks.layout import sample_free_footprint
from hl_tasks.objects import OBJECT_SPECS, TARGET_KINDS
from hl_tasks.tasks.base import EpisodeLayout, HLTaskEnv, Placement, yaw_quat

MIN_GOAL_DISTANCE = 0.10


@register_env("HLRelocate-v1", max_episode_steps=600)
class HLRelocateEnv(HLTaskEnv):
    """**Task Description:**
    Relocate one object, a **sponge** (yellow foam block with a green scouring pad on one face) or a
    **toy football** (white sphere with dark patches), to a goal position on the table with a
    pick-and-place. The goal is shown in the goal image (``env.unwrapped.get_goal_images()``); a green
    goal disc is drawn in the camera images only with ``goal_marker_visible=True``.

    **Randomizations:**
    - the object kind (sponge or football, equally likely)
    - the object's xy over the 0.4 m x 0.4 m workspace and its yaw in [-pi, pi); a sponge is face up
      or back side up with equal probability
    - the goal xy over the workspace, at least 10 cm from the start, the object fitting there

    **Success Conditions:**
    - the xy of the object's geometric centre is within 3 cm of the goal (``is_obj_at_goal``)
    - the object is released (``is_released``) and at rest (``is_obj_at_rest``)
    """

    object_kinds = TARGET_KINDS

    def _sample_target_and_goal(self, rng: np.random.RandomState, placed=None):
        kind = TARGET_KINDS[int(rng.randint(len(TARGET_KINDS)))]
        half = OBJECT_SPECS[kind].footprint_half
        placed = [] if placed is None else placed
        start = sample_free_footprint(rng, half, placed)
        flipped = bool(rng.rand() < 0.5) if kind == "sponge" else False
        for _ in range(500):
            goal = sample_free_footprint(rng, half, placed, yaw=start.yaw)
            if np.hypot(goal.x - start.x, goal.y - start.y) >= MIN_GOAL_DISTANCE:
                break
        else:  # pragma: no cover - the workspace is far larger than needed
            raise RuntimeError("no goal position found")
        return kind, Placement(start, flipped), (goal.x, goal.y)

    def _sample_layout(self, rng: np.random.RandomState) -> EpisodeLayout:
        kind, placement, goal_xy = self._sample_target_and_goal(rng)
        return EpisodeLayout({kind: placement}, target=kind, goal_xy=goal_xy)

    def _goal_target_pose(self, env: int) -> np.ndarray:
        layout = self._layouts[env]
        pl = layout.placements[layout.target]
        z = OBJECT_SPECS[layout.target].height if pl.flipped else 0.0
        return np.concatenate([[layout.goal_xy[0], layout.goal_xy[1], G.TABLE_Z + z], yaw_quat(pl.footprint.yaw, pl.flipped)])

    def evaluate(self):
        c = self.target_centre()
        dist = torch.linalg.norm(c[:, :2] - self.pose_of(self.goal_site)[:, :2], dim=-1)
        at_goal = dist <= self.goal_thresh
        released, at_rest = self._target_released_and_at_rest()
        return {
            "success": at_goal & released & at_rest,
            "is_obj_at_goal": at_goal,
            "is_released": released,
            "is_obj_at_rest": at_rest,
            "obj_to_goal_dist": dist,
        }
