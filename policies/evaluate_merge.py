"""Join the shards of one evaluation (``policies.evaluate --shard K/N``) into one folder with one summary.

    python -m policies.evaluate --policy bc_state --env HLRelocate-v1 --episodes 400 --shard 0/4 --out runs/eval/bc_0
    ...                                                                        (shards 1/4, 2/4, 3/4 elsewhere)
    python -m policies.evaluate_merge --out runs/eval/bc runs/eval/bc_0 runs/eval/bc_1 runs/eval/bc_2 runs/eval/bc_3

The shards must be of the same policy, options, task, first seed and episode budget (their ``summary.json``
says); a seed evaluated in two shards is refused with both files named. ``OUT/episodes.jsonl`` holds every
record (by seed), the strips and videos are copied, and ``OUT/summary.json`` is computed from the joined
records exactly as one unsharded run computes it (the same ``records_digest``).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from dataclasses import dataclass, fields

import tyro

from demos.writer import write_json_atomic
from policies import evaluate as E

SAME = (
    "policy",
    "env",
    "env_kwarg",
    "seed",
    "episodes",
    "opt",
    "max_steps",
    "max_low_level_steps",
    "max_control_steps",
    "allow_train_seeds",
)
"""evaluation arguments every shard must share"""


@dataclass
class Args:
    shards: tyro.conf.Positional[list[str]]
    """the shards' output folders"""
    out: str
    """the joined folder (created; must not hold an evaluation already)"""


def merge(args: Args) -> dict:
    from demos.merge import load_shard_records
    from demos.reader import DatasetError

    try:
        sums = load_shard_records(args.shards, "summary.json", SAME)
    except DatasetError as e:
        raise SystemExit(f"error: {e}") from None
    first = sums[0][1]
    owner: dict[int, str] = {}
    records = []
    for d, _ in sums:
        path = os.path.join(d, "episodes.jsonl")
        for seed, rec in E._finished(path).items():
            if seed in owner:
                raise SystemExit(f"error: seed {seed} is in both {owner[seed]} and {path}")
            owner[seed] = path
            records.append(rec)
    if os.path.exists(os.path.join(args.out, "episodes.jsonl")):
        raise SystemExit(f"error: {args.out} already holds an evaluation; choose another --out")
    os.makedirs(args.out, exist_ok=True)
    for d, _ in sums:
        for sub in ("strips", "videos"):
            if os.path.isdir(os.path.join(d, sub)):
                shutil.copytree(os.path.join(d, sub), os.path.join(args.out, sub), dirs_exist_ok=True)
    records.sort(key=lambda r: r["seed"])
    with open(os.path.join(args.out, "episodes.jsonl"), "w") as f:
        f.writelines(json.dumps(r) + "\n" for r in records)
    from policies.registry import make_policy

    keys = {f.name for f in fields(E.Args)}
    eargs = E.Args(**{k: v for k, v in first["args"].items() if k in keys})
    eargs.shard, eargs.out = None, args.out
    policy = make_policy(eargs.policy, **E.parse_options(eargs.opt))
    s = E.summarize(records, eargs, policy, policy.options)
    want = eargs.episodes
    s.update(
        options_given=first["options_given"],
        train_seed_overlap=[x for _, m in sums for x in m.get("train_seed_overlap", [])],
        unchecked_checkpoints=first.get("unchecked_checkpoints", []),
        args=dict(first["args"], shard=None, out=args.out),
        backend="shards: " + ", ".join(f"{m['args'].get('shard')} ({m.get('backend')})" for _, m in sums),
        workers_lost=sum(m.get("workers_lost", 0) for _, m in sums),
        records_digest=E.records_digest(records),
        merged_from=[os.path.abspath(d) for d, _ in sums],
        complete=len(records) == want,
    )
    write_json_atomic(os.path.join(args.out, "summary.json"), s)
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write(E._markdown(s))
    if len(records) != want:
        print(f"warning: {len(records)} of the {want} episodes are in the shards given", file=sys.stderr)
    return s


def main(args: Args) -> int:
    s = merge(args)
    print(E._markdown(s))
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
