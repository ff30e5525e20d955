"""What an image model of the relocation setting reads from its image, and what is computed from that.

Two read-outs (``BCConfig.readout``):

- ``relative`` (the earlier form): the scene part of the policy state, ``policies.bc.env.AUX_INDEX``, asked of the
  image whole, hand-relative parts included: the TCP-to-object vector and the object's yaw relative to the hand's,
  a product of two angles that a linear read-out of one image forms badly (and the hand is out of view in the
  episode's first frame).
- ``absolute``: only what the image shows by itself (``ABSOLUTE_NAMES``): the goal's position, the object's
  position, the object's absolute yaw as the double angle (sin 2θ, cos 2θ: a parallel gripper's half-turn symmetry,
  no wrap-around) and its kind. A football's yaw is no property of what the camera sees, so its yaw terms carry no
  loss. With ``BCConfig.bottleneck``, the hand-relative features are then computed from this read-out and the
  robot's own state (``scene_features``), the same numbers ``policies.bc.env.policy_state`` gives the state models.
"""

from __future__ import annotations

import torch

from hl_tasks.objects import TARGET_KINDS
from policies.bc import env as E

READOUTS = ("relative", "absolute")
ABSOLUTE_NAMES = ("goal_x", "goal_y", "object_x", "object_y", "object_z", "sin_2yaw", "cos_2yaw") + tuple(
    f"kind_{k}" for k in TARGET_KINDS
)
ABSOLUTE_DIM = len(ABSOLUTE_NAMES)
POSITION_INDEX = [
    E.GOAL_SLICE.start,
    E.GOAL_SLICE.start + 1,
    E.OBJ_XY_SLICE.start,
    E.OBJ_XY_SLICE.start + 1,
    E.OBJ_XY_SLICE.start + 2,
]
"""the policy-state indices of the goal's xy and the object's xyz: the read-out's first five numbers, normalised
with the state's statistics"""
YAW_COLUMNS = slice(5, 7)
KIND_COLUMNS = slice(7, ABSOLUTE_DIM)
NO_YAW_KINDS = ("football",)
"""kinds whose yaw is not read (a sphere looks the same in every yaw)"""
_TCP_POS = slice(9, 12)
_TCP_QUAT = slice(12, 16)
"""the TCP position and quaternion in ``policies.bc.env.proprio``'s vector (after the 9 joint positions)"""


def absolute_targets(state: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``absolute`` read-out's targets (n, ABSOLUTE_DIM) from raw policy states (n, D), and each number's
    weight in the loss (n, ABSOLUTE_DIM): positions normalised by the state's ``mean`` / ``std``, the double
    angle and the kind as they are, the yaw's weight 0 for the kinds in ``NO_YAW_KINDS``."""
    from hl_tasks.tasks.base import quat_yaw

    pos = (state[:, POSITION_INDEX] - mean[POSITION_INDEX]) / std[POSITION_INDEX]
    yaw = quat_yaw(state[:, E.OBJ_QUAT_SLICE])
    kind = state[:, -len(TARGET_KINDS) :]
    target = torch.cat([pos, torch.sin(2 * yaw)[:, None], torch.cos(2 * yaw)[:, None], kind], dim=-1)
    weight = torch.ones_like(target)
    no_yaw = sum(kind[:, TARGET_KINDS.index(k)] for k in NO_YAW_KINDS)
    weight[:, YAW_COLUMNS] = (1.0 - no_yaw)[:, None]
    return target, weight


def absolute_loss(pred: torch.Tensor, state: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """The weighted squared error of an ``absolute`` read-out (n, ABSOLUTE_DIM) against raw policy states."""
    target, weight = absolute_targets(state, mean, std)
    return (weight * (pred - target) ** 2).sum() / weight.sum().clamp_min(1.0)


def decode_absolute(pred: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> dict[str, torch.Tensor]:
    """An ``absolute`` read-out in the scene's units: goal xy (n, 2) and object xyz (n, 3) in metres, the object's
    yaw modulo a half-turn, in (-pi/2, pi/2] (n,), and the kind scores (n, K)."""
    pos = pred[:, :5] * std[POSITION_INDEX] + mean[POSITION_INDEX]
    yaw = 0.5 * torch.atan2(pred[:, 5], pred[:, 6])
    return dict(goal=pos[:, :2], object=pos[:, 2:5], yaw=yaw, kind=pred[:, KIND_COLUMNS])


GOAL_COLUMNS = slice(0, 2)
OBJECT_COLUMNS = slice(2, 7)
"""the read-out's goal xy, and its object xyz with the double angle of its yaw"""


def latched(now: torch.Tensor, first: torch.Tensor, object_moved: bool) -> torch.Tensor:
    """An ``absolute`` read-out (n, ABSOLUTE_DIM) that takes what cannot have changed from the episode's first
    frame's read-out ``first``, where the arm hides and confuses nothing: the goal always (it never moves), and the
    object's position and yaw until ``object_moved`` (the policy has closed the gripper once); the kind and,
    after that, the object from the current read-out ``now``."""
    out = now.clone()
    out[:, GOAL_COLUMNS] = first[:, GOAL_COLUMNS]
    if not object_moved:
        out[:, OBJECT_COLUMNS] = first[:, OBJECT_COLUMNS]
    return out


def scene_features(pred: torch.Tensor, proprio_raw: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """The scene part of the policy state (n, len(AUX_INDEX)), normalised like the state models' input, computed
    from an ``absolute`` read-out (n, ABSOLUTE_DIM) and the robot's own raw state (n, 16; ``policies.bc.env.proprio``):
    the goal, the object's position, the TCP-to-object and object-to-goal vectors and the latter's length, the
    object's yaw relative to the hand's (folded) with its double-angle sine and cosine, and the kind scores."""
    from hl_tasks.tasks.base import quat_yaw

    pos = pred[:, :5] * std[POSITION_INDEX] + mean[POSITION_INDEX]
    goal, obj = pos[:, :2], pos[:, 2:5]
    tcp_to_obj = obj - proprio_raw[:, _TCP_POS]
    d = goal - obj[:, :2]
    s, c = pred[:, 5], pred[:, 6]
    r = torch.sqrt(s * s + c * c).clamp_min(1e-3)
    s, c = s / r, c / r
    hand = 2 * quat_yaw(proprio_raw[:, _TCP_QUAT])
    s2 = s * torch.cos(hand) - c * torch.sin(hand)  # sin(2 (yaw - hand yaw))
    c2 = c * torch.cos(hand) + s * torch.sin(hand)
    dyaw = 0.5 * torch.atan2(s2, c2)
    raw = torch.cat(
        [
            goal,
            obj,
            tcp_to_obj,
            d,
            torch.linalg.norm(d, dim=-1, keepdim=True),
            torch.stack([dyaw, s2, c2], -1),
            pred[:, KIND_COLUMNS],
        ],
        dim=-1,
    )
    idx = E.AUX_INDEX
    return (raw - mean[idx]) / std[idx]


__all__ = [
    "READOUTS",
    "ABSOLUTE_NAMES",
    "ABSOLUTE_DIM",
    "absolute_targets",
    "latched",
    "absolute_loss",
    "decode_absolute",
    "scene_features",
]
