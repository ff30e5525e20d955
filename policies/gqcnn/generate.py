"""Generate a labelled grasp dataset in the simulator (Dex-Net 2.0 style, labels from execution).

    python -m policies.gqcnn.generate --num-grasps 20000 --out runs/grasps/main --num-procs 2
    python -m policies.gqcnn.generate --num-grasps 20000 --out runs/grasps/main --resume   # after an interruption
    python -m policies.gqcnn.generate ... --backend ray --num-procs 32 --ray-address auto   # on a Ray cluster
    python -m policies.gqcnn.generate ... --shard 1/4 --out runs/grasps/main_1   # a job array's task, then
    python -m policies.gqcnn.merge --out runs/grasps/main runs/grasps/main_0 ... runs/grasps/main_3

Scene ``s`` is an episode of ``--envs[s % len(envs)]`` reset with seed ``--seed + s`` (by default the
random pick-and-place scene twice in three, and the relocate, obstacle and round-bowl task scenes;
never the rectangle bowl). Its depth image (the scene camera at ``GRASP_IMAGE_SIZE``) gives
antipodal candidates (``grasps.sample_antipodal``); each is executed from the same scene state
(``trial.GraspTrialRunner``: approach, close, lift, shake) and labelled 1 if an object is still held.
Candidates without an IK solution are not labels and are only counted.

A scene is the unit of work (``hl_tasks.parallel``: this process, local processes or Ray actors, each building
its envs once); scene ``s`` is the same whatever the backend, the worker count or the shard (``--shard K/N``
generates the scenes with ``s % N == K`` until it holds ``ceil(num_grasps / N)`` grasps). This process writes
every file: every scene is written atomically to ``OUT/scenes/scene_XXXXXX.npz`` (crops, gripper depths, labels,
grasps, the held object, the depth image, the scene seed); ``--resume`` generates only the missing
scenes, and a corrupt scene file is reported and generated again. ``OUT/manifest.json`` holds the
arguments, the count, the positive rate and the throughput (labelled grasps per second of one
process, from the time each scene took).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np
import tyro

from hl_tasks import geometry as G
from hl_tasks.parallel import ScaleArgs, WorkError, WorkerSpec, run_indexed
from policies.gqcnn.scenes import (
    HELD_NONE,
    SCENES_DIR,
    GraspDataError,
    SceneGrasps,
    grasp_depth_image,
    read_scene,
    write_scene,
)

DEFAULT_ENVS = (
    "HLPickPlaceRandom-v1",
    "HLPickPlaceRandom-v1",
    "HLRelocate-v1",
    "HLPickPlaceRandom-v1",
    "HLRelocateObstacles-v1",
    "HLPlaceRoundBowl-v1",
)


@dataclass
class Args(ScaleArgs):
    num_grasps: int = 2000
    """labelled grasps the dataset should hold (scenes are added until it does)"""
    out: str = "runs/grasps/default"
    grasps_per_scene: int = 16
    """labelled grasps generated in each scene"""
    envs: tuple[str, ...] = DEFAULT_ENVS
    """scene s is an episode of envs[s % len(envs)]"""
    seed: int = 0
    """seed of scene 0; scene s uses seed + s"""
    resume: bool = False
    quiet: bool = False


def make_grasp_env(env_id: str):
    import gymnasium as gym

    import hl_tasks  # noqa: F401

    return gym.make(
        env_id,
        obs_mode="none",
        control_mode="pd_joint_pos",
        reward_mode="none",
        sim_backend="physx_cpu",
        render_goal_at_reset=False,
        view_camera_size=G.GRASP_IMAGE_SIZE,
        sensor_configs={G.SCENE_CAMERA_UID: dict(width=G.DEFAULT_IMAGE_SIZE, height=G.DEFAULT_IMAGE_SIZE)},
    )


class SceneGenerator:
    """Holds one env per task id and a trial runner for each; ``scene(s)`` labels one scene's grasps."""

    def __init__(self, args: Args):
        self.args = args
        self.envs, self.runners = {}, {}

    @classmethod
    def from_args(cls, args_dict: dict) -> SceneGenerator:
        """The worker of a parallel run (``hl_tasks.parallel``): one torch thread, ``gen(s)`` labels scene ``s``."""
        import torch

        torch.set_num_threads(1)
        return cls(Args(**args_dict))

    def __call__(self, s: int) -> SceneGrasps:
        return self.scene(s)

    def _env(self, env_id: str):
        from policies.gqcnn.trial import GraspTrialRunner

        if env_id not in self.envs:
            self.envs[env_id] = make_grasp_env(env_id)
            self.runners[env_id] = GraspTrialRunner(self.envs[env_id])
        return self.envs[env_id], self.runners[env_id]

    def close(self) -> None:
        for e in self.envs.values():
            e.close()

    def scene(self, s: int) -> SceneGrasps:
        from policies.gqcnn.grasps import Grasp2D, aligned_crops, grasp_to_base, training_candidates

        a = self.args
        t0 = time.perf_counter()
        env_id = a.envs[s % len(a.envs)]
        seed = a.seed + s
        env, runner = self._env(env_id)
        env.reset(seed=seed)
        u = env.unwrapped
        state = u.get_state_dict()
        depth, cam = grasp_depth_image(env)
        rng = np.random.default_rng(seed + 15485863)
        cands = training_candidates(depth, cam, 2 * a.grasps_per_scene, rng)
        rows, labels, held, unreachable = [], [], [], 0
        for g in cands:
            if len(rows) >= a.grasps_per_scene:
                break
            tcp, yaw = grasp_to_base(Grasp2D.from_array(g), cam)
            res = runner.run(tcp, yaw)
            u.set_state_dict(state)
            if res.status != "ok":
                unreachable += 1
                continue
            rows.append(g)
            labels.append(res.label)
            held.append(res.held_kind or HELD_NONE)
        grasps = np.asarray(rows, np.float64).reshape(-1, 4)
        return SceneGrasps(
            s,
            seed,
            env_id,
            depth,
            grasps,
            aligned_crops(depth, grasps),
            np.asarray(labels, np.uint8),
            held,
            unreachable,
            time.perf_counter() - t0,
        )


# ----------------------------------------------------------------------------- generation
def existing_scenes(out: str, log=print) -> dict[int, tuple[int, int]]:
    """Scenes already written: index -> (grasps, positives, seconds, unreachable candidates); corrupt files
    are reported and moved aside."""
    done = {}
    folder = os.path.join(out, SCENES_DIR)
    if not os.path.isdir(folder):
        return done
    for n in os.listdir(folder):
        p = os.path.join(folder, n)
        if ".tmp" in n:
            os.remove(p)
            continue
        if not (n.startswith("scene_") and n.endswith(".npz")):
            continue
        try:
            d = read_scene(p)
        except GraspDataError as e:
            log(f"corrupt scene file, generating it again: {e}")
            os.makedirs(os.path.join(out, "corrupt"), exist_ok=True)
            os.replace(p, os.path.join(out, "corrupt", n))
            continue
        done[int(d["scene"])] = (
            len(d["labels"]),
            int(d["labels"].sum()),
            float(d.get("seconds", 0.0)),
            int(d.get("unreachable", 0)),
        )
    return done


RESUME_KEYS = ("envs", "seed", "grasps_per_scene", "shard")
RESUME_DEFAULTS = {"shard": None}


def generate(args: Args, log=print) -> dict:
    from tqdm import tqdm

    if args.num_grasps < 1 or args.grasps_per_scene < 1:
        raise SystemExit("error: --num-grasps and --grasps-per-scene must be at least 1")
    try:
        backend, shard = args.scale_backend(), args.scale_shard()
    except WorkError as e:
        raise SystemExit(f"error: {e}") from None
    import hl_tasks

    bad = [e for e in args.envs if e not in hl_tasks.TASK_IDS]
    if bad:
        raise SystemExit(f"error: unknown env id(s) {bad}; choose from {', '.join(hl_tasks.TASK_IDS)}")
    if "HLPlaceRectBowl-v1" in args.envs:
        log("warning: HLPlaceRectBowl-v1 is the held-out task; its scenes should stay out of training data")
    man_path = os.path.join(args.out, "manifest.json")
    if os.path.exists(man_path) and not args.resume:
        raise SystemExit(f"error: {args.out} already holds a grasp dataset; pass --resume to extend it or choose another --out")
    if os.path.exists(man_path):  # --resume: the same dataset, or a mix of scenes would be counted
        with open(man_path) as f:
            was = json.load(f)["args"]
        now = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(args).items()}
        diff = {k: (was.get(k), now[k]) for k in RESUME_KEYS if was.get(k, RESUME_DEFAULTS.get(k)) != now[k]}
        if diff:
            raise SystemExit(
                f"error: --resume with other settings than {man_path}: "
                + ", ".join(f"{k}: was {a!r}, now {b!r}" for k, (a, b) in diff.items())
            )
    os.makedirs(os.path.join(args.out, SCENES_DIR), exist_ok=True)
    done = existing_scenes(args.out, log) if args.resume else {}
    count = sum(v[0] for v in done.values())
    pos = sum(v[1] for v in done.values())
    target = args.num_grasps if shard is None else -(-args.num_grasps // shard[1])
    t0 = time.perf_counter()
    bar = tqdm(total=target, initial=min(count, target), desc="labelled grasps", disable=args.quiet, dynamic_ncols=True)
    k, n_shards = shard or (0, 1)
    next_scene = k
    spec = WorkerSpec(SceneGenerator.from_args, (asdict(args),))

    def on_done(d) -> None:
        nonlocal count, pos
        sg = d.result
        write_scene(args.out, sg)
        n, p = len(sg.labels), int(sg.labels.sum())
        done[sg.scene] = (n, p, sg.seconds, sg.unreachable)
        count += n
        pos += p
        bar.update(min(n, max(0, target - bar.n)))
        bar.set_postfix(positive=f"{pos / max(1, count):.0%}", scenes=len(done))

    try:
        while count < target:  # rounds: as many scenes as should reach the target, then a few more if some fell short
            need = target - count
            batch = []
            while len(batch) < max(args.num_procs, int(np.ceil(need / args.grasps_per_scene))):
                if next_scene not in done:
                    batch.append(next_scene)
                next_scene += n_shards
            run_indexed(spec, batch, backend, on_done)
    except WorkError as e:
        raise SystemExit(f"error: {e}\n{len(done)} scene(s) kept in {args.out}; rerun with --resume to finish") from None
    finally:
        bar.close()
    from demos.writer import write_json_atomic

    sim_seconds = sum(v[2] for v in done.values())
    man = dict(
        args=asdict(args),
        grasps=count,
        positives=pos,
        positive_rate=pos / max(1, count),
        scenes=len(done),
        unreachable_candidates=sum(v[3] for v in done.values()),
        scene_seconds=sim_seconds,
        grasps_per_process_second=count / sim_seconds if sim_seconds > 0 else None,
        wall_seconds_this_run=time.perf_counter() - t0,
        backend=backend.describe(),
        shard=args.shard,
        grasp_image_size=G.GRASP_IMAGE_SIZE,
        crop_size=G.GRASP_CROP_SIZE,
        machine=f"{os.cpu_count()} CPUs",
    )
    write_json_atomic(man_path, man)
    log(json.dumps({k: man[k] for k in ("grasps", "positive_rate", "scenes", "grasps_per_process_second")}))
    return man


def main(args: Args) -> int:
    generate(args)
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
