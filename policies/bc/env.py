"""The closed-loop control setting of the behaviour-cloning study: one place that defines it.

``pd_ee_delta_pose`` (ManiSkill's end-effector delta control: xyz in the robot base frame, rotation as
XYZ Euler deltas, both normalised to [-1, 1] = 10 cm / 0.1 rad, plus the gripper) at 10 Hz, the state
observation (``obs_mode='state'``), and the scene camera with the task's green goal disc visible, so
that image models can see the goal that the state vector holds.
"""

from __future__ import annotations

import numpy as np

from hl_tasks import geometry as G
from hl_tasks.objects import TARGET_KINDS

CONTROL_MODE = "pd_ee_delta_pose"
CONTROL_FREQ = 10
"""Hz; half the motion planner's 20 Hz"""
POS_SCALE = 0.1
"""m of a normalised translation action of 1 (ManiSkill's Panda ``pd_ee_delta_pose`` limits)"""
ROT_SCALE = -0.1
"""rad of a normalised rotation action of 1: ManiSkill 3.0.1's ``PDEEPoseController`` multiplies the
normalised rotation by ``rot_lower`` (-0.1), so a positive action turns the hand the negative way"""
ACTION_DIM = 7
EPISODE_STEPS = 150
"""control steps of a test episode (converted demos take about 80-90)"""


def bc_env_kwargs() -> dict:
    """``gym.make`` kwargs of the BC setting."""
    s = G.DEFAULT_IMAGE_SIZE
    return dict(
        obs_mode="state",
        control_mode=CONTROL_MODE,
        reward_mode="sparse",
        sim_backend="physx_cpu",
        sim_config=dict(control_freq=CONTROL_FREQ),
        goal_marker_visible=True,
        render_goal_at_reset=False,
        sensor_configs={G.SCENE_CAMERA_UID: dict(width=s, height=s)},
    )


def make_bc_env(env_id: str = "HLRelocate-v1"):
    import gymnasium as gym

    import hl_tasks  # noqa: F401

    return gym.make(env_id, **bc_env_kwargs())


def state_vector(obs) -> np.ndarray:
    """The flat state observation (D,) of a single-env ManiSkill obs (qpos, qvel, TCP pose, goal, object pose, TCP-to-object)."""
    x = obs.cpu().numpy() if hasattr(obs, "cpu") else np.asarray(obs)
    return x.reshape(-1).astype(np.float32)


RAW_STATE_DIM = 38
"""qpos 9, qvel 9, TCP pose 7, goal 3, object pose 7, TCP-to-object 3 (the task's state observation)"""
VELOCITY_SLICE = slice(9, 18)
"""the Panda's 9 joint velocities (after the 9 joint positions)"""
TCP_QUAT_SLICE, GOAL_SLICE, OBJ_XY_SLICE, OBJ_QUAT_SLICE = slice(21, 25), slice(25, 27), slice(28, 30), slice(31, 35)
TCP_TO_OBJ_SLICE = slice(35, 38)
POLICY_STATE_DIM = RAW_STATE_DIM + 3 + 3 + len(TARGET_KINDS)
PROPRIO_INDEX = list(range(0, 9)) + list(range(18, 25))
"""the robot's own state in the state vector: joint positions (9, fingers included) and TCP pose (7)"""

AUX_INDEX = list(range(25, 27)) + list(range(28, 31)) + list(range(35, POLICY_STATE_DIM))
"""what an image model is trained to read from its image (``BCConfig.aux_weight``): the goal, the object's
position, the TCP-to-object and object-to-goal vectors, the folded yaw difference and the kind one-hot of
the policy state (not its input: a training target only)"""


def proprio(raw):
    """The robot's own state (..., 16) of state vectors (..., >= 38): what an image policy is given besides
    the image (the object, the goal and the target's kind it has to see)."""
    import torch

    return torch.as_tensor(raw, dtype=torch.float32)[..., PROPRIO_INDEX]


def kind_index(kind: str) -> int:
    if kind not in TARGET_KINDS:
        raise ValueError(f"unknown target kind {kind!r} (the relocation targets are {TARGET_KINDS})")
    return TARGET_KINDS.index(kind)


def policy_state(raw, kinds):
    """The state models' input: the state observation (..., 38), the object-to-goal vector in the plane
    and its length (3), the object's yaw relative to the hand's, folded to [-pi/2, pi/2) (a parallel
    gripper's symmetry), with its double-angle sine and cosine (3), and a one-hot of the target's kind
    (``kinds``: one index, or one per row).

    The expert's action next to the object depends on whether the object is already at the goal (descend
    and grasp, or retreat after the release), and its wrist turn on the folded yaw difference: features a
    small MLP otherwise has to learn from few examples (from quaternions, through a wrap-around). The
    kind is privileged state the task's observation lacks: the sponge is grasped 1.6 cm above the table
    and turned to, the football 3 cm and in any yaw, and at the start the two look alike in the pose
    numbers."""
    import torch

    from hl_tasks.tasks.base import quat_yaw

    x = torch.as_tensor(raw, dtype=torch.float32)
    d = x[..., GOAL_SLICE] - x[..., OBJ_XY_SLICE]
    dyaw = quat_yaw(x[..., OBJ_QUAT_SLICE]) - quat_yaw(x[..., TCP_QUAT_SLICE])
    dyaw = torch.remainder(dyaw + torch.pi / 2, torch.pi) - torch.pi / 2
    yaw = torch.stack([dyaw, torch.sin(2 * dyaw), torch.cos(2 * dyaw)], dim=-1)
    k = torch.as_tensor(kinds, dtype=torch.long).expand(x.shape[:-1])
    onehot = torch.nn.functional.one_hot(k, len(TARGET_KINDS)).to(x.dtype)
    return torch.cat([x, d, torch.linalg.norm(d, dim=-1, keepdim=True), yaw, onehot], dim=-1)


def render_frame(env) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 RGB and (H, W) int16 depth (mm) of the scene camera now."""
    out = env.unwrapped.render_scene_camera()
    return out["rgb"][0].cpu().numpy(), out["depth"][0, ..., 0].cpu().numpy().astype(np.int16)


class ControlWrapper:
    """A BC-setting env for the evaluation harness: ``reset(seed)`` / ``step(action)`` return
    ``obs = dict(state=(D,) float32, target_kind=str, rgb=(H, W, 3) uint8, depth=(H, W) int16 mm)`` (images
    only when ``images``), and ``step`` also the task's ``success`` and ``is_obj_at_goal`` for this step. An episode
    runs ``max_steps`` steps whatever happens (the score counts the steps at the goal). ``views`` (cameras beside the
    scene camera) must be empty: the views of earlier versions were removed (a policy's ``needs_views`` is ``()``)."""

    picks = False

    def __init__(self, env_id: str, max_steps: int = EPISODE_STEPS, images: bool = True, views: tuple[str, ...] = ()):
        if tuple(views):
            raise ValueError(
                f"camera views {tuple(views)} beside the scene camera were removed in the training-skeleton rework; "
                "the BC env renders the scene camera only"
            )
        self.env = make_bc_env(env_id)
        self.max_steps, self.images = max_steps, images
        self.t = 0

    def _obs(self, o) -> dict:
        out = dict(state=state_vector(o), target_kind=self.env.unwrapped.target_kind())
        if self.images:
            out["rgb"], out["depth"] = render_frame(self.env)
        return out

    def reset(self, seed: int) -> dict:
        o, _ = self.env.reset(seed=seed)
        self.t = 0
        return self._obs(o)

    def step(self, action) -> tuple[dict, dict, bool]:
        a = np.clip(np.asarray(action, np.float32).reshape(ACTION_DIM), -1.0, 1.0)
        o, _, _, _, info = self.env.step(a)
        self.t += 1
        info = dict(success=bool(info["success"][0]), at_goal=bool(info["is_obj_at_goal"][0]))
        return self._obs(o), info, self.t >= self.max_steps

    def frame(self) -> np.ndarray:
        return render_frame(self.env)[0]

    def close(self) -> None:
        self.env.close()
