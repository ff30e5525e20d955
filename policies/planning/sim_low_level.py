"""The simulator as the model of low-level visual MPC (``perfect_mpc``): the planner's own ceiling.

Each candidate runs from the saved state with the same motion planner and controller the low-level
wrapper executes with, then the retreat the goal image assumes: the gripper opens, the scene settles and
the arm goes to its rest pose, out of the scene camera's view. The scene camera then renders the frame
that is scored against the goal, and the state is restored. Scoring the frame after the retreat is what
keeps the arm out of the cost: the goal image has no arm, and without the retreat the cheapest frame is
the one with the arm tucked away, whatever the object did (docs/notebook/planning.md).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import torch

from hl_tasks import geometry as G
from hl_tasks.low_level_sequences import merge_runs, targets
from hl_tasks.motion import GRIPPER_CLOSED_CMD, GRIPPER_OPEN_CMD, MotionError
from policies.planning.predictors import to_tensor


class SimulatorLowLevelModel:
    """``last_frames(state, actions)``: the scene camera's frame after each candidate and the retreat."""

    def __init__(self, env, settle_steps: int = 6):
        from hl_tasks.executor import KeyframeExecutor
        from hl_tasks.wrappers import default_executor_config

        self.env = env
        self.executor = KeyframeExecutor(env, replace(default_executor_config(env), render=False))
        self.settle_steps = settle_steps
        self.executor.motion._step = self._control_step
        self.rollouts = 0
        self.seconds = 0.0

    def _control_step(self, arm_qpos: np.ndarray) -> None:
        """One control step of the same controller as ``env.step``, without its reward, observation and
        info (a third of the time of a candidate's move): the physics is the same."""
        m = self.executor.motion
        a = torch.as_tensor(np.hstack([arm_qpos, m.gripper_cmd]), dtype=torch.float32)[None]
        self.env.unwrapped._step_action(a)
        m.steps += 1

    def _run(self, keyframes: np.ndarray) -> None:
        m = self.executor.motion
        for prev, k in zip(keyframes[:-1], keyframes[1:]):
            if (k[4] >= 0.5) != (prev[4] >= 0.5):
                m.set_gripper(k[4] >= 0.5)
            if np.any(np.abs(k[:4] - prev[:4]) > 1e-9):
                m.move_to_pose(G.tcp_down_matrix(G.base_to_world(k[:3]), k[3]), collision_aware=False)

    def retreat_frame(self) -> np.ndarray:
        """Open the gripper, let the scene settle, put the arm at rest and render (the state is changed)."""
        m = self.executor.motion
        m.set_gripper(False)
        q = m.qpos()[:7]
        for _ in range(self.settle_steps):
            m._step(q)
        robot = m.robot
        robot.set_qpos(torch.as_tensor(G.REST_QPOS, dtype=torch.float32)[None])
        robot.set_qvel(torch.zeros(1, len(G.REST_QPOS)))
        return self.env.unwrapped.render_scene_camera(depth=False)["rgb"][0].cpu().numpy()

    def last_frames(self, state: np.ndarray, actions: np.ndarray) -> torch.Tensor:
        """``actions`` (N, horizon, 5) low-level actions from the commanded ``state`` -> (N, 3, H, W) in [0, 1]."""
        t0 = time.perf_counter()
        u = self.env.unwrapped
        saved = u.get_state_dict()
        m = self.executor.motion
        m.sync_base_pose()
        outs = []
        for a in actions:
            m.gripper_cmd = GRIPPER_CLOSED_CMD if state[4] >= 0.5 else GRIPPER_OPEN_CMD
            try:
                self._run(merge_runs(targets(state, a)))
            except MotionError:  # the rest of the candidate is unreachable: score where it stopped
                pass
            outs.append(to_tensor(self.retreat_frame()))
            u.set_state_dict(saved)
        self.rollouts += len(actions)
        self.seconds += time.perf_counter() - t0
        return torch.stack(outs)


__all__ = ["SimulatorLowLevelModel"]
