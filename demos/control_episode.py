"""Closed-loop control episodes (behaviour cloning): one file per episode, as the pick-and-place episodes.

Every control step has the observation before it, the action executed and the expert's action (the label,
the same unless noise was injected), the task's per-step success, and the env state (ManiSkill's layout,
so the actions replay); optionally the scene camera's frame at every step. Written by
``policies.bc.convert`` (oracle demos followed closed loop in the BC setting) and by
``hl_tasks.collect_demos`` for the control tasks (``HLCubeToGoal-v1``'s reactive expert); read by
``policies.bc.data``. Layout of ``episodes/ep_XXXXXX.h5``::

    traj/actions (N, A) float32          traj/expert_actions (N, A) float32
    traj/obs (N + 1, D) float32          traj/success, is_obj_at_goal, terminated, truncated, fail (N,) bool
    traj/env_states/{actors,articulations}/<name> (N + 1, S) float32
    traj/rgb (N + 1, H, W, 3) uint8 and traj/depth (N + 1, H, W) int16 mm (with images; depth where the
    camera gives one)
    attrs: format, format_version, env_id, episode_index, seed, success, success_at_end, num_steps, noise,
           control_mode, control_freq, source, target_kind, labeler, env_kwargs_json, seconds
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

CONTROL_FORMAT = "hl-tasks-bc-episode"
"""the ``format`` attribute of a control episode file"""
CONTROL_FORMAT_VERSION = 1


@dataclass
class ControlEpisode:
    index: int
    seed: int
    env_id: str
    success: bool
    """the task's success at some step (ManiSkill's success_once)"""
    success_at_end: bool
    actions: np.ndarray
    """the executed actions (with any noise): replaying them reproduces the episode"""
    expert_actions: np.ndarray
    """the expert's action at every step (the BC label)"""
    obs: np.ndarray
    rgb: np.ndarray | None
    depth: np.ndarray | None
    """None without images, or where the camera gives no depth (panda-gym's)"""
    at_goal: np.ndarray
    step_success: np.ndarray
    env_states: Any
    """list of state dicts, or an object with ``stacked()`` (``demos.writer.write_states``)"""
    seconds: float
    source: str
    target_kind: str
    control_mode: str
    control_freq: int
    env_kwargs: dict = field(default_factory=dict)
    noise: float = 0.0
    labeler: str = "converter"
    """who gave the labels (the converter's controller, or a task's expert)"""


def write_control_episode(out_dir: str, c: ControlEpisode) -> str:
    """Write ``c`` as ``out_dir/episodes/ep_XXXXXX.h5`` atomically; returns the path."""
    from demos.format import EPISODES_DIR, episode_filename
    from demos.writer import write_h5_atomic, write_states

    def fill(f):
        t = f.create_group("traj")
        t.create_dataset("actions", data=np.asarray(c.actions, np.float32))
        t.create_dataset("expert_actions", data=np.asarray(c.expert_actions, np.float32))
        t.create_dataset("obs", data=np.asarray(c.obs, np.float32))
        n = len(c.actions)
        for key, val in (
            ("success", c.step_success),
            ("is_obj_at_goal", c.at_goal),
            ("terminated", c.step_success),
            ("truncated", np.zeros(n, bool)),
            ("fail", np.zeros(n, bool)),
        ):
            t.create_dataset(key, data=np.asarray(val, bool))
        write_states(t.create_group("env_states"), c.env_states)
        for key, frames in (("rgb", c.rgb), ("depth", c.depth)):
            if frames is not None:
                t.create_dataset(key, data=frames, compression="gzip", compression_opts=4)
        attrs = dict(
            format=CONTROL_FORMAT,
            format_version=CONTROL_FORMAT_VERSION,
            env_id=c.env_id,
            episode_index=c.index,
            seed=c.seed,
            success=bool(c.success),
            success_at_end=bool(c.success_at_end),
            num_steps=n,
            noise=c.noise,
            control_mode=c.control_mode,
            control_freq=c.control_freq,
            source=c.source,
            target_kind=c.target_kind,
            labeler=c.labeler,
            env_kwargs_json=json.dumps(c.env_kwargs),
            seconds=c.seconds,
        )
        for k, v in attrs.items():
            f.attrs[k] = v

    return write_h5_atomic(os.path.join(out_dir, EPISODES_DIR, episode_filename(c.index)), fill)


def read_control_attrs(path: str) -> dict:
    """The attributes of a control episode file (``DatasetError`` naming the file if it is not one)."""
    import h5py

    from demos.reader import DatasetError

    try:
        with h5py.File(path, "r") as f:
            attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
            n = f["traj/actions"].shape[0]
            if f["traj/obs"].shape[0] != n + 1:
                raise DatasetError(f"{path}: {n} actions but {f['traj/obs'].shape[0]} observations (expected {n + 1})")
    except (OSError, KeyError) as e:
        raise DatasetError(f"{path}: not a readable control episode file ({e})") from e
    if attrs.get("format") != CONTROL_FORMAT:
        raise DatasetError(f"{path}: not a control episode (format {attrs.get('format')!r}, expected {CONTROL_FORMAT!r})")
    return attrs
