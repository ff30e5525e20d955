"""Collect pick-and-place demonstrations (or random / babbling data) of an hl-tasks task.

    python -m hl_tasks.collect_demos                       # a few oracle demos of HLPlaceRoundBowl-v1
    python -m hl_tasks.collect_demos --env HLRelocate-v1 --num-episodes 500 --num-procs 2
    python -m hl_tasks.collect_demos --env HLPickPlaceRandom-v1 --policy random --num-episodes 5000
    python -m hl_tasks.collect_demos --out DIR --resume    # continue an interrupted collection

Episode ``i`` uses seed ``--seed + i`` whatever the number of processes, so a dataset is the same
however it was sharded. Every finished episode is written atomically to ``DIR/episodes/``; after
Ctrl-C, a crash or a killed worker, ``--resume`` collects only the missing episodes. At the end the
episodes are merged into ManiSkill's ``DIR/trajectory.h5`` + ``trajectory.json`` and
``DIR/manifest.json`` records the arguments, success rate and failure reasons.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import sys
import time
import traceback
from collections import Counter
from dataclasses import asdict, dataclass
from typing import Literal

import tyro

from demos.format import EPISODES_DIR, MANIFEST_JSON
from demos.reader import DatasetError, episode_index_of, episode_paths, load_manifest, read_episode

DEFAULT_ENV = "HLPlaceRoundBowl-v1"


@dataclass
class Args:
    env: str = DEFAULT_ENV
    """task id (one of the hl-tasks tasks)"""
    num_episodes: int = 8
    """number of episodes (high-level examples) the dataset should hold"""
    out: str | None = None
    """output folder (default: runs/demos/<env>-<policy>)"""
    policy: Literal["oracle", "random", "babbling"] = "oracle"
    """oracle: the scripted task expert; random: random pick-and-place; babbling: 20 random end-effector moves"""
    seed: int = 0
    """seed of episode 0; episode i uses seed + i"""
    num_procs: int = 1
    """worker processes (the CPU simulator runs one env per process)"""
    image_size: int = 64
    """side of the square scene-camera keyframe images"""
    resume: bool = False
    """continue the collection in --out: keep every valid episode, collect the missing ones"""
    T: int = 20
    """low-level steps per example (T + 1 frames)"""
    pick_object_prob: float = 0.8
    """random policy: probability that a pick is on an object"""
    pick_jitter: float = 0.01
    """random policy: std (m) of the noise added to an object's grasp point (``RandomPickPlaceConfig.pick_jitter``)"""
    place_in_bowl_prob: float = 0.0
    """random policy: probability that an episode with a bowl and another object in the scene puts that
    object in the bowl (``RandomPickPlaceConfig.place_in_bowl_prob``; 0: every place uniform)"""
    quiet: bool = False
    """no progress bar"""


class CollectError(RuntimeError):
    pass


# ----------------------------------------------------------------------------- checks
def check_args(args: Args) -> str:
    from mani_skill.utils.registration import REGISTERED_ENVS

    import hl_tasks

    if args.env not in hl_tasks.TASK_IDS:
        known = ", ".join(hl_tasks.TASK_IDS)
        hint = " (a ManiSkill task, but not an hl-tasks one)" if args.env in REGISTERED_ENVS else ""
        raise CollectError(f"unknown env id {args.env!r}{hint}; choose one of: {known}")
    if args.num_episodes < 1:
        raise CollectError(f"--num-episodes must be at least 1, got {args.num_episodes}")
    if args.num_procs < 1:
        raise CollectError(f"--num-procs must be at least 1, got {args.num_procs}")
    if args.image_size < 16 or args.image_size > 1024:
        raise CollectError(f"--image-size must be in [16, 1024], got {args.image_size}")
    from hl_tasks.decomposer import MIN_T

    if args.T < MIN_T:
        raise CollectError(f"--T must be at least {MIN_T}, got {args.T}")
    if args.seed < 0:
        raise CollectError(f"--seed must be non-negative, got {args.seed}")
    if not 0.0 <= args.pick_jitter <= 0.05:
        raise CollectError(f"--pick-jitter must be in [0, 0.05] m, got {args.pick_jitter}")
    for name in ("pick_object_prob", "place_in_bowl_prob"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise CollectError(f"--{name.replace('_', '-')} must be a probability in [0, 1], got {getattr(args, name)}")
    out = args.out or os.path.join("runs", "demos", f"{args.env}-{args.policy}")
    try:
        os.makedirs(os.path.join(out, EPISODES_DIR), exist_ok=True)
        probe = os.path.join(out, f".write-test-{os.getpid()}")
        with open(probe, "w") as f:
            f.write("ok")
        os.remove(probe)
    except OSError as e:
        raise CollectError(f"cannot write to --out {out!r}: {e.strerror or e}") from e
    return out


MANIFEST_KEYS = ("env", "policy", "seed", "image_size", "T", "pick_object_prob", "pick_jitter", "place_in_bowl_prob")
MANIFEST_DEFAULTS = {"pick_jitter": 0.01, "place_in_bowl_prob": 0.0}
"""values of keys added after a manifest was written (older collections used these)"""


def scan_existing(out: str, args: Args, log=print) -> set[int]:
    """Indices of the valid finished episodes in ``out``; corrupt files are reported and moved aside."""
    ep_dir = os.path.join(out, EPISODES_DIR)
    for name in os.listdir(ep_dir):
        if name.startswith(".") and name.endswith(".tmp"):
            log(f"removing unfinished temporary file {os.path.join(ep_dir, name)}")
            os.remove(os.path.join(ep_dir, name))
    paths = episode_paths(out)
    manifest = load_manifest(out)
    if paths and not args.resume:
        raise CollectError(
            f"{out} already holds {len(paths)} episode(s); pass --resume to continue that collection, or choose another --out"
        )
    if manifest:
        was = {k: manifest["args"].get(k, MANIFEST_DEFAULTS.get(k)) for k in MANIFEST_KEYS}
        diff = {k: (was[k], getattr(args, k)) for k in MANIFEST_KEYS if was[k] != getattr(args, k)}
        if diff:
            raise CollectError(
                f"--resume with other settings than {out}/{MANIFEST_JSON}: "
                + ", ".join(f"{k}: was {a!r}, now {b!r}" for k, (a, b) in diff.items())
            )
    done = set()
    for p in paths:
        idx = episode_index_of(p)
        try:
            ep = read_episode(p, load_images=False)
            if ep.env_id != args.env or ep.seed != args.seed + idx:
                raise DatasetError(f"{p}: env {ep.env_id} seed {ep.seed} does not belong to this collection")
            done.add(idx)
        except DatasetError as e:
            bad_dir = os.path.join(ep_dir, "corrupt")
            os.makedirs(bad_dir, exist_ok=True)
            dst = os.path.join(bad_dir, f"{os.path.basename(p)}.{int(time.time())}")
            shutil.move(p, dst)
            log(f"corrupt episode file {p}: {e}; moved to {dst}; it will be collected again")
    return {i for i in done if i < args.num_episodes}


# ----------------------------------------------------------------------------- workers
def _worker(args_dict: dict, out: str, indices: list[int], queue) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
        from demos.writer import write_episode
        from hl_tasks.collection import CollectConfig, EpisodeCollector

        args = Args(**args_dict)
        col = EpisodeCollector(
            CollectConfig(
                args.env, args.policy, args.image_size, args.T, args.pick_object_prob, args.pick_jitter, args.place_in_bowl_prob
            )
        )
        for i in indices:
            rec = col.collect(i, args.seed + i)
            write_episode(out, rec)
            queue.put(("done", i, rec.success, rec.status))
        col.close()
        queue.put(("exit", None, None, None))
    except BaseException as e:  # report, then die: the main process tells the user to --resume
        queue.put(("error", None, f"{type(e).__name__}: {e}", traceback.format_exc()))
        raise


def run_collection(args: Args, log=print) -> dict:
    """Collect (or finish collecting) the dataset; returns the manifest written."""
    from demos.merge import write_maniskill_trajectory
    from demos.writer import write_json_atomic

    out = check_args(args)
    done = scan_existing(out, args, log)
    todo = [i for i in range(args.num_episodes) if i not in done]
    manifest_path = os.path.join(out, MANIFEST_JSON)
    manifest = dict(
        args=asdict(args),
        out=os.path.abspath(out),
        seed=args.seed,
        num_episodes=args.num_episodes,
        env_id=args.env,
        policy=args.policy,
        complete=False,
    )
    write_json_atomic(manifest_path, manifest)
    if done:
        log(f"resuming {out}: {len(done)} episode(s) kept, {len(todo)} to collect")
    t0 = time.time()
    results: dict[int, tuple[bool, str]] = {}
    procs = min(args.num_procs, max(1, len(todo)))
    shards = [todo[k::procs] for k in range(procs)]
    bar = None
    if not args.quiet and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"{args.env} {args.policy}", unit="ep", dynamic_ncols=True)
    errors: list[str] = []
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    workers = []
    interrupted = False
    try:
        if todo:
            for shard in shards:
                p = ctx.Process(target=_worker, args=(asdict(args), out, shard, queue), daemon=True)
                p.start()
                workers.append(p)
            alive = len(workers)
            import queue as _q

            while alive:
                try:
                    kind, i, a, b = queue.get(timeout=1.0)
                except _q.Empty:
                    dead = [w for w in workers if not w.is_alive() and w.exitcode not in (0, None)]
                    if dead and all(not w.is_alive() for w in workers):
                        for w in dead:
                            errors.append(f"worker pid {w.pid} died with exit code {w.exitcode}")
                        break
                    continue
                if kind == "done":
                    results[i] = (a, b)
                    if bar is not None:
                        n_ok = sum(s for s, _ in results.values())
                        bar.set_postfix(success=f"{n_ok / len(results):.0%}", eps=f"{len(results) / (time.time() - t0):.2f}/s")
                        bar.update(1)
                elif kind == "exit":
                    alive -= 1
                elif kind == "error":
                    errors.append(a)
                    log(b)
                    alive -= 1
    except KeyboardInterrupt:
        interrupted = True
    finally:
        for w in workers:
            if w.is_alive() and (interrupted or errors):
                w.terminate()
            w.join(timeout=10)
        if bar is not None:
            bar.close()
    elapsed = time.time() - t0
    paths = episode_paths(out)
    indices = sorted(episode_index_of(p) for p in paths)
    complete = len([i for i in indices if i < args.num_episodes]) == args.num_episodes
    eps = [read_episode(p, load_images=False) for p in paths]
    manifest.update(
        complete=complete,
        episodes_found=len(eps),
        success_rate=(sum(e.success for e in eps) / len(eps)) if eps else 0.0,
        status_counts=dict(Counter(e.status for e in eps)),
        collected_now=len(results),
        seconds_now=elapsed,
        episodes_per_second_now=(len(results) / elapsed) if elapsed > 0 and results else 0.0,
        num_procs=procs,
        errors=errors,
    )
    if complete:
        path, n = write_maniskill_trajectory(out)
        manifest["maniskill_trajectory"] = os.path.basename(path)
    write_json_atomic(manifest_path, manifest)
    if interrupted:
        raise CollectError(f"interrupted: {len(eps)}/{args.num_episodes} episodes kept in {out}; rerun with --resume to finish")
    if errors or not complete:
        raise CollectError(
            f"collection incomplete ({len(eps)}/{args.num_episodes} episodes in {out}): {'; '.join(errors) or 'workers stopped'}; "
            "rerun with --resume to finish"
        )
    return manifest


def main(args: Args) -> int:
    try:
        m = run_collection(args)
    except CollectError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(
        f"collected {m['episodes_found']} {m['policy']} episode(s) of {m['env_id']} into {m['out']}\n"
        f"  success rate {m['success_rate']:.1%}, outcomes {m['status_counts']}, "
        f"{m['episodes_per_second_now']:.2f} episodes/s on {m['num_procs']} process(es)\n"
        f"  ManiSkill trajectory: {os.path.join(m['out'], 'trajectory.h5')} (+ .json); validate with: python -m demos.validate {m['out']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
