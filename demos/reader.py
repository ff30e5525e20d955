"""Read hl-tasks datasets: episode files, and the folder that holds them."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, Iterator

import h5py
import numpy as np

from demos.format import EPISODE_RE, EPISODES_DIR, FORMAT_NAME, REQUIRED_ATTRS


class DatasetError(RuntimeError):
    """A dataset file that is missing, truncated, corrupt or not in the hl-tasks format (named in the message)."""


@dataclass
class Episode:
    path: str
    env_id: str
    episode_index: int
    seed: int
    source: str
    success: bool
    status: str
    completed: bool
    T: int
    image_size: int
    meta: dict[str, Any]
    hl: dict[str, np.ndarray]
    actions: np.ndarray
    num_env_steps: int

    @property
    def rgb(self) -> np.ndarray:
        return self.hl["rgb"]

    @property
    def depth(self) -> np.ndarray:
        return self.hl["depth"]


def read_episode(path: str, load_images: bool = True) -> Episode:
    """Read one episode file; raises ``DatasetError`` naming the file if it cannot be read."""
    try:
        with h5py.File(path, "r") as f:
            missing = [a for a in REQUIRED_ATTRS if a not in f.attrs]
            if missing:
                raise DatasetError(f"{path}: missing attributes {missing} (not a complete hl-tasks episode)")
            if f.attrs["format"] != FORMAT_NAME:
                raise DatasetError(f"{path}: format {f.attrs['format']!r} is not {FORMAT_NAME!r}")
            hl = {}
            for key in f["hl"].keys():
                if not load_images and key in ("rgb", "depth", "goal_rgb", "goal_depth"):
                    continue
                hl[key] = f["hl"][key][()]
            a = dict(f.attrs)
            return Episode(
                path=path,
                env_id=str(a["env_id"]),
                episode_index=int(a["episode_index"]),
                seed=int(a["seed"]),
                source=str(a["source"]),
                success=bool(a["success"]),
                status=str(a["status"]),
                completed=bool(a["completed"]),
                T=int(a["T"]),
                image_size=int(a["image_size"]),
                meta=json.loads(a["meta_json"]),
                hl=hl,
                actions=f["traj"]["actions"][()],
                num_env_steps=int(f["traj"]["actions"].shape[0]),
            )
    except DatasetError:
        raise
    except (OSError, KeyError, ValueError) as e:
        raise DatasetError(f"{path}: cannot read episode ({type(e).__name__}: {e})") from e


def episode_paths(dataset_dir: str) -> list[str]:
    """Episode files of a dataset folder, in index order (temporary files are not episodes)."""
    ep_dir = os.path.join(dataset_dir, EPISODES_DIR)
    if not os.path.isdir(ep_dir):
        raise DatasetError(f"{dataset_dir}: no '{EPISODES_DIR}/' folder: not an hl-tasks dataset")
    names = sorted(n for n in os.listdir(ep_dir) if EPISODE_RE.match(n))
    return [os.path.join(ep_dir, n) for n in names]


def episode_index_of(path: str) -> int:
    m = EPISODE_RE.match(os.path.basename(path))
    if not m:
        raise DatasetError(f"{path}: not an episode file name (ep_XXXXXX.h5)")
    return int(m.group(1))


def iter_episodes(dataset_dir: str, load_images: bool = True) -> Iterator[Episode]:
    for p in episode_paths(dataset_dir):
        yield read_episode(p, load_images=load_images)


def load_manifest(dataset_dir: str) -> dict:
    from demos.format import MANIFEST_JSON

    path = os.path.join(dataset_dir, MANIFEST_JSON)
    if not os.path.exists(path):
        return {}
    with open(path) as f:
        return json.load(f)


TIMING_KEYS = ("seconds", "plan_seconds")
"""meta entries that measure the machine, not the episode"""


def episode_digest(path: str) -> str:
    """A hash of everything an episode file records except how long it took (``TIMING_KEYS``): every dataset's
    bytes, the attributes and the meta. Two runs of the same seed on any backend give the same digest."""
    import hashlib

    h = hashlib.sha256()
    try:
        with h5py.File(path, "r") as f:

            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    h.update(name.encode())
                    h.update(np.ascontiguousarray(obj[()]).tobytes())

            f.visititems(visit)
            attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
    except OSError as e:
        raise DatasetError(f"{path}: not a readable episode file ({e})") from e
    meta = json.loads(attrs.pop("meta_json", "{}"))
    for k in TIMING_KEYS:
        meta.pop(k, None)
    attrs.pop("seconds", None)
    h.update(json.dumps(dict(attrs=attrs, meta=meta), sort_keys=True, default=str).encode())
    return h.hexdigest()
