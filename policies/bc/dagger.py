"""DAgger for the image models: roll out a student policy, label every state it visits with a teacher.

    python -m policies.bc.dagger --student runs/bc_train4/bc_cnn/best.pt --teacher bc_transformer \\
        --episodes 100 --seed 2000 --out runs/bc/dagger1 --link runs/bc/relocate_v3
    python -m policies.train_bc --model bc_cnn --data runs/bc/dagger1 --init runs/bc_train4/bc_cnn/best.pt ...

Behaviour cloning trains on the expert's states only; a clone's first mistakes take it to states the
demos never show, and an image policy drifts further from there (Ross et al. 2011). DAgger runs the
student in the BC env (``policies.bc.env``), executes its action (or, with probability
``--teacher-prob``, the teacher's), and records at every step the state, the scene camera and the
*teacher's* action as the label. The teacher is a state policy (default: the shipped ``bc_transformer``,
95% on the test seeds), not the converter's motion-planned expert: that one follows the keyframes of a
plan made for the demo's own start and has no label for a state off its path. A teacher with privileged
state teaching a camera policy is "learning by cheating" (Chen et al. 2019).

Episodes are written in the converted-demo format (``policies.bc.convert``; attribute ``labeler`` =
``teacher:<name>``, episode index ``seed``), so ``BCDataset`` reads them beside the demos; unlike demos they
count whether or not the rollout succeeded. ``--link DIR`` links DIR's episodes into OUT, so one folder
holds demos and rollouts. Seeds must not overlap the test seeds (1000-1099) or the demos (0-599): the
default starts at 2000. An interrupted run keeps its finished episodes; ``--resume`` skips them.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

import numpy as np
import tyro

from policies.bc import env as E


@dataclass
class Args:
    student: str
    """checkpoint of the policy that is rolled out (``policies.train_bc``; an image model)"""
    out: str
    """output folder (converted-demo format)"""
    teacher: str = "bc_transformer"
    """checkpoint (or shipped name) of the state policy that labels every visited state"""
    env: str = "HLRelocate-v1"
    episodes: int = 100
    seed: int = 2000
    """first seed; episode i uses seed + i (keep clear of the demos' 0-599 and the test seeds 1000-1099)"""
    teacher_prob: float = 0.0
    """probability of executing the teacher's action instead of the student's at a step (DAgger's beta)"""
    steps: int = E.EPISODE_STEPS
    link: str | None = None
    """a converted-demo folder whose episodes are linked into OUT (one folder to train on)"""
    resume: bool = False
    """skip the episodes already in OUT"""
    quiet: bool = False


TEST_SEEDS = range(1000, 1100)


def _policy(ckpt: str):
    from policies.registry import make_policy
    from policies.train_bc import load_bc

    model, _ = load_bc(ckpt)
    return make_policy(model.cfg.model, ckpt=ckpt)


def rollout(env, student, teacher, seed: int, teacher_prob: float, env_id: str):
    """One episode in a ``ControlWrapper`` (it ends the episode at its ``max_steps``): returns a ``policies.bc.convert.Converted`` whose labels are the
    teacher's actions at the visited states."""
    from hl_tasks.collection import _state_numpy
    from policies.bc.convert import Converted

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed + 7919)
    obs = env.reset(seed)
    student.reset(env, seed)
    teacher.reset(env, seed)
    views = [v for v in E.VIEWS if f"{v}_rgb" in obs]
    out = dict(actions=[], labels=[], obs=[obs["state"]], rgb=[obs["rgb"]], depth=[obs["depth"]], at_goal=[], success=[],
               states=[_state_numpy(env.env)], **{f"{v}_{k}": [obs[f"{v}_{k}"]] for v in views for k in ("rgb", "depth")})
    done = False
    while not done:
        a_s = np.asarray(student.act(obs, env).action, np.float32)
        a_t = np.asarray(teacher.act(obs, env).action, np.float32)
        run = a_t if rng.random() < teacher_prob else a_s
        obs, info, done = env.step(run)
        out["actions"].append(np.clip(run, -1.0, 1.0))
        out["labels"].append(a_t)
        out["obs"].append(obs["state"])
        out["rgb"].append(obs["rgb"])
        out["depth"].append(obs["depth"])
        for v in views:
            out[f"{v}_rgb"].append(obs[f"{v}_rgb"])
            out[f"{v}_depth"].append(obs[f"{v}_depth"])
        out["at_goal"].append(info["at_goal"])
        out["success"].append(info["success"])
        out["states"].append(_state_numpy(env.env))
    return Converted(
        index=seed, seed=seed, env_id=env_id, success=bool(any(out["success"])),
        success_at_end=bool(out["success"][-1]), actions=np.stack(out["actions"]), expert_actions=np.stack(out["labels"]),
        obs=np.stack(out["obs"]), rgb=np.stack(out["rgb"]), depth=np.stack(out["depth"]),
        **{f"{v}_{k}": np.stack(out[f"{v}_{k}"]) for v in views for k in ("rgb", "depth")},
        at_goal=np.asarray(out["at_goal"], bool), step_success=np.asarray(out["success"], bool), env_states=out["states"],
        seconds=time.perf_counter() - t0, source=f"dagger:{student.options.get('ckpt')}", target_kind=obs["target_kind"],
        noise=teacher_prob, labeler=f"teacher:{teacher.options.get('ckpt')}",
    )


def run(args: Args, log=print) -> dict:
    from tqdm import tqdm

    from demos.format import EPISODES_DIR, episode_filename
    from policies.bc.convert import write_converted

    seeds = list(range(args.seed, args.seed + args.episodes))
    bad = sorted(set(seeds) & set(TEST_SEEDS))
    if bad:
        raise SystemExit(f"error: seeds {bad[0]}-{bad[-1]} are test seeds; choose --seed so that no rollout uses 1000-1099")
    if not 0.0 <= args.teacher_prob <= 1.0:
        raise SystemExit(f"error: --teacher-prob {args.teacher_prob} is not a probability")
    student, teacher = _policy(args.student), _policy(args.teacher)
    if not student.model.cfg.images:
        raise SystemExit(f"error: --student {args.student} is a {student.model.cfg.model} (a state model); DAgger here teaches image models")
    if teacher.model.cfg.images:
        raise SystemExit(f"error: --teacher {args.teacher} is an image model; the teacher labels from the state")
    os.makedirs(os.path.join(args.out, EPISODES_DIR), exist_ok=True)
    from policies.bc.data import link_episodes

    linked = link_episodes(args.link, args.out) if args.link else 0
    exists = lambda s: os.path.exists(os.path.join(args.out, EPISODES_DIR, episode_filename(s)))  # noqa: E731
    taken = [s for s in seeds if exists(s)]
    if taken and not args.resume:
        raise SystemExit(f"error: {args.out} already holds rollouts of seeds {taken[0]}... (pass --resume to skip them)")
    todo = [s for s in seeds if not exists(s)]
    env = E.ControlWrapper(args.env, max_steps=args.steps, images=True, views=student.needs_views)
    done, ok = 0, 0
    try:
        for s in tqdm(todo, desc="dagger", disable=args.quiet, dynamic_ncols=True):
            c = rollout(env, student, teacher, s, args.teacher_prob, args.env)
            write_converted(args.out, c)
            done += 1
            ok += c.success
    finally:
        env.close()
    res = dict(rollouts=done, student_successes=ok, skipped=len(seeds) - len(todo), linked=linked)
    log(f"dagger: {done} rollouts written ({ok} succeeded), {res['skipped']} already there, {linked} demos linked")
    return res


def main(args: Args) -> int:
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
