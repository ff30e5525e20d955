"""The reactive scripted expert of HLCubeToGoal-v1: an action from the current state alone.

It reads only the study's 25-number state (``HLCubeToGoalEnv.study_state``), so it can label any state a
learner visits (DART noise, DAgger): above the cube with the gripper open, down to it, close, then carry
the cube to the goal and hold it there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hl_tasks.tasks.cube_to_goal import CUBE_HALF

STEP = 0.1
"""m of a normalised ``pd_ee_delta_pos`` translation of 1"""


@dataclass(frozen=True)
class CubeExpertConfig:
    step: float = STEP
    """m of the hand's move for a normalised translation of 1 (panda-gym: 0.05)"""
    gain: float = 1.0
    """fraction of the remaining distance asked for in one step (before the [-1, 1] clip)"""
    hover: float = 0.06
    """m above the cube's centre to come from when the hand is not yet over it"""
    align_xy: float = 0.012
    """m: the hand is over the cube within this, and may descend"""
    grasp_z: float = 0.008
    """m: the TCP is this close to the cube's centre height, and may close"""
    held_width: tuple[float, float] = (0.03, 0.046)
    """the fingers' opening (m) that means they are closed on the 4 cm cube"""
    held_distance: float = 0.02
    """m between the TCP and the cube's centre when the cube is in the hand"""


def cube_expert_action(state: np.ndarray, cfg: CubeExpertConfig = CubeExpertConfig()) -> np.ndarray:
    """(4,) normalised action (dx, dy, dz, gripper: 1 open, -1 closed) for a (25,) study state."""
    s = np.asarray(state, np.float64).reshape(-1)
    tcp, width, cube, goal = s[0:3], s[6], s[7:10], s[22:25]
    to_cube = cube - tcp
    held = cfg.held_width[0] <= width <= cfg.held_width[1] and np.linalg.norm(to_cube) <= cfg.held_distance
    if held:
        target, grip = goal + (tcp - cube), -1.0  # carry: the cube's centre onto the goal's
    else:
        if np.linalg.norm(to_cube[:2]) > cfg.align_xy:  # not over the cube yet: come from above
            target, grip = np.r_[cube[:2], cube[2] + cfg.hover], 1.0
        else:  # over it: down to it, and close once there
            target, grip = cube.copy(), (-1.0 if abs(to_cube[2]) <= cfg.grasp_z else 1.0)
    target[2] = max(target[2], CUBE_HALF * 0.5)
    move = np.clip(cfg.gain * (target - tcp) / cfg.step, -1.0, 1.0)
    return np.r_[move, grip].astype(np.float32)
