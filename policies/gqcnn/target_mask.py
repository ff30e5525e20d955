"""The target's mask from the current and the goal depth image alone (no simulator state): the Dex-Net policy's
segmentation-mask interface, built the way a goal-image task can build it.

A pixel is the target's where the current surface stands above the goal image's surface by more than ``rise``:
something is there now that the goal has moved away (``hl_tasks.geometry.height_changes``, the rule the
visual planner's pick proposal uses). The goal location itself (the object is there in the goal,
not now) and everything that stays put (the bowl, the distractors, the table) are not in the mask. The mask is
taken from the scene camera and carried to the grasp camera (same pose, another resolution) by scaling the pixel
coordinates; it is dilated by ``dilate`` grasp-image pixels so that grasps centred on the object's rim count.
"""

from __future__ import annotations

import numpy as np

from hl_tasks import geometry as G


def target_mask(
    depth_now_m: np.ndarray,
    goal_depth_m: np.ndarray,
    scene_cam: G.CameraGeometry,
    grasp_cam: G.CameraGeometry,
    rise: float = 0.01,
    dilate: int = 2,
) -> np.ndarray:
    """(grasp_cam.height, grasp_cam.width) bool: the pixels of whatever the goal moves away (see the module)."""
    now, goal = np.asarray(depth_now_m, np.float64), np.asarray(goal_depth_m, np.float64)
    if now.shape != goal.shape:
        raise ValueError(f"current and goal depth images differ in shape: {now.shape} and {goal.shape}")
    if not np.allclose(scene_cam.extrinsic, grasp_cam.extrinsic, atol=1e-6):
        raise ValueError("the target mask needs the grasp camera at the scene camera's pose (only the resolution may differ)")
    small = G.height_changes(scene_cam, now, goal, rise)[0] & (now > 0) & (goal > 0)
    h, w = grasp_cam.height, grasp_cam.width
    # the scene pixel under each grasp pixel's centre (pinhole cameras at one pose: the pixel grid scales)
    sx, sy = scene_cam.K[0, 0] / grasp_cam.K[0, 0], scene_cam.K[1, 1] / grasp_cam.K[1, 1]
    us = ((np.arange(w) + 0.5 - grasp_cam.K[0, 2]) * sx + scene_cam.K[0, 2]).astype(int).clip(0, now.shape[1] - 1)
    vs = ((np.arange(h) + 0.5 - grasp_cam.K[1, 2]) * sy + scene_cam.K[1, 2]).astype(int).clip(0, now.shape[0] - 1)
    mask = small[vs[:, None], us[None, :]]
    for _ in range(max(0, dilate)):
        m = mask.copy()
        m[1:] |= mask[:-1]
        m[:-1] |= mask[1:]
        m[:, 1:] |= mask[:, :-1]
        m[:, :-1] |= mask[:, 1:]
        mask = m
    return mask


def in_mask(mask: np.ndarray, grasps: np.ndarray) -> np.ndarray:
    """(N,) bool: whether each grasp's centre ``(u, v)`` lies on the mask."""
    g = np.asarray(grasps, np.float64).reshape(-1, 4)
    u = np.floor(g[:, 0]).astype(int).clip(0, mask.shape[1] - 1)
    v = np.floor(g[:, 1]).astype(int).clip(0, mask.shape[0] - 1)
    return mask[v, u]
