"""Convert motion-planned oracle demos (``pd_joint_pos``, 20 Hz) to the BC control setting (``policies.bc.env``).

    python -m policies.bc.convert --src runs/demos/relocate600 --out runs/bc/relocate --num-procs 2
    python -m policies.bc.convert --src runs/demos/relocate600 --out runs/bc/relocate --resume
    python -m policies.bc.convert ... --backend ray --num-procs 32 --ray-address auto   # on a Ray cluster
    python -m policies.bc.convert ... --shard 2/4 --out runs/bc/relocate_2   # a job array's task; then
    python -m policies.bc.merge --out runs/bc/relocate --src runs/bc/relocate_0 ... runs/bc/relocate_3

One demo is the unit of work (``hl_tasks.parallel``: this process, local processes or Ray actors, each building
the BC env once; ``--shard K/N`` converts the demos with index % N == K); this process writes every file. On a
Ray cluster the workers read the demos themselves, so ``--src`` must be readable at the same path on every node
(a shared disk, or a copy at that path).

The project's own closed-loop converter (ManiSkill's replay tool converts the control mode too, but
cannot record the state vector and the goal-marked camera image in one pass): each demo is reset with
its seed in the BC env and its motion-planned keyframes (``hl/keyframes``: above the pick, the grasp,
the lift, above the place, the release, the retreat; the motion planner joins them by straight screw
moves) are followed by a proportional ``pd_ee_delta_pose`` controller, 5 cm a step at most, stopping
within 5 mm where the motion stops and holding the pose while the gripper closes or opens, so the
fingers close and open where the motion-planned expert's did. The expert's action is then a function
of the state (where the object, the goal and the gripper are), not of the time along a planned path,
which a cloned policy could not observe. During travel the executed action carries DART-style noise
(``--noise``) while the noise-free expert action is recorded as the label. At every step the state vector, the scene-camera RGB-D
image and the task's ``is_obj_at_goal`` / ``success`` are recorded. An episode's ``success`` is ManiSkill's
``success_once`` (the task succeeded at some step; ``success_at_end`` is kept too).

Writes ``OUT/episodes/ep_XXXXXX.h5`` (one per demo, atomically; same index as the demo, plus ``--index-offset``) and
``OUT/manifest.json`` (success rate, and the mean score: steps with the object at the goal out of a
150-step test episode, the expert's row of the study's table when the demos are of the test seeds and
``--noise 0``). A demo whose converted run fails is kept with ``success = False`` and counted.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np
import sapien
import torch
import tyro

from demos.control_episode import ControlEpisode, write_control_episode
from hl_tasks import geometry as G
from hl_tasks.parallel import ScaleArgs, WorkError, WorkerSpec, run_indexed, shard_of
from policies.bc import env as E

ROUND_KINDS = ("football",)


@dataclass
class Args(ScaleArgs):
    src: str
    """oracle demo dataset (python -m hl_tasks.collect_demos --policy oracle)"""
    out: str
    num_episodes: int | None = None
    """convert only the first N demos (default: all)"""
    resume: bool = False
    index_offset: int = 0
    """the converted episode of demo ``i`` gets index ``i + index_offset`` (its ``source`` attribute names the
    demo file): two collections converted with offsets that keep their indices apart can be merged into one
    training folder (``python -m policies.bc.merge``); the held-out split is index % 10 == 0 either way"""
    images: bool = True
    """render and store the scene camera at every step (image models need it)"""
    pos_tol: float = 0.005
    """a keyframe before a gripper change (and the last) is reached within this (m) ...; keyframes passed
    through on a straight move are not targets"""
    rot_tol: float = 0.15
    """... and within this (rad) of its yaw"""
    pass_tol: float = 0.02
    pass_rot_tol: float = 0.3
    """a corner of the path (a keyframe followed by another move) counts as reached this close (m, rad): the
    expert never stops there, so no state of the demos has both a stop and a go label"""
    gain: float = 1.5
    """proportional gain on the pose error: the delta controller covers about 2/3 of a commanded step in
    one control step, so 1.5 nearly closes the error in one step (and keeps the labels near a target large
    enough for a cloned policy to still move)"""
    max_speed: float = 0.5
    """translation actions are capped at this norm (normalised: 5 cm a step)"""
    approach_speed: float = 0.2
    """translation cap (normalised: 2 cm a step) on the last move before the fingers close or open: the
    descent to a grasp spreads over several states (a cloned policy sees how the approach ends) and does not
    knock the object"""
    gripper_steps: int = 4
    """steps holding the pose after the gripper command changed, while the fingers finish closing or opening"""
    gripper_lag: int = 3
    """DART-style noise on the gripper (with ``noise`` > 0): at each toggle the executed gripper command keeps
    its old value for 0 to this many steps (uniform) while the label already says close (open), so the
    demos hold several "at the grasp, fingers still open: close" states, the state a clone stops in"""
    toggle_distance: float = 0.0
    """the gripper command changes this far (m) before the grasp or the release pose; 0: once the pose is
    reached (within ``pos_tol``), so the fingers close on a still hand (closing during the last 1.2 cm of a
    moving approach squeezed the football out of 38% of the grasps) and a clone that arrives at the grasp with
    open fingers is in a state the demos label close"""
    max_steps_per_keyframe: int = 25
    noise: float = 0.15
    """DART-style noise: the executed action is the expert's plus Gaussian noise of this standard deviation
    (translation and rotation dims, normalised units) and the expert's own action is recorded as the
    label, so the demos show how the expert recovers from the deviations a learned policy makes (0: off)"""
    noise_free_radius: float = 0.04
    """no noise within this distance (m) of the keyframe: the last few cm of the descent to a grasp are
    clean (a finger that brushes the football on the way down rolls it away)"""
    carry_noise: float = 0.05
    """the noise while the fingers are closed (carrying): jerks at the full ``noise`` shake the football out
    of the hand"""
    quiet: bool = False


class ConvertError(RuntimeError):
    pass


# ----------------------------------------------------------------------------- poses and actions
def _pose_matrix(p, q) -> np.ndarray:
    return sapien.Pose(np.asarray(p, np.float64), np.asarray(q, np.float64)).to_transformation_matrix()


def current_tcp(env) -> np.ndarray:
    """TCP pose (4x4) in the robot's root frame now."""
    u = env.unwrapped
    root = u.agent.robot.pose
    T_root = _pose_matrix(root.p[0].cpu().numpy(), root.q[0].cpu().numpy())
    tcp = u.agent.tcp.pose
    return np.linalg.inv(T_root) @ _pose_matrix(tcp.p[0].cpu().numpy(), tcp.q[0].cpu().numpy())


def delta_action(cur: np.ndarray, target: np.ndarray, gripper: float, max_speed: float = 1.0, gain: float = 1.0) -> np.ndarray:
    """The normalised ``pd_ee_delta_pose`` action (7,) that moves the TCP from ``cur`` towards ``target``:
    ``gain`` times the pose error, translation capped at ``max_speed`` in norm, rotation at 1."""
    from mani_skill.utils.geometry.rotation_conversions import matrix_to_euler_angles

    dp = gain * (target[:3, 3] - cur[:3, 3]) / E.POS_SCALE
    n = np.linalg.norm(dp)
    if n > max_speed:
        dp = dp * (max_speed / n)
    dR = target[:3, :3] @ cur[:3, :3].T  # root-aligned rotation delta, applied as q = dq * q_prev
    rot = gain * matrix_to_euler_angles(torch.as_tensor(dR[None]), "XYZ")[0].numpy() / E.ROT_SCALE
    n = np.linalg.norm(rot)
    if n > 1.0:
        rot = rot / n
    return np.concatenate([dp, rot, [gripper]]).astype(np.float32)


def _same_direction(k0, k1, k2) -> bool:
    """Keyframes k0 -> k1 -> k2 lie on one straight move (k1 is passed through, not stopped at)."""
    d1, d2 = k1[:4] - k0[:4], k2[:4] - k1[:4]
    n1, n2 = np.linalg.norm(d1), np.linalg.norm(d2)
    return bool(n1 > 1e-9 and n2 > 1e-9 and d1 @ d2 / (n1 * n2) > 0.999)


def pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    dR = a[:3, :3] @ b[:3, :3].T
    ang = float(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1.0, 1.0)))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), ang


# ----------------------------------------------------------------------------- one episode
class Converter:
    def __init__(self, env_id: str, args: Args):
        self.env_id, self.args = env_id, args
        self.env = E.make_bc_env(env_id)

    def close(self):
        self.env.close()

    def convert(self, demo_path: str) -> ControlEpisode:
        from demos.reader import read_episode
        from hl_tasks.sim_state import state_numpy

        a = self.args
        t0 = time.perf_counter()
        ep = read_episode(demo_path, load_images=False)
        if ep.env_id != self.env_id:
            raise ConvertError(f"{demo_path}: a {ep.env_id} demo, the converter runs {self.env_id}")
        keys = np.asarray(ep.hl["keyframes"], np.float64).copy()  # (T + 1, 5) base-frame x, y, z, yaw, gripper (1 closed)
        if ep.meta.get("target") in ROUND_KINDS:
            keys[1:, 3] = keys[0, 3]  # a sphere is grasped in any yaw: keep the hand's, do not turn to the ball's

        env = self.env
        obs, _ = env.reset(seed=ep.seed)
        out = dict(
            actions=[], expert=[], obs=[E.state_vector(obs)], rgb=[], depth=[], at_goal=[], success=[], states=[state_numpy(env)]
        )

        def record_images():
            if a.images:
                r, d = E.render_frame(env)
                out["rgb"].append(r)
                out["depth"].append(d)

        record_images()
        rng = np.random.default_rng(ep.seed + 31337)

        def step(target, g, speed=None, run_gripper=None):
            cur = current_tcp(env)
            act = delta_action(cur, target, g, a.max_speed if speed is None else speed, a.gain)
            run = act.copy()
            if run_gripper is not None:
                run[6] = run_gripper
            sigma = 0.0 if after_toggle[0] else a.noise if g > 0 else a.carry_noise
            if sigma > 0 and np.linalg.norm(target[:3, 3] - cur[:3, 3]) > a.noise_free_radius:
                run[:6] = np.clip(run[:6] + rng.normal(0.0, sigma, 6).astype(np.float32), -1.0, 1.0)
            o, _, _, _, info = env.step(run)
            out["actions"].append(run)
            out["expert"].append(act)
            out["obs"].append(E.state_vector(o))
            out["at_goal"].append(bool(info["is_obj_at_goal"][0]))
            out["success"].append(bool(info["success"][0]))
            out["states"].append(state_numpy(env))
            record_images()

        def reach(target, g, tol, rot_tol):
            for _ in range(a.max_steps_per_keyframe):
                dp, dr = pose_error(current_tcp(env), target)
                if dp <= tol and dr <= rot_tol:
                    return
                step(target, g)

        g = 1.0  # open
        after_toggle = [False]  # the move right after the fingers closed (the lift) or opened (the retreat) runs noise-free
        for k in range(1, len(keys)):
            target = G.tcp_down_matrix(keys[k, :3], keys[k, 3])  # the robot's root frame is the base frame
            if keys[k, 4] != keys[k - 1, 4]:  # the gripper toggled on the way in; hold the pose until it has
                g_prev, g = g, -1.0 if keys[k, 4] >= 0.5 else 1.0
                lag = int(rng.integers(0, a.gripper_lag + 1)) if a.noise > 0 else 0
                for _ in range(lag):  # DART on the gripper: the label toggles, the executed command lags
                    step(target, g, run_gripper=g_prev)
                for _ in range(a.gripper_steps):
                    step(target, g)
                after_toggle[0] = True  # a jerk here knocks the object out of (or back into) the fingers
                continue
            if k < len(keys) - 1 and keys[k + 1, 4] == keys[k, 4] and _same_direction(keys[k - 1], keys[k], keys[k + 1]):
                continue  # a keyframe passed through on a straight move: aim at the end of the move instead
            before_gripper = k < len(keys) - 1 and keys[k + 1, 4] != keys[k, 4]
            if before_gripper:
                # close (open) the fingers during the last ``toggle_distance`` of the approach, not after a stop:
                # the toggle is then a function of how far the gripper is from the grasp (release)
                g_next = -1.0 if keys[k + 1, 4] >= 0.5 else 1.0
                for _ in range(a.max_steps_per_keyframe):
                    dp, dr = pose_error(current_tcp(env), target)
                    if dp <= a.pos_tol and dr <= a.rot_tol:
                        break
                    step(target, g_next if dp <= a.toggle_distance else g, a.approach_speed)
                g = g_next
            elif k == len(keys) - 1:
                reach(target, g, a.pos_tol, a.rot_tol)
            else:
                reach(target, g, a.pass_tol, a.pass_rot_tol)  # a corner of the path: turn towards the next one early
            after_toggle[0] = False
        info = env.unwrapped.evaluate()
        n = len(out["actions"])
        return ControlEpisode(
            index=ep.episode_index + a.index_offset,
            seed=ep.seed,
            env_id=ep.env_id,
            success=bool(any(out["success"]) or info["success"][0]),
            success_at_end=bool(info["success"][0]),
            actions=np.stack(out["actions"]),
            expert_actions=np.stack(out["expert"]),
            obs=np.stack(out["obs"]),
            rgb=np.stack(out["rgb"]) if a.images else None,
            depth=np.stack(out["depth"]) if a.images else None,
            at_goal=np.asarray(out["at_goal"], bool).reshape(n),
            step_success=np.asarray(out["success"], bool).reshape(n),
            env_states=out["states"],
            seconds=time.perf_counter() - t0,
            source=os.path.abspath(demo_path),
            target_kind=str(env.unwrapped.target_kind()),
            control_mode=E.CONTROL_MODE,
            control_freq=E.CONTROL_FREQ,
            env_kwargs=E.bc_env_kwargs(),
            noise=a.noise,
        )


# ----------------------------------------------------------------------------- the job
class ConvertWorker:
    """A converter (the BC env, built once per worker); ``worker(i)`` converts the demo of index ``i`` in ``--src``."""

    def __init__(self, env_id: str, args_dict: dict):
        torch.set_num_threads(1)
        self.args = Args(**args_dict)
        self.converter = Converter(env_id, self.args)

    def __call__(self, i: int) -> ControlEpisode:
        from demos.format import EPISODES_DIR, episode_filename

        return self.converter.convert(os.path.join(self.args.src, EPISODES_DIR, episode_filename(i)))

    def close(self) -> None:
        self.converter.close()


def episode_score(at_goal: np.ndarray, steps: int = E.EPISODE_STEPS) -> int:
    """Steps with the object at the goal in a test-length episode; after a shorter demo the scene stays as it ended."""
    a = np.asarray(at_goal, bool)[:steps]
    return int(a.sum() + (steps - len(a)) * bool(a[-1])) if len(a) else 0


def run(args: Args, log=print) -> dict:
    from tqdm import tqdm

    from demos.reader import DatasetError, episode_index_of, episode_paths, read_episode
    from policies.bc.data import BCDataError, read_bc_episode

    try:
        backend, shard = args.scale_backend(), args.scale_shard()
    except WorkError as e:
        raise SystemExit(f"error: {e}") from None
    args.src = os.path.abspath(args.src)  # workers on other nodes read it at this path
    srcs = episode_paths(args.src)
    if args.num_episodes is not None:
        srcs = srcs[: args.num_episodes]
    keep = set(shard_of([episode_index_of(p) for p in srcs], shard))
    srcs = [p for p in srcs if episode_index_of(p) in keep]
    if not srcs:
        raise SystemExit(f"error: {args.src} holds no episodes")
    env_id = read_episode(srcs[0], load_images=False).env_id
    man_path = os.path.join(args.out, "manifest.json")
    if os.path.exists(man_path) and not args.resume:
        raise SystemExit(f"error: {args.out} exists; pass --resume to continue it or choose another --out")
    if args.index_offset < 0:
        raise SystemExit(f"error: --index-offset {args.index_offset} is negative")
    if os.path.exists(man_path):
        with open(man_path) as f:
            before = json.load(f)["args"].get("index_offset", 0)
        if before != args.index_offset:
            raise SystemExit(
                f"error: {args.out} was converted with --index-offset {before}; resume it with the same offset, not {args.index_offset}"
            )
    done = {}
    ep_dir = os.path.join(args.out, "episodes")
    if args.resume and os.path.isdir(ep_dir):
        for n in os.listdir(ep_dir):
            p = os.path.join(ep_dir, n)
            if n.endswith(".tmp"):
                os.remove(p)
                continue
            try:
                e = read_bc_episode(p, load_images=False)
                done[e["episode_index"]] = (e["success"], e["num_steps"], episode_score(e["is_obj_at_goal"]))
            except (BCDataError, DatasetError) as err:
                log(f"corrupt converted episode, converting it again: {err}")
                os.makedirs(os.path.join(args.out, "corrupt"), exist_ok=True)
                os.replace(p, os.path.join(args.out, "corrupt", n))
    todo = [episode_index_of(p) for p in srcs if episode_index_of(p) + args.index_offset not in done]
    t0 = time.perf_counter()
    results = dict(done)
    bar = tqdm(total=len(todo), desc="convert", disable=args.quiet, dynamic_ncols=True)

    def on_done(d) -> None:
        c = d.result
        write_control_episode(args.out, c)
        results[c.index] = (c.success, len(c.actions), episode_score(c.at_goal))
        bar.update(1)
        bar.set_postfix(success=f"{np.mean([v[0] for v in results.values()]):.0%}")

    try:
        run_indexed(WorkerSpec(ConvertWorker, (env_id, asdict(args))), todo, backend, on_done)
    except WorkError as e:
        raise SystemExit(f"error: {e}\n{len(results)} episode(s) kept in {args.out}; rerun with --resume to finish") from None
    finally:
        bar.close()
    from demos.writer import write_json_atomic

    dt = time.perf_counter() - t0
    man = dict(
        args=asdict(args),
        env_id=env_id,
        episodes=len(results),
        successes=int(sum(v[0] for v in results.values())),
        success_rate=float(np.mean([v[0] for v in results.values()])),
        mean_steps=float(np.mean([v[1] for v in results.values()])),
        mean_score=float(np.mean([v[2] for v in results.values()])),
        score_steps=E.EPISODE_STEPS,
        control_mode=E.CONTROL_MODE,
        control_freq=E.CONTROL_FREQ,
        env_kwargs=E.bc_env_kwargs(),
        seconds_this_run=dt,
        backend=backend.describe(),
        shard=args.shard,
        episodes_per_second_this_run=len(todo) / dt if dt > 0 else None,
    )
    os.makedirs(args.out, exist_ok=True)
    write_json_atomic(man_path, man)
    log(json.dumps({k: man[k] for k in ("episodes", "success_rate", "mean_steps", "mean_score")}))
    return man


def main(args: Args) -> int:
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
