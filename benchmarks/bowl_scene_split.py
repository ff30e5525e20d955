"""An evaluation of a bowl task split by what its scenes leave ambiguous to a policy that does not see the goal.

    python benchmarks/bowl_scene_split.py runs/eval/table6/transporter_s1000/HLPlaceRoundBowl-v1 [--json FILE]

The bowl tasks' target is the sponge or the football, and a distractor may be the other of the two. A policy
without the goal image (the plain Transporter) cannot tell which of them to put into the bowl; with one target
kind on the table, it can. For each episode of the evaluation (its ``episodes.jsonl``) the scene is rebuilt from
its seed (a reset, no rollout) and the episodes are split by whether both target kinds are on the table; success
is reported per part with its Wilson 95% interval.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass

import tyro


@dataclass
class Args:
    eval_dir: tyro.conf.Positional[str]
    """a policies.evaluate output folder of a bowl task (its summary.json and episodes.jsonl)"""
    json: str | None = None
    """write the split here"""


def main(args: Args) -> int:
    import gymnasium as gym

    import hl_tasks  # noqa: F401
    from hl_tasks.objects import TARGET_KINDS
    from policies.stats import wilson

    summary_path, records_path = (os.path.join(args.eval_dir, f) for f in ("summary.json", "episodes.jsonl"))
    for p in (summary_path, records_path):
        if not os.path.exists(p):
            raise SystemExit(f"error: {p} not found (an evaluation folder holds summary.json and episodes.jsonl)")
    summary = json.load(open(summary_path))
    env_id = summary["env_id"]
    if "Bowl" not in env_id:
        raise SystemExit(f"error: {env_id} is not a bowl task")
    records = [json.loads(line) for line in open(records_path) if line.strip()]
    env = gym.make(env_id, obs_mode="none", sim_backend="physx_cpu", render_goal_at_reset=False)
    parts: dict[str, list[bool]] = {"one target kind on the table": [], "both target kinds on the table": []}
    seeds: dict[str, list[int]] = {k: [] for k in parts}
    for r in records:
        env.reset(seed=r["seed"])
        kinds = set(env.unwrapped._layouts[0].placements)
        key = "both target kinds on the table" if set(TARGET_KINDS) <= kinds else "one target kind on the table"
        parts[key].append(bool(r["success"]))
        seeds[key].append(r["seed"])
    env.close()
    out = dict(eval_dir=args.eval_dir, policy=summary["policy"], env_id=env_id, parts={})
    print(f"{summary['policy']} on {env_id}, {len(records)} episodes:")
    for k, v in parts.items():
        n, s = len(v), sum(v)
        lo, hi = wilson(s, n) if n else (0.0, 0.0)
        out["parts"][k] = dict(successes=s, episodes=n, ci95=[lo, hi], seeds=seeds[k])
        print(f"  {k}: {s}/{n}" + (f" = {100 * s / n:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]" if n else ""))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args)))
