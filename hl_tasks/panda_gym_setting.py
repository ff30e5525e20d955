"""panda-gym's ``PandaPickAndPlace-v3``, the behaviour-cloning study's own simulator, as a cross-check of
``HLCubeToGoal-v1`` (optional: ``pip install 'hl-tasks[pandagym]'``).

The same reactive expert (``hl_tasks.cube_expert``) acts from the same 25-number state, which panda-gym
gives in that order (observation 19, achieved goal 3, desired goal 3). Two things differ from this pack's
task and are set here, not in the expert: panda-gym moves the hand 5 cm per unit of action (ours 10 cm),
and its fingers hold the cube less centred, so the expert accepts a cube up to 3 cm from the TCP as held
and descends within 2 cm of alignment (tuned on seeds 3000-3099, clear of the test and selection seeds).
The frame is panda-gym's own camera (TinyRenderer, its default view) rendered at 96x96, with the cube red
and the goal yellow as the study describes (panda-gym 3 draws both green, the goal translucent, which the
TinyRenderer does not show). ``PandaGymCollector`` writes control episodes (``demos.control_episode``)
like ``hl_tasks.control_collection``; their env states are panda-gym's bodies in ManiSkill's layout, a
record of the state, not replayable in ManiSkill.
"""

from __future__ import annotations

import time

import numpy as np

from hl_tasks.cube_expert import CubeExpertConfig

PANDA_GYM_ENV_ID = "PandaPickAndPlace-v3"
EPISODE_STEPS = 50
"""panda-gym's own time limit, the study's episode length"""
CONTROL_FREQ = 25
"""Hz: panda-gym's 20 physics substeps of 2 ms a control step"""
IMAGE_SIZE = 96
PANDA_GYM_EXPERT = CubeExpertConfig(step=0.05, align_xy=0.02, held_distance=0.03)
"""the reactive expert's settings in panda-gym (see the module's docstring)"""
CUBE_RGBA = (0.85, 0.1, 0.1, 1.0)
GOAL_RGBA = (0.95, 0.85, 0.1, 1.0)
PANDA_JOINTS = (0, 1, 2, 3, 4, 5, 6, 9, 10)
"""the Panda's seven arm joints and two fingers in panda-gym's URDF"""
MISSING = "panda-gym is not installed: pip install 'hl-tasks[pandagym]' (panda-gym 3.0.7, pybullet 3.2.7)"


def make_panda_gym():
    """``PandaPickAndPlace-v3`` (sparse reward) whose ``render()`` gives the 96x96 frame, cube and goal recoloured
    (a frame is rendered only when asked for)."""
    import gymnasium as gym

    try:
        import panda_gym  # noqa: F401  (registers its envs)
    except ImportError as e:
        raise ImportError(MISSING) from e
    env = gym.make(PANDA_GYM_ENV_ID, render_mode="rgb_array", renderer="Tiny", render_width=IMAGE_SIZE, render_height=IMAGE_SIZE)
    sim = env.unwrapped.sim
    for body, rgba in (("object", CUBE_RGBA), ("target", GOAL_RGBA)):
        sim.physics_client.changeVisualShape(sim._bodies_idx[body], -1, rgbaColor=list(rgba))
    return env


def panda_gym_state(obs: dict) -> np.ndarray:
    """panda-gym's observation dict -> the study's (25,) float32 state (``HLCubeToGoalEnv.study_state``'s order)."""
    return np.concatenate([obs["observation"], obs["achieved_goal"], obs["desired_goal"]]).astype(np.float32)


def _wxyz(q_xyzw) -> np.ndarray:
    return np.r_[q_xyzw[3], q_xyzw[:3]]


def sim_state(env) -> dict:
    """panda-gym's bodies in ManiSkill's state layout: actors ``object`` and ``target`` (position, quaternion wxyz,
    linear and angular velocity), articulation ``panda`` (root pose and velocity, then the nine joints' positions
    and velocities)."""
    sim = env.unwrapped.sim

    def body(name):
        return np.r_[
            sim.get_base_position(name),
            _wxyz(sim.get_base_orientation(name)),
            sim.get_base_velocity(name),
            sim.get_base_angular_velocity(name),
        ]

    q = [sim.get_joint_angle("panda", j) for j in PANDA_JOINTS]
    dq = [sim.get_joint_velocity("panda", j) for j in PANDA_JOINTS]
    return dict(
        actors=dict(object=body("object"), target=body("target")),
        articulations=dict(panda=np.r_[body("panda"), q, dq]),
    )


class PandaGymCollector:
    """``collect(index, seed)`` -> one ``ControlEpisode`` of the reactive expert in ``PandaPickAndPlace-v3``: the
    state and (with ``images``) the frame before every action, the full 50 steps whatever happens."""

    def __init__(self, images: bool = True):
        self.images = images
        self.env = make_panda_gym()

    def close(self) -> None:
        self.env.close()

    def collect(self, index: int, seed: int):
        from demos.control_episode import ControlEpisode
        from hl_tasks.cube_expert import cube_expert_action

        t0 = time.perf_counter()
        o, _ = self.env.reset(seed=seed)
        obs, rgb, states, actions, success = [panda_gym_state(o)], [], [sim_state(self.env)], [], []
        if self.images:
            rgb.append(self.env.render())
        for _ in range(EPISODE_STEPS):
            a = cube_expert_action(obs[-1], PANDA_GYM_EXPERT)
            o, _, _, _, info = self.env.step(a)
            actions.append(a)
            success.append(bool(info["is_success"]))
            obs.append(panda_gym_state(o))
            states.append(sim_state(self.env))
            if self.images:
                rgb.append(self.env.render())
        acts = np.stack(actions)
        return ControlEpisode(
            index=index,
            seed=seed,
            env_id=PANDA_GYM_ENV_ID,
            success=any(success),
            success_at_end=success[-1],
            actions=acts,
            expert_actions=acts.copy(),
            obs=np.stack(obs),
            rgb=np.stack(rgb) if self.images else None,
            depth=None,  # panda-gym's camera gives none; the study's input is RGB
            at_goal=np.asarray(success),
            step_success=np.asarray(success),
            env_states=states,
            seconds=time.perf_counter() - t0,
            source="expert",
            target_kind="cube",
            control_mode="ee_delta_pos",
            control_freq=CONTROL_FREQ,
            env_kwargs=dict(render_size=IMAGE_SIZE if self.images else 0),
            labeler="cube_expert",
        )
