"""``HighLevelActionWrapper``: one gym step = one whole motion-planned pick-and-place."""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from hl_tasks import geometry as G
from hl_tasks.actions import ActionError, HeightConfig, HighLevelAction, resolve_heights
from hl_tasks.decomposer import DecomposerConfig, Decomposition, decompose
from hl_tasks.executor import ExecutionResult, ExecutorConfig, KeyframeExecutor


@dataclass
class HighLevelConfig:
    decomposer: DecomposerConfig = field(default_factory=DecomposerConfig)
    heights: HeightConfig = field(default_factory=HeightConfig)
    executor: ExecutorConfig | None = None
    """None: the default, obstacle-aware where the task has obstacles"""
    clip_actions: bool = False
    """clip out-of-workspace actions (reported in info['clipped']) instead of raising ActionError"""
    max_high_level_steps: int = 5
    """episode length in pick-and-places (truncation)"""


def default_executor_config(env) -> ExecutorConfig:
    return ExecutorConfig(obstacle_aware=bool(getattr(env.unwrapped, "has_obstacles", False)))


@dataclass
class PlannedPickPlace:
    action: HighLevelAction
    pick_z: float
    place_z: float
    decomposition: Decomposition


def plan_pick_place(
    action: HighLevelAction,
    depth_mm: np.ndarray | None,
    cam: G.CameraGeometry,
    cfg: HighLevelConfig,
    s0=None,
    heightmap: np.ndarray | None = None,
    pick_z: float | None = None,
) -> PlannedPickPlace:
    """Resolve the heights of an action from a depth image (or its ``heightmap``) and decompose it.

    ``pick_z`` (base-frame TCP height of the grasp, e.g. a grasp planner's gripper depth) replaces the
    pick height read from the image; the place height follows from it as in ``resolve_heights``.
    """
    from hl_tasks.decomposer import DEFAULT_S0

    depth_m = None if heightmap is not None else G.depth_to_meters(depth_mm)
    pz, qz = resolve_heights(action, depth_m, cam, cfg.heights, heightmap=heightmap)
    if pick_z is not None:
        qz, pz = qz + (float(pick_z) - pz), float(pick_z)
    dec = decompose(
        (action.pick_x, action.pick_y, pz, action.pick_theta),
        (action.place_x, action.place_y, qz, action.place_theta),
        s0=DEFAULT_S0 if s0 is None else s0,
        cfg=cfg.decomposer,
    )
    return PlannedPickPlace(action, pz, qz, dec)


class HighLevelActionWrapper(gym.Wrapper):
    """Wrap an hl-tasks env (``control_mode='pd_joint_pos'``, any ``obs_mode``; ``'none'`` is fastest).

    Observations are the scene camera's ``rgb`` (H, W, 3) uint8 and ``depth`` (H, W) float32 metres,
    with the goal images ``goal_rgb`` and ``goal_depth``. ``step(a)`` takes a 6-vector
    ``(pick x, y, theta, place x, y, theta)`` in the robot base frame; the reward is 1 on success;
    ``info`` holds the task's ``evaluate()`` entries plus ``execution`` (an ``ExecutionResult``),
    ``plan`` (heights and decomposition) and ``clipped``.
    """

    def __init__(self, env, cfg: HighLevelConfig | None = None, on_step=None):
        super().__init__(env)
        self.cfg = cfg or HighLevelConfig()
        self.executor = KeyframeExecutor(env, self.cfg.executor or default_executor_config(env), on_step=on_step)
        cam = self.camera()
        img = gym.spaces.Box(0, 255, (cam.height, cam.width, 3), np.uint8)
        dep = gym.spaces.Box(0.0, np.inf, (cam.height, cam.width), np.float32)
        self.observation_space = gym.spaces.Dict(dict(rgb=img, depth=dep, goal_rgb=img, goal_depth=dep))
        lo, hi = G.WORKSPACE_LOW_BASE, G.WORKSPACE_HIGH_BASE
        self.action_space = gym.spaces.Box(
            np.array([lo[0], lo[1], -np.pi, lo[0], lo[1], -np.pi], np.float32),
            np.array([hi[0], hi[1], np.pi, hi[0], hi[1], np.pi], np.float32),
        )
        self._hl_steps = 0
        self._last = None

    def camera(self) -> G.CameraGeometry:
        return self.env.unwrapped.scene_camera_geometry()

    def _observation(self, rgb=None, depth_mm=None) -> dict:
        u = self.env.unwrapped
        if rgb is None:
            out = u.render_scene_camera()
            rgb, depth_mm = out["rgb"][0].cpu().numpy(), out["depth"][0, ..., 0].cpu().numpy()
        goal = u.get_goal_images()
        self._last = (rgb, depth_mm)
        return dict(
            rgb=rgb,
            depth=G.depth_to_meters(depth_mm).astype(np.float32),
            goal_rgb=goal["rgb"][0].cpu().numpy(),
            goal_depth=G.depth_to_meters(goal["depth"][0].cpu().numpy()).astype(np.float32),
        )

    def reset(self, **kwargs):
        _, info = self.env.reset(**kwargs)
        self._hl_steps = 0
        return self._observation(), info

    def step(self, action, pick_z: float | None = None):
        """One pick-and-place; ``pick_z`` (base frame) overrides the grasp height read from the depth image."""
        a = action if isinstance(action, HighLevelAction) else HighLevelAction.from_array(action)
        clipped = False
        if self.cfg.clip_actions:
            a, clipped = a.clipped()
        else:
            a.validate()
        plan = plan_pick_place(a, self._last[1], self.camera(), self.cfg, pick_z=pick_z)
        res: ExecutionResult = self.executor.execute_decomposition(plan.decomposition, first_frame=self._last)
        self._hl_steps += 1
        info = {k: _scalar(v) for k, v in self.env.unwrapped.evaluate().items()}
        info.update(execution=res, plan=plan, clipped=clipped)
        success = bool(info["success"])
        fail = bool(info.get("fail", False))
        if res.completed and res.rgb is not None:
            obs = self._observation(res.rgb[-1], res.depth[-1])
        else:
            obs = self._observation()
        truncated = self._hl_steps >= self.cfg.max_high_level_steps and not success
        return obs, float(success), success or fail, truncated, info


class LowLevelActionWrapper(HighLevelActionWrapper):
    """One gym step = one low-level end-effector displacement ``(dx, dy, dz, dtheta, gripper)``
    (base frame; gripper 0 open, 1 closed), motion-planned to the next keyframe, as in babbling data.

    At reset the arm moves (unrecorded) from the rest pose to ``start`` above the workspace so that the
    first frame shows it as babbling frames do. Targets are clipped to the babbling box
    (``hl_tasks.random_policies.BabblingConfig``); ``info['clipped']`` says when.
    """

    picks = False

    def __init__(self, env, max_steps: int = 40, start=None, on_step=None):
        from hl_tasks.random_policies import BabblingConfig

        super().__init__(env, HighLevelConfig(max_high_level_steps=max_steps), on_step=on_step)
        b = BabblingConfig()
        base_z = G.TABLE_Z - G.ROBOT_BASE_XYZ[2]
        self.low, self.high = b.box()
        c = (G.WORKSPACE_LOW_BASE + G.WORKSPACE_HIGH_BASE) / 2
        self.start = np.asarray(start if start is not None else [c[0], c[1], base_z + 0.15, 0.0, 0.0], dtype=np.float64)
        step = np.r_[b.step_limits(), 1.0].astype(np.float32)
        self.action_space = gym.spaces.Box(np.r_[-step[:4], 0.0].astype(np.float32), step)
        self.state = self.start.copy()

    def reset(self, **kwargs):
        _, info = self.env.reset(**kwargs)
        self._hl_steps = 0
        m = self.executor.motion
        m.sync_base_pose()
        m.gripper_cmd = 1.0
        m.move_to_pose(G.tcp_down_matrix(G.base_to_world(self.start[:3]), self.start[3]), collision_aware=False)
        self.state = self.start.copy()
        return self._observation(), info

    def _observation(self, rgb=None, depth_mm=None) -> dict:
        obs = super()._observation(rgb, depth_mm)
        obs["state"] = self.state.copy()  # the commanded gripper state (x, y, z, theta, gripper)
        return obs

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(5)
        target = self.state.copy()
        target[:4] = self.state[:4] + a[:4]
        clipped_t = np.clip(target[:4], self.low, self.high)
        clipped = bool(np.any(np.abs(clipped_t - target[:4]) > 1e-9))
        target[:4] = clipped_t
        target[4] = 1.0 if a[4] >= 0.5 else 0.0
        res = self.executor.execute(np.stack([self.state, target]), None, check_grasp=False, first_frame=self._last)
        if res.completed:
            self.state = target
        self._hl_steps += 1
        info = {k: _scalar(v) for k, v in self.env.unwrapped.evaluate().items()}
        info.update(execution=res, clipped=clipped, state=self.state.copy())
        success, fail = bool(info["success"]), bool(info.get("fail", False))
        obs = self._observation(res.rgb[-1], res.depth[-1]) if res.completed and res.rgb is not None else self._observation()
        truncated = self._hl_steps >= self.cfg.max_high_level_steps and not success
        return obs, float(success), success or fail, truncated, info


def _scalar(v):
    """A one-element tensor as a Python bool/float (single-env info), anything else unchanged."""
    if hasattr(v, "numel") and v.numel() == 1:
        return v.item()
    return v


__all__ = [
    "ActionError",
    "HighLevelActionWrapper",
    "LowLevelActionWrapper",
    "HighLevelConfig",
    "plan_pick_place",
    "PlannedPickPlace",
]
