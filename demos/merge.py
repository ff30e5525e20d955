"""Build the ManiSkill trajectory files of a dataset, or merge several datasets into one.

    python -m demos.merge DIR                 # (re)write DIR/trajectory.h5 + DIR/trajectory.json
    python -m demos.merge --out ALL DIR_0 DIR_1   # join shards (collect_demos --shard K/N): indices and seeds kept
    python -m demos.merge --out NEW DIR1 DIR2 --renumber   # pool unrelated datasets, episodes renumbered from 0

Joining keeps every episode's index (episode ``i`` has seed ``seed + i``), so the joined folder is the dataset an
unsharded run would have written: ``collect_demos --resume`` continues it (the shards' manifests, which must
agree on every setting, become one), and ``demos.validate`` and ManiSkill's replay read it. Two inputs holding
the same index are refused, with both files named.

The ``trajectory.h5/json`` pair is ManiSkill's format (``traj_<id>`` groups with ``actions``,
``env_states``, ``success`` ...; the json holds ``env_info`` and one entry per episode with its
``reset_kwargs``), so ``python -m hl_tasks.replay_trajectory`` (ManiSkill's replay tool with the pack
registered) can replay and convert it.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from dataclasses import dataclass

import h5py
import tyro

from demos.format import EPISODES_DIR, MANIFEST_JSON, TRAJECTORY_H5, TRAJECTORY_JSON, episode_filename
from demos.reader import DatasetError, episode_index_of, episode_paths, load_manifest, read_episode
from demos.writer import host_tag, write_json_atomic


def write_maniskill_trajectory(dataset_dir: str, source_desc: str = "hl-tasks motion-planned pick-and-place") -> tuple[str, int]:
    """Write the dataset's episodes as one ManiSkill ``trajectory.h5`` + ``trajectory.json``."""
    paths = episode_paths(dataset_dir)
    if not paths:
        raise DatasetError(f"{dataset_dir}: no episodes to merge")
    out_h5 = os.path.join(dataset_dir, TRAJECTORY_H5)
    tmp_h5 = out_h5 + f".{host_tag()}.tmp"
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


RUN_KEYS = ("out", "shard", "num_procs", "backend", "ray_address", "resume", "quiet", "num_episodes")
"""collection arguments that say how a shard ran, not what its episodes are: shards may differ in these"""


def merge_datasets(out_dir: str, inputs: list[str], renumber: bool = False) -> int:
    """Copy the episodes of several datasets into ``out_dir`` and write its trajectory files. By default every
    episode keeps its index (shards of one collection; a collision is refused), with ``renumber`` they are
    numbered from 0 in input order (unrelated datasets)."""
    plan: list[tuple[str, int]] = []
    owner: dict[int, str] = {}
    for d in inputs:
        paths = episode_paths(d)
        if not paths:
            raise DatasetError(f"{d}: no episodes to merge")
        for path in paths:
            read_episode(path, load_images=False)  # refuse corrupt inputs
            idx = len(plan) if renumber else episode_index_of(path)
            if idx in owner:
                raise DatasetError(
                    f"episode index {idx} is in both {owner[idx]} and {path}: these are not shards of one collection "
                    "(pass --renumber to pool unrelated datasets)"
                )
            owner[idx] = path
            plan.append((path, idx))
    manifest = None if renumber else _joined_manifest(inputs, sorted(owner))
    os.makedirs(os.path.join(out_dir, EPISODES_DIR), exist_ok=False)
    origin = []
    for path, idx in plan:
        dst = os.path.join(out_dir, EPISODES_DIR, episode_filename(idx))
        tmp = os.path.join(out_dir, EPISODES_DIR, f".{episode_filename(idx)}.{host_tag()}.tmp")
        shutil.copyfile(path, tmp)
        if renumber:
            with h5py.File(tmp, "r+") as f:
                f.attrs["episode_index"] = idx
        os.replace(tmp, dst)
        origin.append(
            dict(
                index=idx, from_dataset=os.path.abspath(os.path.dirname(os.path.dirname(path))), from_file=os.path.basename(path)
            )
        )
    write_json_atomic(os.path.join(out_dir, "merged_from.json"), origin)
    path, n = write_maniskill_trajectory(out_dir)
    if manifest is not None:
        manifest.update(out=os.path.abspath(out_dir), maniskill_trajectory=os.path.basename(path))
        write_json_atomic(os.path.join(out_dir, MANIFEST_JSON), manifest)
    return n


def check_shards_agree(records: list[tuple[str, dict]], keys) -> None:
    """Refuse shards (folder, record with an ``args`` dict) whose ``args`` differ in one of ``keys``, naming it."""
    first_dir, first = records[0]
    for d, r in records[1:]:
        for k in keys:
            a, b = first["args"].get(k), r["args"].get(k)
            if a != b:
                raise DatasetError(f"{first_dir} and {d} differ in {k} ({a!r} vs {b!r}): not shards of one job")


def load_shard_records(folders: list[str], name: str, keys) -> list[tuple[str, dict]]:
    """Each shard's ``name`` JSON (a manifest or an evaluation summary), checked to agree on ``keys``."""
    out = []
    for d in folders:
        p = os.path.join(d, name)
        if not os.path.exists(p):
            raise DatasetError(f"{d} holds no {name} (an unfinished shard? finish it with --resume)")
        with open(p) as f:
            out.append((d, json.load(f)))
    check_shards_agree(out, keys)
    return out


def _joined_manifest(inputs: list[str], indices: list[int]) -> dict | None:
    """One manifest for the shards of one collection (None when the inputs have none); shards whose settings
    differ are refused with the setting named."""
    mans = [(d, load_manifest(d)) for d in inputs]
    if not all(m for _, m in mans):
        return None
    first = mans[0][1]
    check_shards_agree(mans, [k for k in first["args"] if k not in RUN_KEYS])
    n = max(int(m["args"].get("num_episodes", 0)) for _, m in mans)
    args = dict(first["args"], shard=None, num_episodes=n, num_procs=None, backend=None, ray_address=None)
    return dict(
        args=args,
        seed=first.get("seed"),
        num_episodes=n,
        shard=None,
        env_id=first.get("env_id"),
        policy=first.get("policy"),
        complete=set(range(n)) <= set(indices),
        episodes_found=len(indices),
        merged_from=[os.path.abspath(d) for d in inputs],
    )


@dataclass
class Args:
    datasets: tyro.conf.Positional[list[str]]
    """dataset folders"""
    out: str | None = None
    """the new folder to merge the datasets into (indices kept)"""
    renumber: bool = False
    """number the episodes from 0 in input order (pooling unrelated datasets, whose indices collide)"""


def main(args: Args) -> int:
    try:
        if args.out is None:
            if len(args.datasets) != 1:
                print("error: give --out NEW to merge several datasets", file=sys.stderr)
                return 2
            path, n = write_maniskill_trajectory(args.datasets[0])
            print(f"wrote {path} ({n} episodes)")
        else:
            n = merge_datasets(args.out, args.datasets, renumber=args.renumber)
            print(f"merged {n} episodes into {args.out}")
    except (DatasetError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
