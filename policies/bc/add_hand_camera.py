"""Add the eye-in-hand camera's images (or the fovea's) to converted BC episodes, by replaying their recorded sim states.

    python -m policies.bc.add_hand_camera --data runs/bc/relocate_v3 --num-procs 2
    python -m policies.bc.add_hand_camera --data runs/bc/relocate_v3 --num-procs 2 --view fovea

Every converted episode stores ManiSkill's sim state at every step (``traj/env_states``). This resets the BC
env with the episode's seed and the view's camera (``--view hand``: the eye-in-hand camera,
``hl_tasks.geometry.HAND_CAMERA_*``; ``--view fovea``: the scene camera at 3x the resolution, cut to the window
around the TCP, ``policies.bc.env.render_fovea``), sets each recorded state and renders the view, and writes
``traj/{view}_rgb`` (N+1, H, W, 3) uint8 and ``traj/{view}_depth`` (N+1, H, W) int16 mm into the episode (a copy is written and renamed over it: an interrupted run leaves every
episode whole, and a rerun skips the episodes that have the images). Before it trusts a replay it renders the
scene camera at the first and every ``--check-every``-th step and compares it with the recorded frame: an
episode whose replay does not reproduce its images is reported and left unchanged (the run then fails).

Episodes the BC dataset does not train on (conversions that did not succeed and are not DAgger rollouts)
are skipped unless ``--all``. (``python -m policies.bc.convert --hand-camera`` records the view while it
converts; this is for episodes converted without it.)
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from dataclasses import dataclass

import numpy as np

from policies.bc import env as E


@dataclass
class Args:
    data: str
    """folder of converted episodes (``python -m policies.bc.convert``)"""
    view: str = "hand"
    """which view to add: ``hand`` (the eye-in-hand camera) or ``fovea`` (the window around the TCP at 3x the
    scene camera's resolution); ``policies.bc.env.VIEWS``"""
    num_procs: int = 1
    """worker processes (each one simulator and renderer)"""
    check_every: int = 10
    """compare the replayed scene camera with the recorded frame at the first and every N-th step"""
    tolerance: float = 1.0
    """largest mean absolute RGB difference (0-255) of a checked frame that counts as reproduced"""
    all: bool = False
    """also episodes the BC dataset skips (failed conversions)"""
    num_episodes: int | None = None
    """only the first N episodes (in file order)"""
    quiet: bool = False


class ReplayMismatch(RuntimeError):
    """A recorded state that does not re-render to the recorded scene image."""


def _states_at(group, i: int) -> dict:
    import torch

    return {k: {n: torch.as_tensor(group[k][n][i])[None] for n in group[k]} for k in ("actors", "articulations")}


_ENV = None


def _init(env_id: str, view: str = "hand") -> None:
    global _ENV
    import torch

    torch.set_num_threads(1)
    _ENV = E.make_bc_env(env_id, hand_camera=view == "hand", fovea=view == "fovea")


def hand_images(env, path: str, check_every: int, tolerance: float, view: str = "hand") -> tuple[np.ndarray, np.ndarray, float]:
    """The view's (``hand`` or ``fovea``) RGB and depth at every recorded state of the converted episode at ``path``,
    and the largest checked scene-image difference; raises ``ReplayMismatch`` above ``tolerance``."""
    import h5py

    from policies.bc.data import read_bc_episode

    ep = read_bc_episode(path, load_images=False)
    u = env.unwrapped
    if ep["attrs"].get("env_id") != u.spec.id:
        raise ReplayMismatch(f"{path}: a {ep['attrs'].get('env_id')} episode, the replay env is {u.spec.id}")
    env.reset(seed=ep["seed"])
    rgb, depth, worst = [], [], 0.0
    with h5py.File(path, "r") as f:
        t = f["traj"]
        n = len(t["obs"])
        for i in range(n):
            u.set_state_dict(_states_at(t["env_states"], i))
            if i % check_every == 0:
                scene, _ = E.render_frame(env)
                diff = float(np.abs(scene.astype(np.int16) - t["rgb"][i].astype(np.int16)).mean())
                worst = max(worst, diff)
                if diff > tolerance:
                    raise ReplayMismatch(f"{path}: step {i}: the replayed scene camera differs from the recorded frame by {diff:.2f} "
                                         f"(mean |RGB|, tolerance {tolerance}); the recorded states do not reproduce this episode")
            r, d = E.RENDER_VIEW[view](env)
            rgb.append(r)
            depth.append(d)
    return np.stack(rgb), np.stack(depth), worst


def write_hand_images(path: str, rgb: np.ndarray, depth: np.ndarray, view: str = "hand") -> None:
    """Write the view's images into the episode at ``path`` through a renamed copy (the file is never half written)."""
    from demos.writer import write_h5_atomic

    def fill(f):
        t = f["traj"]
        for k in (f"{view}_rgb", f"{view}_depth"):
            if k in t:
                del t[k]
        t.create_dataset(f"{view}_rgb", data=rgb, compression="gzip", compression_opts=4)
        t.create_dataset(f"{view}_depth", data=depth, compression="gzip", compression_opts=4)

    real = os.path.realpath(path)  # DAgger folders link the demos: write the file, keep the link
    write_h5_atomic(real, fill, copy_of=real)


def _work(job: tuple[str, int, float, str]) -> tuple[str, str | None, float]:
    path, check_every, tol, view = job
    try:
        rgb, depth, worst = hand_images(_ENV, path, check_every, tol, view)
    except ReplayMismatch as e:
        return path, str(e), float("nan")
    write_hand_images(path, rgb, depth, view)
    return path, None, worst


def needs_hand_images(path: str, include_all: bool, view: str = "hand") -> bool:
    import h5py

    from policies.bc.data import read_bc_episode

    e = read_bc_episode(path, load_images=False)
    if not include_all and not e["success"] and not e["teacher_labels"]:
        return False
    with h5py.File(path, "r") as f:
        return f"{view}_rgb" not in f["traj"]


def run(args: Args, log=print) -> dict:
    from tqdm import tqdm

    from policies.bc.data import bc_episode_paths, read_bc_episode

    view = E.check_views((args.view,))[0]
    paths = bc_episode_paths(args.data)
    if args.num_episodes is not None:
        paths = paths[: args.num_episodes]
    todo = [p for p in paths if needs_hand_images(p, args.all, view)]
    log(f"{len(todo)} of {len(paths)} episodes need the {view} view")
    failed, worst = [], 0.0
    jobs = [(p, args.check_every, args.tolerance, view) for p in todo]
    env_id = str(read_bc_episode(todo[0], load_images=False)["attrs"]["env_id"]) if todo else None
    pool = mp.get_context("spawn").Pool(args.num_procs, initializer=_init, initargs=(env_id, view)) if args.num_procs > 1 and todo else None
    if pool is None and todo:
        _init(env_id, view)
    try:
        it = pool.imap_unordered(_work, jobs) if pool is not None else map(_work, jobs)
        for path, err, w in tqdm(it, total=len(jobs), desc=f"{view} view", disable=args.quiet, dynamic_ncols=True):
            if err:
                failed.append(err)
                log(err)
            else:
                worst = max(worst, w)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return dict(episodes=len(paths), written=len(todo) - len(failed), failed=failed, worst_scene_difference=worst)


def main(args: Args) -> int:
    res = run(args)
    print(f"wrote the {args.view} view into {res['written']} episodes; largest checked scene-image difference "
          f"{res['worst_scene_difference']:.3f}; {len(res['failed'])} failed")
    return 1 if res["failed"] else 0


if __name__ == "__main__":
    import tyro

    sys.exit(main(tyro.cli(Args, description=__doc__)))
