"""Training throughput of every family: the shared loop against the trainers it replaced, in one run.

    git worktree add /tmp/before 5af99c0          # the last commit with the per-family trainers
    python benchmarks/train_throughput.py --before /tmp/before --out docs/bench/train_throughput.json \
        --bc runs/bc/relocate_state --predictive runs/data/random40 --gqcnn runs/grasps/bench --transporter runs/demos/round20

Each trainer runs twice as a fresh process, for K and for 2K steps (``--steps-<family>``), with validation only at
the end, on one thread; its throughput is ``K / (T(2K) - T(K))``, so start-up, data loading and the final
validation cancel out. Trainers alternate (before, after, before, after) so a drift of the machine hits both.
Prints and writes steps/s of each and the ratio after / before (the target: >= 0.9).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import tyro


@dataclass
class Args:
    before: str
    """a checkout of the commit before the shared loop (git worktree add /tmp/before 5af99c0)"""
    out: str = "docs/bench/train_throughput.json"
    bc: str | None = None
    """converted BC folder (python -m policies.bc.convert)"""
    predictive: str | None = None
    """keyframe dataset (python -m hl_tasks.collect_demos --policy random)"""
    gqcnn: str | None = None
    """grasp dataset (python -m policies.gqcnn.generate)"""
    transporter: str | None = None
    """oracle demos of the round bowl"""
    steps_bc: int = 2000
    """K of the BC trainer: each trainer runs K and 2K steps"""
    steps_predictive: int = 20
    steps_gqcnn: int = 100
    steps_transporter: int = 30
    repeats: int = 1


def commands(fam: str, data: str, out: str, steps: int) -> tuple[list[str], list[str]]:
    """(before, after) argument lists of one family's trainer, validation at the end only."""
    big = str(10 * steps)
    if fam == "bc":
        old = [
            "policies.train_bc",
            "--model",
            "bc_state",
            "--data",
            data,
            "--head-hidden",
            "256",
            "--lr",
            "1e-3",
            "--ignore-velocities",
            "--toggle-weight",
            "10",
            "--eval-every",
            big,
        ]
        new = ["policies.bc.train", "--model", "bc_state", "--data", data, "--eval-every", big]
    elif fam == "predictive":
        old = [
            "policies.train_predictive",
            "--data",
            data,
            "--config",
            "small",
            "--transport",
            "True",
            "--transport-mask",
            "True",
            "--self-feed",
            "True",
            "--last-weight",
            "10",
            "--val-every",
            big,
            "--val-examples",
            "8",
        ]
        new = ["policies.predictive.train", "--data", data, "--config", "small", "--eval-every", big, "--val-examples", "8"]
    elif fam == "gqcnn":
        old = ["policies.gqcnn.train", "--data", data, "--eval-every", big]
        new = ["policies.gqcnn.train", "--data", data, "--eval-every", big]
    elif fam == "transporter":
        old = ["transporter_baseline.train", "--data", data, "--val-every", big]
        new = ["transporter_baseline.train", "--data", data, "--eval-every", big]
    else:
        raise ValueError(fam)
    tail = ["--out", out, "--steps", str(steps), "--threads", "1", "--quiet"]
    return ["-m"] + old + tail, ["-m"] + new + tail


def timed(argv: list[str], cwd: str) -> float:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=cwd)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable] + argv, cwd=cwd, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"error: {' '.join(argv)} in {cwd} failed:\n{r.stderr[-3000:]}")
    return time.perf_counter() - t0


def main(args: Args) -> int:
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    before = os.path.abspath(args.before)
    if not os.path.isdir(os.path.join(before, "policies")):
        raise SystemExit(f"error: {before} is not a checkout of this project")
    fams = {
        k: os.path.abspath(v)
        for k, v in dict(bc=args.bc, predictive=args.predictive, gqcnn=args.gqcnn, transporter=args.transporter).items()
        if v
    }
    if not fams:
        raise SystemExit("error: give at least one dataset (--bc, --predictive, --gqcnn, --transporter)")
    res = {}
    for fam, data in fams.items():
        rates = {"before": [], "after": []}
        K = getattr(args, f"steps_{fam}")
        for _ in range(args.repeats):
            for which, cwd in (("before", before), ("after", here)):
                t = {}
                for k in (K, 2 * K):
                    with tempfile.TemporaryDirectory() as tmp:
                        argv = commands(fam, data, os.path.join(tmp, "run"), k)[0 if which == "before" else 1]
                        t[k] = timed(argv, cwd)
                rates[which].append(K / max(1e-9, t[2 * K] - t[K]))
        b, a = max(rates["before"]), max(rates["after"])
        res[fam] = dict(steps=K, before_steps_per_s=b, after_steps_per_s=a, ratio=a / b, all=rates)
        print(f"{fam:12s} before {b:8.2f} steps/s   after {a:8.2f} steps/s   ratio {a / b:.3f}", flush=True)
    out = dict(
        repeats=args.repeats,
        machine=f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.processor()}",
        threads=1,
        results=res,
        command="python benchmarks/train_throughput.py " + " ".join(sys.argv[1:]),
    )
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
