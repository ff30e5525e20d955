"""Shared logic of the place-into-a-bowl tasks (HLPlaceRoundBowl-v1, HLPlaceRectBowl-v1)."""

from __future__ import annotations

import numpy as np
import torch

from hl_tasks import geometry as G
from hl_tasks.layout import sample_free_footprint
from hl_tasks.objects import BOWL_HEIGHT, OBJECT_SPECS, OBSTACLE_KINDS, TARGET_KINDS
from hl_tasks.tasks.base import EpisodeLayout, HLTaskEnv, Placement, quat_yaw, yaw_quat


class HLPlaceBowlEnv(HLTaskEnv):
    """Put the target object into the bowl. Subclasses set ``bowl_kind``."""

    bowl_kind: str = ""
    max_distractors = 2

    def __init__(self, *args, num_distractors: int | None = None, **kwargs):
        if num_distractors is not None and not 0 <= num_distractors <= self.max_distractors:
            raise ValueError(f"num_distractors must be in [0, {self.max_distractors}], got {num_distractors}")
        self.num_distractors = num_distractors
        super().__init__(*args, **kwargs)

    @property
    def object_kinds(self):  # type: ignore[override]
        return TARGET_KINDS + OBSTACLE_KINDS + (self.bowl_kind,)

    def _sample_layout(self, rng: np.random.RandomState) -> EpisodeLayout:
        target = TARGET_KINDS[int(rng.randint(len(TARGET_KINDS)))]
        bowl = sample_free_footprint(rng, OBJECT_SPECS[self.bowl_kind].footprint_half, [])
        start = sample_free_footprint(rng, OBJECT_SPECS[target].footprint_half, [bowl], gap=0.02)
        flipped = bool(rng.rand() < 0.5) if target == "sponge" else False
        placements = {self.bowl_kind: Placement(bowl), target: Placement(start, flipped)}
        n = int(rng.randint(self.max_distractors + 1)) if self.num_distractors is None else self.num_distractors
        pool = [k for k in TARGET_KINDS + OBSTACLE_KINDS if k != target]
        placed = [bowl, start]
        for i in rng.permutation(len(pool))[:n]:
            kind = pool[int(i)]
            f = sample_free_footprint(rng, OBJECT_SPECS[kind].footprint_half, placed, gap=0.02)
            placed.append(f)
            placements[kind] = Placement(f)
        return EpisodeLayout(placements, target=target, goal_xy=None)

    def _goal_xy_tensor(self) -> torch.Tensor:
        return self.objects[self.bowl_kind].pose.p[:, :2]

    def _goal_target_pose(self, env: int) -> np.ndarray:
        layout = self._layouts[env]
        pl = layout.placements[layout.target]
        bowl = layout.placements[self.bowl_kind].footprint
        spec = OBJECT_SPECS[layout.target]
        z = G.TABLE_Z + OBJECT_SPECS[self.bowl_kind].floor_top + (spec.height if pl.flipped else 0.0)
        yaw = bowl.yaw if self.bowl_kind == "rect_bowl" else pl.footprint.yaw  # the long side along the tray
        return np.concatenate([[bowl.x, bowl.y, z], yaw_quat(yaw, pl.flipped)])

    def evaluate(self):
        bowl = self.pose_of(self.objects[self.bowl_kind])
        centre = self.target_centre()
        d = centre[:, :2] - bowl[:, :2]
        yaw = quat_yaw(bowl[:, 3:])
        c, s = torch.cos(yaw), torch.sin(yaw)
        local = torch.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], dim=-1)
        hx, hy = OBJECT_SPECS[self.bowl_kind].inner_half_extent
        if self.bowl_kind == "round_bowl":
            inside = torch.linalg.norm(local, dim=-1) <= hx
        else:
            inside = (local[:, 0].abs() <= hx) & (local[:, 1].abs() <= hy)
        # the object's centre is below the rim: it rests within the bowl, not on top of its wall
        below_rim = (centre[:, 2] - bowl[:, 2]) < BOWL_HEIGHT
        released, at_rest = self._target_released_and_at_rest()
        return {
            "success": inside & below_rim & released & at_rest,
            "is_obj_in_bowl_footprint": inside,
            "is_obj_below_rim": below_rim,
            "is_released": released,
            "is_obj_at_rest": at_rest,
        }
