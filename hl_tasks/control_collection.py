"""Collect one closed-loop control episode of a control task with its reactive expert.

At every step the study's state vector and the scene camera's frame are recorded before the expert acts
(``demos.control_episode``: what behaviour cloning trains on), with the env state, the task's per-step
success and the expert's action; the episode runs its full length whatever happens, as the study's do.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from demos.control_episode import ControlEpisode
from hl_tasks.sim_state import StateLog


def control_env_kwargs() -> dict:
    """``gym.make`` kwargs of a control task as collected (also stored in every episode file)."""
    return dict(obs_mode="none", reward_mode="sparse", sim_backend="physx_cpu", render_goal_at_reset=False)


class ControlCollector:
    """One env of a control task (``HLCubeToGoal-v1``); ``collect(index, seed)`` returns a ``ControlEpisode``."""

    def __init__(self, env_id: str = "HLCubeToGoal-v1", images: bool = True):
        import hl_tasks
        from hl_tasks.collection import freeze_startup_heap

        if env_id not in hl_tasks.CONTROL_TASK_IDS:
            raise ValueError(f"no reactive expert for {env_id!r}; the control tasks are {hl_tasks.CONTROL_TASK_IDS}")
        freeze_startup_heap()
        self.env_id, self.images = env_id, images
        self.env = gym.make(env_id, **control_env_kwargs())
        self.u = self.env.unwrapped
        from mani_skill.utils.registration import REGISTERED_ENVS

        self.steps = int(REGISTERED_ENVS[env_id].max_episode_steps)

    def close(self) -> None:
        self.env.close()

    def collect(self, index: int, seed: int) -> ControlEpisode:
        from hl_tasks.cube_expert import cube_expert_action
        from hl_tasks.tasks.cube_to_goal import CONTROL_FREQ

        t0 = time.perf_counter()
        self.env.reset(seed=seed)
        states = StateLog(self.env)
        states.append()
        obs, rgb, depth, actions, at_goal, success = [], [], [], [], [], []

        def observe():
            """The state now; the frame of now starts rendering and is fetched by ``fetch`` after the next
            step (the expert acts from the state, so the CPU renderer works while the physics steps)."""
            obs.append(self.u.study_state()[0].cpu().numpy().astype(np.float32))
            if self.images:
                self.u.begin_scene_capture()

        def fetch():
            if self.images:
                out = self.u.finish_scene_capture()
                rgb.append(out["rgb"][0].cpu().numpy())
                depth.append(out["depth"][0, ..., 0].cpu().numpy().astype(np.int16))

        observe()
        for _ in range(self.steps):
            a = cube_expert_action(obs[-1])
            _, _, _, _, info = self.env.step(a)
            fetch()
            states.append()
            actions.append(a)
            at_goal.append(bool(info["is_obj_at_goal"][0]))
            success.append(bool(info["success"][0]))
            observe()
        fetch()
        acts = np.stack(actions)
        return ControlEpisode(
            index=index,
            seed=seed,
            env_id=self.env_id,
            success=bool(any(success)),
            success_at_end=bool(success[-1]),
            actions=acts,
            expert_actions=acts.copy(),
            obs=np.stack(obs),
            rgb=np.stack(rgb) if self.images else None,
            depth=np.stack(depth) if self.images else None,
            at_goal=np.asarray(at_goal),
            step_success=np.asarray(success),
            env_states=states.freeze(),
            seconds=time.perf_counter() - t0,
            source="expert",
            target_kind="cube",
            control_mode=self.u.control_mode,
            control_freq=CONTROL_FREQ,
            env_kwargs=control_env_kwargs(),
            labeler="cube_expert",
        )
