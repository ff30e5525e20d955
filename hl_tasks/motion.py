"""Motion-planned Panda moves with mplib (screw motion first, RRTConnect as the fallback).

A thin layer over ``mplib.Planner`` that drives a ManiSkill env in ``pd_joint_pos`` and reports
*why* a move failed instead of printing it: ``unreachable`` (no inverse-kinematics solution) or
``planning_failed`` (no collision-free path).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import mplib
import numpy as np
import sapien

GRIPPER_OPEN_CMD, GRIPPER_CLOSED_CMD = 1.0, -1.0

StepCallback = Callable[[np.ndarray, tuple], None]


def _toppra_logging_once() -> None:
    """Make ``toppra.setup_logging`` add its console handler once, not on every call.

    mplib 0.1.1's ``plan_screw`` calls it before every time parametrization, and each call adds a new handler to the
    ``toppra`` logger: a process that plans for hours (``perfect_mpc`` plans thousands of moves an episode) collects
    hundreds of thousands, each added after a scan of the whole list (so every plan is slower than the one before),
    and every toppra message would be printed once per handler. The level it sets is kept.
    """
    import toppra

    original = toppra.setup_logging
    if getattr(original, "adds_one_handler", False):
        return

    def setup_logging(level="WARN"):
        logger = logging.getLogger("toppra")
        if logger.handlers:
            logger.setLevel(level)
        else:
            original(level)

    setup_logging.adds_one_handler = True  # type: ignore[attr-defined]
    toppra.setup_logging = setup_logging


_toppra_logging_once()


class MotionError(RuntimeError):
    def __init__(self, reason: str, message: str):
        super().__init__(f"{reason}: {message}")
        self.reason = reason
        self.message = message


@dataclass
class PlannerConfig:
    joint_vel_scale: float = 1.0
    """fraction of the Panda's joint velocity limits used by planned paths"""
    joint_acc_scale: float = 1.0
    rrt_planning_time: float = 1.0
    """seconds RRTConnect may search when the screw motion fails"""
    settle_steps: int = 1
    """extra control steps holding the last waypoint of every move"""
    gripper_close_steps: int = 6
    gripper_open_steps: int = 5


class PandaMotionPlanner:
    """Plans and executes TCP moves of the env's Panda. One per env; reuse it across episodes."""

    MOVE_GROUP = "panda_hand_tcp"

    def __init__(self, env, cfg: PlannerConfig = PlannerConfig(), on_step: StepCallback | None = None):
        self.env = env
        self.base_env = env.unwrapped
        if self.base_env.control_mode != "pd_joint_pos":
            raise ValueError(
                f"the motion planner drives control_mode='pd_joint_pos', the env uses {self.base_env.control_mode!r}"
            )
        self.cfg = cfg
        self.on_step = on_step
        agent = self.base_env.agent
        links = [link.get_name() for link in self.robot.get_links()]
        joints = [j.get_name() for j in self.robot.get_active_joints()]
        self.planner = mplib.Planner(
            urdf=agent.urdf_path,
            srdf=agent.urdf_path.replace(".urdf", ".srdf"),
            user_link_names=links,
            user_joint_names=joints,
            move_group=self.MOVE_GROUP,
        )
        self.planner.joint_vel_limits = np.asarray(self.planner.joint_vel_limits) * cfg.joint_vel_scale
        self.planner.joint_acc_limits = np.asarray(self.planner.joint_acc_limits) * cfg.joint_acc_scale
        self.sync_base_pose()
        self.gripper_cmd = GRIPPER_OPEN_CMD
        self.use_point_cloud = False
        self.steps = 0
        self.plan_seconds = 0.0

    @property
    def robot(self):
        """The env's robot now (a reset that reconfigures the scene builds a new one)."""
        return self.base_env.agent.robot

    def sync_base_pose(self) -> None:
        p = self.robot.pose.sp
        self.planner.set_base_pose(np.hstack([p.p, p.q]))

    # ------------------------------------------------------------------ obstacles
    def set_obstacle_points(self, pts: np.ndarray | None, radius: float = 0.01) -> None:
        """World-frame points the planned paths must avoid (None or empty clears them)."""
        if pts is None or len(pts) == 0:
            self.use_point_cloud = False
            return
        self.planner.update_point_cloud(np.asarray(pts, dtype=np.float64), radius=radius)
        self.use_point_cloud = True

    # ------------------------------------------------------------------ stepping
    def qpos(self) -> np.ndarray:
        return self.robot.get_qpos().cpu().numpy()[0]

    def _step(self, arm_qpos: np.ndarray) -> tuple:
        action = np.hstack([arm_qpos, self.gripper_cmd]).astype(np.float32)
        out = self.env.step(action)
        self.steps += 1
        if self.on_step is not None:
            self.on_step(action, out)
        return out

    def finger_gap(self) -> float:
        """Distance between the fingers (m): about 0 when closed on nothing."""
        q = self.qpos()
        return float(q[7] + q[8])

    # ------------------------------------------------------------------ moves
    def tcp_world(self) -> np.ndarray:
        """Current TCP position (world)."""
        return self.base_env.agent.tcp_pose.p[0].cpu().numpy().astype(np.float64)

    def move_to_pose(self, pose_world: np.ndarray, collision_aware: bool | None = None, after_step=None) -> int:
        """Move the TCP to a 4x4 world pose. Returns the control steps used; raises ``MotionError``.

        ``after_step(i, n)`` is called after each of the n control steps (for keyframe rendering);
        if it has ``on_path(joint_path)``, that is called first with the planned (n, 7) joint path.
        """
        pose = sapien.Pose(pose_world)
        target = np.concatenate([pose.p, pose.q])
        use_pc = self.use_point_cloud if collision_aware is None else (collision_aware and self.use_point_cloud)
        q0 = self.qpos()
        dt = self.base_env.control_timestep
        t0 = time.perf_counter()
        res = self.planner.plan_screw(target, q0, time_step=dt, use_point_cloud=use_pc)
        if res["status"] != "Success":
            res = self.planner.plan_qpos_to_pose(
                target,
                q0,
                time_step=dt,
                use_point_cloud=use_pc,
                planning_time=self.cfg.rrt_planning_time,
                wrt_world=True,
            )
        self.plan_seconds += time.perf_counter() - t0
        status = str(res["status"])
        if status != "Success":
            reason = "unreachable" if "IK" in status else "planning_failed"
            raise MotionError(reason, f"{status} (target xyz {np.round(pose.p, 3).tolist()})")
        path = res["position"]
        n = len(path)
        if n == 0:  # already there (a move shorter than the planner's resolution): nothing to execute
            return 0
        total = n + self.cfg.settle_steps
        if after_step is not None and hasattr(after_step, "on_path"):
            after_step.on_path(np.asarray(path)[:, :7])
        for i in range(total):
            self._step(path[min(i, n - 1)])
            if after_step is not None:
                after_step(i, total)
        return total

    def set_gripper(self, closed: bool) -> int:
        self.gripper_cmd = GRIPPER_CLOSED_CMD if closed else GRIPPER_OPEN_CMD
        n = self.cfg.gripper_close_steps if closed else self.cfg.gripper_open_steps
        arm = self.qpos()[:7]
        for _ in range(n):
            self._step(arm)
        return n
