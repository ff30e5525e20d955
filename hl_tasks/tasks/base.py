"""Shared machinery of the hl-tasks tabletop tasks.

A task builds one actor of every object kind it may use; an episode places the kinds it draws on
the workspace and parks the others far outside the camera's view and the robot's reach. All
randomness comes from ManiSkill's per-episode RNG, so the same seed reproduces an episode exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils.structs import Actor, Link
from mani_skill.utils.structs.pose import Pose

from hl_tasks import geometry as G
from hl_tasks.layout import Footprint, PlacementError
from hl_tasks.objects import BUILDERS, OBJECT_SPECS, build_workspace_surface
from hl_tasks.seeding import seed_native_rng

PARK_X = 3.0  # parked objects rest on the table here, far outside the view and the reach


@dataclass
class Placement:
    """Where an object of the episode starts: footprint on the table and whether it is upside down."""

    footprint: Footprint
    flipped: bool = False


@dataclass
class EpisodeLayout:
    placements: dict[str, Placement]
    target: str | None = None
    goal_xy: tuple[float, float] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def yaw_quat(yaw: float, flipped: bool = False) -> np.ndarray:
    """wxyz quaternion of a rotation about world z by ``yaw``, optionally preceded by a flip about local x."""
    qz = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    if not flipped:
        return qz
    qx = np.array([0.0, 1.0, 0.0, 0.0])  # pi about x
    w1, x1, y1, z1 = qz
    w2, x2, y2, z2 = qx
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_yaw(q) -> torch.Tensor:
    """Yaw (rad) of the local x axis of wxyz quaternions (..., 4)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_tilt(q) -> torch.Tensor:
    """Angle (rad) between the local z axis of wxyz quaternions (..., 4) and world +z (or -z if flipped)."""
    x, y = q[..., 1], q[..., 2]
    zz = 1 - 2 * (x * x + y * y)  # world-z component of the local z axis
    return torch.arccos(torch.clamp(zz.abs(), -1.0, 1.0))


class HLTaskEnv(BaseEnv):
    """Base class of every hl-tasks task (not registered itself)."""

    SUPPORTED_ROBOTS = ["panda"]
    SUPPORTED_REWARD_MODES = ("normalized_dense", "dense", "sparse", "none")
    agent: Panda
    object_kinds: tuple[str, ...] = ()
    goal_thresh = 0.03
    has_obstacles = False
    """whether the motion planner should plan around the objects seen in the depth image"""
    has_goal_image = True
    """whether ``get_goal_images`` renders the solved scene (False: the goal is an object in view)"""
    rest_lin_vel = 0.05  # m/s: an object moving slower is "at rest"
    rest_ang_vel = 1.0  # rad/s
    grasp_query_radius = 0.1
    """an object whose origin is farther than this (m) from the TCP is not in the gripper"""

    def __init__(
        self,
        *args,
        robot_uids="panda",
        robot_init_qpos_noise: float = 0.0,
        goal_marker_visible: bool = False,
        render_goal_at_reset: bool = True,
        view_camera_size: int | None = None,
        hand_camera_size: int | None = None,
        **kwargs,
    ):
        self.robot_init_qpos_noise = robot_init_qpos_noise
        self.view_camera_size = view_camera_size
        self.hand_camera_size = hand_camera_size
        self.render_goal_at_reset = render_goal_at_reset
        self.goal_marker_visible = goal_marker_visible
        self._layouts: list[EpisodeLayout] = []
        self._init_state: dict | None = None
        self._goal_images: dict | None = None
        # Rebuild the scene at every reset: PhysX's CPU solver otherwise carries state across resets and
        # the same seed can end differently after other episodes (seen in about 2% of grasps). Costs
        # about 0.15 s a reset; pass reconfiguration_freq=0 to trade exactness for speed.
        kwargs.setdefault("reconfiguration_freq", 1)
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    # ------------------------------------------------------------------ scene
    @property
    def _default_sim_config(self):
        from mani_skill.utils.structs.types import SceneConfig, SimConfig

        # PhysX's enhanced-determinism mode; on its own it does not make an episode independent of the
        # episodes simulated before it in the same scene, hence reconfiguration_freq=1 in __init__
        return SimConfig(sim_freq=100, control_freq=20, scene_config=SceneConfig(enable_enhanced_determinism=True))

    @property
    def _default_sensor_configs(self):
        pose = sapien.Pose(G.look_at_matrix(G.SCENE_CAMERA_EYE, G.SCENE_CAMERA_TARGET, G.SCENE_CAMERA_UP))
        size = G.DEFAULT_IMAGE_SIZE
        cams = [CameraConfig(G.SCENE_CAMERA_UID, pose, size, size, G.SCENE_CAMERA_FOV, G.CAMERA_NEAR, G.CAMERA_FAR)]
        if self.view_camera_size:  # the same view at a higher resolution, rendered only on request (teleop)
            s = int(self.view_camera_size)
            cams.append(CameraConfig(G.VIEW_CAMERA_UID, pose, s, s, G.SCENE_CAMERA_FOV, G.CAMERA_NEAR, G.CAMERA_FAR))
        if self.hand_camera_size:  # an eye-in-hand camera looking down past the fingers (behaviour cloning)
            s = int(self.hand_camera_size)
            cams.append(
                CameraConfig(
                    G.HAND_CAMERA_UID,
                    sapien.Pose(G.HAND_CAMERA_POSE_IN_HAND),
                    s,
                    s,
                    G.HAND_CAMERA_FOV,
                    G.CAMERA_NEAR,
                    G.CAMERA_FAR,
                    mount=self.agent.robot.links_map[G.HAND_CAMERA_LINK],
                )
            )
        return cams

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien.Pose(G.look_at_matrix(G.HUMAN_CAMERA_EYE, G.HUMAN_CAMERA_TARGET, [0, 0, 1]))
        s = G.HUMAN_CAMERA_SIZE
        return CameraConfig("render_camera", pose, s, s, 1.0, G.CAMERA_NEAR, G.CAMERA_FAR)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=G.ROBOT_BASE_XYZ.tolist()))

    def _load_lighting(self, options: dict):
        self.scene.set_ambient_light([0.45, 0.45, 0.45])
        self.scene.add_directional_light([0.3, 0.2, -1.0], [0.8, 0.8, 0.8], shadow=self.enable_shadow)
        self.scene.add_directional_light([-0.2, -0.3, -1.0], [0.3, 0.3, 0.3])

    def _builder_kwargs(self, kind: str) -> dict:
        """Extra arguments of an object's builder (a task option such as the tray's colour)."""
        return {}

    def _load_scene(self, options: dict):
        self.table = build_workspace_surface(self.scene)
        self.objects = {kind: BUILDERS[kind](self.scene, name=kind, **self._builder_kwargs(kind)) for kind in self.object_kinds}
        b = self.scene.create_actor_builder()
        b.add_cylinder_visual(
            sapien.Pose([0, 0, 0.001], [0.7071068, 0.0, 0.7071068, 0.0]),
            radius=self.goal_thresh,
            half_length=0.001,
            material=sapien.render.RenderMaterial(base_color=[0.1, 0.8, 0.1, 1.0]),
        )
        b.initial_pose = sapien.Pose([PARK_X, -1.0, 0.0])
        self.goal_site = b.build_kinematic(name="goal_site")
        if not self.goal_marker_visible:
            self._hidden_objects.append(self.goal_site)

    # ------------------------------------------------------------------ episodes
    def _sample_layout(self, rng: np.random.RandomState) -> EpisodeLayout:  # pragma: no cover - abstract
        """Each task draws its episode layout here (overridden by every registered task)."""
        raise NotImplementedError(f"{type(self).__name__} must define _sample_layout")

    def _sample_layout_with_retries(self, rng: np.random.RandomState, tries: int = 100) -> EpisodeLayout:
        """Resample the whole layout when a crowded draw leaves no room (deterministic per seed)."""
        for _ in range(tries):
            try:
                return self._sample_layout(rng)
            except PlacementError:
                continue
        raise PlacementError(f"{type(self).__name__}: no layout found in {tries} tries")

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        b = len(env_idx)
        if len(self._layouts) != self.num_envs:
            self._layouts = [None] * self.num_envs  # type: ignore[list-item]
        qpos = np.tile(G.REST_QPOS, (b, 1))
        if self.robot_init_qpos_noise > 0:
            rng0 = self._batched_episode_rng[int(env_idx[0])]
            qpos[:, :7] += rng0.normal(0, self.robot_init_qpos_noise, (b, 7))
        self.agent.reset(torch.as_tensor(qpos, dtype=torch.float32, device=self.device))
        self.agent.robot.set_pose(sapien.Pose(G.ROBOT_BASE_XYZ.tolist()))

        poses = {kind: np.zeros((b, 7)) for kind in self.object_kinds}
        goal = np.zeros((b, 7))
        for j, i in enumerate(env_idx.tolist()):
            layout = self._sample_layout_with_retries(self._batched_episode_rng[i])
            self._layouts[i] = layout
            for k, kind in enumerate(self.object_kinds):
                pl = layout.placements.get(kind)
                if pl is None:  # parked
                    poses[kind][j] = [PARK_X, 0.4 * k, 0.0, 1, 0, 0, 0]
                else:
                    f = pl.footprint
                    z = OBJECT_SPECS[kind].height if pl.flipped else 0.0
                    poses[kind][j, :3] = [f.x, f.y, G.TABLE_Z + z]
                    poses[kind][j, 3:] = yaw_quat(f.yaw, pl.flipped)
            if layout.goal_xy is not None:
                goal[j] = [layout.goal_xy[0], layout.goal_xy[1], G.TABLE_Z, 1, 0, 0, 0]
            else:
                goal[j] = [PARK_X, -1.0, 0.0, 1, 0, 0, 0]
        for kind, P in poses.items():
            t = torch.as_tensor(P, dtype=torch.float32, device=self.device)
            self.objects[kind].set_pose(Pose.create_from_pq(t[:, :3], t[:, 3:]))
            self.objects[kind].set_linear_velocity(torch.zeros((b, 3), device=self.device))
            self.objects[kind].set_angular_velocity(torch.zeros((b, 3), device=self.device))
        gt = torch.as_tensor(goal, dtype=torch.float32, device=self.device)
        self.goal_site.set_pose(Pose.create_from_pq(gt[:, :3], gt[:, 3:]))
        if b == self.num_envs or not hasattr(self, "_initial_object_pose"):
            self._initial_object_pose = {k: torch.zeros((self.num_envs, 7), device=self.device) for k in poses}
        for kind, P in poses.items():  # where every object started (the obstacles task measures moves from it)
            self._initial_object_pose[kind][env_idx] = torch.as_tensor(P, dtype=torch.float32, device=self.device)
        targets = [l.target if l is not None and l.target in self.object_kinds else self.object_kinds[0] for l in self._layouts]
        self._target_kinds = sorted(set(targets), key=self.object_kinds.index)
        self._target_slot = torch.as_tensor([self._target_kinds.index(t) for t in targets], device=self.device)
        # per-episode constants of the targets, so evaluate() (every control step) does not rebuild them
        self._target_half_height = torch.as_tensor([OBJECT_SPECS[t].height / 2 for t in targets], device=self.device)
        self._target_grasp_width = torch.as_tensor([OBJECT_SPECS[t].grasp_width for t in targets], device=self.device)

    def reset(self, seed=None, options=None):
        if seed is not None and np.size(seed) > 0:  # the motion planner's IK restarts draw from the C rand()
            seed_native_rng(int(np.ravel(seed)[0]))
        obs, info = super().reset(seed=seed, options=options)
        self._init_state = self.get_state_dict()
        self._goal_images = self._render_goal() if self.render_goal_at_reset and self._can_render() else None
        return obs, info

    def _can_render(self) -> bool:
        return G.SCENE_CAMERA_UID in self.scene.sensors and self.scene.can_render()

    # ------------------------------------------------------------------ episode facts
    @property
    def layouts(self) -> list[EpisodeLayout]:
        """The sampled layout of every sub-environment's current episode (kinds, footprints, target, goal)."""
        return self._layouts

    def active_kinds(self, env: int = 0) -> list[str]:
        return list(self._layouts[env].placements.keys())

    def target_kind(self, env: int = 0) -> str | None:
        return self._layouts[env].target

    def _select_target(self, fn) -> torch.Tensor:
        """Per sub-environment, ``fn(kind)`` (an (n, ...) tensor) of its target kind.

        ``fn`` is evaluated only for kinds that are a target in some sub-environment (reading actor
        state costs tens of microseconds a call on the CPU, and evaluate() runs every step).
        """
        kinds = self._target_kinds
        if len(kinds) == 1:
            return fn(kinds[0])
        stacked = torch.stack([fn(k) for k in kinds], dim=1)
        return stacked[torch.arange(self.num_envs, device=self.device), self._target_slot]

    # ------------------------------------------------------------------ state reads of evaluate()
    # evaluate() runs at every control step; on the CPU with one sub-environment a pose read through
    # ManiSkill's batched wrappers costs ~0.1 ms (a list of sapien.Pose turned into tensors), about as
    # much as a physics sub-step, so these read the same float32 numbers from SAPIEN directly.
    direct_reads = True
    """read evaluate()'s poses and velocities from SAPIEN directly where that is exact (False: ManiSkill's wrappers)"""

    @property
    def _direct_reads(self) -> bool:
        return self.direct_reads and not self.gpu_sim_enabled and self.num_envs == 1

    def pose_of(self, obj: Actor | Link) -> torch.Tensor:
        """(n, 7) raw pose [p, wxyz] of an Actor or a Link: ``obj.pose.raw_pose``, read directly where possible."""
        if not self._direct_reads:
            return obj.pose.raw_pose
        o = obj._objs[0]
        p = o.entity_pose if isinstance(obj, Link) else o.pose
        return torch.from_numpy(np.concatenate([p.p, p.q]))[None]

    def speeds_of(self, actor: Actor) -> tuple[torch.Tensor, torch.Tensor]:
        """(n,) norms of an actor's linear and angular velocity."""
        if not self._direct_reads:
            return torch.linalg.norm(actor.linear_velocity, dim=-1), torch.linalg.norm(actor.angular_velocity, dim=-1)
        body = actor._bodies[0]
        v = torch.from_numpy(np.stack([body.linear_velocity, body.angular_velocity]))
        n = torch.linalg.norm(v, dim=-1)
        return n[:1], n[1:]

    def tcp_p(self) -> torch.Tensor:
        """(n, 3) world position of the TCP (``agent.tcp_pose.p``)."""
        return self.pose_of(self.agent.tcp)[:, :3]

    def target_pose_pq(self) -> tuple[torch.Tensor, torch.Tensor]:
        raw = self._select_target(lambda k: self.pose_of(self.objects[k]))
        return raw[:, :3], raw[:, 3:]

    def target_centre(self) -> torch.Tensor:
        """World position (n, 3) of the target's geometric centre: its origin is at the bottom of the rest
        pose, so once the object has turned over (a football rolls in the hand and after a release) the
        origin can lie a radius away from the centre in the plane; goal tests use the centre."""
        p, q = self.target_pose_pq()
        h = self._target_half_height
        w, x, y, z = q.unbind(-1)
        axis = torch.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], dim=-1)  # local z in the world
        return p + h[:, None] * axis

    def target_centre_z(self) -> torch.Tensor:
        """World z of the target's geometric centre (its origin is at the bottom of the rest pose)."""
        return self.target_centre()[:, 2]

    def _target_released_and_at_rest(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Released: the fingers are open wider than the target's grasp width, or it is far from the TCP.

        (A geometric test instead of ManiSkill's contact-force ``is_grasping``, which costs about 1 ms a
        step on the CPU; an object cannot be held by fingers opened wider than it.)
        """
        p, _ = self.target_pose_pq()
        q = self.agent.robot.get_qpos()
        gap = q[:, -1] + q[:, -2]
        width = self._target_grasp_width
        far = torch.linalg.norm(p - self.tcp_p(), dim=-1) > self.grasp_query_radius
        released = far | (gap > width + 0.005)
        speeds = self._select_target(lambda k: torch.stack(self.speeds_of(self.objects[k]), dim=-1))
        lin, ang = speeds[:, 0], speeds[:, 1]
        at_rest = (lin <= self.rest_lin_vel) & (ang <= self.rest_ang_vel)
        return released, at_rest

    # ------------------------------------------------------------------ goal pose and images
    def _goal_target_pose(self, env: int) -> np.ndarray:  # pragma: no cover - abstract
        """(7,) world pose [p, wxyz] of the target once the task is solved."""
        raise NotImplementedError(f"{type(self).__name__} must define _goal_target_pose")

    def goal_state_dict(self) -> dict:
        """The episode's initial state with the target moved to its solved pose and the robot at rest."""
        if self._init_state is None:
            raise RuntimeError("reset() the env before asking for its goal")
        state = {grp: {k: v.clone() for k, v in d.items()} for grp, d in self._init_state.items()}
        for i in range(self.num_envs):
            tgt = self._layouts[i].target
            if tgt is None:
                continue
            pose = torch.as_tensor(self._goal_target_pose(i), dtype=state["actors"][tgt].dtype)
            state["actors"][tgt][i, :7] = pose
            state["actors"][tgt][i, 7:] = 0.0
        return state

    def _render_goal(self, camera_uid: str = G.SCENE_CAMERA_UID) -> dict[str, torch.Tensor]:
        """Render the solved scene: the episode's initial state with the target at its goal.

        Only the targets' poses are touched, and restored bit for bit afterwards; this runs inside
        every ``reset`` (so replays of recorded actions see exactly the same simulation).
        """
        saved = {k: self.objects[k].pose.raw_pose.clone() for k in self.object_kinds}
        for i in range(self.num_envs):
            tgt = self._layouts[i].target
            if tgt is None:
                continue
            raw = saved[tgt].clone()
            raw[i] = torch.as_tensor(self._goal_target_pose(i), dtype=raw.dtype, device=raw.device)
            self.objects[tgt].set_pose(Pose.create(raw))
        images = self.render_scene_camera(camera_uid=camera_uid)
        for k, raw in saved.items():
            self.objects[k].set_pose(Pose.create(raw))
        return images

    def get_goal_images(self) -> dict[str, torch.Tensor]:
        """Scene-camera ``rgb`` (n, H, W, 3) uint8 and ``depth`` (n, H, W, 1) int16 mm of the solved scene.

        The goal is the episode's initial scene with the target at its solved pose (at the goal
        position, or resting in the bowl) and the robot at rest, out of view. It is rendered in
        ``reset`` (``render_goal_at_reset=True``, the default) or on the first call.
        """
        if self._goal_images is None:
            if self._init_state is None:
                raise RuntimeError("reset() the env before asking for its goal images")
            current = self.get_state_dict()
            self.set_state_dict(self.goal_state_dict())
            self._goal_images = self.render_scene_camera()
            self.set_state_dict(current)
        return self._goal_images

    # ------------------------------------------------------------------ cameras
    @property
    def scene_camera(self):
        return self.scene.sensors[G.SCENE_CAMERA_UID]

    def render_scene_camera(
        self,
        rgb: bool = True,
        depth: bool = True,
        segmentation: bool = False,
        camera_uid: str = G.SCENE_CAMERA_UID,
    ) -> dict[str, torch.Tensor]:
        """Render the scene camera (or the view camera) now, whatever ``obs_mode`` is."""
        self.begin_scene_capture(camera_uid)
        return self.finish_scene_capture(rgb=rgb, depth=depth, segmentation=segmentation, camera_uid=camera_uid)

    def render_goal_view(self, camera_uid: str = G.VIEW_CAMERA_UID) -> dict[str, torch.Tensor]:
        """The goal image of another camera (e.g. the teleop view); call it before the robot moves."""
        return self._render_goal(camera_uid)

    def begin_scene_capture(self, camera_uid: str = G.SCENE_CAMERA_UID) -> None:
        """Snapshot the scene for the scene camera and start rendering it.

        The picture shows the scene as it is now, even if the simulation steps on before
        ``finish_scene_capture`` fetches it: on a CPU renderer the rendering then overlaps the physics.
        Nothing else may render in between.
        """
        for obj in self._hidden_objects:
            obj.hide_visual()
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        self.scene.sensors[camera_uid].capture()

    def finish_scene_capture(
        self,
        rgb: bool = True,
        depth: bool = True,
        segmentation: bool = False,
        camera_uid: str = G.SCENE_CAMERA_UID,
    ) -> dict[str, torch.Tensor]:
        out = self.scene.sensors[camera_uid].get_obs(rgb=rgb, depth=depth, position=False, segmentation=segmentation)
        return {k: v.clone() for k, v in out.items()}

    def scene_camera_geometry(self, camera_uid: str = G.SCENE_CAMERA_UID) -> G.CameraGeometry:
        """Intrinsics and extrinsics of the scene camera (or another camera), read from the simulator."""
        cam = self.scene.sensors[camera_uid]
        cfg = cam.config
        return G.CameraGeometry.from_sensor_param(cam.get_params(), cfg.width, cfg.height)

    # ------------------------------------------------------------------ rewards
    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        p, _ = self.target_pose_pq()
        goal = self._goal_xy_tensor()
        reach = 1 - torch.tanh(5 * torch.linalg.norm(p - self.agent.tcp_pose.p, dim=-1))
        place = 1 - torch.tanh(5 * torch.linalg.norm(p[:, :2] - goal, dim=-1))
        reward = reach + 2 * place
        reward[info["success"]] = 4.0
        return reward

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return self.compute_dense_reward(obs, action, info) / 4.0

    def _goal_xy_tensor(self) -> torch.Tensor:
        return self.goal_site.pose.p[:, :2]

    def _get_obs_extra(self, info: dict):
        p, q = self.target_pose_pq()
        obs = dict(
            tcp_pose=self.agent.tcp_pose.raw_pose,
            goal_pos=torch.cat([self._goal_xy_tensor(), torch.zeros_like(p[:, :1])], dim=-1),
        )
        if "state" in self.obs_mode:
            obs.update(obj_pose=torch.cat([p, q], dim=-1), tcp_to_obj_pos=p - self.agent.tcp_pose.p)
        return obs
