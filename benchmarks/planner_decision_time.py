"""Seconds per planning decision of the visual planner (Table 5's defaults), per model and thread count.

    python benchmarks/planner_decision_time.py --episodes 3 --threads 1 2 --ckpt predictive cvae [--json FILE]

For each task and seed (selection seeds 2000+; the test seeds are refused), the episode's first decision is
planned once per (model, thread count): ``visual_planner`` with its defaults (100 samples, up to 4 CEM
iterations), timed around ``act`` (sampling, decomposition, the model's rollouts and the cost). The target of the
fair-tables issue is a median decision of at most 10 s on 2 cores: run it on a quiet machine, since every other
job on the two cores is time taken from it. The decisions are the same whatever the thread count (the chosen
action is printed as a check).
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import torch
import tyro

TASKS = ("HLRelocate-v1", "HLRelocateObstacles-v1", "HLPlaceRoundBowl-v1", "HLPlaceRectBowl-v1")


@dataclass
class Args:
    ckpt: list[str] = field(default_factory=lambda: ["predictive", "cvae"])
    """the planner's models (shipped names or checkpoint paths)"""
    threads: list[int] = field(default_factory=lambda: [2, 1])
    """torch thread counts to time each decision with"""
    tasks: list[str] = field(default_factory=lambda: list(TASKS))
    episodes: int = 3
    """seeds per task"""
    seed: int = 2000
    """first seed (selection seeds 2000+)"""
    json: str | None = None
    """write every decision's time and the medians here"""


def main(args: Args) -> int:
    from policies.evaluate import make_env
    from policies.registry import make_policy

    if args.seed <= 1999 and args.seed + args.episodes - 1 >= 1000:
        raise SystemExit("error: seeds 1000-1999 are the test seeds; use the selection seeds 2000+")
    rows = []
    for ckpt in args.ckpt:
        policy = make_policy("visual_planner", ckpt=ckpt)
        for task in args.tasks:
            wenv = make_env(task, policy.kind, 3)
            for seed in range(args.seed, args.seed + args.episodes):
                actions = []
                for n in args.threads:
                    torch.set_num_threads(n)
                    obs, _ = wenv.reset(seed=seed)
                    policy.reset(wenv.env, seed)
                    obs["camera"] = wenv.camera()
                    t0 = time.perf_counter()
                    d = policy.act(obs, wenv.env)
                    dt = time.perf_counter() - t0
                    actions.append(np.round(np.asarray(d.action), 5).tolist())
                    rows.append(dict(ckpt=ckpt, task=task, seed=seed, threads=n, seconds=dt, iterations=d.iterations))
                    print(f"{ckpt:>10} {task:<24} seed {seed} threads {n}: {dt:6.2f} s, {d.iterations} CEM iterations")
                if any(a != actions[0] for a in actions):
                    print(f"warning: {ckpt} {task} seed {seed}: the thread counts chose different actions: {actions}")
            wenv.close()
    medians = {
        f"{c} threads={n}": float(np.median([r["seconds"] for r in rows if r["ckpt"] == c and r["threads"] == n]))
        for c in args.ckpt
        for n in args.threads
    }
    print("\nmedian seconds per decision:")
    for k, v in medians.items():
        print(f"  {k}: {v:.2f} s")
    if args.json:
        meta = dict(machine=f"{platform.machine()}, {os.cpu_count()} CPUs", torch=torch.__version__)
        with open(args.json, "w") as f:
            json.dump(dict(args=vars(args), medians=medians, decisions=rows, **meta), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args)))
