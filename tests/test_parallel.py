"""Scale-out (``hl_tasks.parallel``): the scheduler's contract on local processes, then the real jobs on the
real simulator: the same seeds give the same episodes on every backend, worker count and sharding, a killed
worker loses nothing, and shards join into the unsharded dataset. The Ray tests run a real local Ray cluster
(``num_cpus=2``) and skip, saying why, when the ``[cluster]`` extra is not installed."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from demos.reader import DatasetError, episode_digest, episode_paths
from hl_tasks.parallel import Backend, WorkError, WorkerSpec, parse_shard, run_indexed, shard_of

try:
    import ray
except ImportError:  # the suite runs without the extra
    ray = None

needs_ray = pytest.mark.skipif(ray is None, reason="Ray is not installed: pip install -e '.[cluster]' (make test installs it)")
ENV_ID = "HLRelocate-v1"
N = 4


# ----------------------------------------------------------------------------- pure logic
def test_shards_split_a_job_exactly():
    assert parse_shard(None) is None and parse_shard("") is None
    assert parse_shard("2/5") == (2, 5)
    parts = [shard_of(range(23), (k, 4)) for k in range(4)]
    assert sorted(i for p in parts for i in p) == list(range(23))
    assert shard_of(range(5), None) == list(range(5))
    for bad, word in (("5/5", "0 <= K < N"), ("1-2", "not K/N"), ("a/b", "not K/N"), ("0/0", "0 <= K < N")):
        with pytest.raises(WorkError, match=word):
            parse_shard(bad)
    with pytest.raises(WorkError, match="unknown backend 'slurm'"):
        Backend("slurm")
    with pytest.raises(WorkError, match="at least 1"):
        Backend("local", 0)
    with pytest.raises(WorkError, match="needs --backend ray"):
        Backend("local", 2, "auto")


class Square:
    """A worker without a simulator: squares its index, slowly; index 13 raises."""

    def __init__(self, delay: float):
        self.delay = delay

    def __call__(self, i: int) -> int:
        time.sleep(self.delay)
        if i == 13:
            raise ValueError("thirteen")
        return i * i


def test_processes_deliver_every_index_once_and_replace_a_killed_worker():
    got, pids = {}, []

    def on_done(d):
        assert d.index not in got
        got[d.index] = d.result
        if not pids:  # kill the worker that finished first while it works on its next index
            pids.append(d.pid)
            threading.Timer(0.1, os.kill, (d.pid, signal.SIGKILL)).start()

    stats = run_indexed(WorkerSpec(Square, (0.4,)), range(10), Backend("local", 2), on_done)
    assert got == {i: i * i for i in range(10)}
    assert stats.workers_lost >= 1 and stats.workers_started >= 3 and stats.done == 10


def test_a_worker_exception_stops_the_run_with_its_traceback_and_keeps_the_results():
    got = {}
    with pytest.raises(WorkError, match="index 13[\\s\\S]*ValueError: thirteen"):
        run_indexed(
            WorkerSpec(Square, (0.05,)), [11, 12, 13, 14, 15, 16], Backend("local", 2), lambda d: got.update({d.index: d.result})
        )
    assert {11, 12} <= set(got) and 13 not in got


class Unpicklable:
    """A worker whose result cannot travel back to the driver."""

    def __call__(self, i: int):
        return lambda: i


def test_a_result_that_cannot_be_sent_and_a_worker_that_cannot_be_built_are_errors_not_hangs():
    with pytest.raises(WorkError, match="index 0[\\s\\S]*pickle"):
        run_indexed(WorkerSpec(Unpicklable), [0, 1], Backend("local", 2), lambda d: None)
    with pytest.raises(WorkError, match="building the worker failed[\\s\\S]*TypeError"):
        run_indexed(WorkerSpec(Square), [0, 1], Backend("local", 2), lambda d: None)


# ----------------------------------------------------------------------------- the real jobs
def _collect(out, **kw):
    from hl_tasks.collect_demos import Args, run_collection

    return run_collection(Args(env=ENV_ID, num_episodes=N, out=str(out), quiet=True, **kw), log=lambda *_: None)


def _digests(folder) -> list[str]:
    return [episode_digest(p) for p in episode_paths(str(folder))]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The episodes 0..N-1 collected in this process (the serial run every other run must equal)."""
    out = tmp_path_factory.mktemp("serial")
    _collect(out)
    return out, _digests(out)


def test_two_shards_merged_equal_the_unsharded_run_and_a_collision_is_refused(reference, tmp_path):
    from demos.merge import merge_datasets
    from demos.validate import validate
    from hl_tasks.collect_demos import Args, run_collection

    ref_dir, ref = reference
    for k in (0, 1):
        m = _collect(tmp_path / f"s{k}", shard=f"{k}/2")
        assert m["complete"] and m["episodes_found"] == N // 2 and validate(str(tmp_path / f"s{k}")).ok
    from hl_tasks.collect_demos import CollectError

    with pytest.raises(CollectError, match="holds no episode"):
        _collect(tmp_path / "empty", shard="5/8")
    assert merge_datasets(str(tmp_path / "all"), [str(tmp_path / "s0"), str(tmp_path / "s1")]) == N
    assert _digests(tmp_path / "all") == ref
    assert validate(str(tmp_path / "all")).ok
    # the joined folder is the unsharded dataset: --resume extends it by seed = seed + i
    m = run_collection(
        Args(env=ENV_ID, num_episodes=N + 1, out=str(tmp_path / "all"), resume=True, quiet=True), log=lambda *_: None
    )
    assert m["complete"] and m["collected_now"] == 1
    with pytest.raises(DatasetError) as e:
        merge_datasets(str(tmp_path / "bad"), [str(tmp_path / "s0"), str(ref_dir)])
    assert str(tmp_path / "s0" / "episodes" / "ep_000000.h5") in str(e.value) and str(
        ref_dir / "episodes" / "ep_000000.h5"
    ) in str(e.value)
    assert not (tmp_path / "bad").exists()


def _kill_when_first_episode_lands(out, match, killed: list, stop: threading.Event, timeout: float = 300.0) -> threading.Thread:
    """A thread that SIGKILLs one of this process's worker processes (``match(command line)``) once ``out`` holds an
    episode, so the worker dies in the middle of its next one."""
    import psutil

    def run():
        deadline = time.time() + timeout
        while time.time() < deadline and not stop.is_set():
            if list((out / "episodes").glob("ep_*.h5")):
                for p in psutil.Process().children(recursive=True):  # this test's own workers only
                    try:
                        cmd = " ".join(p.cmdline())
                    except psutil.Error:
                        continue
                    if match(cmd):
                        os.kill(p.pid, signal.SIGKILL)
                        killed.append(p.pid)
                        return
            time.sleep(0.2)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_a_killed_worker_process_loses_nothing_and_resume_finishes_a_cut_collection(reference, tmp_path):
    """collect_demos on 2 local processes, one SIGKILLed mid-episode: every episode written once and equal to the
    serial run's; then an episode file lost from the folder is collected again by --resume."""
    out, killed, stop = tmp_path / "p2", [], threading.Event()
    t = _kill_when_first_episode_lands(out, lambda cmd: "spawn_main" in cmd and "resource_tracker" not in cmd, killed, stop)
    m = _collect(out, num_procs=2)
    stop.set()
    t.join(5)
    assert killed, "no worker process was found to kill"
    assert m["backend"] == "2 local processes" and m["workers_lost"] >= 1 and m["collected_now"] == N, m
    assert _digests(out) == reference[1]
    os.remove(episode_paths(str(out))[1])
    m = _collect(out, resume=True)
    assert m["complete"] and m["collected_now"] == 1 and _digests(out) == reference[1]


def test_evaluation_records_are_the_same_serial_on_two_processes_and_in_shards(tmp_path):
    from policies.evaluate import Args, evaluate
    from policies.evaluate_merge import Args as MergeArgs
    from policies.evaluate_merge import merge

    kw = dict(policy="bc_state", env=ENV_ID, episodes=N, quiet=True, videos=False, strips=False)
    serial = evaluate(Args(out=str(tmp_path / "serial"), **kw))
    two = evaluate(Args(out=str(tmp_path / "two"), num_procs=2, **kw))
    assert two["records_digest"] == serial["records_digest"] and two["success_rate"] == serial["success_rate"]
    for k in (0, 1):
        evaluate(Args(out=str(tmp_path / f"s{k}"), shard=f"{k}/2", **kw))
    joined = merge(MergeArgs(shards=[str(tmp_path / "s0"), str(tmp_path / "s1")], out=str(tmp_path / "joined")))
    assert joined["records_digest"] == serial["records_digest"] and joined["complete"]
    with pytest.raises(SystemExit, match="seed 1000 is in both"):
        merge(MergeArgs(shards=[str(tmp_path / "s0"), str(tmp_path / "serial")], out=str(tmp_path / "bad")))


# ----------------------------------------------------------------------------- Ray
@pytest.fixture(scope="module")
def ray_cluster():
    if ray is None:
        pytest.skip("Ray is not installed: pip install -e '.[cluster]' (make test installs it)")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


@needs_ray
def test_collect_demos_on_ray_loses_nothing_to_a_killed_actor(reference, ray_cluster, tmp_path):
    """--backend ray with an actor SIGKILLed mid-episode: replaced, its episode collected again, the serial episodes."""
    out, killed, stop = tmp_path / "ray", [], threading.Event()
    t = _kill_when_first_episode_lands(out, lambda cmd: "ray::_RayWorker" in cmd, killed, stop)
    m = _collect(out, backend="ray", num_procs=2)
    stop.set()
    t.join(5)
    assert killed, "no Ray actor process was found to kill"
    assert m["backend"].startswith("ray (2 actor(s)") and m["workers_lost"] >= 1 and m["collected_now"] == N
    assert _digests(out) == reference[1]


@needs_ray
def test_a_ray_worker_that_cannot_be_built_is_an_error_with_its_reason(ray_cluster):
    from hl_tasks.collect_demos import CollectWorker

    with pytest.raises(WorkError, match="building the worker failed[\\s\\S]*NoSuchTask"):
        run_indexed(WorkerSpec(CollectWorker, (dict(env="NoSuchTask-v9"),)), [0, 1], Backend("ray", 2), lambda d: None)


@needs_ray
def test_ray_evaluation_gives_the_serial_records(ray_cluster, tmp_path):
    from policies.evaluate import Args, evaluate

    kw = dict(policy="oracle", env="HLPlaceRoundBowl-v1", episodes=3, quiet=True, videos=False, strips=False)
    serial = evaluate(Args(out=str(tmp_path / "serial"), **kw))
    on_ray = evaluate(Args(out=str(tmp_path / "ray"), backend="ray", num_procs=2, **kw))
    assert on_ray["records_digest"] == serial["records_digest"] and on_ray["episodes"] == 3
