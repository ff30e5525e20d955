"""Collection against the simulator's floor: how close the collector comes to the work it cannot avoid.

    python benchmarks/collect_floor.py [--episodes 10] [--maniskill-episodes 10] [--json FILE]

In one run on this machine, each pinned to one core (the CPU renderer's threads included):
1. **collector**: ``EpisodeCollector`` (oracle, HLRelocate-v1, 64x64 keyframes) collecting and writing
   ``--episodes`` episodes after a warm-up one, as ``collect_demos`` does; its reset, planning and
   capture times are split out of the total;
2. **floor**: the same episodes' physics and keyframe renders alone: each episode's recorded control
   actions replayed as raw PhysX joint drive targets (the targets ManiSkill's controller set, read
   beforehand) with 5 PhysX steps each, and its keyframe captures at the recorded steps (render-state
   update, picture taken, colour and depth fetched, overlapped with the physics as the collector does);
   no ManiSkill, no success test, no state recording, no planning. The replay must end in the recorded
   final state bit for bit (``floor_replay_exact``), else the floor would not be the same work;
3. **ManiSkill's motion-planning tool** on PickCube-v1 with ``--obs-mode rgb``, per episode from the
   difference of an (n + 1)- and a 1-episode run, so its start-up is not counted;
4. the collector in 2 processes, one core each, against 1 (the speed-up on 2 cores).
Prints s/episode for each and the ratios. Targets (issue 30): collector <= 1.3x the floor, >= 4x
ManiSkill's tool per episode, >= 1.8x on 2 processes.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import sys
import tempfile
import time
from dataclasses import dataclass

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from collect_throughput import hl_throughput, maniskill_tool_seconds  # noqa: E402


@dataclass
class Args:
    episodes: int = 10
    """episodes of the collector and of the floor replay (after one warm-up episode)"""
    maniskill_episodes: int = 10
    env: str = "HLRelocate-v1"
    seed: int = 0
    json: str = ""
    """also write the figures to this JSON file"""


def _drive_targets(env, rec) -> list:
    """The joint drive targets ManiSkill's controller sets for each recorded action (replayed through env.step)."""
    import numpy as np

    env.reset(seed=rec.seed)
    joints = [j._objs[0] for j in env.unwrapped.agent.robot.active_joints]
    out = []
    for a in rec.trajectory.actions:
        env.step(a)
        out.append([float(np.asarray(j.drive_target).reshape(-1)[0]) for j in joints])
    return out


def _floor_episode(env, rec, targets) -> dict:
    """Reset (timed apart), then the episode's physics steps and keyframe captures alone."""
    import numpy as np

    from hl_tasks import geometry as G

    t0 = time.perf_counter()
    env.reset(seed=rec.seed)
    reset_s = time.perf_counter() - t0
    u = env.unwrapped
    sub = u.scene.sub_scenes[0]
    px = u.scene.px
    cam = u.scene.sensors[G.SCENE_CAMERA_UID].camera._render_cameras[0]
    joints = [j._objs[0] for j in u.agent.robot.active_joints]
    for obj in u._hidden_objects:
        obj.hide_visual()
    shots = list(np.asarray(rec.hl["keyframe_env_step"]))
    n_sub = u._sim_steps_per_control
    pending = False
    frames = []

    spent = dict(physics=0.0, captures=0.0)

    def capture():
        t = time.perf_counter()
        _capture()
        spent["captures"] += time.perf_counter() - t

    def _capture():
        nonlocal pending
        if pending:
            frames.append((cam.get_picture("Color"), cam.get_picture("PositionSegmentation")))
        sub.update_render()
        cam.take_picture()
        pending = True

    t0 = time.perf_counter()
    k = 0
    while k < len(shots) and shots[k] == 0:
        capture()
        k += 1
    for step, targ in enumerate(targets, start=1):
        t = time.perf_counter()
        for j, x in zip(joints, targ):
            j.set_drive_target(x)
        for _ in range(n_sub):
            px.step()
        spent["physics"] += time.perf_counter() - t
        while k < len(shots) and shots[k] == step:
            capture()
            k += 1
    if pending:
        frames.append((cam.get_picture("Color"), cam.get_picture("PositionSegmentation")))
    seconds = time.perf_counter() - t0
    art = u.agent.robot._objs[0]
    last = rec.trajectory.env_states.stacked()["articulations"][u.agent.robot.name][-1]
    exact = bool(np.array_equal(np.r_[art.qpos, art.qvel].astype(np.float32), np.r_[last[13:22], last[22:31]]))
    return dict(
        seconds=seconds, reset_seconds=reset_s, captures=len(frames), exact=exact, **{f"{k}_seconds": v for k, v in spent.items()}
    )


def _collector_and_floor(env_id: str, n: int, seed: int, cpu: int | None, queue) -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    import torch

    torch.set_num_threads(1)
    from demos.writer import write_episode
    from hl_tasks.collection import CollectConfig, EpisodeCollector

    col = EpisodeCollector(CollectConfig(env_id, "oracle"))
    out = tempfile.mkdtemp(prefix="hl_floor_")
    write_episode(out, col.collect(0, 10_000 + seed))  # warm-up (shader compilation, first plans)
    recs, reset_s = [], 0.0
    t0 = time.perf_counter()
    for i in range(n):
        t = time.perf_counter()
        col.env.reset(seed=seed + i)
        reset_s += time.perf_counter() - t
        rec = col.collect(i + 1, seed + i, reset=False)
        write_episode(out, rec)
        recs.append(rec)
    collect_s = time.perf_counter() - t0
    plan_s = sum(r.meta["plan_seconds"] for r in recs)
    targets = [_drive_targets(col.env, r) for r in recs]  # untimed
    floor = [_floor_episode(col.env, r, tg) for r, tg in zip(recs, targets)]
    queue.put(
        dict(
            episodes=n,
            success_rate=sum(r.success for r in recs) / n,
            control_steps_per_episode=sum(len(r.trajectory) for r in recs) / n,
            collector_seconds_per_episode=collect_s / n,
            collector_reset_seconds_per_episode=reset_s / n,
            collector_plan_seconds_per_episode=plan_s / n,
            floor_seconds_per_episode=sum(f["seconds"] for f in floor) / n,
            floor_reset_seconds_per_episode=sum(f["reset_seconds"] for f in floor) / n,
            floor_captures_per_episode=sum(f["captures"] for f in floor) / n,
            floor_physics_seconds_per_episode=sum(f["physics_seconds"] for f in floor) / n,
            floor_capture_seconds_per_episode=sum(f["captures_seconds"] for f in floor) / n,
            floor_replay_exact=all(f["exact"] for f in floor),
        )
    )


def main(args: Args) -> dict:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    cpu = sorted(os.sched_getaffinity(0))[0]
    p = ctx.Process(target=_collector_and_floor, args=(args.env, args.episodes, args.seed, cpu, queue))
    p.start()
    res = queue.get()
    p.join()
    one = hl_throughput(args.env, args.episodes, 1, pin=True)
    two = hl_throughput(args.env, args.episodes, 2, pin=True)
    t1 = maniskill_tool_seconds(1, cpu=cpu)
    tn = maniskill_tool_seconds(args.maniskill_episodes + 1, cpu=cpu)
    ms = (tn - t1) / args.maniskill_episodes
    col = res["collector_seconds_per_episode"]
    bound = (
        res["floor_seconds_per_episode"] + res["collector_reset_seconds_per_episode"] + res["collector_plan_seconds_per_episode"]
    )
    out = dict(
        machine=dict(cpus=os.cpu_count(), python=sys.version.split()[0]),
        env=args.env,
        seeds=[args.seed, args.seed + args.episodes - 1],
        **res,
        collector_over_floor=col / res["floor_seconds_per_episode"],
        floor_plus_reset_and_planning_seconds=bound,
        collector_over_floor_plus_reset_and_planning=col / bound,
        maniskill_tool=dict(env="PickCube-v1", obs_mode="rgb", seconds_per_episode=ms, runs_seconds=(t1, tn)),
        ratio_vs_maniskill=ms / col,
        one_process=one,
        two_processes=two,
        speedup_2proc=two["episodes_per_second"] / one["episodes_per_second"],
    )
    print(f"{args.env} oracle, {args.episodes} episodes (seeds {args.seed}-{args.seed + args.episodes - 1}), one core each:")
    print(
        f"  collector {col:.3f} s/ep (reset {res['collector_reset_seconds_per_episode']:.3f}, planning "
        f"{res['collector_plan_seconds_per_episode']:.3f}; {res['control_steps_per_episode']:.0f} control steps, success {res['success_rate']:.0%})"
    )
    print(
        f"  floor     {res['floor_seconds_per_episode']:.3f} s/ep (physics {res['floor_physics_seconds_per_episode']:.3f}, "
        f"{res['floor_captures_per_episode']:.0f} captures {res['floor_capture_seconds_per_episode']:.3f}; "
        f"replay exact: {res['floor_replay_exact']}); collector / floor = {out['collector_over_floor']:.2f}x, "
        f"collector / (floor + reset + planning) = {out['collector_over_floor_plus_reset_and_planning']:.2f}x"
    )
    print(
        f"  ManiSkill's tool (PickCube-v1, --obs-mode rgb) {ms:.3f} s/ep: {out['ratio_vs_maniskill']:.2f}x slower than the collector"
    )
    print(
        f"  floor + reset + planning (what no cut of bookkeeping removes): {bound:.3f} s/ep, so the collector can be "
        f"{ms / bound:.2f}x faster than ManiSkill's tool at most"
    )
    print(
        f"  2 processes {two['episodes_per_second']:.2f} ep/s against 1 process {one['episodes_per_second']:.2f} ep/s: "
        f"{out['speedup_2proc']:.2f}x"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return out


if __name__ == "__main__":
    import tyro

    main(tyro.cli(Args, description=__doc__))
