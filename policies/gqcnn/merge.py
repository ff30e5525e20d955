"""Join the shards of one grasp dataset (``policies.gqcnn.generate --shard K/N``) into one folder.

    python -m policies.gqcnn.merge --out runs/grasps/main runs/grasps/main_0 runs/grasps/main_1

Every scene keeps its index (scene ``s`` has seed ``seed + s``) and is copied to ``OUT/scenes/``; a scene index
found in two shards is refused with both files named, as are corrupt scene files and shards generated with other
settings (``envs``, ``seed``, ``grasps_per_scene``, ``num_grasps``). ``OUT/manifest.json`` sums the shards' counts.
"""

from __future__ import annotations

import os
import shutil
import sys
from dataclasses import dataclass

import tyro

from demos.writer import host_tag, write_json_atomic
from policies.gqcnn.scenes import SCENES_DIR, GraspDataError, read_scene, scene_files

SAME = ("envs", "seed", "grasps_per_scene", "num_grasps")


@dataclass
class Args:
    shards: tyro.conf.Positional[list[str]]
    """the shards' dataset folders"""
    out: str
    """the joined folder (created; must not exist)"""


def merge(args: Args) -> dict:
    from demos.merge import load_shard_records
    from demos.reader import DatasetError

    try:
        mans = load_shard_records(args.shards, "manifest.json", SAME)
    except DatasetError as e:
        raise SystemExit(f"error: {e}") from None
    owner, grasps, pos = {}, 0, 0
    for d, _ in mans:
        for path in scene_files(d):
            try:
                sc = read_scene(path)
            except GraspDataError as e:
                raise SystemExit(f"error: {e}") from None
            s = int(sc["scene"])
            if s in owner:
                raise SystemExit(f"error: scene {s} is in both {owner[s]} and {path}")
            owner[s] = path
            grasps += len(sc["labels"])
            pos += int(sc["labels"].sum())
    if os.path.exists(args.out):
        raise SystemExit(f"error: {args.out} exists; choose a new --out")
    os.makedirs(os.path.join(args.out, SCENES_DIR))
    for path in owner.values():
        dst = os.path.join(args.out, SCENES_DIR, os.path.basename(path))
        tmp = f"{dst}.{host_tag()}.tmp"
        shutil.copyfile(path, tmp)
        os.replace(tmp, dst)
    first = mans[0][1]
    man = dict(
        first,
        args=dict(first["args"], shard=None, out=args.out),
        grasps=grasps,
        positives=pos,
        positive_rate=pos / max(1, grasps),
        scenes=len(owner),
        unreachable_candidates=sum(m.get("unreachable_candidates", 0) for _, m in mans),
        scene_seconds=sum(m.get("scene_seconds", 0.0) for _, m in mans),
        shard=None,
        merged_from=[os.path.abspath(d) for d, _ in mans],
    )
    man["grasps_per_process_second"] = grasps / man["scene_seconds"] if man["scene_seconds"] else None
    write_json_atomic(os.path.join(args.out, "manifest.json"), man)
    return man


def main(args: Args) -> int:
    m = merge(args)
    print(f"joined {m['scenes']} scenes ({m['grasps']} labelled grasps, {m['positive_rate']:.0%} positive) into {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
