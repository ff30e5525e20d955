"""The action sequences of low-level visual MPC, as visual foresight plans them (Ebert et al. 2018).

A candidate is ``nactions`` end-effector displacements ``(dx, dy, dz, dyaw)`` (base frame), each repeated
``repeat`` times, so the horizon is ``nactions * repeat`` low-level steps. The gripper is not sampled: it
follows the anchor's *autograsp* rule, closing when the commanded TCP goes below ``z_close`` (metres above
the table) and staying closed for the rest of the plan. ``expand`` turns a candidate into the
``(horizon, 5)`` low-level actions of ``hl_tasks.wrappers.LowLevelActionWrapper`` (the displacement and the
gripper command, 0 open, 1 closed), with the wrapper's own clipping to the babbling box.

The same sequences, ended by the retreat every pick-and-place of ``hl_tasks.decomposer`` ends with
(``retreat_actions``: open, straight up, to the rest pose, out of the scene camera's view), are the
``foresight`` babbling data (``foresight_keyframes``) a learned model of the MPC trains on: it then predicts
the arm-free frame the goal image shows, as the simulator model renders it for ``perfect_mpc``.

Pure logic (no simulator): the planners, the simulator model and the data collection share it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hl_tasks import geometry as G
from hl_tasks.decomposer import GRIPPER_OPEN, DecomposerConfig, actions_from_keyframes, keyframes_from_actions
from hl_tasks.random_policies import BabblingConfig


@dataclass(frozen=True)
class SequenceConfig:
    nactions: int = 5
    """distinct displacements per candidate (visual foresight: 5)"""
    repeat: int = 3
    """low-level steps each displacement is repeated (visual foresight: 3; horizon 15)"""
    z_close: float = 0.04
    """autograsp: the gripper closes once the commanded TCP is below this height above the table (m)"""
    init_std_fraction: float = 0.5
    """first CEM draw: standard deviation as a fraction of the largest low-level step"""

    def __post_init__(self):
        if self.nactions < 1 or self.repeat < 1:
            raise ValueError(f"nactions and repeat must be >= 1, got {self.nactions} and {self.repeat}")
        lo, hi = BabblingConfig().z_range
        if not lo < self.z_close < hi:
            raise ValueError(f"z_close must lie inside the babbling height range {lo}..{hi} m, got {self.z_close}")

    @property
    def horizon(self) -> int:
        return self.nactions * self.repeat

    @property
    def dim(self) -> int:
        return 4 * self.nactions


def step_limits() -> np.ndarray:
    """The largest low-level displacement per step: dx, dy, dz, dyaw (the babbling data's)."""
    return BabblingConfig().step_limits()


def state_box() -> tuple[np.ndarray, np.ndarray]:
    """The box (x, y, z, yaw; base frame) the low-level wrapper clips its targets to."""
    return BabblingConfig().box()


def close_height_base(cfg: SequenceConfig) -> float:
    """``cfg.z_close`` in the base frame."""
    return G.TABLE_Z - G.ROBOT_BASE_XYZ[2] + cfg.z_close


def expand(x: np.ndarray, state: np.ndarray, cfg: SequenceConfig) -> np.ndarray:
    """Candidates ``(N, 4 * nactions)`` -> low-level actions ``(N, horizon, 5)`` from the commanded
    ``state`` (x, y, z, yaw, gripper). Displacements are as sampled (the wrapper clips the targets); the
    gripper column is the autograsp rule applied to the clipped targets."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    d = np.repeat(x.reshape(n, cfg.nactions, 4), cfg.repeat, axis=1)
    low, high = state_box()
    z_close = close_height_base(cfg)
    pos = np.tile(np.asarray(state[:4], np.float64), (n, 1))
    closed = np.full(n, float(state[4]) >= 0.5)
    out = np.empty((n, cfg.horizon, 5))
    for t in range(cfg.horizon):
        pos = np.clip(pos + d[:, t], low, high)
        closed |= pos[:, 2] < z_close
        out[:, t, :4] = d[:, t]
        out[:, t, 4] = closed
    return out


def targets(state: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The commanded states ``(horizon + 1, 5)`` that low-level ``actions`` (horizon, 5) reach from
    ``state``, clipped as the wrapper clips them (row 0 is ``state``)."""
    low, high = state_box()
    k = np.empty((len(actions) + 1, 5))
    k[0] = state
    for t, a in enumerate(actions):
        k[t + 1, :4] = np.clip(k[t, :4] + a[:4], low, high)
        k[t + 1, 4] = 1.0 if a[4] >= 0.5 else 0.0
    return k


def merge_runs(keyframes: np.ndarray) -> np.ndarray:
    """Keyframes with straight runs of equal steps and one gripper state merged into their endpoints
    (a repeated displacement is one straight move): the simulator model then plans one move per run."""
    keep = [0]
    for t in range(1, len(keyframes)):
        if t + 1 < len(keyframes):
            same_grip = keyframes[t + 1, 4] == keyframes[t, 4] == keyframes[t - 1, 4]
            step_a, step_b = keyframes[t, :4] - keyframes[t - 1, :4], keyframes[t + 1, :4] - keyframes[t, :4]
            if same_grip and np.allclose(step_a, step_b, atol=1e-9):
                continue
        keep.append(t)
    return keyframes[keep]


RETREAT_STEPS = 3
"""low-level steps of ``retreat_actions``"""


def retreat_actions(end: np.ndarray) -> np.ndarray:
    """The retreat (``RETREAT_STEPS``, 5) from the commanded state ``end`` (x, y, z, yaw, gripper): open in place,
    straight up to the travel height, then to the rest pose, gripper open: the decomposer's release and retreat,
    after which the arm is out of the scene camera's view. Not clipped to the box (it runs as keyframes)."""
    end = np.asarray(end, np.float64)
    up = max(DecomposerConfig().travel_z, float(end[2]))  # the decomposer's own travel height
    k = np.array([end, [*end[:4], GRIPPER_OPEN], [*end[:2], up, end[3], GRIPPER_OPEN], [*G.REST_TCP_BASE, 0.0, GRIPPER_OPEN]])
    return actions_from_keyframes(k)[1]


def with_retreat(state: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Low-level actions (N, horizon, 5) from ``state`` -> (N, horizon + RETREAT_STEPS, 5), each ended by the
    retreat from where it leaves the gripper: the query whose last frame a ``foresight``-trained model predicts
    arm-free."""
    return np.stack([np.concatenate([a, retreat_actions(targets(state, a)[-1])]) for a in np.asarray(actions)])


@dataclass(frozen=True)
class ForesightBabblingConfig:
    """Random visual-foresight candidates as training data (visual foresight's collection: random actions biased
    down towards the table, the gripper by autograsp), ``segments`` of them in a row from a random start above
    the workspace, then the retreat. The first segments leave the gripper wherever they end (often holding an
    object: the MPC's decisions mid-carry); the retreat's last frame is arm-free, as the goal image."""

    sequence: SequenceConfig = SequenceConfig()
    segments: int = 2
    down_bias: float = 0.3
    """mean of each displacement's z as a fraction of the largest z step, downwards"""
    start_z: tuple[float, float] = (0.06, 0.16)
    """height range of the random start (m above the table)"""

    @property
    def T(self) -> int:
        return self.segments * self.sequence.horizon + RETREAT_STEPS


def foresight_keyframes(
    rng: np.random.RandomState,
    cfg: ForesightBabblingConfig = ForesightBabblingConfig(),
    start_xy_yaw: tuple[float, float, float] | None = None,
) -> np.ndarray:
    """(cfg.T + 1, 5) keyframes: a start (gripper open; ``start_xy_yaw`` in the base frame, or random in the
    box), ``cfg.segments`` random candidates expanded with autograsp and clipped to the box as the MPC's, then
    the retreat."""
    low, high = state_box()
    sq = cfg.sequence
    start = np.empty(5)
    start[:2] = rng.uniform(low[:2], high[:2])
    start[2] = rng.uniform(*cfg.start_z) + G.TABLE_Z - G.ROBOT_BASE_XYZ[2]
    start[3] = rng.uniform(-np.pi / 2, np.pi / 2)
    if start_xy_yaw is not None:
        start[:2] = np.clip(start_xy_yaw[:2], low[:2], high[:2])
        start[3] = G.wrap_half_pi(start_xy_yaw[2])
    start[4] = GRIPPER_OPEN
    lim = np.tile(step_limits(), sq.nactions)
    mean = np.tile([0.0, 0.0, -cfg.down_bias * step_limits()[2], 0.0], sq.nactions)
    keys = [start[None]]
    for _ in range(cfg.segments):
        x = np.clip(rng.normal(mean, lim * sq.init_std_fraction), -lim, lim)
        keys.append(targets(keys[-1][-1], expand(x[None], keys[-1][-1], sq)[0])[1:])
    keys.append(keyframes_from_actions(keys[-1][-1], retreat_actions(keys[-1][-1]))[1:])
    return np.concatenate(keys)


__all__ = [
    "RETREAT_STEPS",
    "ForesightBabblingConfig",
    "SequenceConfig",
    "close_height_base",
    "expand",
    "foresight_keyframes",
    "merge_runs",
    "retreat_actions",
    "state_box",
    "step_limits",
    "targets",
    "with_retreat",
]
