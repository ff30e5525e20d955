"""What a larger low-level step budget does for a low-level MPC cell: its timed-out episodes rerun with more steps.

    python benchmarks/mpc_step_budget.py runs/eval/table5/perfect_mpc_l1_goal_s1010/HLRelocate-v1 --steps 80 \\
        [--shard K/N] [--report-only] [--json FILE]

The episodes of the evaluation folders (their ``summary.json`` and ``episodes.jsonl``; shards of one cell are fine)
that ran out of their low-level steps are evaluated again, one seed a folder under ``--out``, with the same policy,
options and seeds and ``--max-low-level-steps STEPS`` (``policies.evaluate --resume``: a finished seed is not rerun).
The planner does not see the budget, so a rerun repeats its episode's actions up to the old budget and then goes
on, as far as the episode is a function of its seed; the report checks that prefix for every rerun (each rerun is
the first episode of a fresh process, which can part from its episode where a later episode of a process would not,
docs/notebook/planning.md; it is then a new episode of that seed at the larger budget). An episode solved within the old budget ends there, so the
cell's rate at STEPS is its solved episodes plus the reruns solved, with its Wilson 95% interval, once every timeout
has been rerun; ``exact`` says whether every prefix matched (otherwise the old budget's successes were not replayed
and the rate is an estimate; the report then also gives the floor that counts only the reruns whose prefix matched,
each parted rerun keeping its episode's old outcome). ``--shard K/N`` reruns the timeouts with index % N == K (two
processes side by side); ``--report-only`` reruns nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass

import tyro


@dataclass
class Args:
    eval_dirs: tyro.conf.Positional[list[str]]
    """policies.evaluate output folders of one cell (its summary.json and episodes.jsonl each)"""
    steps: int = 80
    """the larger low-level step budget of the reruns"""
    out: str = "runs/eval/table5/perfect_mpc_step_budget"
    """where the reruns go, one folder per seed (seed_S)"""
    shard: str | None = None
    """K/N: rerun only the timeouts with index % N == K"""
    report_only: bool = False
    """rerun nothing; report the reruns found under --out"""
    json: str | None = None
    """write the report here"""


def _read(eval_dir: str) -> tuple[dict, list[dict]]:
    paths = [os.path.join(eval_dir, f) for f in ("summary.json", "episodes.jsonl")]
    for p in paths:
        if not os.path.exists(p):
            raise SystemExit(f"error: {p} not found (an evaluation folder holds summary.json and episodes.jsonl)")
    return json.load(open(paths[0])), [json.loads(line) for line in open(paths[1]) if line.strip()]


def _shard(spec: str | None) -> tuple[int, int]:
    if spec is None:
        return 0, 1
    try:
        k, n = (int(v) for v in spec.split("/"))
    except ValueError:
        raise SystemExit(f"error: --shard takes K/N, got {spec!r}") from None
    if not 0 <= k < n:
        raise SystemExit(f"error: --shard {spec}: K must be in 0..N-1")
    return k, n


def main(args: Args) -> int:
    from policies.stats import wilson

    k, n = _shard(args.shard)
    summaries, records = [], {}
    for d in args.eval_dirs:
        s, rs = _read(d)
        summaries.append(s)
        for r in rs:
            if r["seed"] in records:
                raise SystemExit(f"error: seed {r['seed']} is in two of the evaluation folders")
            records[r["seed"]] = r
    keys = {(s["policy"], s["env_id"], tuple(s["args"]["opt"]), s["args"]["max_low_level_steps"]) for s in summaries}
    if len(keys) != 1:
        raise SystemExit(f"error: the folders are not one cell (policy, env, options, step budget differ): {sorted(keys)}")
    policy, env_id, opts, budget = keys.pop()
    if args.steps <= budget:
        raise SystemExit(f"error: --steps {args.steps} is not above the cell's budget of {budget} low-level steps")
    timeouts = sorted(s for s, r in records.items() if not r["success"] and r["steps"] >= budget)
    if not args.report_only:
        for s in timeouts[k::n]:
            cmd = [sys.executable, "-m", "policies.evaluate", "--policy", policy, "--env", env_id, "--episodes", "1"]
            cmd += ["--seed", str(s), "--max-low-level-steps", str(args.steps), "--no-videos", "--no-strips", "--resume"]
            cmd += ["--threads", "1", "--quiet", "--opt", *opts, "--out", os.path.join(args.out, f"seed_{s}")]
            print(" ".join(cmd[1:]), flush=True)
            subprocess.run(cmd, check=True)
    reruns = []
    for s in timeouts:
        path = os.path.join(args.out, f"seed_{s}", "episodes.jsonl")
        if not os.path.exists(path):
            continue
        (r,) = [json.loads(line) for line in open(path) if line.strip()]
        old = records[s]["actions"]
        reruns.append(dict(seed=s, success=bool(r["success"]), steps=r["steps"], prefix_equal=r["actions"][: len(old)] == old))
    solved = sum(bool(r["success"]) for r in records.values())
    out = dict(
        eval_dirs=args.eval_dirs,
        policy=policy,
        env_id=env_id,
        options=list(opts),
        seeds=sorted(records),
        episodes=len(records),
        budget=budget,
        successes=solved,
        timeouts=timeouts,
        steps=args.steps,
        reruns=reruns,
        rescued=sum(r["success"] for r in reruns),
        rescued_exact=sum(r["success"] and r["prefix_equal"] for r in reruns),
    )
    print(f"{policy} on {env_id}: {solved}/{len(records)} within {budget} low-level steps, {len(timeouts)} timeouts")
    for r in reruns:
        print(
            f"  seed {r['seed']}: {'solved' if r['success'] else 'not solved'} in {r['steps']} steps"
            f" (first {budget} actions {'equal' if r['prefix_equal'] else 'not equal: a new episode of that seed'})"
        )
    if len(reruns) == len(timeouts):
        total = solved + out["rescued"]
        lo, hi = wilson(total, len(records))
        exact = all(r["prefix_equal"] for r in reruns)
        out.update(successes_at_steps=total, success_rate_at_steps=total / len(records), ci95_at_steps=[lo, hi], exact=exact)
        print(
            f"  within {args.steps} steps: {total}/{len(records)} = {100 * total / len(records):.0f}%"
            f" [{100 * lo:.0f}, {100 * hi:.0f}]" + ("" if exact else " (an estimate: not every prefix matched)")
        )
        # the floor: a rerun that parted from its episode keeps that episode's outcome at the old budget
        floor = solved + out["rescued_exact"]
        lo, hi = wilson(floor, len(records))
        out.update(successes_exact_only=floor, success_rate_exact_only=floor / len(records), ci95_exact_only=[lo, hi])
        if not exact:
            print(
                f"  counting only the exact continuations: {floor}/{len(records)} = {100 * floor / len(records):.0f}%"
                f" [{100 * lo:.0f}, {100 * hi:.0f}]"
            )
    else:
        left = len(timeouts) - len(reruns)
        print(f"  {left} timeout{'s' * (left != 1)} not rerun yet: no rate at {args.steps} steps")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args)))
