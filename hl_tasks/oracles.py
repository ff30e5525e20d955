"""Scripted oracles: one per task, reading the true simulator state (a demo is data, an agent is code).

Each oracle returns a ``HighLevelAction``; the heights come from the depth image like for every
other policy, and the motion goes through the same decomposer and motion-planned executor.
Grasps close across the object's narrow side (gripper yaw = the object's long-axis yaw).
"""

from __future__ import annotations

import numpy as np

from hl_tasks import geometry as G
from hl_tasks.actions import HighLevelAction
from hl_tasks.tasks.base import HLTaskEnv, quat_yaw
from hl_tasks.tasks.bowl_task import HLPlaceBowlEnv


def _pose_xy_yaw(actor) -> tuple[np.ndarray, float]:
    p = actor.pose.p[0].cpu().numpy()
    yaw = float(quat_yaw(actor.pose.q)[0])
    return p[:2], yaw


def grasp_of(env: HLTaskEnv, kind: str) -> tuple[np.ndarray, float]:
    """Base-frame xy and gripper yaw that grasp an object of the current episode across its narrow side."""
    xy, yaw = _pose_xy_yaw(env.objects[kind])
    if kind == "hammer":  # grasp the handle, 3 cm from its middle towards the free end
        xy = xy + np.array([np.cos(yaw), np.sin(yaw)]) * -0.02
    return G.world_to_base(np.r_[xy, 0.0])[:2], yaw


def oracle_action(env) -> HighLevelAction:
    """The oracle's pick-and-place for the current state of any hl-tasks task."""
    u: HLTaskEnv = env.unwrapped
    target = u.target_kind(0)
    if target is None:
        raise ValueError(f"{type(u).__name__} has no target object for an oracle")
    pick_xy, pick_yaw = grasp_of(u, target)
    if isinstance(u, HLPlaceBowlEnv):
        bowl_xy, bowl_yaw = _pose_xy_yaw(u.objects[u.bowl_kind])
        place_xy = G.world_to_base(np.r_[bowl_xy, 0.0])[:2]
        # in the tray, turn the object's long side along the tray's long side
        place_yaw = bowl_yaw if u.bowl_kind == "rect_bowl" else pick_yaw
    else:
        goal = u.goal_site.pose.p[0].cpu().numpy()
        place_xy = G.world_to_base(np.r_[goal[:2], 0.0])[:2]
        place_yaw = pick_yaw
    return HighLevelAction(float(pick_xy[0]), float(pick_xy[1]), pick_yaw, float(place_xy[0]), float(place_xy[1]), place_yaw)
