"""Execute keyframe sequences (decomposed pick-and-places or babbling) with motion planning.

The scene camera is rendered only at the keyframes ``I_0..I_T``: this is the cheap path on a CPU
(rendering every control step costs ~25 ms a step). The result says what happened: ``ok``, or a
failure reason from ``FAILURE_REASONS``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hl_tasks import geometry as G
from hl_tasks.decomposer import GRIPPER_CLOSED, PRIMITIVES, Decomposition
from hl_tasks.motion import MotionError, PandaMotionPlanner, PlannerConfig

FAILURE_REASONS = ("unreachable", "planning_failed", "grasp_missed", "object_dropped", "timeout")
"""``unreachable``: no IK solution for a keyframe; ``planning_failed``: no path found;
``grasp_missed``: the fingers closed on nothing; ``object_dropped``: the object fell out of the
gripper before the release; ``timeout``: the control-step budget ran out. After the first two and
``timeout`` the sequence stops (``completed`` is False); after a missed grasp or a drop it goes on."""

EMPTY_GAP = 0.004  # finger gap (m) below which the gripper holds nothing


@dataclass
class ExecutorConfig:
    render: bool = True
    """render the scene camera at every keyframe"""
    obstacle_aware: bool = False
    """plan the travel moves around the points seen in the first depth frame"""
    obstacle_exclusion_radius: float = 0.09
    """points this close (xy, m) to the pick or the place are not obstacles (the object, the bowl)"""
    obstacle_min_height: float = 0.008
    max_env_steps: int = 500
    """control-step budget of one sequence"""
    recover_on_failure: bool = True
    """after an aborted sequence, open the gripper and go back to the rest pose"""
    planner: PlannerConfig = field(default_factory=PlannerConfig)


@dataclass
class ExecutionResult:
    status: str
    """``ok`` or one of FAILURE_REASONS (the first failure seen)"""
    completed: bool
    """every keyframe was reached"""
    message: str
    rgb: np.ndarray | None
    """(K, H, W, 3) uint8 keyframe images, K = keyframes reached (T + 1 when completed)"""
    depth: np.ndarray | None
    """(K, H, W) int16 depth in millimetres"""
    keyframes_reached: int
    frame_env_steps: np.ndarray
    """(K,) control steps executed when each keyframe image was taken"""
    env_steps: int
    plan_seconds: float
    seconds: float
    events: list[str] = field(default_factory=list)
    held_kind: str | None = None
    """the object that rose with the gripper at the lift and was still held at the place (None if none;
    only with ``primitives``)"""

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class KeyframeExecutor:
    """Drives one env through keyframes; holds one motion planner, reused across sequences."""

    def __init__(self, env, cfg: ExecutorConfig = ExecutorConfig(), on_step=None):
        self.env = env
        self.base_env = env.unwrapped
        self.cfg = cfg
        self.motion = PandaMotionPlanner(env, cfg.planner, on_step=on_step)

    @property
    def on_step(self):
        return self.motion.on_step

    @on_step.setter
    def on_step(self, fn):
        self.motion.on_step = fn

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        out = self.base_env.render_scene_camera()
        return out["rgb"][0].cpu().numpy(), out["depth"][0, ..., 0].cpu().numpy()

    def _capture(self, frames: "_Frames") -> None:
        """Start rendering a keyframe; it is fetched at the next capture or at ``frames.flush()``,
        so that the CPU renderer works while the simulation steps on."""
        frames.flush()
        self.base_env.begin_scene_capture()
        frames.pending = (self.base_env, self.motion.steps)

    def _obstacle_points(self, depth_mm: np.ndarray, keep_out_xy: list[np.ndarray]) -> np.ndarray:
        cam = self.base_env.scene_camera_geometry()
        d = G.depth_to_meters(depth_mm)
        jj, ii = np.meshgrid(np.arange(cam.height), np.arange(cam.width), indexing="ij")
        pts = cam.pixel_to_world(np.stack([ii + 0.5, jj + 0.5], -1), d).reshape(-1, 3)
        valid = (d.reshape(-1) > 0) & (pts[:, 2] > G.TABLE_Z + self.cfg.obstacle_min_height)
        for xy in keep_out_xy:
            w = G.base_to_world(np.r_[xy, 0.0])[:2]
            valid &= np.linalg.norm(pts[:, :2] - w, axis=1) > self.cfg.obstacle_exclusion_radius
        pts = pts[valid]
        # fill the space under each seen surface point down to the table, so the planner sees volumes
        cols = [pts]
        for f in (0.66, 0.33):
            q = pts.copy()
            q[:, 2] = G.TABLE_Z + (pts[:, 2] - G.TABLE_Z) * f
            cols.append(q)
        return np.concatenate(cols)

    def execute(
        self,
        keyframes: np.ndarray,
        primitives: np.ndarray | None = None,
        check_grasp: bool = True,
        first_frame: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> ExecutionResult:
        """Reach ``keyframes[1:]`` in order (``keyframes[0]`` is the current state ``s0``).

        ``primitives[t]`` names the primitive of step ``t`` (indices into ``decomposer.PRIMITIVES``);
        with it, the gripper is checked after the lift (grasp missed) and before the release (drop).
        ``first_frame`` (rgb, depth) is the image ``I_0`` when the caller rendered it already.
        """
        cfg = self.cfg
        t_start = time.perf_counter()
        m = self.motion
        m.sync_base_pose()
        m.steps, m.plan_seconds = 0, 0.0
        m.gripper_cmd = 1.0 if keyframes[0][4] < 0.5 else -1.0
        frames = _Frames()
        events = []
        status, message = "ok", ""
        if first_frame is not None:
            frames.add(first_frame[0], first_frame[1], 0)
        elif cfg.render or cfg.obstacle_aware:
            self._capture(frames)
            if cfg.obstacle_aware:
                frames.flush()
        depths = frames.depth
        if cfg.obstacle_aware and primitives is not None:
            keep = [
                keyframes[int(np.argmax(primitives == PRIMITIVES.index("descend_pick"))) + 1][:2],
                keyframes[int(np.argmax(primitives == PRIMITIVES.index("descend_place"))) + 1][:2],
            ]
            m.set_obstacle_points(self._obstacle_points(depths[0], keep))
        else:
            m.set_obstacle_points(None)
        reached = 1
        holding = False
        heights0 = object_heights(self.base_env)
        held_kind = None
        completed = True
        # one planned move per run of keyframes of the same primitive; the intermediate keyframes
        # are rendered when the TCP has covered their share of the run
        prims = primitives if primitives is not None else np.arange(len(keyframes) - 1)
        runs = []
        for t in range(1, len(keyframes)):
            if (
                runs
                and primitives is not None
                and prims[t - 1] == prims[runs[-1][-1] - 1]
                and _collinear(keyframes[runs[-1][-1]] - keyframes[runs[-1][-1] - 1], keyframes[t] - keyframes[t - 1])
            ):
                runs[-1].append(t)
            else:
                runs.append([t])
        for run in runs:
            prim = PRIMITIVES[int(primitives[run[0] - 1])] if primitives is not None else None
            prev, k = keyframes[run[0] - 1], keyframes[run[-1]]
            try:
                if m.steps >= cfg.max_env_steps:
                    raise MotionError("timeout", f"{m.steps} control steps used before keyframe {run[0]}")
                if (k[4] >= 0.5) != (prev[4] >= 0.5):
                    m.set_gripper(k[4] >= 0.5)
                if np.any(np.abs(k[:4] - prev[:4]) > 1e-9):
                    collide = prim in ("above_pick", "above_place", "retreat")
                    hook = _RunRenderer(self, run, frames) if cfg.render and len(run) > 1 else None
                    m.move_to_pose(G.tcp_down_matrix(G.base_to_world(k[:3]), k[3]), collision_aware=collide, after_step=hook)
                    if hook is not None:
                        hook.finish()
            except MotionError as e:
                status, message, completed = e.reason, e.message, False
                events.append(f"keyframe {run[0]}: {e}")
                break
            reached += len(run)
            if check_grasp and prim == "lift":
                holding = m.finger_gap() > EMPTY_GAP
                held_kind = risen_object(self.base_env, heights0) if holding else None
                if not holding and status == "ok":
                    status, message = "grasp_missed", f"finger gap {m.finger_gap() * 1000:.1f} mm after the lift"
                    events.append(f"keyframe {run[-1]}: {message}")
            if check_grasp and prim == "descend_place" and holding and k[4] >= GRIPPER_CLOSED and m.finger_gap() <= EMPTY_GAP:
                if status == "ok":
                    status, message = "object_dropped", "the gripper closed on nothing before the release"
                    events.append(f"keyframe {run[-1]}: {message}")
                holding = False
                held_kind = None
            if cfg.render and (len(run) == 1 or np.all(np.abs(k[:4] - prev[:4]) <= 1e-9)):
                for _ in run:
                    self._capture(frames)
        frames.flush()
        if not completed and cfg.recover_on_failure:
            try:
                m.set_obstacle_points(None)
                m.set_gripper(False)
                m.move_to_pose(G.tcp_down_matrix(G.base_to_world(keyframes[0][:3]), keyframes[0][3]), collision_aware=False)
            except MotionError as e:
                events.append(f"recovery: {e}")
        return ExecutionResult(
            status=status,
            completed=completed,
            message=message,
            rgb=np.stack(frames.rgb) if frames.rgb and cfg.render else None,
            depth=np.stack(frames.depth) if frames.depth and cfg.render else None,
            keyframes_reached=reached,
            frame_env_steps=np.asarray(frames.steps, dtype=np.int32),
            env_steps=m.steps,
            plan_seconds=m.plan_seconds,
            seconds=time.perf_counter() - t_start,
            events=events,
            held_kind=held_kind,
        )

    def execute_decomposition(self, dec: Decomposition, first_frame=None) -> ExecutionResult:
        return self.execute(dec.keyframes(), dec.step_primitive, check_grasp=True, first_frame=first_frame)


def object_heights(base_env) -> dict[str, float]:
    """World z of every object of an hl-tasks env (single sub-environment)."""
    return {k: float(a.pose.p[0, 2]) for k, a in getattr(base_env, "objects", {}).items()}


def risen_object(base_env, before: dict[str, float], min_rise: float = 0.02) -> str | None:
    """The object that rose most since ``before`` (at least ``min_rise`` m), i.e. the one in the gripper."""
    now = object_heights(base_env)
    rise = {k: now[k] - before[k] for k in before}
    if not rise:
        return None
    k = max(rise, key=rise.get)
    return k if rise[k] >= min_rise else None


@dataclass
class _Frames:
    rgb: list = field(default_factory=list)
    depth: list = field(default_factory=list)
    steps: list = field(default_factory=list)
    pending: tuple | None = None

    def add(self, rgb, depth, step) -> None:
        self.flush()
        self.rgb.append(rgb)
        self.depth.append(depth)
        self.steps.append(step)

    def flush(self) -> None:
        if self.pending is None:
            return
        env, step = self.pending
        self.pending = None
        out = env.finish_scene_capture()
        self.add(out["rgb"][0].cpu().numpy(), out["depth"][0, ..., 0].cpu().numpy(), step)


def _collinear(d1: np.ndarray, d2: np.ndarray) -> bool:
    """Two keyframe displacements (x, y, z, yaw, gripper) along one straight move."""
    if d1[4] != 0 or d2[4] != 0:
        return False
    a, b = d1[:4], d2[:4]
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return bool(na > 0 and nb > 0 and a @ b / (na * nb) > 0.9999)


class _RunRenderer:
    """Renders keyframes ``run[:-1]`` as the planned move passes them, then the run's last keyframe.

    A keyframe at fraction f of the run is taken at the first control step whose waypoint has covered
    fraction f of the path's joint-space length (a screw motion is straight in task space, so this
    tracks the TCP closely without querying the simulator every step).
    """

    def __init__(self, ex: KeyframeExecutor, run, frames: "_Frames"):
        self.ex, self.frames = ex, frames
        self.thresholds = [(i + 1) / len(run) for i in range(len(run) - 1)]
        self.done = 0
        self.progress = None

    def on_path(self, joint_path: np.ndarray) -> None:
        seg = np.linalg.norm(np.diff(joint_path, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.progress = cum / cum[-1] if cum[-1] > 1e-12 else np.linspace(0.0, 1.0, len(cum))

    def __call__(self, i: int, n: int) -> None:
        if self.done >= len(self.thresholds):
            return
        prog = self.progress[min(i, len(self.progress) - 1)] if self.progress is not None else (i + 1) / n
        while self.done < len(self.thresholds) and prog >= self.thresholds[self.done] - 1e-3:
            self._grab()

    def _grab(self):
        self.ex._capture(self.frames)
        self.done += 1

    def finish(self) -> None:
        while self.done < len(self.thresholds):
            self._grab()
        self._grab()  # the run's last keyframe
