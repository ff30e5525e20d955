"""Checkpoints chosen by rollouts: each saved snapshot of a training run evaluated through the harness on the
selection seeds (2000 and up, never the test seeds), the best copied to ``best.pt`` with its numbers.

    python -m policies.bc.train ... --select-by rollouts           # at the end of training
    python -m policies.selection --run runs/bc_train/state --policy bc_state --env HLRelocate-v1 --episodes 20

Ranks by success rate, then by the mean score (steps at the goal, for control policies), then the later step.
The choice and every snapshot's numbers go to ``RUN/selection.json``; the rollouts to ``RUN/selection/``.
"""

from __future__ import annotations

import glob
import json
import os
import sys
from dataclasses import dataclass

import tyro

from policies.train.seeds import SELECT_SEEDS


def rank(row: dict) -> tuple:
    """The order of candidates: success rate, then mean score (control policies), then the later step."""
    return (row["success_rate"], row["avg_score"] or 0.0, row["step"])


def select_after_training(family, args, result: dict) -> dict | None:
    """``--select-by rollouts`` at the end of a training run (``result`` from ``policies.train.fit``); None otherwise
    (or when the run stopped early with ``--stop-at``)."""
    from policies.train.loop import selection_task

    if args.select_by != "rollouts" or result["steps"] != args.steps:
        return None
    policy, env_id = selection_task(family, args)
    kw = getattr(family, "select_eval_kwargs", {})
    return select_by_rollouts(args.out, policy, env_id, args.select_episodes, args.select_last, args.threads, args.quiet, **kw)


def select_by_rollouts(
    run: str, policy: str, env_id: str, episodes: int = 20, last: int = 4, threads: int = 1, quiet: bool = False, **eval_kwargs
) -> dict:
    """Each of the last ``last`` snapshots of ``run`` through the harness (``eval_kwargs``: more ``policies.evaluate.Args``
    fields, e.g. ``max_steps``); the best becomes ``best.pt``."""
    from demos.writer import write_json_atomic
    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate
    from policies.train.checkpoint_io import load_state, save_state

    snaps = sorted(glob.glob(os.path.join(run, "snapshots", "step_*.pt")))[-max(1, last) :]
    if not snaps:
        raise SystemExit(f"error: {run}/snapshots holds no step_*.pt (train with --select-by rollouts to keep them)")
    rows = []
    for path in snaps:
        step = int(os.path.basename(path)[5:-3])
        out = os.path.join(run, "selection", f"{policy}_{env_id}", f"step_{step:07d}")
        s = evaluate(
            EvalArgs(
                policy=policy,
                env=env_id,
                out=out,
                episodes=episodes,
                seed=SELECT_SEEDS.start,
                opt=[f"ckpt={path}"],
                resume=True,
                videos=False,
                strips=False,
                threads=threads,
                quiet=quiet,
                **eval_kwargs,
            )
        )
        errors = {k: n for k, n in s.get("failure_reasons", {}).items() if k.startswith("policy_error")}
        if errors:  # a broken policy is no candidate: say so instead of choosing among zeros
            raise SystemExit(
                f"error: selection of {run}: snapshot step {step} raised in {sum(errors.values())} of {s['episodes']} "
                f"episodes ({out}/episodes.jsonl): {next(iter(errors))}"
            )
        rows.append(
            dict(
                step=step,
                path=path,
                success_rate=s["success_rate"],
                avg_score=s.get("avg_score"),
                episodes=s["episodes"],
                seeds=[SELECT_SEEDS.start, SELECT_SEEDS.start + episodes - 1],
            )
        )
    best = max(rows, key=rank)
    d = load_state(best["path"])
    card = d["extra"].get("card", {})
    card.update(
        selected_by=f"rollouts: success {best['success_rate']:.2f} on {env_id} seeds {best['seeds'][0]}-{best['seeds'][1]}",
        selection=rows,
    )
    d["extra"]["card"] = card
    save_state(os.path.join(run, "best.pt"), d)
    res = dict(policy=policy, env_id=env_id, chosen_step=best["step"], candidates=rows)
    write_json_atomic(os.path.join(run, "selection.json"), res)
    result_path = os.path.join(run, "result.json")
    if os.path.exists(result_path):  # a selection run again after training: the run's result follows it
        with open(result_path) as f:
            result = json.load(f)
        write_json_atomic(result_path, dict(result, selection=res, best_step=best["step"], selected_by="rollouts"))
    return res


@dataclass
class Args:
    run: str
    """a training run's folder (its snapshots/ hold the candidates)"""
    policy: str
    """the registered policy that runs a snapshot (e.g. bc_state)"""
    env: str
    """task id"""
    episodes: int = 20
    """episodes per snapshot, seeds 2000 and up"""
    last: int = 4
    """compare the last this many snapshots"""
    max_steps: int | None = None
    """decisions per episode of a high-level policy (the GQ-CNN's training-time selection uses 1)"""
    threads: int = 1
    quiet: bool = False


def main(args: Args) -> int:
    kw = {} if args.max_steps is None else dict(max_steps=args.max_steps)
    res = select_by_rollouts(args.run, args.policy, args.env, args.episodes, args.last, args.threads, args.quiet, **kw)
    for r in res["candidates"]:
        print(f"step {r['step']:>7}: success {r['success_rate']:.2f}  score {r['avg_score']}")
    print(f"chosen: step {res['chosen_step']} -> {os.path.join(args.run, 'best.pt')}")
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
