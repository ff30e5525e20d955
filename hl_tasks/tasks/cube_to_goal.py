"""HLCubeToGoal-v1: the behaviour-cloning study's own setting (panda-gym's PickAndPlace) in this pack."""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.pose import Pose

from hl_tasks import geometry as G
from hl_tasks.objects import _mat, _physx, build_workspace_surface
from hl_tasks.tasks.base import PARK_X, HLTaskEnv

CUBE_HALF = 0.02
"""half the side of the cube (m): a 4 cm cube, as panda-gym's"""
XY_RANGE = 0.15
"""cube and goal xy are drawn within +-15 cm of the workspace centre"""
GOAL_Z_RANGE = 0.20
"""an airborne goal's centre is 0-20 cm above a resting cube's centre"""
GOAL_ON_TABLE_PROB = 0.3
SUCCESS_DISTANCE = 0.05
"""m between the cube's centre and the goal's (3-D)"""
EPISODE_STEPS = 50
CONTROL_FREQ = 10
"""Hz of ``pd_ee_delta_pos``; a normalised action of 1 asks for 10 cm a step"""
IMAGE_SIZE = 96
CAMERA_EYE = np.array([0.45, 0.5, 0.6])
CAMERA_TARGET = np.array([-0.18, -0.05, 0.16])
CAMERA_FOV = 1.05
NO_GOAL_IMAGE = "HLCubeToGoal-v1 has no goal image (render_goal_at_reset, get_goal_images): its goal is the visible yellow cube"
STATE_DIM = 25
"""the study's (panda-gym's) state vector, see ``HLCubeToGoalEnv.study_state``"""


def quat_to_euler_xyz(q: torch.Tensor) -> torch.Tensor:
    """Roll, pitch, yaw (..., 3) of wxyz quaternions (..., 4), as PyBullet's ``getEulerFromQuaternion``."""
    w, x, y, z = q.unbind(-1)
    roll = torch.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = torch.asin(torch.clamp(2 * (w * y - z * x), -1.0, 1.0))
    yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return torch.stack([roll, pitch, yaw], dim=-1)


@register_env("HLCubeToGoal-v1", max_episode_steps=EPISODE_STEPS)
class HLCubeToGoalEnv(HLTaskEnv):
    """**Task Description:**
    The behaviour-cloning study's task ("Learning Robotic Tasks from Video Demonstrations", run on
    panda-gym's PickAndPlace): pick up a red 4 cm cube and bring it to a goal, a yellow cube with no
    collision that the camera sees, either on the table or in the air. The arm is driven by end-effector
    translations and the gripper (``pd_ee_delta_pos``: 4 numbers, normalised to [-1, 1]; 1 = 10 cm) at
    10 Hz for 50 steps; the hand never turns, and the cube never needs to. The study's 25-number state
    is ``env.unwrapped.study_state()``; the scene camera is an oblique 96x96 view of the robot, the cube
    and the goal.

    **Randomizations:**
    - the cube's xy within +-15 cm of the workspace centre (resting on the table, not turned)
    - the goal's xy likewise; its centre on the table (30% of episodes) or 0-20 cm above a resting
      cube's centre (uniform)

    **Success Conditions:**
    - the cube's centre is within 5 cm of the goal's (``is_obj_at_goal``); nothing else (no release)
    """

    goal_thresh = SUCCESS_DISTANCE
    has_goal_image = False
    object_kinds = ("cube",)

    def __init__(self, *args, goal_marker_visible: bool = True, render_goal_at_reset: bool = False, **kwargs):
        if render_goal_at_reset:
            raise ValueError(NO_GOAL_IMAGE)
        kwargs.setdefault("control_mode", "pd_ee_delta_pos")
        super().__init__(*args, goal_marker_visible=goal_marker_visible, render_goal_at_reset=render_goal_at_reset, **kwargs)

    @property
    def _default_sim_config(self):
        cfg = super()._default_sim_config
        cfg.control_freq = CONTROL_FREQ
        return cfg

    @property
    def _default_sensor_configs(self):
        pose = sapien.Pose(G.look_at_matrix(CAMERA_EYE, CAMERA_TARGET, [0, 0, 1]))
        return [CameraConfig(G.SCENE_CAMERA_UID, pose, IMAGE_SIZE, IMAGE_SIZE, CAMERA_FOV, G.CAMERA_NEAR, G.CAMERA_FAR)]

    def _load_scene(self, options: dict):
        self.table = build_workspace_surface(self.scene)
        b = self.scene.create_actor_builder()
        half = [CUBE_HALF] * 3
        b.add_box_collision(half_size=half, material=_physx(1.0), density=500)
        b.add_box_visual(half_size=half, material=_mat([0.85, 0.1, 0.1]))
        b.initial_pose = sapien.Pose([0, 0, CUBE_HALF])
        self.cube = b.build(name="cube")
        self.objects = {"cube": self.cube}
        g = self.scene.create_actor_builder()
        g.add_box_visual(half_size=half, material=_mat([0.95, 0.85, 0.1]))
        g.initial_pose = sapien.Pose([PARK_X, -1.0, CUBE_HALF])
        self.goal_site = g.build_kinematic(name="goal_site")
        if not self.goal_marker_visible:
            self._hidden_objects.append(self.goal_site)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        b = len(env_idx)
        qpos = np.tile(G.REST_QPOS, (b, 1))
        self.agent.reset(torch.as_tensor(qpos, dtype=torch.float32, device=self.device))
        self.agent.robot.set_pose(sapien.Pose(G.ROBOT_BASE_XYZ.tolist()))
        cube, goal = np.zeros((b, 3)), np.zeros((b, 3))
        for j, i in enumerate(env_idx.tolist()):
            rng = self._batched_episode_rng[i]
            cube[j] = [*(G.WORKSPACE_CENTER_WORLD + rng.uniform(-XY_RANGE, XY_RANGE, 2)), G.TABLE_Z + CUBE_HALF]
            gxy = G.WORKSPACE_CENTER_WORLD + rng.uniform(-XY_RANGE, XY_RANGE, 2)
            lift = 0.0 if rng.rand() < GOAL_ON_TABLE_PROB else rng.uniform(0.0, GOAL_Z_RANGE)
            goal[j] = [*gxy, G.TABLE_Z + CUBE_HALF + lift]
        q = torch.tensor([[1.0, 0, 0, 0]], device=self.device).expand(b, 4)
        self.cube.set_pose(Pose.create_from_pq(torch.as_tensor(cube, dtype=torch.float32, device=self.device), q))
        self.cube.set_linear_velocity(torch.zeros((b, 3), device=self.device))
        self.cube.set_angular_velocity(torch.zeros((b, 3), device=self.device))
        self.goal_site.set_pose(Pose.create_from_pq(torch.as_tensor(goal, dtype=torch.float32, device=self.device), q))
        self._layouts = [None] * self.num_envs  # type: ignore[list-item]
        self._target_kinds = ["cube"]
        self._target_slot = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self._target_half_height = torch.full((self.num_envs,), CUBE_HALF, device=self.device)

    def active_kinds(self, env: int = 0) -> list[str]:
        return ["cube"]

    def target_kind(self, env: int = 0) -> str | None:
        return "cube"

    def target_centre(self) -> torch.Tensor:
        return self.pose_of(self.cube)[:, :3]  # the cube's origin is its centre

    def goal_position(self) -> torch.Tensor:
        """(n, 3) world position of the goal's centre."""
        return self.pose_of(self.goal_site)[:, :3]

    def evaluate(self):
        dist = torch.linalg.norm(self.target_centre() - self.goal_position(), dim=-1)
        at_goal = dist <= self.goal_thresh
        return {"success": at_goal, "is_obj_at_goal": at_goal, "obj_to_goal_dist": dist}

    def study_state(self) -> torch.Tensor:
        """(n, 25): panda-gym's PickAndPlace observation, achieved goal and desired goal, in its order: the
        TCP's position and velocity (3 + 3), the fingers' opening (1), the cube's position, XYZ Euler angles,
        linear and angular velocity (3 x 4), the cube's position again (achieved goal) and the goal (3 + 3)."""
        tcp = self.agent.tcp
        q = self.agent.robot.get_qpos()
        cube = self.pose_of(self.cube)
        return torch.cat(
            [
                self.tcp_p(),
                tcp.linear_velocity,
                (q[:, -1] + q[:, -2])[:, None],
                cube[:, :3],
                quat_to_euler_xyz(cube[:, 3:]),
                self.cube.linear_velocity,
                self.cube.angular_velocity,
                cube[:, :3],
                self.goal_position(),
            ],
            dim=-1,
        )

    def compute_dense_reward(self, obs, action: torch.Tensor, info: dict):
        return -info["obj_to_goal_dist"]  # panda-gym's dense reward

    def compute_normalized_dense_reward(self, obs, action: torch.Tensor, info: dict):
        return 1 - torch.tanh(5 * info["obj_to_goal_dist"])

    def _get_obs_extra(self, info: dict):
        return dict(study_state=self.study_state())

    def get_goal_images(self) -> dict[str, torch.Tensor]:
        raise RuntimeError(NO_GOAL_IMAGE)

    def render_goal_view(self, camera_uid: str = G.VIEW_CAMERA_UID) -> dict[str, torch.Tensor]:
        raise RuntimeError(NO_GOAL_IMAGE)
