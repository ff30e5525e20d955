"""Grasp datasets on disk (``python -m policies.gqcnn.generate`` writes them): one ``OUT/scenes/scene_XXXXXX.npz`` per
scene (crops, gripper depths, labels, grasps, the held object, the depth image, the scene seed and task), read
back one by one or concatenated; and the grasp camera's depth image of a scene."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from demos.writer import host_tag
from hl_tasks import geometry as G

SCENES_DIR = "scenes"
HELD_NONE = ""


@dataclass
class SceneGrasps:
    scene: int
    seed: int
    env_id: str
    depth: np.ndarray  # (H, W) float32 m
    grasps: np.ndarray  # (n, 4) u, v, phi, depth
    crops: np.ndarray  # (n, 32, 32) float32
    labels: np.ndarray  # (n,) uint8
    held: list[str] = field(default_factory=list)
    unreachable: int = 0
    seconds: float = 0.0


def scene_path(out: str, scene: int) -> str:
    return os.path.join(out, SCENES_DIR, f"scene_{scene:06d}.npz")


def grasp_depth_image(env) -> tuple[np.ndarray, G.CameraGeometry]:
    """The grasp camera's depth image (m) and geometry."""
    u = env.unwrapped
    out = u.render_scene_camera(rgb=False, depth=True, camera_uid=G.VIEW_CAMERA_UID)
    return G.depth_to_meters(out["depth"][0].cpu().numpy()).astype(np.float32), u.scene_camera_geometry(G.VIEW_CAMERA_UID)


def write_scene(out: str, sg: SceneGrasps) -> str:
    path = scene_path(out, sg.scene)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + f".{host_tag()}.tmp.npz"
    np.savez_compressed(
        tmp,
        scene=sg.scene,
        seed=sg.seed,
        env_id=sg.env_id,
        depth=(sg.depth * 1000).round().astype(np.int16),
        grasps=sg.grasps.astype(np.float32),
        crops=sg.crops.astype(np.float32),
        gripper_depth=sg.grasps[:, 3].astype(np.float32),
        labels=sg.labels,
        held=np.asarray(sg.held, dtype="U16"),
        unreachable=sg.unreachable,
        seconds=sg.seconds,
    )
    os.replace(tmp, path)
    return path


class GraspDataError(RuntimeError):
    pass


SCENE_KEYS = ("scene", "seed", "env_id", "crops", "gripper_depth", "labels", "grasps", "held")


def read_scene(path: str) -> dict:
    """One scene file as a dict of arrays; raises ``GraspDataError`` naming the file if it is unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in SCENE_KEYS if k not in z.files]
            if missing:
                raise GraspDataError(f"{path}: missing arrays {missing}")
            d = {k: z[k] for k in z.files}
    except GraspDataError:
        raise
    except Exception as e:  # zip errors, truncation, bad headers
        raise GraspDataError(f"{path}: cannot read scene file ({type(e).__name__}: {e})") from e
    n = len(d["labels"])
    if d["crops"].shape[0] != n or d["gripper_depth"].shape[0] != n or d["grasps"].shape[0] != n:
        raise GraspDataError(f"{path}: {n} labels but {d['crops'].shape[0]} crops / {d['grasps'].shape[0]} grasps")
    return d


def scene_files(out: str) -> list[str]:
    folder = os.path.join(out, SCENES_DIR)
    if not os.path.isdir(folder):
        raise GraspDataError(f"{out}: no '{SCENES_DIR}/' folder: not a grasp dataset (python -m policies.gqcnn.generate)")
    return sorted(os.path.join(folder, n) for n in os.listdir(folder) if n.startswith("scene_") and n.endswith(".npz"))


def load_dataset(out: str) -> dict:
    """All scenes of a dataset concatenated: crops, gripper_depth, labels, held, scene (per grasp)."""
    parts = [read_scene(p) for p in scene_files(out)]
    if not parts:
        raise GraspDataError(f"{out}: the dataset has no scenes")
    cat = lambda k: np.concatenate([p[k] for p in parts])  # noqa: E731
    scene = np.concatenate([np.full(len(p["labels"]), int(p["scene"])) for p in parts])
    env_id = np.concatenate([np.full(len(p["labels"]), str(p["env_id"])) for p in parts])
    seed = np.concatenate([np.full(len(p["labels"]), int(p["seed"])) for p in parts])
    return dict(
        crops=cat("crops"),
        gripper_depth=cat("gripper_depth"),
        labels=cat("labels"),
        held=cat("held"),
        grasps=cat("grasps"),
        scene=scene,
        env_id=env_id,
        seed=seed,
    )
