"""Run any registered policy on any task over fixed seeds and write the results.

    python -m policies.evaluate --policy visual_planner --env HLRelocate-v1 --episodes 30 --out runs/eval/vp_relocate
    python -m policies.evaluate --policy oracle --env HLPlaceRoundBowl-v1 --episodes 100 --out runs/eval/oracle_round
    python -m policies.evaluate ... --resume               # continue an interrupted evaluation
    python -m policies.evaluate ... --opt samples=200 ckpt=runs/train/pp/best.pt   # policy options
    python -m policies.evaluate --policy visual_planner --list-opts                # what the options are
    python -m policies.evaluate ... --num-procs 2                                  # episodes on 2 local processes
    python -m policies.evaluate ... --backend ray --num-procs 32 --ray-address auto   # on a Ray cluster
    python -m policies.evaluate ... --shard 0/4 --out runs/eval/x_0                # a job array's task; then
    python -m policies.evaluate_merge --out runs/eval/x runs/eval/x_0 ... runs/eval/x_3

Episode ``i`` uses seed ``--seed + i``; the default first seed, 1000, starts the test seeds of the project's
seed rule (``policies.train.seeds``: tables use 1000-1999, checkpoint selection 2000-2999). A policy's
checkpoints are checked against the evaluation: seeds of the same task that their training data used are refused,
with the overlap named (``--allow-train-seeds`` runs anyway, and the summary says so). Policy options are typed:
an unknown key or a bad value is an error listing the valid ones, and the defaults are each policy's best measured
settings. Writes, in ``--out``:

* ``episodes.jsonl``: one line per finished episode (seed, success, steps, iterations, seconds,
  failure reason, pick outcomes); appended as each episode ends, so an interruption loses nothing and
  ``--resume`` skips the seeds already there;
* ``summary.json`` and ``summary.md``: policy, env_id, episodes, seeds, success_rate with its Wilson 95%
  interval (``success_ci95``),
  avg_cem_iterations and avg_decisions (planning policies), avg_plan_seconds (per decision), pick_success_rate, ...;
* ``strips/seed_XXXX.png``: per episode and step, the current image, the goal, the predicted outcome of
  the chosen action (where the policy predicts one) and the real outcome (a control policy: five rows, the frame
  at a step and the frame a fifth of the episode later);
* ``videos/seed_XXXX.gif``: the executed keyframes (``--videos``).

Episodes run on this process, on ``--num-procs`` local processes or on Ray actors (``hl_tasks.parallel``: one
episode is the unit of work, each worker builds the env and the policy once); this process writes every file,
and the records are the same whatever the backend or the number of workers (``records_digest``).

Policies: ``oracle``, ``random``, ``visual_planner``, ``perfect_planner``, ``visual_mpc`` (and those
registered by later modules; an unknown name lists them).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import tyro

from demos.writer import write_json_atomic
from hl_tasks.parallel import ScaleArgs, WorkError, WorkerSpec, run_indexed, shard_of


@dataclass
class Args(ScaleArgs):
    policy: str
    """registered policy name"""
    env: str = ""
    """task id, e.g. HLRelocate-v1 (control policies also PandaPickAndPlace-v3, panda-gym's own, the [pandagym] extra)"""
    out: str = ""
    """output folder"""
    episodes: int = 20
    seed: int = 1000
    """first seed; episode i uses seed + i (1000-1999: the test seeds; 2000-2999: checkpoint selection)"""
    max_steps: int = 3
    """decisions per episode for high-level policies (pick-and-places)"""
    max_low_level_steps: int = 40
    """decisions per episode for low-level policies"""
    max_control_steps: int | None = None
    """control steps of an episode for closed-loop control policies (BC; default policies.bc.env.EPISODE_STEPS)"""
    env_kwarg: list[str] = field(default_factory=list)
    """task options as key=value pairs passed to gym.make: --env-kwarg tray_color=blue (HLPlaceRectBowl-v1)"""
    opt: list[str] = field(default_factory=list)
    """policy options as key=value pairs: --opt samples=100 ckpt=PATH (--list-opts lists them)"""
    list_opts: bool = False
    """print the policy's options (type, default, what each does) and exit"""
    allow_train_seeds: bool = False
    """evaluate even on seeds that the policy's checkpoints were trained on (the summary records it)"""
    resume: bool = False
    videos: bool = True
    strips: bool = True
    threads: int = 2
    """torch threads of this process when it runs the episodes itself (each worker process or actor uses 1)"""
    quiet: bool = False


def parse_options(items: list[str]) -> dict:
    out = {}
    for it in items:
        if "=" not in it:
            raise SystemExit(f"error: --opt {it!r} is not key=value")
        k, v = it.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def parse_env_kwargs(items: list[str]) -> dict:
    """``key=value`` task options; a value that reads as JSON (a number, true, a list) is that, else a string."""
    out = {}
    for k, v in parse_options(items).items():
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def check_seeds(policy, env_id: str, seeds: list[int]) -> tuple[list[dict], list[str]]:
    """Each checkpoint of ``policy`` whose training data (its card) used some of ``seeds`` of ``env_id`` (the
    checkpoint and the overlapping seeds), and the checkpoints whose card records no training data (unchecked)."""
    from policies.train.seeds import overlap, seed_ranges
    from policies.train.zoo import card_of

    out, unchecked = [], []
    for ckpt in getattr(policy, "checkpoints", []):
        data = card_of(ckpt).get("training_data")
        if not data:
            unchecked.append(ckpt)
            continue
        ov = overlap(data, env_id, seeds)
        if ov:
            out.append(dict(checkpoint=ckpt, env_id=env_id, seeds=seed_ranges(ov)))
    return out, unchecked


def _finished(path: str) -> dict[int, dict]:
    done = {}
    if not os.path.exists(path):
        return done
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                r = json.loads(line)
            except json.JSONDecodeError as e:
                raise SystemExit(f"error: {path} line {n} is not JSON ({e}); fix or remove the line, then --resume") from e
            done[int(r["seed"])] = r
    return done


RECORD_TIMING_KEYS = ("seconds", "plan_seconds", "avg_plan_seconds")
"""record entries that measure the machine, not the episode"""


def records_digest(records: list[dict]) -> str:
    """A hash of the records (sorted by seed) without their timings: the same on every backend and worker count."""
    import hashlib

    rows = [{k: v for k, v in r.items() if k not in RECORD_TIMING_KEYS} for r in sorted(records, key=lambda r: r["seed"])]
    return hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()


def make_env(env_id: str, policy_kind: str, max_steps: int, env_kwargs: dict | None = None):
    import gymnasium as gym

    import hl_tasks  # noqa: F401
    from hl_tasks import geometry as G
    from hl_tasks.wrappers import HighLevelActionWrapper, HighLevelConfig, LowLevelActionWrapper

    env = gym.make(
        env_id,
        obs_mode="none",
        control_mode="pd_joint_pos",
        reward_mode="sparse",
        sim_backend="physx_cpu",
        sensor_configs={G.SCENE_CAMERA_UID: dict(width=G.DEFAULT_IMAGE_SIZE, height=G.DEFAULT_IMAGE_SIZE)},
        **(env_kwargs or {}),
    )
    if policy_kind == "low_level":
        return LowLevelActionWrapper(env, max_steps=max_steps)
    return HighLevelActionWrapper(env, HighLevelConfig(clip_actions=True, max_high_level_steps=max_steps))


CONTROL_STRIP_ROWS = 5
"""a control episode's strip: this many rows, each the frames a fifth of the episode apart"""


def _goal_frame(wenv) -> np.ndarray | None:
    """The task's goal image (robot out of view) for the strip, rendered after the episode so the episode is the
    same with or without it; None where the task has none (``has_goal_image``: HLCubeToGoal-v1's goal is a cube in view)."""
    u = wenv.env.unwrapped
    if not getattr(u, "has_goal_image", False):
        return None
    return u.get_goal_images()["rgb"][0].cpu().numpy()


def run_control_episode(policy, wenv, seed: int, video_every: int = 5, strips: bool = True) -> tuple[dict, list, list]:
    """One closed-loop control episode (``policy.kind == 'control'``): ``wenv.max_steps`` steps, never
    stopped early; ``score`` = steps with the object at the goal, ``success`` = succeeded at some step. Its strip
    rows (``CONTROL_STRIP_ROWS``) pair the frame at a step with the frame a fifth of the episode later."""
    t0 = time.perf_counter()
    obs = wenv.reset(seed=seed)
    policy.reset(wenv.env, seed)
    every = max(1, wenv.max_steps // CONTROL_STRIP_ROWS) if strips else 0
    marks = [obs["rgb"] if "rgb" in obs else wenv.frame()] if strips else []
    frames, score, success, success_end, plan_s, reason = [], 0, False, False, [], "never_succeeded"
    while True:
        try:
            d = policy.act(obs, wenv.env)
        except Exception as e:  # recorded with its reason, never hidden
            reason = f"policy_error: {type(e).__name__}: {e}"
            break
        plan_s.append(d.plan_seconds)
        obs, info, done = wenv.step(d.action)
        score += int(info["at_goal"])
        success |= info["success"]
        success_end = info["success"]
        video = bool(video_every) and wenv.t % video_every == 0
        mark = bool(every) and (wenv.t % every == 0 or done)
        if video or mark:
            frame = obs["rgb"] if "rgb" in obs else wenv.frame()
            if video:
                frames.append(frame)
            if mark:
                marks.append(frame)
        if done:
            break
    rec = dict(
        seed=seed,
        success=bool(success),
        success_at_end=bool(success_end),
        score=score,
        steps=wenv.t,
        iterations=0,
        seconds=time.perf_counter() - t0,
        plan_seconds=float(np.sum(plan_s)),
        avg_plan_seconds=float(np.mean(plan_s)) if plan_s else 0.0,
        failure_reason="" if success else reason,
        picks=0,
        picks_held=0,
        picks_target=0,
        pick_outcomes=[],
        last_status=None,
    )
    rows = []
    if strips:
        goal = _goal_frame(wenv)
        rows = [(a, goal, None, b) for a, b in zip(marks[:-1], marks[1:])][:CONTROL_STRIP_ROWS]
    return rec, rows, frames


def run_episode(policy, wenv, seed: int) -> tuple[dict, list, list]:
    """One episode; returns its record, the strip rows and the executed frames."""
    t0 = time.perf_counter()
    obs, _ = wenv.reset(seed=seed)
    policy.reset(wenv.env, seed)
    rows, frames = [], [obs["rgb"]]
    steps = iterations = 0
    plan_s = []
    picks = []
    actions, costs, infos = [], [], []
    reason, success, info = "max_steps", False, {}
    while True:
        obs["camera"] = wenv.camera()
        try:
            d = policy.act(obs, wenv.env)
        except Exception as e:  # a planning failure is recorded with its reason, never hidden
            reason = f"policy_error: {type(e).__name__}: {e}"
            break
        plan_s.append(d.plan_seconds)
        iterations += d.iterations
        actions.append([round(float(v), 5) for v in np.asarray(d.action).ravel()])
        costs.append(None if d.info.get("cost") is None else float(d.info["cost"]))
        infos.append({k: v for k, v in d.info.items() if v is None or isinstance(v, (bool, int, float, str))})
        before = obs["rgb"]
        obs, _, terminated, truncated, info = wenv.step(d.action) if d.pick_z is None else wenv.step(d.action, pick_z=d.pick_z)
        steps += 1
        res = info.get("execution")
        if res is not None:
            if res.rgb is not None:
                frames += list(res.rgb[1:])
            if getattr(wenv, "picks", True) and res.status != "planning_failed" and res.status != "unreachable":
                picks.append(pick_outcome(res, wenv.env.unwrapped))
        rows.append((before, obs["goal_rgb"], d.predicted, obs["rgb"]))
        success = bool(info.get("success", False))
        if success:
            reason = ""
            break
        if bool(info.get("fail", False)):
            reason = "task_failed (" + ", ".join(k for k in ("touched_obstacle", "object_fell") if info.get(k)) + ")"
            break
        if res is not None and not res.completed:
            reason = f"execution_{res.status}"  # recorded, then the episode goes on from where the robot is
        if truncated:
            reason = "max_steps"
        if terminated or truncated:
            break
    rec = dict(
        seed=seed,
        success=success,
        steps=steps,
        iterations=iterations,
        seconds=time.perf_counter() - t0,
        plan_seconds=float(np.sum(plan_s)),
        avg_plan_seconds=float(np.mean(plan_s)) if plan_s else 0.0,
        failure_reason=reason,
        picks=len(picks),
        picks_held=sum(p != "missed" for p in picks),
        picks_target=sum(p == "target" for p in picks),
        pick_outcomes=picks,
        last_status=getattr(info.get("execution"), "status", None),
        actions=actions,
        costs=costs,
        decision_info=infos,
    )
    return rec, rows, frames


def pick_outcome(res, env) -> str:
    """What a pick-and-place's grasp did: ``target`` (the task's object, held to the place), ``missed``
    (closed on nothing), ``dropped`` (lost before the place), or the kind of wrong object held to the
    place: ``bowl`` or ``distractor``."""
    from hl_tasks.objects import BOWL_KINDS

    if res.status == "grasp_missed":
        return "missed"
    if res.status == "object_dropped" or res.held_kind is None:
        return "dropped"
    if res.held_kind == env.target_kind(0):
        return "target"
    return "bowl" if res.held_kind in BOWL_KINDS else "distractor"


def _strip(rows, path):
    import imageio.v2 as imageio

    blank = None
    lines = []
    for cur, goal, pred, real in rows:
        blank = np.full_like(cur, 255) if blank is None else blank
        sep = np.full((cur.shape[0], 2, 3), 255, np.uint8)
        goal = blank if goal is None else goal
        lines.append(np.concatenate([cur, sep, goal, sep, pred if pred is not None else blank, sep, real], 1))
    if lines:
        imageio.imwrite(path, np.concatenate(lines, 0))


def _decisions(record: dict) -> int:
    """Planning decisions of an episode (the study's "avg. iters"): the steps whose action was planned
    (with a cost); a low-level MPC executing several steps of one plan decides once for them."""
    return sum(c is not None for c in record.get("costs", []))


def summarize(records: list[dict], args: Args, policy, options: dict) -> dict:
    from policies.stats import wilson

    n = len(records)
    succ = [r for r in records if r["success"]]
    picks = sum(r["picks"] for r in records)
    picks_target = sum(r.get("picks_target", 0) for r in records)
    s = dict(
        policy=args.policy,
        options=options,
        env_id=args.env,
        episodes=n,
        seeds=sorted(r["seed"] for r in records),
        success_rate=len(succ) / n if n else 0.0,
        successes=len(succ),
        success_ci95=list(wilson(len(succ), n)),
        avg_steps=float(np.mean([r["steps"] for r in records])) if n else 0.0,
        avg_steps_solved=float(np.mean([r["steps"] for r in succ])) if succ else None,
        avg_cem_iterations=float(np.mean([r["iterations"] for r in records])) if policy.plans and n else None,
        avg_cem_iterations_solved=float(np.mean([r["iterations"] for r in succ])) if policy.plans and succ else None,
        avg_decisions=float(np.mean([_decisions(r) for r in records])) if policy.plans and n else None,
        avg_plan_seconds=float(np.sum([r["plan_seconds"] for r in records]) / max(1, sum(r["steps"] for r in records))),
        avg_episode_seconds=float(np.mean([r["seconds"] for r in records])) if n else 0.0,
        pick_success_rate=(picks_target / picks) if picks else None,
        pick_success_ci95=list(wilson(picks_target, picks)) if picks else None,
        first_pick_success_rate=_first_pick_rate(records),
        pick_outcomes={k: sum(o == k for r in records for o in r.get("pick_outcomes", [])) for k in PICK_OUTCOMES},
        failure_reasons={
            k: sum(1 for r in records if r["failure_reason"] == k)
            for k in sorted({r["failure_reason"] for r in records if not r["success"]})
        },
        max_steps=_max_steps(args, policy),
        machine=_machine(),
    )
    if policy.kind == "control":
        ends = sum(bool(r["success_at_end"]) for r in records)
        s.update(
            avg_score=float(np.mean([r["score"] for r in records])) if n else 0.0,
            success_at_end_rate=ends / n if n else 0.0,
            success_at_end_ci95=list(wilson(ends, n)),
        )
    return s


def _max_steps(args: Args, policy) -> int:
    if policy.kind == "control":
        from policies.bc.cube_env import CUBE_ENV_IDS
        from policies.bc.env import EPISODE_STEPS

        if args.env in CUBE_ENV_IDS:
            from hl_tasks.panda_gym_setting import EPISODE_STEPS as PANDA_GYM_STEPS
            from hl_tasks.panda_gym_setting import PANDA_GYM_ENV_ID
            from hl_tasks.tasks.cube_to_goal import EPISODE_STEPS as CUBE_STEPS

            return args.max_control_steps or (PANDA_GYM_STEPS if args.env == PANDA_GYM_ENV_ID else CUBE_STEPS)
        return args.max_control_steps or EPISODE_STEPS
    return args.max_steps if policy.kind == "high_level" else args.max_low_level_steps


PICK_OUTCOMES = ("target", "missed", "dropped", "bowl", "distractor")


def _first_pick_rate(records: list[dict]) -> float | None:
    firsts = [r["pick_outcomes"][0] for r in records if r.get("pick_outcomes")]
    return sum(o == "target" for o in firsts) / len(firsts) if firsts else None


def _machine() -> str:
    import platform

    return f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}"


def _rate(s: dict, key: str) -> str:
    ci = s.get(f"{key}_ci95")
    r = f"{100 * s[f'{key}_rate']:.0f}%"
    return r + (f" [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]" if ci else "")


def _markdown(s: dict) -> str:
    if "avg_score" in s:
        return (
            "| policy | task | episodes | score (steps at the goal) | success | success at end | s / decision |\n"
            "|---|---|---|---|---|---|---|\n"
            f"| {s['policy']} | {s['env_id']} | {s['episodes']} | {s['avg_score']:.1f} / {s['max_steps']} | "
            f"{_rate(s, 'success')} | {_rate(s, 'success_at_end')} | {s['avg_plan_seconds']:.4f} |\n"
        )
    it = "n/a" if s["avg_cem_iterations"] is None else f"{s['avg_cem_iterations']:.2f}"
    pk = "n/a" if s["pick_success_rate"] is None else f"{100 * s['pick_success_rate']:.0f}%"
    return (
        "| policy | task | episodes | success | avg CEM iterations | avg steps | plan s / decision | pick success |\n"
        "|---|---|---|---|---|---|---|---|\n"
        f"| {s['policy']} | {s['env_id']} | {s['episodes']} | {_rate(s, 'success')} | {it} | {s['avg_steps']:.2f} | "
        f"{s['avg_plan_seconds']:.2f} | {pk} |\n"
    )


class EpisodeWorker:
    """One policy and its env (built once per worker); ``worker(i)`` runs episode ``i`` (seed ``seed + i``) and
    returns its record, strip rows and frames."""

    def __init__(self, args_dict: dict, threads: int):
        import torch

        from hl_tasks.collection import freeze_startup_heap
        from policies.registry import make_policy

        torch.set_num_threads(threads)
        args = Args(**args_dict)
        self.seed = args.seed
        self.policy = make_policy(args.policy, **parse_options(args.opt))
        freeze_startup_heap()  # after the policy's imports and weights, before its env
        env_kwargs = parse_env_kwargs(args.env_kwarg)
        if self.policy.kind == "control":
            from policies.bc.cube_env import cube_control_wrapper, setting_of
            from policies.bc.env import ControlWrapper

            if env_kwargs:
                raise ValueError(f"--env-kwarg is not supported for control policies ({args.policy})")
            setting = getattr(self.policy, "setting", None)
            if setting is not None and setting != setting_of(args.env):
                raise ValueError(
                    f"{args.policy} acts in the BC {setting!r} setting, but {args.env} is a {setting_of(args.env)!r} task "
                    f"(HLCubeToGoal-v1 is 'cube', the relocation tasks 'relocate'); pass a checkpoint of this task's setting"
                )
            if setting_of(args.env) == "cube":
                images = getattr(self.policy, "needs_images", True)
                self.wenv = cube_control_wrapper(args.env, _max_steps(args, self.policy), images=images)
            else:
                self.wenv = ControlWrapper(
                    args.env,
                    _max_steps(args, self.policy),
                    images=getattr(self.policy, "needs_images", True),
                    views=getattr(self.policy, "needs_views", ()),
                )
            every = 5 if args.videos else 0
            self.episode = lambda p, w, sd: run_control_episode(p, w, sd, video_every=every, strips=args.strips)  # noqa: E731
        else:
            self.wenv = make_env(
                args.env, self.policy.kind, _max_steps(args, self.policy), {**self.policy.env_kwargs, **env_kwargs}
            )
            self.episode = run_episode

    def __call__(self, i: int):
        return self.episode(self.policy, self.wenv, self.seed + i)

    def close(self) -> None:
        self.wenv.close()


def _check_env_kwargs(env_id: str, kwargs: dict, policy_name: str, kind: str) -> None:
    """Refuse, before any episode runs, task options that the task's constructor does not take."""
    import inspect

    from mani_skill.utils.registration import REGISTERED_ENVS

    import hl_tasks  # noqa: F401

    if kind == "control":
        raise SystemExit(f"error: --env-kwarg is not supported for control policies ({policy_name})")
    if env_id not in REGISTERED_ENVS:
        raise SystemExit(f"error: unknown env id {env_id!r}")
    names = set()
    for c in REGISTERED_ENVS[env_id].cls.__mro__:
        if "__init__" in c.__dict__:
            names |= {
                p.name
                for p in inspect.signature(c.__init__).parameters.values()
                if p.kind == p.KEYWORD_ONLY or p.default is not p.empty
            }
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise SystemExit(f"error: {env_id} takes no option(s) {', '.join(unknown)}; its options: {', '.join(sorted(names))}")


def evaluate(args: Args) -> dict:
    import torch
    from tqdm import tqdm

    from policies.registry import make_policy

    torch.set_num_threads(args.threads)
    if not args.env or not args.out:
        raise SystemExit("error: --env and --out are required (only --list-opts runs without them)")
    try:
        backend, shard = args.scale_backend(), args.scale_shard()
    except WorkError as e:
        raise SystemExit(f"error: {e}") from None
    if args.episodes < 1:
        raise SystemExit(f"error: --episodes must be at least 1, got {args.episodes}")
    options = parse_options(args.opt)
    policy = make_policy(args.policy, **options)
    if args.env_kwarg:
        _check_env_kwargs(args.env, parse_env_kwargs(args.env_kwarg), args.policy, policy.kind)
    indices = shard_of(range(args.episodes), shard)
    seeds = [args.seed + i for i in indices]
    leaks, unchecked = check_seeds(policy, args.env, seeds)
    for ckpt in unchecked:
        print(f"warning: {ckpt} records no training data (no card): its training seeds cannot be checked", file=sys.stderr)
    if leaks and not args.allow_train_seeds:
        from policies.train.seeds import describe_ranges

        what = "; ".join(f"{x['checkpoint']} was trained on {x['env_id']} seeds {describe_ranges(x['seeds'])}" for x in leaks)
        raise SystemExit(
            f"error: evaluation seeds {seeds[0]}-{seeds[-1]} overlap the training data: {what}. Use the test seeds "
            "(--seed 1000), or pass --allow-train-seeds to run anyway (the summary records it)"
        )
    os.makedirs(args.out, exist_ok=True)
    ep_path = os.path.join(args.out, "episodes.jsonl")
    if os.path.exists(ep_path) and not args.resume:
        raise SystemExit(f"error: {ep_path} exists; pass --resume to continue it or choose another --out")
    done = _finished(ep_path)
    todo = [i for i in indices if args.seed + i not in done]
    records = [done[s] for s in seeds if s in done]
    stats = None
    if todo:
        if args.strips:
            os.makedirs(os.path.join(args.out, "strips"), exist_ok=True)
        if args.videos:
            os.makedirs(os.path.join(args.out, "videos"), exist_ok=True)
        bar = tqdm(total=len(todo), desc=f"{args.policy} on {args.env}", disable=args.quiet, dynamic_ncols=True)

        def on_done(d) -> None:
            rec, rows, frames = d.result
            seed = rec["seed"]
            records.append(rec)
            with open(ep_path, "a") as f:
                f.write(json.dumps(rec) + "\n")
            if args.strips and rows:
                _strip(rows, os.path.join(args.out, "strips", f"seed_{seed:04d}.png"))
            if args.videos and frames:
                import imageio.v2 as imageio

                imageio.mimsave(os.path.join(args.out, "videos", f"seed_{seed:04d}.gif"), frames, duration=0.15, loop=0)
            bar.update(1)
            bar.set_postfix(success=f"{np.mean([r['success'] for r in records]):.0%}")

        inline = backend.kind == "local" and backend.workers == 1
        spec = WorkerSpec(EpisodeWorker, (asdict(args), args.threads if inline else 1))
        try:
            stats = run_indexed(spec, todo, backend, on_done)
        except WorkError as e:
            raise SystemExit(f"error: {e}\n{len(records)} episode(s) kept in {ep_path}; rerun with --resume to finish") from None
        finally:
            bar.close()
    records.sort(key=lambda r: r["seed"])
    s = summarize(records, args, policy, policy.options)
    s["options_given"] = options
    s["train_seed_overlap"] = leaks
    s["unchecked_checkpoints"] = unchecked
    s["args"] = asdict(args)
    s["backend"] = backend.describe()
    s["workers_lost"] = stats.workers_lost if stats else 0
    s["records_digest"] = records_digest(records)
    write_json_atomic(os.path.join(args.out, "summary.json"), s)
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write(_markdown(s))
    return s


def main(args: Args) -> int:
    if args.list_opts:
        from policies.options import describe_options
        from policies.registry import policy_class

        cls = policy_class(args.policy)
        print(f"options of {args.policy} (--opt key=value ...):")
        print(describe_options(cls.Options), end="")
        return 0
    s = evaluate(args)
    print(_markdown(s))
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
