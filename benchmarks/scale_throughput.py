"""Scale-out speed: the real commands' throughput on 1 and 2 workers, locally and on Ray, in one run.

    python benchmarks/scale_throughput.py [--collect-episodes 30] [--eval-episodes 100] [--jobs collect evaluate] [--json FILE]

Runs, one after another on this machine (nothing else should be running):
1. ``hl_tasks.collect_demos`` (oracle, HLRelocate-v1): this process; 2 local processes; 1 Ray actor; 2 Ray actors
   (one local Ray cluster with ``num_cpus=2``, started once before the Ray runs and not timed);
2. ``policies.evaluate`` (``bc_state`` on HLRelocate-v1, test seeds 1000+): serial; ``--num-procs 2``; 1 and 2
   Ray actors.
3. the same workers alone in a subprocess pinned to one core (``sched_setaffinity`` before any import, so the
   renderer's threads share that core): the rate of one worker that uses exactly one CPU, as a Ray actor with
   ``num_cpus=1`` is accounted; ``efficiency`` = the 2-worker steady rate / twice that rate.
Each run is timed from the call to its return (workers' start-up, env and policy building, every file written by
the driver: what a user waits for), and its steady rate is taken between its first and last finished episode
(start-up excluded). Every run's episodes are hashed (``episode_digest``, ``records_digest``) and must be
identical across runs. Prints, and with ``--json`` writes, seconds, episodes/s and the speed-ups.
Targets (the scale-out issue): 2 Ray actors >= 1.8x one for collection and for evaluation; ``--num-procs 2``
>= 1.8x serial for evaluation.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass

import tyro


@dataclass
class Args:
    collect_episodes: int = 30
    eval_episodes: int = 100
    env: str = "HLRelocate-v1"
    policy: str = "bc_state"
    jobs: tuple[str, ...] = ("collect", "evaluate")
    """which jobs to measure (a JSON file already holding the other job's figures keeps them)"""
    json: str = ""
    """also write the figures to this JSON file"""


def _timed(fn, finished: list[float]):
    t0 = time.perf_counter()
    out = fn()
    wall = time.perf_counter() - t0
    steady = (len(finished) - 1) / (finished[-1] - finished[0]) if len(finished) > 1 else None
    return out, wall, steady


def collect_runs(a: Args, tmp: str, configs) -> dict:
    from demos.reader import episode_digest, episode_paths
    from hl_tasks import collect_demos as C

    out = {}
    for name, kw in configs:
        finished: list[float] = []
        real = C.run_indexed

        def spy(spec, todo, backend, on_done, _real=real, _finished=finished):  # time each finished episode
            return _real(spec, todo, backend, lambda done: (on_done(done), _finished.append(time.perf_counter())))

        C.run_indexed = spy
        try:
            d = os.path.join(tmp, f"collect_{name}")
            _, wall, steady = _timed(
                lambda d=d, kw=kw: C.run_collection(
                    C.Args(env=a.env, num_episodes=a.collect_episodes, out=d, quiet=True, **kw), log=lambda *_: None
                ),
                finished,
            )
        finally:
            C.run_indexed = real
        digest = "".join(episode_digest(p) for p in episode_paths(d))
        out[name] = dict(
            seconds=wall, episodes_per_second=a.collect_episodes / wall, steady_episodes_per_second=steady, digest=digest
        )
        print(f"collect {name:>8}: {wall:7.1f} s, {a.collect_episodes / wall:.3f} ep/s (steady {steady:.3f})", flush=True)
    return out


def eval_runs(a: Args, tmp: str, configs) -> dict:
    from policies import evaluate as E

    out = {}
    for name, kw in configs:
        finished: list[float] = []
        real = E.run_indexed

        def spy(spec, todo, backend, on_done, _real=real, _finished=finished):
            return _real(spec, todo, backend, lambda done: (on_done(done), _finished.append(time.perf_counter())))

        E.run_indexed = spy
        try:
            d = os.path.join(tmp, f"eval_{name}")
            args = E.Args(
                policy=a.policy, env=a.env, episodes=a.eval_episodes, out=d, quiet=True, videos=False, strips=False, **kw
            )
            s, wall, steady = _timed(lambda args=args: E.evaluate(args), finished)
        finally:
            E.run_indexed = real
        out[name] = dict(
            seconds=wall,
            episodes_per_second=a.eval_episodes / wall,
            steady_episodes_per_second=steady,
            digest=s["records_digest"],
            success_rate=s["success_rate"],
        )
        print(f"eval    {name:>8}: {wall:7.1f} s, {a.eval_episodes / wall:.3f} ep/s (steady {steady:.3f})", flush=True)
    return out


ONE_CORE = """
import os, sys, time
os.sched_setaffinity(0, {0})
os.environ["OMP_NUM_THREADS"] = "1"
from dataclasses import asdict
job, env, policy, n = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
if job == "collect":
    from hl_tasks.collect_demos import Args, CollectWorker
    w = CollectWorker(asdict(Args(env=env)))
else:
    from policies.evaluate import Args, EpisodeWorker
    w = EpisodeWorker(asdict(Args(policy=policy, env=env, videos=False, strips=False)), 1)
w(0)
t0 = time.perf_counter()
for i in range(1, n + 1):
    w(i)
print(n / (time.perf_counter() - t0))
"""


def one_core_rate(a: Args, job: str, n: int) -> float:
    import subprocess

    r = subprocess.run([sys.executable, "-c", ONE_CORE, job, a.env, a.policy, str(n)], capture_output=True, text=True, check=True)
    rate = float(r.stdout.strip().splitlines()[-1])
    print(f"{job:7} one core: {rate:.3f} ep/s", flush=True)
    return rate


def main(a: Args) -> int:
    import ray

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    local = [("serial", {}), ("procs2", dict(num_procs=2))]
    rays = [("ray1", dict(backend="ray", num_procs=1)), ("ray2", dict(backend="ray", num_procs=2))]
    runs = dict(collect=collect_runs, evaluate=eval_runs)
    figures = {}
    with tempfile.TemporaryDirectory() as tmp:
        for job in a.jobs:
            figures[job] = runs[job](a, tmp, local)
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
        for job in a.jobs:
            figures[job] |= runs[job](a, tmp, rays)
        ray.shutdown()
    res = {}
    if a.json and os.path.exists(a.json):
        with open(a.json) as f:
            res = json.load(f)
    res["machine"] = f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.processor() or platform.system()}"
    for job in a.jobs:
        r = figures[job]
        one = one_core_rate(a, job, 10 if job == "collect" else 20)
        res[job] = dict(
            args=dict(episodes=a.collect_episodes if job == "collect" else a.eval_episodes, env=a.env, policy=a.policy),
            runs=r,
            identical=len({v["digest"] for v in r.values()}) == 1,
        )
        res[job]["speedup"] = dict(
            ray2_over_ray1=r["ray1"]["seconds"] / r["ray2"]["seconds"],
            procs2_over_serial=r["serial"]["seconds"] / r["procs2"]["seconds"],
            steady_ray2_over_ray1=r["ray2"]["steady_episodes_per_second"] / r["ray1"]["steady_episodes_per_second"],
            steady_procs2_over_serial=r["procs2"]["steady_episodes_per_second"] / r["serial"]["steady_episodes_per_second"],
            one_core_episodes_per_second=one,
            serial_cores_worth=r["serial"]["steady_episodes_per_second"] / one,
            efficiency_ray2=r["ray2"]["steady_episodes_per_second"] / (2 * one),
            efficiency_procs2=r["procs2"]["steady_episodes_per_second"] / (2 * one),
        )
        for v in r.values():
            v.pop("digest")
    print(json.dumps({j: dict(identical=res[j]["identical"], **res[j]["speedup"]) for j in a.jobs}, indent=2))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
