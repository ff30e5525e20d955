"""Collect pick-and-place demonstrations (or random / babbling data) of an hl-tasks task.

    python -m hl_tasks.collect_demos                       # a few oracle demos of HLPlaceRoundBowl-v1
    python -m hl_tasks.collect_demos --env HLRelocate-v1 --num-episodes 500 --num-procs 2
    python -m hl_tasks.collect_demos --env HLPickPlaceRandom-v1 --policy random --num-episodes 5000
    python -m hl_tasks.collect_demos --out DIR --resume    # continue an interrupted collection
    python -m hl_tasks.collect_demos --env HLCubeToGoal-v1 --num-episodes 3000 --seed 10000 --num-procs 2
                               # the behaviour-cloning study's setting: its reactive expert, state + image every step
    python -m hl_tasks.collect_demos --env PandaPickAndPlace-v3 --num-episodes 3000 --seed 10000 --no-images
                               # the same expert in panda-gym itself, the study's simulator (the [pandagym] extra)

    python -m hl_tasks.collect_demos ... --backend ray --num-procs 16 --ray-address auto   # on a Ray cluster
    python -m hl_tasks.collect_demos ... --shard 3/8 --out DIR_3   # one task of a job array (then demos.merge)

Episode ``i`` uses seed ``--seed + i`` whatever the backend, the number of workers or the sharding, so a
dataset is the same however it was made (``hl_tasks.parallel``: one episode is the unit of work, handed to
whichever worker is free; a worker that dies is replaced and its episode collected again). This process is
the only writer: every finished episode is written atomically to ``DIR/episodes/``; after Ctrl-C or a crash,
``--resume`` collects only the missing episodes. At the end the episodes are merged into ManiSkill's
``DIR/trajectory.h5`` + ``trajectory.json`` and ``DIR/manifest.json`` records the arguments, success rate and
failure reasons. Shards (``--shard K/N``: the episodes with ``i % N == K``) are joined, indices kept, by
``python -m demos.merge --out ALL DIR_0 ... DIR_N-1``. A control task (``HLCubeToGoal-v1``) writes control
episodes instead (``demos.control_episode``: the state, the 96x96 frame, the expert's action and the env state
at every step), one file each, with the same resume, workers and manifest (panda-gym's ``PandaPickAndPlace-v3``
likewise, ``hl_tasks.panda_gym_setting``); their shards are joined by
``python -m policies.bc.merge`` (the behaviour-cloning data's join, by episode index).
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass
from typing import Literal

import tyro

from demos.format import EPISODES_DIR, MANIFEST_JSON
from demos.reader import DatasetError, episode_index_of, episode_paths, load_manifest, read_episode
from hl_tasks.panda_gym_setting import PANDA_GYM_ENV_ID
from hl_tasks.parallel import ScaleArgs, WorkError, WorkerSpec, run_indexed, shard_of
from hl_tasks.tasks import CONTROL_TASK_IDS

CONTROL_ENV_IDS = CONTROL_TASK_IDS + (PANDA_GYM_ENV_ID,)
"""the tasks with a reactive expert: this pack's, and panda-gym's own (the behaviour-cloning study's simulator)"""

DEFAULT_ENV = "HLPlaceRoundBowl-v1"


@dataclass
class Args(ScaleArgs):
    env: str = DEFAULT_ENV
    """task id (one of the hl-tasks tasks)"""
    num_episodes: int = 8
    """number of episodes (high-level examples) the dataset should hold"""
    out: str | None = None
    """output folder (default: runs/demos/<env>-<policy>)"""
    policy: Literal["oracle", "random", "babbling", "foresight", "expert"] = "oracle"
    """oracle: the scripted task expert; random: random pick-and-place; babbling: 20 random end-effector moves;
    foresight: random visual-foresight candidates (5 displacements x 3 steps, biased down, autograsp), then the
    retreat out of view, the data of a low-level MPC model that predicts the arm-free frame (needs --T 33 or
    18); expert: a control task's reactive expert (HLCubeToGoal-v1, PandaPickAndPlace-v3; their only policy, chosen
    by itself)"""
    seed: int = 0
    """seed of episode 0; episode i uses seed + i"""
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
    images: bool = True
    """control tasks: record the camera's frame at every step (--no-images: the state only, for state models)"""
    quiet: bool = False
    """no progress bar"""


class CollectError(RuntimeError):
    pass


# ----------------------------------------------------------------------------- checks
def check_args(args: Args) -> str:
    from mani_skill.utils.registration import REGISTERED_ENVS

    import hl_tasks

    if args.env not in hl_tasks.TASK_IDS + CONTROL_ENV_IDS:
        known = ", ".join(hl_tasks.TASK_IDS + CONTROL_ENV_IDS)
        hint = " (a ManiSkill task, but not an hl-tasks one)" if args.env in REGISTERED_ENVS else ""
        raise CollectError(f"unknown env id {args.env!r}{hint}; choose one of: {known}")
    if is_control(args) and args.policy == "oracle":
        args.policy = "expert"  # a control task's one policy
    if is_control(args):
        pick_place = ("image_size", "T", "pick_object_prob", "pick_jitter", "place_in_bowl_prob")
        changed = [k for k in pick_place if getattr(args, k) != Args.__dataclass_fields__[k].default]
        if changed:
            raise CollectError(
                f"{', '.join('--' + k.replace('_', '-') for k in changed)} do(es) not apply to the control task {args.env} "
                "(its camera is 96x96 and it has no pick-and-place)"
            )
    if not args.images and not is_control(args):
        raise CollectError(f"--no-images is for the control tasks; {args.env}'s examples are their keyframe images")
    if is_control(args) != (args.policy == "expert"):
        raise CollectError(
            f"--policy {args.policy} does not apply to {args.env}: "
            + (
                "a control task collects its reactive expert (--policy expert)"
                if is_control(args)
                else "--policy expert is for the control tasks"
            )
        )
    if args.num_episodes < 1:
        raise CollectError(f"--num-episodes must be at least 1, got {args.num_episodes}")
    try:
        args.scale_backend(), args.scale_shard()
    except WorkError as e:
        raise CollectError(str(e)) from None
    if not wanted_indices(args):
        raise CollectError(f"--shard {args.shard} of {args.num_episodes} episodes holds no episode")
    if args.image_size < 16 or args.image_size > 1024:
        raise CollectError(f"--image-size must be in [16, 1024], got {args.image_size}")
    from hl_tasks.decomposer import MIN_T

    if args.T < MIN_T:
        raise CollectError(f"--T must be at least {MIN_T}, got {args.T}")
    if args.policy == "foresight":
        from hl_tasks.collection import foresight_config

        try:
            foresight_config(args.T)
        except ValueError as e:
            raise CollectError(str(e)) from None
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


def is_control(args: Args) -> bool:
    """Whether the task is a closed-loop control task (control episodes, ``demos.control_episode``)."""
    return args.env in CONTROL_ENV_IDS


def control_status(success: bool) -> str:
    """A control episode's outcome in the manifest's ``status_counts`` (it runs its 50 steps whatever happens)."""
    return "ok" if success else "not_at_goal"


def episode_summary(path: str, control: bool) -> tuple[str, int, bool, str]:
    """(env id, seed, success, status) of a finished episode file; ``DatasetError`` if it cannot be read."""
    if control:
        from demos.control_episode import read_control_attrs

        a = read_control_attrs(path)
        return str(a["env_id"]), int(a["seed"]), bool(a["success"]), control_status(bool(a["success"]))
    ep = read_episode(path, load_images=False)
    return ep.env_id, ep.seed, ep.success, ep.status


MANIFEST_KEYS = ("env", "policy", "seed", "image_size", "T", "pick_object_prob", "pick_jitter", "place_in_bowl_prob", "shard")
MANIFEST_DEFAULTS = {"pick_jitter": 0.01, "place_in_bowl_prob": 0.0, "shard": None}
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
            env_id, seed, _, _ = episode_summary(p, is_control(args))
            if env_id != args.env or seed != args.seed + idx:
                raise DatasetError(f"{p}: env {env_id} seed {seed} does not belong to this collection")
            done.add(idx)
        except DatasetError as e:
            bad_dir = os.path.join(ep_dir, "corrupt")
            os.makedirs(bad_dir, exist_ok=True)
            dst = os.path.join(bad_dir, f"{os.path.basename(p)}.{int(time.time())}")
            shutil.move(p, dst)
            log(f"corrupt episode file {p}: {e}; moved to {dst}; it will be collected again")
    return {i for i in done if i < args.num_episodes}


def wanted_indices(args: Args) -> list[int]:
    """The episode indices this collection holds: all of ``range(num_episodes)``, or the shard's share."""
    return shard_of(range(args.num_episodes), args.scale_shard())


# ----------------------------------------------------------------------------- the job
class CollectWorker:
    """One env and its executor (built once per worker); ``worker(i)`` collects episode ``i``."""

    def __init__(self, args_dict: dict):
        import torch

        from hl_tasks.collection import CollectConfig, EpisodeCollector

        torch.set_num_threads(1)
        a = Args(**args_dict)
        self.seed = a.seed
        if a.policy == "expert" and a.env == PANDA_GYM_ENV_ID:
            from hl_tasks.panda_gym_setting import PandaGymCollector

            self.collector = PandaGymCollector(a.images)
            return
        if a.policy == "expert":
            from hl_tasks.control_collection import ControlCollector

            self.collector = ControlCollector(a.env, a.images)
            return
        self.collector = EpisodeCollector(
            CollectConfig(a.env, a.policy, a.image_size, a.T, a.pick_object_prob, a.pick_jitter, a.place_in_bowl_prob)
        )

    def __call__(self, i: int):
        return self.collector.collect(i, self.seed + i)

    def close(self) -> None:
        self.collector.close()


def run_collection(args: Args, log=print) -> dict:
    """Collect (or finish collecting) the dataset; returns the manifest written."""
    from demos.merge import write_maniskill_trajectory
    from demos.writer import write_episode, write_json_atomic

    out = check_args(args)
    done = scan_existing(out, args, log)
    wanted = wanted_indices(args)
    todo = [i for i in wanted if i not in done]
    manifest_path = os.path.join(out, MANIFEST_JSON)
    manifest = dict(
        args=asdict(args),
        out=os.path.abspath(out),
        seed=args.seed,
        # what this folder holds when complete (a shard: its share of --num-episodes)
        num_episodes=len(wanted),
        shard=args.shard,
        env_id=args.env,
        policy=args.policy,
        complete=False,
    )
    write_json_atomic(manifest_path, manifest)
    if done:
        log(f"resuming {out}: {len(done)} episode(s) kept, {len(todo)} to collect")
    t0 = time.time()
    results: dict[int, tuple[bool, str]] = {}
    bar = None
    if not args.quiet and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"{args.env} {args.policy}", unit="ep", dynamic_ncols=True)

    control = is_control(args)

    def on_done(d) -> None:
        rec = d.result
        if control:
            from demos.control_episode import write_control_episode

            write_control_episode(out, rec)
            results[d.index] = (rec.success, control_status(rec.success))
        else:
            write_episode(out, rec)
            results[d.index] = (rec.success, rec.status)
        if bar is not None:
            n_ok = sum(s for s, _ in results.values())
            bar.set_postfix(success=f"{n_ok / len(results):.0%}", eps=f"{len(results) / (time.time() - t0):.2f}/s")
            bar.update(1)

    errors: list[str] = []
    interrupted = False
    backend = args.scale_backend()
    stats = None
    try:
        stats = run_indexed(WorkerSpec(CollectWorker, (asdict(args),)), todo, backend, on_done)
    except WorkError as e:
        errors.append(str(e))
        log(f"error: {e}")
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.time() - t0
    paths = episode_paths(out)
    indices = {episode_index_of(p) for p in paths}
    complete = all(i in indices for i in wanted)
    eps = [episode_summary(p, control) for p in paths]
    manifest.update(
        complete=complete,
        episodes_found=len(eps),
        success_rate=(sum(e[2] for e in eps) / len(eps)) if eps else 0.0,
        status_counts=dict(Counter(e[3] for e in eps)),
        collected_now=len(results),
        seconds_now=elapsed,
        episodes_per_second_now=(len(results) / elapsed) if elapsed > 0 and results else 0.0,
        num_procs=args.num_procs,
        backend=backend.describe(),
        workers_lost=stats.workers_lost if stats else None,
        errors=errors,
    )
    if complete and not control:  # control episodes stay one file each (demos.control_episode)
        path, n = write_maniskill_trajectory(out)
        manifest["maniskill_trajectory"] = os.path.basename(path)
    write_json_atomic(manifest_path, manifest)
    if interrupted:
        raise CollectError(f"interrupted: {len(eps)}/{len(wanted)} episodes kept in {out}; rerun with --resume to finish")
    if errors or not complete:
        raise CollectError(
            f"collection incomplete ({len(eps)}/{len(wanted)} episodes in {out}): {'; '.join(errors) or 'workers stopped'}; "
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
        f"{m['episodes_per_second_now']:.2f} episodes/s on {m['backend']}"
    )
    if "maniskill_trajectory" in m:
        print(
            f"  ManiSkill trajectory: {os.path.join(m['out'], 'trajectory.h5')} (+ .json); validate with: python -m demos.validate {m['out']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
