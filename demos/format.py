"""The hl-tasks dataset format (documented in docs/dataset.md).

A dataset is a folder::

    DIR/
      episodes/ep_000000.h5 ...   one file per episode, written atomically (the source of truth)
      trajectory.h5, trajectory.json   ManiSkill trajectory format of all episodes (made by merge)
      manifest.json               what was collected, with which arguments, and how it went

An episode file has a ManiSkill trajectory group ``traj`` and the high-level annotations ``hl``.
"""

from __future__ import annotations

import re

FORMAT_NAME = "hl-tasks-episode"
FORMAT_VERSION = 1
EPISODES_DIR = "episodes"
TRAJECTORY_H5 = "trajectory.h5"
TRAJECTORY_JSON = "trajectory.json"
MANIFEST_JSON = "manifest.json"
SOURCES = ("oracle", "random", "babbling", "foresight", "teleop")
BABBLING_SOURCES = ("babbling", "foresight")
"""sources of low-level babbling, not of a pick-and-place (no high-level action, no stages)"""
ARM_DOF = 7
ACTION_DIM = ARM_DOF + 1  # pd_joint_pos: 7 joint targets + gripper

EPISODE_RE = re.compile(r"^ep_(\d{6})\.h5$")

# (dataset path inside the episode file, dtype, shape with T = low-level steps, K = frames, H, W)
HL_FIELDS = {
    "hl/action_base": ("float64", (6,)),
    "hl/action_world": ("float64", (6,)),
    "hl/action_pixels": ("float64", (2, 2)),
    "hl/heights": ("float64", (2,)),
    "hl/s0": ("float64", (5,)),
    "hl/a_low": ("float64", ("T", 5)),
    "hl/keyframes": ("float64", ("T+1", 5)),
    "hl/step_stage": ("int8", ("T",)),
    "hl/step_primitive": ("int8", ("T",)),
    "hl/frame_stage": ("int8", ("T+1",)),
    "hl/rgb": ("uint8", ("K", "H", "W", 3)),
    "hl/depth": ("int16", ("K", "H", "W")),
    "hl/keyframe_env_step": ("int32", ("K",)),
    "hl/goal_rgb": ("uint8", ("H", "W", 3)),
    "hl/goal_depth": ("int16", ("H", "W")),
}

REQUIRED_ATTRS = (
    "format",
    "format_version",
    "env_id",
    "episode_index",
    "seed",
    "source",
    "success",
    "status",
    "completed",
    "T",
    "image_size",
    "meta_json",
)


def episode_filename(index: int) -> str:
    if not 0 <= index < 1_000_000:
        raise ValueError(f"episode index {index} outside [0, 999999]")
    return f"ep_{index:06d}.h5"
