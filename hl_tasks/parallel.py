"""Run one unit of work per index: in this process, on local worker processes, or on Ray actors.

Every long job of the project (collecting demos, labelling grasp scenes, converting demos, evaluating a
policy) is a list of indices (episode ``i`` has seed ``seed + i``) and a worker: an object built once per
process (env, motion planner, policy) whose ``worker(index)`` returns a picklable result. ``run_indexed``
hands the indices out one at a time to whichever worker is free (dynamic scheduling), and gives every result
to the driver (the calling process) as it arrives: the driver is the only writer of files, so workers on other
machines need no shared disk.

* ``Backend("local", 1)``: the worker runs in this process (no start-up cost);
* ``Backend("local", N)``: N spawned processes;
* ``Backend("ray", N, address)``: N Ray actors (one CPU each) on the cluster at ``address``, or on a local Ray
  started for the job (``num_cpus=N``) when there is none. Ray is the optional ``[cluster]`` extra.

A worker that dies (killed, out of memory, a lost node) is replaced and its index handed out again, so a run
completes with every index done exactly once; an index that kills ``max_retries + 1`` workers stops the run.
A Python exception raised by a worker stops the run too (after the other workers finish their current index,
whose results are delivered), with the worker's traceback in the error: a bug is never retried.

``--shard K/N`` (``parse_shard``, ``shard_of``) splits a job for a scheduler's job array: shard K takes the
indices with ``index % N == K``, so N shards together are exactly the unsharded job.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

BACKENDS = ("local", "ray")


class WorkError(RuntimeError):
    """A run could not finish: a worker raised, an index kept killing its worker, or a backend is missing."""


@dataclass(frozen=True)
class WorkerSpec:
    """How to build a worker: ``factory(*args)``; ``factory`` must be importable by name (a module-level callable)."""

    factory: Callable[..., Any]
    args: tuple = ()

    def build(self):
        return self.factory(*self.args)


@dataclass(frozen=True)
class Backend:
    kind: Literal["local", "ray"] = "local"
    workers: int = 1
    ray_address: str | None = None
    """a running cluster (``ray start --head`` prints it; "auto" finds the local node's); None: a local Ray for the job"""

    def __post_init__(self):
        if self.kind not in BACKENDS:
            raise WorkError(f"unknown backend {self.kind!r}; choose one of: {', '.join(BACKENDS)}")
        if self.workers < 1:
            raise WorkError(f"the number of workers must be at least 1, got {self.workers}")
        if self.ray_address and self.kind != "ray":
            raise WorkError("--ray-address needs --backend ray")

    def describe(self) -> str:
        if self.kind == "ray":
            return f"ray ({self.workers} actor(s), {self.ray_address or 'local cluster'})"
        return "this process" if self.workers == 1 else f"{self.workers} local processes"


@dataclass
class Done:
    """One finished index: the worker's result, where and how long it ran."""

    index: int
    result: Any
    host: str
    pid: int
    seconds: float


@dataclass
class RunStats:
    done: int = 0
    workers_started: int = 0
    workers_lost: int = 0
    """workers that died and were replaced (their indices were handed out again)"""
    errors: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------- shards
def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``"K/N"`` -> ``(K, N)`` with 0 <= K < N; None or "" -> None (the whole job)."""
    if not text:
        return None
    try:
        k, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise WorkError(f"--shard {text!r} is not K/N (for example 0/4: the first of four shards)") from None
    if n < 1 or not 0 <= k < n:
        raise WorkError(f"--shard {text!r}: need 0 <= K < N, got K={k}, N={n}")
    return k, n


def shard_of(indices: Iterable[int], shard: tuple[int, int] | None) -> list[int]:
    """The indices of ``shard`` (all of them for None): ``index % N == K``."""
    if shard is None:
        return list(indices)
    k, n = shard
    return [i for i in indices if i % n == k]


# ----------------------------------------------------------------------------- entry point
def run_indexed(
    spec: WorkerSpec,
    indices: Iterable[int],
    backend: Backend,
    on_done: Callable[[Done], None],
    max_retries: int = 2,
) -> RunStats:
    """Run ``worker(i)`` for every index and call ``on_done`` (in the driver) as each finishes; returns the
    run's statistics, or raises ``WorkError`` once the results that could be delivered have been."""
    todo = list(dict.fromkeys(indices))
    stats = RunStats()
    if not todo:
        return stats
    if backend.kind == "ray":
        _run_ray(spec, todo, backend, on_done, max_retries, stats)
    elif backend.workers == 1:
        _run_inline(spec, todo, on_done, stats)
    else:
        _run_processes(spec, todo, backend.workers, on_done, max_retries, stats)
    if stats.errors:
        raise WorkError("; ".join(stats.errors))
    return stats


def _call(worker, index: int) -> tuple[Any, str, int, float]:
    t0 = time.perf_counter()
    result = worker(index)
    return result, socket.gethostname(), os.getpid(), time.perf_counter() - t0


def _close(worker) -> None:
    close = getattr(worker, "close", None)
    if close is not None:
        close()


def _may_retry(i: int, deaths: dict[int, int], max_retries: int, stats: RunStats, what: str) -> bool:
    """Count a worker lost while on index ``i``; False (and an error recorded) once ``i`` killed too many of them."""
    stats.workers_lost += 1
    deaths[i] = deaths.get(i, 0) + 1
    if deaths[i] > max_retries:
        stats.errors.append(f"index {i} killed {deaths[i]} {what}")
        return False
    return True


def _run_inline(spec: WorkerSpec, todo: list[int], on_done, stats: RunStats) -> None:
    worker = spec.build()
    stats.workers_started = 1
    try:
        for i in todo:
            r, host, pid, dt = _call(worker, i)
            stats.done += 1
            on_done(Done(i, r, host, pid, dt))
    finally:
        _close(worker)


# ----------------------------------------------------------------------------- local processes
def _process_main(spec: WorkerSpec, inbox, outbox) -> None:
    """A worker process: builds the worker, then answers each index from ``inbox`` on its own pipe ``outbox``
    (a pipe per worker, pickled here: a worker killed mid-send can only break its own pipe)."""
    import pickle

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        worker = spec.build()
    except BaseException:
        outbox.send_bytes(pickle.dumps(("error", None, f"building the worker failed:\n{traceback.format_exc()}")))
        return
    try:
        while True:
            i = inbox.recv()
            if i is None:
                break
            try:
                msg = pickle.dumps(("done", i, _call(worker, i)))
            except BaseException:
                outbox.send_bytes(pickle.dumps(("error", i, traceback.format_exc())))
                break
            outbox.send_bytes(msg)
    finally:
        _close(worker)


def _run_processes(spec: WorkerSpec, todo: list[int], n: int, on_done, max_retries: int, stats: RunStats) -> None:
    import multiprocessing as mp
    import pickle
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    pending = deque(todo)
    workers: dict[int, dict] = {}  # slot -> process, its pipes, the index it works on
    finished: set[int] = set()
    deaths: dict[int, int] = {}
    stopping = False

    def start(slot: int) -> None:
        from_driver, to_w = ctx.Pipe(duplex=False)  # Pipe(duplex=False) is (receiving end, sending end)
        from_w, to_driver = ctx.Pipe(duplex=False)
        p = ctx.Process(target=_process_main, args=(spec, from_driver, to_driver), daemon=True)
        p.start()
        from_driver.close()
        to_driver.close()
        workers[slot] = dict(proc=p, send=to_w, recv=from_w, index=None)
        stats.workers_started += 1

    def dispatch(slot: int) -> None:
        w = workers[slot]
        w["index"] = pending.popleft() if pending and not stopping else None
        try:
            w["send"].send(w["index"])
        except (BrokenPipeError, OSError):
            pass  # it died: its sentinel says so next

    def lost(slot: int) -> None:
        nonlocal stopping
        w = workers.pop(slot)
        i = w["index"]
        w["proc"].join(timeout=5)
        if i is None or i in finished:
            return
        if not _may_retry(i, deaths, max_retries, stats, f"worker processes (last exit code {w['proc'].exitcode})"):
            stopping = True
            return
        pending.appendleft(i)
        if not stopping:
            start(slot)
            dispatch(slot)

    try:
        for slot in range(min(n, len(todo))):
            start(slot)
            dispatch(slot)
        while any(w["index"] is not None for w in workers.values()):
            by_conn = {id(w["recv"]): s for s, w in workers.items()}
            by_sentinel = {w["proc"].sentinel: s for s, w in workers.items()}
            ready = wait([w["recv"] for w in workers.values()] + list(by_sentinel))
            for r in ready:
                slot = by_conn.get(id(r))
                if slot is None or slot not in workers:
                    continue
                try:
                    kind, i, payload = pickle.loads(r.recv_bytes())
                except (EOFError, OSError, pickle.UnpicklingError):
                    lost(slot)  # died, maybe mid-message
                    continue
                if kind == "done":
                    if i not in finished:
                        finished.add(i)
                        stats.done += 1
                        res, host, pid, dt = payload
                        on_done(Done(i, res, host, pid, dt))
                    dispatch(slot)
                else:  # a Python error in the worker (or while building it): stop handing out work
                    workers[slot]["index"] = None
                    stats.errors.append(f"worker error{'' if i is None else f' on index {i}'}:\n{payload}")
                    stopping = True
            for r in ready:
                slot = by_sentinel.get(r)
                if slot is not None and slot in workers and not workers[slot]["recv"].poll():
                    lost(slot)
    finally:
        for w in workers.values():
            try:
                w["send"].send(None)
            except (BrokenPipeError, OSError):
                pass
        deadline = time.monotonic() + (10 if not stopping else 2)
        for w in workers.values():
            w["proc"].join(timeout=max(0.0, deadline - time.monotonic()))
            if w["proc"].is_alive():
                w["proc"].terminate()
                w["proc"].join(timeout=5)


# ----------------------------------------------------------------------------- Ray
class _RayWorker:
    """The body of a Ray actor: the worker, built once."""

    def __init__(self, spec: WorkerSpec):
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        self.worker = spec.build()

    def run(self, index: int):
        return _call(self.worker, index)

    def pid(self) -> int:
        return os.getpid()


def _run_ray(spec: WorkerSpec, todo: list[int], backend: Backend, on_done, max_retries: int, stats: RunStats) -> None:
    try:
        import ray
    except ImportError:
        raise WorkError("--backend ray needs Ray: pip install -e '.[cluster]'") from None
    from ray.exceptions import RayActorError, RayTaskError

    started_here = not ray.is_initialized()
    if started_here:
        kw = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if backend.ray_address:
            ray.init(address=backend.ray_address, **kw)
        else:
            ray.init(num_cpus=backend.workers, **kw)
    actor_cls = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(_RayWorker)
    pending = deque(todo)
    actors: dict[int, Any] = {}
    refs: dict[Any, tuple[int, int]] = {}
    finished: set[int] = set()
    deaths: dict[int, int] = {}
    stopping = False

    def start(slot: int) -> None:
        actors[slot] = actor_cls.remote(spec)
        stats.workers_started += 1

    def dispatch(slot: int) -> None:
        if pending and not stopping:
            i = pending.popleft()
            refs[actors[slot].run.remote(i)] = (slot, i)
        else:  # nothing left for it: free its CPU for actors still waiting for one
            ray.kill(actors.pop(slot), no_restart=True)

    try:
        for slot in range(min(backend.workers, len(todo))):
            start(slot)
            dispatch(slot)
        while refs:
            (ref,), _ = ray.wait(list(refs), num_returns=1)
            slot, i = refs.pop(ref)
            try:
                r, host, pid, dt = ray.get(ref)
            except RayActorError as e:  # the actor died: replace it and hand the index out again
                if getattr(e, "actor_init_failed", False):  # a Python error while building it: a bug, not a death
                    if not stopping:
                        stats.errors.append(f"building the worker failed:\n{e}")
                    stopping = True
                    continue
                if not _may_retry(i, deaths, max_retries, stats, f"Ray actors (last: {type(e).__name__})"):
                    stopping = True
                    continue
                pending.appendleft(i)
                ray.kill(actors[slot], no_restart=True)
                start(slot)
                dispatch(slot)
                continue
            except RayTaskError as e:
                stats.errors.append(f"worker error on index {i}:\n{e}")
                stopping = True
                continue
            if i not in finished:
                finished.add(i)
                stats.done += 1
                on_done(Done(i, r, host, pid, dt))
            dispatch(slot)
    finally:
        for a in actors.values():
            try:
                ray.kill(a, no_restart=True)
            except Exception:  # already gone
                pass
        if started_here:
            ray.shutdown()


# ----------------------------------------------------------------------------- the shared options
@dataclass(kw_only=True)
class ScaleArgs:
    """The options every parallel job shares (inherit them into a job's ``Args``)."""

    num_procs: int = 1
    """workers: local processes (1: this process), or Ray actors with --backend ray"""
    backend: Literal["local", "ray"] = "local"
    """local: this machine's processes; ray: actors on a Ray cluster (pip install -e '.[cluster]')"""
    ray_address: str | None = None
    """with --backend ray: the cluster to join (e.g. auto, or ray://head:10001); default: a local Ray for this job"""
    shard: str | None = None
    """K/N: only the indices i with i % N == K (one task of a job array; merge the shards afterwards)"""

    def scale_backend(self) -> Backend:
        return Backend(self.backend, self.num_procs, self.ray_address)

    def scale_shard(self) -> tuple[int, int] | None:
        return parse_shard(self.shard)
