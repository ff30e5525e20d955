"""Write one episode file atomically (temporary file, fsync, rename): a crash never leaves half a file."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import h5py
import numpy as np

from demos.format import EPISODES_DIR, FORMAT_NAME, FORMAT_VERSION, SOURCES, episode_filename


@dataclass
class TrajectoryRecord:
    """The ManiSkill part of an episode: control actions and the env state before/after each."""

    actions: list[np.ndarray] = field(default_factory=list)
    env_states: Any = field(default_factory=list)
    """the N + 1 env states: a list of ``{group: {name: (D,)}}`` dicts, or any object whose ``stacked()``
    gives ``{group: {name: (N + 1, D)}}`` (``hl_tasks.sim_state.StateLog``)"""
    terminated: list[bool] = field(default_factory=list)
    truncated: list[bool] = field(default_factory=list)
    success: list[bool] = field(default_factory=list)
    fail: list[bool] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.actions)


@dataclass
class EpisodeRecord:
    env_id: str
    episode_index: int
    seed: int
    source: str
    success: bool
    status: str
    completed: bool
    T: int
    image_size: int
    trajectory: TrajectoryRecord
    hl: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)


def host_tag() -> str:
    """``host-pid``: part of every temporary file name, so writers on different machines sharing a disk never collide."""
    import socket

    return f"{socket.gethostname()}-{os.getpid()}"


def write_states(group: h5py.Group, states) -> None:
    if hasattr(states, "stacked"):
        for kind, arrays in states.stacked().items():
            sub = group.create_group(kind)
            for name, arr in arrays.items():
                sub.create_dataset(name, data=np.asarray(arr, np.float32))
        return
    for kind in ("actors", "articulations"):
        sub = group.create_group(kind)
        names = states[0][kind].keys()
        for name in names:
            sub.create_dataset(name, data=np.stack([s[kind][name] for s in states]).astype(np.float32))


def write_h5_atomic(final: str, fill, copy_of: str | None = None) -> str:
    """Write an HDF5 file at ``final`` atomically: ``fill(h5py.File)`` writes a temporary file, which is
    fsynced and renamed; a crash or an exception never leaves a half file under the final name. With
    ``copy_of`` the temporary file starts as a copy of that file (``fill`` adds to it: an in-place edit)."""
    import shutil

    os.makedirs(os.path.dirname(os.path.abspath(final)), exist_ok=True)
    tmp = os.path.join(os.path.dirname(final), f".{os.path.basename(final)}.{host_tag()}.tmp")
    try:
        if copy_of is not None:
            shutil.copyfile(copy_of, tmp)
        with h5py.File(tmp, "a" if copy_of is not None else "w") as f:
            fill(f)
            f.flush()
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, final)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return final


def write_episode(out_dir: str, rec: EpisodeRecord) -> str:
    """Write ``rec`` as ``out_dir/episodes/ep_XXXXXX.h5``; returns the path."""
    if rec.source not in SOURCES:
        raise ValueError(f"unknown source {rec.source!r}; expected one of {SOURCES}")

    def fill(f: h5py.File) -> None:
        traj = f.create_group("traj")
        tr = rec.trajectory
        acts = np.asarray(tr.actions, dtype=np.float32).reshape(len(tr), -1)
        traj.create_dataset("actions", data=acts)
        for key in ("terminated", "truncated", "success", "fail"):
            traj.create_dataset(key, data=np.asarray(getattr(tr, key), dtype=bool))
        write_states(traj.create_group("env_states"), tr.env_states)
        hl = f.create_group("hl")
        for key, value in rec.hl.items():
            arr = np.asarray(value)
            big = arr.ndim >= 2 and arr.size > 4096
            hl.create_dataset(key, data=arr, compression="gzip" if big else None, compression_opts=4 if big else None)
        attrs = dict(
            format=FORMAT_NAME,
            format_version=FORMAT_VERSION,
            env_id=rec.env_id,
            episode_index=rec.episode_index,
            seed=rec.seed,
            source=rec.source,
            success=bool(rec.success),
            status=rec.status,
            completed=bool(rec.completed),
            T=rec.T,
            image_size=rec.image_size,
            meta_json=json.dumps(rec.meta, sort_keys=True, default=_json_default),
        )
        for k, v in attrs.items():
            f.attrs[k] = v

    return write_h5_atomic(os.path.join(out_dir, EPISODES_DIR, episode_filename(rec.episode_index)), fill)


def write_json_atomic(path: str, data: Any) -> None:
    tmp = f"{path}.{host_tag()}.tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2, sort_keys=True, default=_json_default)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if hasattr(o, "__dataclass_fields__"):
        from dataclasses import asdict

        return asdict(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
