"""Execute one top-down grasp in the simulator and label it: approach, close, lift, shake, still held?

The arm is set (not driven) to a pre-grasp pose above the grasp, solved by inverse kinematics, so a
trial costs only the motions that matter for the label: descend, close, lift and a shake. A trial
starts from a saved scene state and the caller restores it afterwards, so many grasps share one scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien
import torch

from hl_tasks import geometry as G
from hl_tasks.executor import EMPTY_GAP, object_heights, risen_object
from hl_tasks.motion import MotionError, PandaMotionPlanner, PlannerConfig


@dataclass(frozen=True)
class TrialConfig:
    approach_height: float = 0.08
    """the TCP starts this far (m) above the grasp"""
    lift_height: float = 0.12
    shake_offsets: tuple[float, ...] = (0.04, -0.04, 0.0)
    """y offsets (m) of the shake moves after the lift (back and forth, then back to the centre)"""
    min_lift: float = 0.05
    """a held object has risen at least this far (m)"""
    ik_restarts: int = 8


@dataclass
class TrialResult:
    status: str
    """``ok`` (executed, ``label`` says held or not), ``unreachable`` (no IK / no path: not a label)"""
    label: bool = False
    held_kind: str | None = None
    """the object lifted by the grasp (None if nothing)"""
    message: str = ""


class GraspTrialRunner:
    """One per env (``control_mode='pd_joint_pos'``); ``run(tcp_base, yaw)`` executes one grasp."""

    def __init__(self, env, cfg: TrialConfig = TrialConfig()):
        self.env = env
        self.u = env.unwrapped
        self.cfg = cfg
        self.motion = PandaMotionPlanner(env, PlannerConfig(rrt_planning_time=0.2))

    def _teleport(self, tcp_base: np.ndarray, yaw: float) -> bool:
        m = self.motion
        m.sync_base_pose()
        pose = sapien.Pose(G.tcp_down_matrix(tcp_base, yaw))  # base frame: the planner's IK frame
        status, sols = m.planner.IK(np.concatenate([pose.p, pose.q]), G.REST_QPOS.copy(), n_init_qpos=self.cfg.ik_restarts)
        if status != "Success" or not sols:
            return False
        q = np.asarray(sols[0], dtype=np.float64).copy()
        q[7:] = 0.04  # fingers open
        robot = self.u.agent.robot
        robot.set_qpos(torch.as_tensor(q[None], dtype=torch.float32))
        robot.set_qvel(torch.zeros((1, len(q))))
        m.gripper_cmd = 1.0
        m._step(q[:7])  # one control step holding the pose, so the drives take it as their target
        return True

    def run(self, tcp_base, yaw: float) -> TrialResult:
        cfg = self.cfg
        tcp_base = np.asarray(tcp_base, dtype=np.float64)
        before = object_heights(self.u)
        above = tcp_base + np.array([0.0, 0.0, cfg.approach_height])
        if not self._teleport(above, yaw):
            return TrialResult("unreachable", message="no IK solution above the grasp")
        m = self.motion
        try:
            m.move_to_pose(G.tcp_down_matrix(G.base_to_world(tcp_base), yaw), collision_aware=False)
            m.set_gripper(True)
            lifted = tcp_base + np.array([0.0, 0.0, cfg.lift_height])
            m.move_to_pose(G.tcp_down_matrix(G.base_to_world(lifted), yaw), collision_aware=False)
            for dy in cfg.shake_offsets:
                m.move_to_pose(G.tcp_down_matrix(G.base_to_world(lifted + np.array([0.0, dy, 0.0])), yaw), collision_aware=False)
        except MotionError as e:
            return TrialResult("unreachable", message=str(e))
        kind = risen_object(self.u, before, cfg.min_lift)
        held = m.finger_gap() > EMPTY_GAP and kind is not None
        return TrialResult("ok", label=bool(held), held_kind=kind if held else None)
