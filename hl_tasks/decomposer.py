"""The high-level action decomposer: ``a_high -> (s0, a_low[0..T-1])`` (pure numpy).

A pick-and-place runs through the motion primitives of the method: move above the pick, descend
to the pick height, close the gripper, lift, move above the place, descend, open the gripper and
retreat (straight up, then to the rest pose, out of the camera's view). Each primitive spans one or more low-level
steps; keyframe ``t`` (``t = 0..T``) is the gripper state after ``t`` steps.

* ``s0 = (x, y, z, theta, gripper)``: the starting gripper state (base frame; gripper 0 = open, 1 = closed).
* ``a_low[t] = (dx, dy, dz, dtheta, gripper)``: displacement from keyframe ``t`` to ``t + 1`` and the
  gripper command held during it.

Stages, for per-stage metrics: 0 approach the pick (move above, descend), 1 grasp (close, lift),
2 move to the place (move above, descend), 3 release (open, retreat).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hl_tasks import geometry as G

STAGES = ("approach", "grasp", "move", "release")
PRIMITIVES = ("above_pick", "descend_pick", "close", "lift", "above_place", "descend_place", "open", "retreat")
PRIMITIVE_STAGE = (0, 0, 1, 1, 2, 2, 3, 3)
MOTION_WEIGHTS = {"above_pick": 4, "descend_pick": 2, "lift": 2, "above_place": 4, "descend_place": 2, "retreat": 4}
MIN_T = len(PRIMITIVES)

GRIPPER_OPEN, GRIPPER_CLOSED = 0.0, 1.0
DEFAULT_S0 = np.array([*G.REST_TCP_BASE, 0.0, GRIPPER_OPEN])


@dataclass(frozen=True)
class DecomposerConfig:
    T: int = 20
    """number of low-level steps (the sequence has T + 1 frames)"""
    travel_z: float = G.TRAVEL_Z - G.ROBOT_BASE_XYZ[2]
    """TCP height (base frame) above the pick and the place, and while carrying"""


@dataclass(frozen=True)
class Decomposition:
    s0: np.ndarray  # (5,)
    a_low: np.ndarray  # (T, 5)
    step_stage: np.ndarray  # (T,) stage of each low-level step
    step_primitive: np.ndarray  # (T,) index into PRIMITIVES
    frame_stage: np.ndarray  # (T + 1,) stage of each frame; frame 0 belongs to the approach

    @property
    def T(self) -> int:
        return len(self.a_low)

    def keyframes(self) -> np.ndarray:
        return keyframes_from_actions(self.s0, self.a_low)


def steps_per_primitive(T: int) -> list[int]:
    """How many low-level steps each primitive gets: one for close and open, the rest by weight."""
    if T < MIN_T:
        raise ValueError(f"T must be at least {MIN_T} (one step per primitive), got {T}")
    motions = [p for p in PRIMITIVES if p in MOTION_WEIGHTS]
    w = np.array([MOTION_WEIGHTS[p] for p in motions], dtype=np.float64)
    m = T - 2
    share = 1 + (m - len(motions)) * w / w.sum()  # every motion gets at least one step
    n = np.floor(share).astype(int)
    for i in np.argsort(-(share - n), kind="stable")[: m - n.sum()]:
        n[i] += 1
    counts = dict(zip(motions, n.tolist()))
    return [counts.get(p, 1) for p in PRIMITIVES]


def keyframes_from_actions(s0, a_low) -> np.ndarray:
    """(T + 1, 5) keyframe gripper states from ``s0`` and the low-level actions."""
    s0 = np.asarray(s0, dtype=np.float64)
    a = np.asarray(a_low, dtype=np.float64)
    k = np.empty((len(a) + 1, 5))
    k[0] = s0
    k[1:, :4] = s0[:4] + np.cumsum(a[:, :4], axis=0)
    k[1:, 4] = a[:, 4]
    return k


def actions_from_keyframes(keyframes) -> tuple[np.ndarray, np.ndarray]:
    k = np.asarray(keyframes, dtype=np.float64)
    a = np.empty((len(k) - 1, 5))
    a[:, :4] = np.diff(k[:, :4], axis=0)
    a[:, 4] = k[1:, 4]
    return k[0].copy(), a


def decompose(
    pick_xyz_theta,
    place_xyz_theta,
    s0=DEFAULT_S0,
    cfg: DecomposerConfig = DecomposerConfig(),
) -> Decomposition:
    """Decompose a pick-and-place with resolved heights (base frame) into ``(s0, a_low)``.

    ``pick_xyz_theta`` and ``place_xyz_theta`` are ``(x, y, z, theta)``; the yaws follow the modulo-pi
    convention of ``hl_tasks.actions``: the pick yaw is wrapped to [-pi/2, pi/2) and the place yaw
    becomes pick yaw + wrap_half_pi(place - pick).
    """
    s0 = np.asarray(s0, dtype=np.float64)
    px, py, pz, pth = map(float, pick_xyz_theta)
    qx, qy, qz, qth = map(float, place_xyz_theta)
    pth_w = float(G.wrap_half_pi(pth))
    qth_w = pth_w + float(G.wrap_half_pi(qth - pth))
    tz = max(cfg.travel_z, pz, qz)
    O, C = GRIPPER_OPEN, GRIPPER_CLOSED
    # the target state at the end of every primitive
    targets = [
        (px, py, tz, pth_w, O),
        (px, py, pz, pth_w, O),
        (px, py, pz, pth_w, C),
        (px, py, tz, pth_w, C),
        (qx, qy, tz, qth_w, C),
        (qx, qy, qz, qth_w, C),
        (qx, qy, qz, qth_w, O),
        (*s0[:4], O),
    ]
    counts = steps_per_primitive(cfg.T)
    keys = [s0.copy()]
    prim_of_step = []
    for p_idx, (tgt, n) in enumerate(zip(targets, counts)):
        tgt = np.asarray(tgt, dtype=np.float64)
        if PRIMITIVES[p_idx] == "retreat" and n >= 2:
            # first straight up, clear of the released object, then back to the rest pose
            up = keys[-1].copy()
            up[2] = tz
            up[4] = O
            keys.append(up)
            prim_of_step.append(p_idx)
            n -= 1
        start = keys[-1]
        for i in range(1, n + 1):
            k = start.copy()
            k[:4] = tgt[:4] if i == n else start[:4] + (tgt[:4] - start[:4]) * (i / n)
            k[4] = tgt[4]
            keys.append(k)
            prim_of_step.append(p_idx)
    keys_arr = np.stack(keys)
    s0_out, a_low = actions_from_keyframes(keys_arr)
    step_primitive = np.asarray(prim_of_step, dtype=np.int64)
    step_stage = np.asarray([PRIMITIVE_STAGE[i] for i in prim_of_step], dtype=np.int64)
    frame_stage = np.concatenate([[0], step_stage])
    return Decomposition(s0_out, a_low, step_stage, step_primitive, frame_stage)
