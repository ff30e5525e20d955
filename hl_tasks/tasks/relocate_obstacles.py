"""HLRelocateObstacles-v1: relocate the object past a plush toy and a toy hammer without touching them."""

from __future__ import annotations

import numpy as np
import torch
from mani_skill.utils.registration import register_env

from hl_tasks.layout import Footprint, PlacementError, footprints_overlap, inside_workspace, sample_free_footprint
from hl_tasks.objects import OBJECT_SPECS, OBSTACLE_KINDS, TARGET_KINDS
from hl_tasks.tasks.base import EpisodeLayout, Placement, quat_tilt
from hl_tasks.tasks.relocate import HLRelocateEnv

MIN_PATH, MAX_PATH = 0.26, 0.45
HAND_CLEARANCE = {"plush": 0.05, "hammer": 0.02}
"""Gap (m) kept between an obstacle and the start and goal footprints: the Panda hand is 20 cm
wide across its fingers, and must not hit the 13 cm tall plush while it descends."""
OBSTACLE_MOVE_TOL = 0.02
OBSTACLE_TILT_TOL = np.deg2rad(30.0)


@register_env("HLRelocateObstacles-v1", max_episode_steps=600)
class HLRelocateObstaclesEnv(HLRelocateEnv):
    """**Task Description:**
    Relocate a sponge or a toy football to a goal position while one or two obstacles, a **plush
    toy** (a rounded teddy, 12 cm tall) and a **toy hammer** (wooden handle, red head), stand on the
    straight path between start and goal. The robot must carry the object over them: touching an
    obstacle enough to shift it by more than 2 cm or to tip it over fails the episode.

    **Randomizations:**
    - object kind, start pose and flip as in HLRelocate-v1
    - a goal 26 cm to 45 cm from the start
    - 1 or 2 obstacles (kinds drawn without replacement) placed on the start-goal segment, with a
      lateral jitter of up to 1.5 cm and a random yaw (the hammer lies across the path, +-0.3 rad),
      keeping 5 cm (plush) or 2 cm (hammer) clear of the start and the goal for the hand

    **Success Conditions:**
    - the object's centre is within 3 cm (xy) of the goal, released and at rest (as in HLRelocate-v1)
    - every obstacle is within 2 cm (xy) of its initial position (``obstacles_not_moved``) and tilted
      less than 30 degrees (``obstacles_upright``)
    """

    object_kinds = TARGET_KINDS + OBSTACLE_KINDS
    has_obstacles = True

    def _sample_layout(self, rng: np.random.RandomState) -> EpisodeLayout:
        for _ in range(1000):
            kind = TARGET_KINDS[int(rng.randint(len(TARGET_KINDS)))]
            half = OBJECT_SPECS[kind].footprint_half
            start = sample_free_footprint(rng, half, [])
            goal = sample_free_footprint(rng, half, [start], yaw=start.yaw, gap=0.0)
            d = np.array([goal.x - start.x, goal.y - start.y])
            L = float(np.linalg.norm(d))
            if not (MIN_PATH <= L <= MAX_PATH):
                continue
            n_obs = 1 + int(rng.rand() < 0.5)
            kinds = [OBSTACLE_KINDS[i] for i in rng.permutation(len(OBSTACLE_KINDS))[:n_obs]]
            fracs = [rng.uniform(0.42, 0.58)] if n_obs == 1 else [rng.uniform(0.3, 0.38), rng.uniform(0.62, 0.7)]
            u, nrm = d / L, np.array([-d[1], d[0]]) / L
            path_yaw = float(np.arctan2(d[1], d[0]))
            placed = [start, goal]
            obstacles = {}
            ok = True
            for ok_kind, t in zip(kinds, fracs):
                c = np.array([start.x, start.y]) + t * L * u + rng.uniform(-0.015, 0.015) * nrm
                yaw = path_yaw + np.pi / 2 + rng.uniform(-0.3, 0.3) if ok_kind == "hammer" else rng.uniform(-np.pi, np.pi)
                f = Footprint(float(c[0]), float(c[1]), float(yaw), OBJECT_SPECS[ok_kind].footprint_half)
                gap = HAND_CLEARANCE[ok_kind]
                if not inside_workspace(f) or any(footprints_overlap(f, p, gap if j < 2 else 0.01) for j, p in enumerate(placed)):
                    ok = False
                    break
                placed.append(f)
                obstacles[ok_kind] = Placement(f)
            if not ok:
                continue
            flipped = bool(rng.rand() < 0.5) if kind == "sponge" else False
            placements = {kind: Placement(start, flipped), **obstacles}
            return EpisodeLayout(placements, target=kind, goal_xy=(goal.x, goal.y), extra={"obstacles": list(obstacles)})
        raise PlacementError("no obstacle layout found")  # pragma: no cover

    def evaluate(self):
        out = super().evaluate()
        n = self.num_envs
        not_moved = torch.ones(n, dtype=torch.bool, device=self.device)
        upright = torch.ones(n, dtype=torch.bool, device=self.device)
        for kind in OBSTACLE_KINDS:
            active = torch.as_tensor([kind in l.placements for l in self._layouts], device=self.device)
            pose = self.pose_of(self.objects[kind])
            moved = torch.linalg.norm(pose[:, :2] - self._initial_object_pose[kind][:, :2], dim=-1)
            not_moved &= ~active | (moved <= OBSTACLE_MOVE_TOL)
            upright &= ~active | (quat_tilt(pose[:, 3:]) <= OBSTACLE_TILT_TOL)
        out["obstacles_not_moved"] = not_moved
        out["obstacles_upright"] = upright
        out["fail"] = ~(not_moved & upright)
        out["success"] = out["success"] & not_moved & upright
        return out
