"""Random data policies: random pick-and-place actions and low-level babbling.

Both give T + 1 frames and T low-level actions per example, so a model trains on either with the
same code (the simulated counterparts of a pick-and-place dataset and a babbling dataset).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hl_tasks import geometry as G
from hl_tasks.actions import HighLevelAction
from hl_tasks.decomposer import GRIPPER_CLOSED, GRIPPER_OPEN
from hl_tasks.objects import BOWL_KINDS, OBJECT_SPECS
from hl_tasks.oracles import grasp_of
from hl_tasks.tasks.base import quat_yaw


@dataclass(frozen=True)
class RandomPickPlaceConfig:
    pick_object_prob: float = 0.8
    """probability that the pick is on a random object (else a random workspace point)"""
    pick_jitter: float = 0.01
    """std (m) of the noise added to an object's grasp point"""
    yaw_jitter: float = 0.25
    """std (rad) of the noise added to an object's grasp yaw"""
    place_margin: float = 0.04
    """places are drawn this far (m) inside the workspace border"""
    place_in_bowl_prob: float = 0.0
    """probability that an episode whose scene holds a bowl and another object picks one of the other
    objects and places it in the bowl (the bowl's centre plus ``place_in_bowl_jitter``); uniform
    placements put an object in a bowl about once in a hundred episodes, too rarely to learn from"""
    place_in_bowl_jitter: float = 0.015
    """std (m) of the noise added to the bowl's centre for a place in the bowl"""


def random_pick_place(env, rng: np.random.RandomState, cfg: RandomPickPlaceConfig = RandomPickPlaceConfig()) -> HighLevelAction:
    u = env.unwrapped
    lo, hi = G.WORKSPACE_LOW_BASE, G.WORKSPACE_HIGH_BASE
    kinds = u.active_kinds()
    bowls = [k for k in kinds if k in BOWL_KINDS]
    others = [k for k in kinds if k not in BOWL_KINDS]
    kind = into = None  # the object picked (None: a random point) and the bowl it is put in (None: a random place)
    if cfg.place_in_bowl_prob > 0 and bowls and others and rng.rand() < cfg.place_in_bowl_prob:
        kind, into = others[int(rng.randint(len(others)))], bowls[int(rng.randint(len(bowls)))]
    elif kinds and rng.rand() < cfg.pick_object_prob:
        kind = kinds[int(rng.randint(len(kinds)))]
    if kind is not None:
        if kind in BOWL_KINDS:  # grasp the wall at a random point, across it
            xy_w = u.objects[kind].pose.p[0, :2].cpu().numpy()
            bowl_yaw = float(quat_yaw(u.objects[kind].pose.q)[0])
            phi = rng.uniform(-np.pi, np.pi)
            hx, hy = OBJECT_SPECS[kind].footprint_half
            t = OBJECT_SPECS[kind].grasp_width / 2
            if kind == "round_bowl":
                off = (hx - t) * np.array([np.cos(phi), np.sin(phi)])
                yaw = phi + np.pi / 2 + bowl_yaw
            else:
                side = int(rng.randint(4))
                s = rng.uniform(-0.6, 0.6)
                off = [(hx - t, s * hy), (-hx + t, s * hy), (s * hx, hy - t), (s * hx, -hy + t)][side]
                yaw = bowl_yaw + (np.pi / 2 if side < 2 else 0.0)
            c, s_ = np.cos(bowl_yaw), np.sin(bowl_yaw)
            off = np.array([[c, -s_], [s_, c]]) @ np.asarray(off) if kind != "round_bowl" else off
            pick_xy = G.world_to_base(np.r_[xy_w + off, 0.0])[:2]
        else:
            pick_xy, yaw = grasp_of(u, kind)
        pick_xy = np.clip(pick_xy + rng.normal(0, cfg.pick_jitter, 2), lo, hi)
        pick_yaw = float(yaw + rng.normal(0, cfg.yaw_jitter))
    else:
        pick_xy = rng.uniform(lo, hi)
        pick_yaw = rng.uniform(-np.pi / 2, np.pi / 2)
    if into is not None:
        centre = G.world_to_base(np.r_[u.objects[into].pose.p[0, :2].cpu().numpy(), 0.0])[:2]
        place_xy = np.clip(centre + rng.normal(0, cfg.place_in_bowl_jitter, 2), lo, hi)
    else:
        place_xy = rng.uniform(lo + cfg.place_margin, hi - cfg.place_margin)
    place_yaw = pick_yaw + rng.uniform(-np.pi / 2, np.pi / 2)
    return HighLevelAction(
        float(pick_xy[0]), float(pick_xy[1]), float(pick_yaw), float(place_xy[0]), float(place_xy[1]), float(place_yaw)
    )


@dataclass(frozen=True)
class BabblingConfig:
    T: int = 20
    max_step_xy: float = 0.05
    """largest displacement (m) per step in x and y"""
    max_step_z: float = 0.04
    max_step_yaw: float = 0.3
    toggle_prob: float = 0.1
    """probability that a step toggles the gripper"""
    z_range: tuple[float, float] = (0.03, 0.22)
    """TCP height range (m above the table)"""
    margin: float = 0.03

    def step_limits(self) -> np.ndarray:
        """The largest displacement per step: dx, dy, dz, dyaw."""
        return np.array([self.max_step_xy, self.max_step_xy, self.max_step_z, self.max_step_yaw])

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The (x, y, z, yaw) box, base frame, that babbling and the low-level wrapper keep the TCP in."""
        low = np.r_[G.WORKSPACE_LOW_BASE + self.margin, self.z_range[0] + G.TABLE_Z - G.ROBOT_BASE_XYZ[2], -np.pi / 2]
        high = np.r_[G.WORKSPACE_HIGH_BASE - self.margin, self.z_range[1] + G.TABLE_Z - G.ROBOT_BASE_XYZ[2], np.pi / 2]
        return low, high


def babbling_keyframes(rng: np.random.RandomState, cfg: BabblingConfig = BabblingConfig()) -> np.ndarray:
    """(T + 1, 5) keyframes of random end-effector displacements from a random start above the workspace."""
    low, high = cfg.box()
    lo, hi = low[:3], high[:3]
    k = np.empty((cfg.T + 1, 5))
    k[0, :3] = rng.uniform(lo, hi)
    k[0, 3] = rng.uniform(-np.pi / 2, np.pi / 2)
    k[0, 4] = GRIPPER_OPEN
    step = cfg.step_limits()
    for t in range(1, cfg.T + 1):
        d = rng.uniform(-step, step)
        k[t, :3] = np.clip(k[t - 1, :3] + d[:3], lo, hi)
        k[t, 3] = np.clip(k[t - 1, 3] + d[3], -np.pi / 2, np.pi / 2)
        g = k[t - 1, 4]
        k[t, 4] = (GRIPPER_CLOSED if g == GRIPPER_OPEN else GRIPPER_OPEN) if rng.rand() < cfg.toggle_prob else g
    return k
