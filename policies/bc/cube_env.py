"""The behaviour-cloning study's own setting, ``HLCubeToGoal-v1``: its env for the harness and its inputs.

The study's models see the 25-number state (``HLCubeToGoalEnv.study_state``) or the 96x96 RGB frame of the
oblique camera, and act with ``pd_ee_delta_pos`` (4 numbers) at 10 Hz for 50 steps. Demos come from
``python -m hl_tasks.collect_demos --env HLCubeToGoal-v1`` (the task's reactive expert), in the same control
episode files as the relocation setting's converted demos (``demos.control_episode``).
"""

from __future__ import annotations

import numpy as np
import torch

from hl_tasks.panda_gym_setting import PANDA_GYM_ENV_ID

CUBE_ENV_ID = "HLCubeToGoal-v1"
CUBE_ENV_IDS = (CUBE_ENV_ID, PANDA_GYM_ENV_ID)
"""the tasks of the 'cube' setting: this pack's, and panda-gym's own as a cross-check (``hl_tasks.panda_gym_setting``)"""
SETTINGS = ("relocate", "cube")
"""``relocate``: HLRelocate-v1 etc. with converted motion-planned demos (``policies.bc.env``); ``cube``: this one"""


CUBE_PROPRIO_INDEX = list(range(7))
"""the robot's own part of the study's 25-number state: the TCP's position and velocity and the fingers' opening"""


def proprio_index(setting: str) -> list[int]:
    """Where the robot's own state sits in a setting's state vector (what an image model with ``proprio`` is given)."""
    from policies.bc.env import PROPRIO_INDEX

    return CUBE_PROPRIO_INDEX if setting == "cube" else PROPRIO_INDEX


def setting_of(env_id: str) -> str:
    """The BC setting an env id belongs to (panda-gym's ``PandaPickAndPlace-v3``, the cross-check, is 'cube')."""
    return "cube" if env_id in CUBE_ENV_IDS else "relocate"


def cube_control_wrapper(env_id: str, max_steps: int | None = None, images: bool = True):
    """The harness's env of a 'cube' setting task: ``CubeControlWrapper`` or ``PandaGymControlWrapper``."""
    if env_id == PANDA_GYM_ENV_ID:
        return PandaGymControlWrapper(max_steps, images)
    return CubeControlWrapper(max_steps, images)


def cube_image_input(rgb) -> torch.Tensor:
    """(..., H, W, 3) uint8 -> (..., 3, H, W) float32 in [0, 1]: the study's image input (RGB, no depth)."""
    from policies.bc.data import rgb_tensor

    return rgb_tensor(rgb)


class CubeControlWrapper:
    """``HLCubeToGoal-v1`` for the evaluation harness, with ``policies.bc.env.ControlWrapper``'s interface:
    ``reset(seed)`` / ``step(action)`` give ``obs = dict(state=(25,) float32, target_kind='cube', rgb=(96, 96, 3)
    uint8, depth=(96, 96) int16 mm)`` (images only with ``images``); ``step`` also the task's ``success`` and
    ``at_goal``; an episode runs ``max_steps`` steps whatever happens (the score counts the steps at the goal)."""

    picks = False

    def __init__(self, max_steps: int | None = None, images: bool = True):
        import gymnasium as gym

        import hl_tasks  # noqa: F401
        from hl_tasks.control_collection import control_env_kwargs
        from hl_tasks.tasks.cube_to_goal import EPISODE_STEPS

        self.env = gym.make(CUBE_ENV_ID, **control_env_kwargs())
        self.u = self.env.unwrapped
        self.max_steps, self.images = max_steps or EPISODE_STEPS, images
        self.t = 0

    def _obs(self) -> dict:
        out = dict(state=self.u.study_state()[0].cpu().numpy().astype(np.float32), target_kind="cube")
        if self.images:
            f = self.u.render_scene_camera()
            out["rgb"] = f["rgb"][0].cpu().numpy()
            out["depth"] = f["depth"][0, ..., 0].cpu().numpy().astype(np.int16)
        return out

    def reset(self, seed: int) -> dict:
        self.env.reset(seed=seed)
        self.t = 0
        return self._obs()

    def step(self, action) -> tuple[dict, dict, bool]:
        a = np.clip(np.asarray(action, np.float32).reshape(4), -1.0, 1.0)
        _, _, _, _, info = self.env.step(a)
        self.t += 1
        info = dict(success=bool(info["success"][0]), at_goal=bool(info["is_obj_at_goal"][0]))
        return self._obs(), info, self.t >= self.max_steps

    def frame(self) -> np.ndarray:
        return self.u.render_scene_camera()["rgb"][0].cpu().numpy()

    def close(self) -> None:
        self.env.close()


class PandaGymControlWrapper:
    """panda-gym's ``PandaPickAndPlace-v3`` with ``CubeControlWrapper``'s interface (``obs`` without depth: its camera
    gives none); ``success`` and ``at_goal`` are both panda-gym's ``is_success`` at the step."""

    picks = False

    def __init__(self, max_steps: int | None = None, images: bool = True):
        from hl_tasks.panda_gym_setting import EPISODE_STEPS, make_panda_gym

        self.env = make_panda_gym()
        self.max_steps, self.images = max_steps or EPISODE_STEPS, images
        self.t = 0
        self._o = None

    def _obs(self) -> dict:
        from hl_tasks.panda_gym_setting import panda_gym_state

        out = dict(state=panda_gym_state(self._o), target_kind="cube")
        if self.images:
            out["rgb"] = self.env.render()
        return out

    def reset(self, seed: int) -> dict:
        self._o, _ = self.env.reset(seed=seed)
        self.t = 0
        return self._obs()

    def step(self, action) -> tuple[dict, dict, bool]:
        a = np.clip(np.asarray(action, np.float32).reshape(4), -1.0, 1.0)
        self._o, _, _, _, info = self.env.step(a)
        self.t += 1
        ok = bool(info["is_success"])
        return self._obs(), dict(success=ok, at_goal=ok), self.t >= self.max_steps

    def frame(self) -> np.ndarray:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
