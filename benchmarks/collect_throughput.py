"""Collection throughput: oracle pick-and-place episodes per second with 64x64 keyframes.

    python benchmarks/collect_throughput.py [--episodes 20] [--maniskill-episodes 10] [--json FILE]

Measures, in one run on this machine:
1. hl-tasks steady-state throughput of ``EpisodeCollector`` (oracle, HLRelocate-v1, the episode
   files written to a temporary folder as ``collect_demos`` does) in 1 process (free to use both
   cores: the CPU renderer's threads overlap the physics), in 1 process pinned to one core, and in
   2 processes pinned to one core each, started together after one warm-up episode each;
2. ManiSkill's own motion-planning demo tool on PickCube-v1 with ``--obs-mode rgb`` (it renders its
   camera at every control step), per episode from the difference of two runs (n and 1 episodes),
   so its start-up is not counted either;
and prints the per-episode speed ratio and the 1 -> 2 process speed-up.
Targets (issue 3): >= 1 episode/s per core, >= 3x ManiSkill's tool per episode, >= 1.7x on 2 processes.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass


@dataclass
class Args:
    episodes: int = 20
    """episodes per hl-tasks worker (after one warm-up episode)"""
    maniskill_episodes: int = 10
    env: str = "HLRelocate-v1"
    json: str = ""
    """also write the figures to this JSON file"""


def _worker(env_id: str, n: int, start_seed: int, cpu, barrier, queue) -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    if cpu is not None:  # this process and its renderer threads on one core
        os.sched_setaffinity(0, {cpu})
    import torch

    torch.set_num_threads(1)
    from demos.writer import write_episode
    from hl_tasks.collection import CollectConfig, EpisodeCollector

    col = EpisodeCollector(CollectConfig(env_id, "oracle"))
    out = tempfile.mkdtemp(prefix="hl_bench_")
    write_episode(out, col.collect(0, 10_000 + start_seed))  # warm-up
    barrier.wait()
    t0 = time.perf_counter()
    ok = 0
    for i in range(n):
        rec = col.collect(i + 1, start_seed + i)
        write_episode(out, rec)
        ok += rec.success
    queue.put((n, time.perf_counter() - t0, ok))


def hl_throughput(env_id: str, n: int, procs: int, pin: bool) -> dict:
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(procs), ctx.Queue()
    cpus = sorted(os.sched_getaffinity(0))
    ps = [
        ctx.Process(target=_worker, args=(env_id, n, 1000 * k, cpus[k % len(cpus)] if pin else None, barrier, queue))
        for k in range(procs)
    ]
    for p in ps:
        p.start()
    res = [queue.get() for _ in ps]
    for p in ps:
        p.join()
    total = sum(r[0] for r in res)
    wall = max(r[1] for r in res)
    return dict(
        processes=procs,
        pinned_one_core_each=pin,
        episodes=total,
        seconds=wall,
        episodes_per_second=total / wall,
        success_rate=sum(r[2] for r in res) / total,
    )


def maniskill_tool_seconds(n: int, cpu: int | None = None) -> float:
    """Wall seconds of ManiSkill's motion-planning tool collecting ``n`` PickCube-v1 episodes (on core ``cpu`` if given)."""
    with tempfile.TemporaryDirectory() as d:
        cmd = [
            sys.executable,
            "-m",
            "mani_skill.examples.motionplanning.panda.run",
            "-e",
            "PickCube-v1",
            "--obs-mode",
            "rgb",
            "--record-dir",
            d,
            "-n",
        ]
        env = dict(os.environ, OMP_NUM_THREADS="1")
        t = time.perf_counter()
        pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
        subprocess.run(cmd + [str(n)], check=True, capture_output=True, env=env, preexec_fn=pin)
        return time.perf_counter() - t


def main(args: Args) -> dict:
    free = hl_throughput(args.env, args.episodes, 1, pin=False)
    one = hl_throughput(args.env, args.episodes, 1, pin=True)
    two = hl_throughput(args.env, args.episodes, 2, pin=True)
    t1 = maniskill_tool_seconds(1)
    tn = maniskill_tool_seconds(args.maniskill_episodes + 1)
    ms_per_ep = (tn - t1) / args.maniskill_episodes
    ours_per_ep = 1.0 / free["episodes_per_second"]
    out = dict(
        machine=dict(cpus=os.cpu_count(), python=sys.version.split()[0]),
        hl_tasks_1proc_unpinned=free,
        hl_tasks_1proc_one_core=one,
        hl_tasks_2proc_one_core_each=two,
        episodes_per_second_per_core=two["episodes_per_second"] / 2,
        speedup_2proc=two["episodes_per_second"] / one["episodes_per_second"],
        maniskill_tool=dict(
            env="PickCube-v1",
            obs_mode="rgb",
            seconds_per_episode=ms_per_ep,
            runs_seconds=(t1, tn),
            episodes=args.maniskill_episodes,
        ),
        hl_seconds_per_episode=ours_per_ep,
        ratio_vs_maniskill=ms_per_ep / ours_per_ep,
    )
    print(
        f"hl-tasks {args.env} oracle, 64x64 keyframes, 1 process: {free['episodes_per_second']:.2f} ep/s "
        f"({ours_per_ep:.2f} s/ep, success {free['success_rate']:.0%}); pinned to one core: {one['episodes_per_second']:.2f} ep/s"
    )
    print(
        f"2 processes, one core each: {two['episodes_per_second']:.2f} ep/s ({out['episodes_per_second_per_core']:.2f} ep/s per core)"
    )
    print(f"ManiSkill motion-planning tool, PickCube-v1 --obs-mode rgb: {ms_per_ep:.2f} s/ep")
    print(f"per-episode speed ratio (ManiSkill s/ep / hl-tasks s/ep, both one process): {out['ratio_vs_maniskill']:.2f}x")
    print(f"speed-up 1 -> 2 processes (one core each): {out['speedup_2proc']:.2f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return out


if __name__ == "__main__":
    import tyro

    main(tyro.cli(Args, description=__doc__))
