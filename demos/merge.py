"""Build the ManiSkill trajectory files of a dataset, or merge several datasets into one.

    python -m demos.merge DIR                 # (re)write DIR/trajectory.h5 + DIR/trajectory.json
    python -m demos.merge --out NEW DIR1 DIR2  # copy the episodes of DIR1, DIR2 into NEW, renumbered

The ``trajectory.h5/json`` pair is ManiSkill's format (``traj_<id>`` groups with ``actions``,
``env_states``, ``success`` ...; the json holds ``env_info`` and one entry per episode with its
``reset_kwargs``), so ``python -m hl_tasks.replay_trajectory`` (ManiSkill's replay tool with the pack
registered) can replay and convert it.
"""

from __future__ import annotations

import os
import shutil
import sys
from dataclasses import dataclass

import h5py
import tyro

from demos.format import EPISODES_DIR, TRAJECTORY_H5, TRAJECTORY_JSON, episode_filename
from demos.reader import DatasetError, episode_paths, read_episode
from demos.writer import write_json_atomic


def write_maniskill_trajectory(dataset_dir: str, source_desc: str = "hl-tasks motion-planned pick-and-place") -> tuple[str, int]:
    """Write the dataset's episodes as one ManiSkill ``trajectory.h5`` + ``trajectory.json``."""
    paths = episode_paths(dataset_dir)
    if not paths:
        raise DatasetError(f"{dataset_dir}: no episodes to merge")
    out_h5 = os.path.join(dataset_dir, TRAJECTORY_H5)
    tmp_h5 = out_h5 + f".{os.getpid()}.tmp"
    episodes, env_info, sources = [], None, set()
    try:
        with h5py.File(tmp_h5, "w") as out:
            for path in paths:
                ep = read_episode(path, load_images=False)
                meta = ep.meta
                info = dict(env_id=ep.env_id, env_kwargs=meta["env_kwargs"], max_episode_steps=meta["max_episode_steps"])
                if env_info is None:
                    env_info = info
                elif info["env_id"] != env_info["env_id"]:
                    raise DatasetError(
                        f"{path}: env {info['env_id']} differs from {env_info['env_id']}: one ManiSkill file holds one env"
                    )
                sources.add(ep.source)
                with h5py.File(path, "r") as f:
                    f.copy(f["traj"], out, name=f"traj_{ep.episode_index}")
                episodes.append(
                    dict(
                        episode_id=ep.episode_index,
                        episode_seed=ep.seed,
                        reset_kwargs=dict(seed=ep.seed),
                        control_mode=meta["env_kwargs"]["control_mode"],
                        elapsed_steps=ep.num_env_steps,
                        success=ep.success,
                        hl_status=ep.status,
                        hl_source=ep.source,
                    )
                )
        os.replace(tmp_h5, out_h5)
    finally:
        if os.path.exists(tmp_h5):
            os.remove(tmp_h5)
    src = sorted(sources)
    data = dict(
        env_info=env_info,
        source_type="teleoperation" if src == ["teleop"] else "motionplanning",
        source_desc=f"{source_desc} (sources: {', '.join(src)})",
        episodes=episodes,
    )
    write_json_atomic(os.path.join(dataset_dir, TRAJECTORY_JSON), data)
    return out_h5, len(episodes)


def merge_datasets(out_dir: str, inputs: list[str]) -> int:
    """Copy the episodes of several datasets into ``out_dir``, renumbered from 0, then write its trajectory files."""
    os.makedirs(os.path.join(out_dir, EPISODES_DIR), exist_ok=False)
    n = 0
    origin = []
    for d in inputs:
        for path in episode_paths(d):
            read_episode(path, load_images=False)  # refuse corrupt inputs
            dst = os.path.join(out_dir, EPISODES_DIR, episode_filename(n))
            shutil.copyfile(path, dst + ".tmp")
            with h5py.File(dst + ".tmp", "r+") as f:
                f.attrs["episode_index"] = n
            os.replace(dst + ".tmp", dst)
            origin.append(dict(index=n, from_dataset=os.path.abspath(d), from_file=os.path.basename(path)))
            n += 1
    write_json_atomic(os.path.join(out_dir, "merged_from.json"), origin)
    write_maniskill_trajectory(out_dir)
    return n


@dataclass
class Args:
    datasets: tyro.conf.Positional[list[str]]
    """dataset folders"""
    out: str | None = None
    """with several datasets: the new folder to merge them into (episodes renumbered)"""


def main(args: Args) -> int:
    try:
        if args.out is None:
            if len(args.datasets) != 1:
                print("give --out NEW to merge several datasets", file=sys.stderr)
                return 2
            path, n = write_maniskill_trajectory(args.datasets[0])
            print(f"wrote {path} ({n} episodes)")
        else:
            n = merge_datasets(args.out, args.datasets)
            print(f"merged {n} episodes into {args.out}")
    except (DatasetError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
