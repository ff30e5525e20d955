"""Collect one episode (one high-level example) of a policy and record it in the dataset format.

An episode is: reset with its seed, render ``I_0``, ask the policy for a pick-and-place (or a
babbling sequence), decompose and execute it with the motion planner while recording every control
action and env state (ManiSkill's trajectory format), and keep the keyframe images.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace

import gymnasium as gym
import numpy as np

from demos.writer import EpisodeRecord, TrajectoryRecord
from hl_tasks import geometry as G
from hl_tasks.actions import ActionError, HighLevelAction
from hl_tasks.decomposer import DecomposerConfig, actions_from_keyframes
from hl_tasks.executor import ExecutorConfig, KeyframeExecutor
from hl_tasks.low_level_sequences import RETREAT_STEPS, ForesightBabblingConfig, foresight_keyframes
from hl_tasks.objects import BOWL_KINDS
from hl_tasks.oracles import grasp_of, oracle_action
from hl_tasks.random_policies import BabblingConfig, RandomPickPlaceConfig, babbling_keyframes, random_pick_place
from hl_tasks.sim_state import StateLog
from hl_tasks.wrappers import HighLevelConfig, default_executor_config, plan_pick_place

POLICIES = ("oracle", "random", "babbling", "foresight")
NO_STAGE = -1  # babbling frames belong to no pick-and-place stage
FORESIGHT_STEPS_PER_KEYFRAME = 40
"""control-step budget per keyframe of a ``foresight`` episode: with the executor's 500 (a pick-and-place's), 444 of
1,000 episodes of T = 33 ran out before the retreat, the frame the data exists for"""


@dataclass(frozen=True)
class CollectConfig:
    env_id: str
    policy: str = "oracle"
    image_size: int = G.DEFAULT_IMAGE_SIZE
    T: int = 20
    pick_object_prob: float = 0.8
    pick_jitter: float = 0.01
    place_in_bowl_prob: float = 0.0
    view_camera_size: int | None = None
    """also create the high-resolution view camera (teleop)"""

    def env_kwargs(self) -> dict:
        """The kwargs of ``gym.make`` (also stored in the ManiSkill json, for replays)."""
        kw = dict(
            obs_mode="none",
            control_mode="pd_joint_pos",
            reward_mode="sparse",
            sim_backend="physx_cpu",
            sensor_configs={G.SCENE_CAMERA_UID: dict(width=self.image_size, height=self.image_size)},
        )
        if self.view_camera_size:
            kw["view_camera_size"] = int(self.view_camera_size)
        return kw


def foresight_config(T: int) -> ForesightBabblingConfig:
    """The ``foresight`` babbling of ``T`` low-level steps: (T - RETREAT_STEPS) / 15 visual-foresight candidates,
    then the retreat."""
    cfg = ForesightBabblingConfig()
    h = cfg.sequence.horizon
    k, rest = divmod(T - RETREAT_STEPS, h)
    if k < 1 or rest:
        raise ValueError(
            f"--policy foresight runs candidates of {h} low-level steps, then the {RETREAT_STEPS}-step retreat: "
            f"T must be {RETREAT_STEPS} + k * {h} (e.g. {cfg.T}), got {T}"
        )
    return replace(cfg, segments=k)


def make_collection_env(cfg: CollectConfig):
    import hl_tasks  # noqa: F401

    return gym.make(cfg.env_id, **cfg.env_kwargs())


_HEAP_FROZEN = False


def freeze_startup_heap() -> None:
    """Move every object alive now (the imported modules: torch, SAPIEN, mplib) out of the garbage collector's
    reach, so that the full ``gc.collect()`` ManiSkill runs at every scene rebuild (each reset here) walks only
    the objects made since: 0.3 s a reset becomes ~0.1 ms. Nothing alive now is ever freed by a cycle
    collection afterwards, so call it in a worker after its imports and before its env exists."""
    import gc

    global _HEAP_FROZEN
    if _HEAP_FROZEN:  # once a process: a later freeze would also pin what the first env and its episodes made
        return
    _HEAP_FROZEN = True
    gc.collect()
    gc.freeze()


class EpisodeCollector:
    """Holds one env and one executor; ``collect(index, seed)`` returns an ``EpisodeRecord``."""

    def __init__(self, cfg: CollectConfig, source: str | None = None):
        if cfg.policy not in POLICIES:
            raise ValueError(f"unknown policy {cfg.policy!r}; expected one of {POLICIES}")
        self.cfg = cfg
        self.source = source or cfg.policy
        freeze_startup_heap()
        self.env = make_collection_env(cfg)
        self.hl_cfg = HighLevelConfig(decomposer=DecomposerConfig(T=cfg.T))
        ex_cfg: ExecutorConfig = default_executor_config(self.env)
        if cfg.policy == "foresight":  # 33 short moves and the retreat need more than a pick-and-place's budget
            ex_cfg = replace(ex_cfg, max_env_steps=max(ex_cfg.max_env_steps, FORESIGHT_STEPS_PER_KEYFRAME * (cfg.T + 1)))
        self.executor = KeyframeExecutor(self.env, ex_cfg, on_step=self._on_step)
        self._traj: TrajectoryRecord | None = None

    def close(self) -> None:
        self.env.close()

    def _on_step(self, action, out) -> None:
        if self._traj is None:
            return
        _, _, terminated, truncated, info = out
        t = self._traj
        t.actions.append(np.asarray(action, dtype=np.float32))
        t.env_states.append()
        t.terminated.append(bool(np.asarray(terminated).reshape(-1)[0]))
        t.truncated.append(bool(np.asarray(truncated).reshape(-1)[0]))
        t.success.append(bool(np.asarray(info["success"]).reshape(-1)[0]))
        t.fail.append(bool(np.asarray(info.get("fail", False)).reshape(-1)[0]))

    def _foresight_start(self, rng: np.random.RandomState) -> tuple[float, float, float] | None:
        """Half the ``foresight`` episodes start above one of the scene's objects (its grasp point and yaw, jittered
        by ``pick_jitter``), so that autograsp closes on something; None: a random start."""
        u = self.env.unwrapped
        kinds = [k for k in u.active_kinds() if k not in BOWL_KINDS]
        if not kinds or rng.rand() >= 0.5:
            return None
        xy, yaw = grasp_of(u, kinds[int(rng.randint(len(kinds)))])
        xy = xy + rng.normal(0, self.cfg.pick_jitter, 2)
        return float(xy[0]), float(xy[1]), float(yaw)

    def collect(self, index: int, seed: int, action: HighLevelAction | None = None, reset: bool = True) -> EpisodeRecord:
        """Collect episode ``index`` with ``seed``; ``action`` overrides the policy (teleop).

        ``reset=False`` continues from a reset the caller made with the same seed just before.
        """
        cfg = self.cfg
        t0 = time.perf_counter()
        env = self.env
        if reset:
            env.reset(seed=seed)
        u = env.unwrapped
        self._traj = TrajectoryRecord(env_states=StateLog(env))  # bound to this reset's scene
        self._traj.env_states.append()
        rng = np.random.RandomState(seed + 7919)  # the policy's own randomness, fixed by the episode seed
        cam = u.scene_camera_geometry()
        hl: dict[str, np.ndarray] = {}
        nan6 = np.full(6, np.nan)
        try:
            if cfg.policy in ("babbling", "foresight") and action is None:
                if cfg.policy == "babbling":
                    keys = babbling_keyframes(rng, BabblingConfig(T=cfg.T))
                else:
                    keys = foresight_keyframes(rng, foresight_config(cfg.T), self._foresight_start(rng))
                # move (recorded in the trajectory, not as a frame) to the babbling start
                self.executor.motion.sync_base_pose()
                self.executor.motion.move_to_pose(
                    G.tcp_down_matrix(G.base_to_world(keys[0][:3]), keys[0][3]), collision_aware=False
                )
                steps_before = len(self._traj)  # control steps recorded before I_0
                res = self.executor.execute(keys, None, check_grasp=False)
                s0, a_low = actions_from_keyframes(keys)
                hl.update(action_base=nan6, action_world=nan6, action_pixels=np.full((2, 2), np.nan), heights=np.full(2, np.nan))
                stages = np.full(cfg.T, NO_STAGE, np.int8)
                hl.update(step_stage=stages, step_primitive=stages.copy(), frame_stage=np.full(cfg.T + 1, NO_STAGE, np.int8))
                frame_steps = res.frame_env_steps + steps_before
            else:
                first = self.executor.render()
                if action is None:
                    action = (
                        oracle_action(env)
                        if cfg.policy == "oracle"
                        else random_pick_place(
                            env,
                            rng,
                            RandomPickPlaceConfig(
                                pick_object_prob=cfg.pick_object_prob,
                                pick_jitter=cfg.pick_jitter,
                                place_in_bowl_prob=cfg.place_in_bowl_prob,
                            ),
                        )
                    )
                plan = plan_pick_place(action, first[1], cam, self.hl_cfg)
                res = self.executor.execute_decomposition(plan.decomposition, first_frame=first)
                dec = plan.decomposition
                s0, a_low, keys = dec.s0, dec.a_low, dec.keyframes()
                a_base = action.to_array()
                a_world = a_base.copy()
                a_world[[0, 1]] = G.base_to_world(np.r_[a_base[:2], 0.0])[:2]
                a_world[[3, 4]] = G.base_to_world(np.r_[a_base[3:5], 0.0])[:2]
                hl.update(
                    action_base=a_base,
                    action_world=a_world,
                    action_pixels=action.to_pixels(cam),
                    heights=np.array([plan.pick_z, plan.place_z]),
                )
                hl.update(
                    step_stage=dec.step_stage.astype(np.int8),
                    step_primitive=dec.step_primitive.astype(np.int8),
                    frame_stage=dec.frame_stage.astype(np.int8),
                )
                frame_steps = res.frame_env_steps
        except ActionError as e:
            raise ActionError(f"episode {index} (seed {seed}): {e}") from e
        info = u.evaluate()
        success = bool(info["success"][0])
        goal = u.get_goal_images()
        hl.update(
            s0=np.asarray(s0, np.float64),
            a_low=np.asarray(a_low, np.float64),
            keyframes=np.asarray(keys, np.float64),
            rgb=res.rgb,
            depth=res.depth.astype(np.int16),
            keyframe_env_step=np.asarray(frame_steps, np.int32),
            goal_rgb=goal["rgb"][0].cpu().numpy(),
            goal_depth=goal["depth"][0, ..., 0].cpu().numpy().astype(np.int16),
        )
        traj, self._traj = self._traj, None
        traj.env_states = traj.env_states.freeze()
        meta = dict(
            env_kwargs=cfg.env_kwargs(),
            max_episode_steps=int(env.spec.max_episode_steps or 0),
            policy=cfg.policy,
            collect_config=asdict(cfg),
            decomposer=asdict(self.hl_cfg.decomposer),
            heights=asdict(self.hl_cfg.heights),
            obstacle_aware=self.executor.cfg.obstacle_aware,
            message=res.message,
            events=res.events,
            seconds=time.perf_counter() - t0,
            plan_seconds=res.plan_seconds,
            env_steps=res.env_steps,
            layout_kinds=u.active_kinds(),
            target=u.target_kind(0),
            camera=dict(K=cam.K.tolist(), extrinsic=cam.extrinsic.tolist()),
        )
        return EpisodeRecord(
            env_id=cfg.env_id,
            episode_index=index,
            seed=seed,
            source=self.source,
            success=success,
            status=res.status,
            completed=res.completed,
            T=cfg.T,
            image_size=cfg.image_size,
            trajectory=traj,
            hl=hl,
            meta=meta,
        )
