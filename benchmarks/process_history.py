"""Does a process carry anything from one episode of ``perfect_mpc`` into the next? Three checks of the suspects.

    python benchmarks/process_history.py --seed 1012 --other 1011 [--samples 24] [--json FILE]

An episode of ``perfect_mpc`` is meant to be a function of its seed, yet a rerun of seed 1012 that was the first
episode of a fresh process parted from two earlier runs of it at action 30 (docs/notebook/planning.md). Each check
below runs ``--seed``'s scene as the first episode of this process, then again after an episode of ``--other`` (a
reset and one executed ``perfect_mpc`` decision), and compares:

- ``frames``: the goal image and the scene camera's first frame, bit for bit;
- ``candidates``: the frames the simulator model renders after a fixed batch of candidates at the first decision
  (half drawn from the MPC's first distribution, half driven down onto the target so that autograsp closes on it),
  each run from the saved state and restored after it, as the policy's CEM runs them (``candidates_moving_the_scene``
  counts those whose frame, after the retreat, differs from the no-motion candidate's by more than 0.1 somewhere);
- ``fallback``: the motion planner's fallback (``plan_qpos_to_pose``) on targets where the screw motion fails,
  three times after the same reseed of the C library's ``rand()``.

Every check reports the largest difference it saw; 0 means the suspect carried nothing here. Only the first decision
is checked, so a carrier that needs a held object or many steps of contact is not ruled out by zeros.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import numpy as np
import tyro


@dataclass
class Args:
    seed: int = 1012
    """the episode compared (first in the process, then after --other)"""
    other: int = 1011
    """the episode run in between"""
    samples: int = 24
    """candidates in the fixed batch (and the CEM samples of --other's decision)"""
    fallback_targets: int = 6
    """targets where the screw motion fails, each planned three times"""
    json: str | None = None


def _frames(env) -> dict[str, np.ndarray]:
    u = env.unwrapped
    out = {f"goal_{k}": v.cpu().numpy().copy() for k, v in u.get_goal_images().items()}
    out.update({f"first_{k}": v.cpu().numpy().copy() for k, v in u.render_scene_camera().items()})
    return out


def _candidates(policy, obs, env, seed: int, n: int) -> np.ndarray:
    """The fixed batch: half from the first CEM draw, half down onto the target (seeded by ``seed`` only)."""
    from hl_tasks import geometry as G
    from hl_tasks.low_level_sequences import step_limits

    rng = np.random.default_rng(seed)
    mpc = policy.mpc
    sq = mpc.cfg.sequence
    drawn = mpc.sampler().sample(n - n // 2, rng)
    state = policy._planning_state(obs, env)
    u = env.unwrapped
    target = u.target_kind()
    obj = G.world_to_base(u.objects[target].pose.p[0].cpu().numpy())
    lim = step_limits()
    down = np.zeros((n // 2, sq.nactions, 4))
    for i in range(n // 2):
        dxy = (obj[:2] - state[:2]) / (sq.repeat * 2) + rng.normal(0, 0.003, 2)
        down[i, :2, :2] = np.clip(dxy, -lim[:2], lim[:2])
        down[i, 2:, 2] = -lim[2]
    still = np.zeros((1, sq.dim))  # no motion: the reference frame of candidates_moving_the_scene
    return np.vstack([drawn, down.reshape(n // 2, -1), still]), state


def _candidate_frames(policy, obs, env, seed: int, n: int) -> np.ndarray:
    from hl_tasks.low_level_sequences import expand

    x, state = _candidates(policy, obs, env, seed, n)
    return policy.model.last_frames(state, expand(x, state, policy.mpc.cfg.sequence)).numpy()


def _episode_start(wenv, policy, seed: int):
    obs, _ = wenv.reset(seed=seed)
    policy.reset(wenv.env, seed)
    return obs


def _fallback(env, n: int) -> list[int]:
    """Per target: 0 when the three plans after the same reseed are identical, else 1."""
    import sapien

    from hl_tasks import geometry as G
    from hl_tasks.motion import PandaMotionPlanner
    from hl_tasks.seeding import seed_native_rng

    m = PandaMotionPlanner(env)
    q0, dt = m.qpos(), env.unwrapped.control_timestep
    rng = np.random.default_rng(0)
    out = []
    for _ in range(400):
        xyz = G.base_to_world(np.array([rng.uniform(0.3, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(0.02, 0.3)]))
        pose = sapien.Pose(G.tcp_down_matrix(xyz, rng.uniform(-np.pi, np.pi)))
        target = np.concatenate([pose.p, pose.q])
        if m.planner.plan_screw(target, q0, time_step=dt)["status"] == "Success":
            continue
        paths = []
        for _ in range(3):
            seed_native_rng(5)
            r = m.planner.plan_qpos_to_pose(target, q0, time_step=dt, planning_time=1.0, wrt_world=True)
            paths.append(np.asarray(r["position"]) if r["status"] == "Success" else np.zeros((0, 9)))
        out.append(int(any(p.shape != paths[0].shape or not np.array_equal(p, paths[0]) for p in paths)))
        if len(out) == n:
            break
    return out


def main(a: Args) -> int:
    import gymnasium as gym

    import hl_tasks  # noqa: F401
    from policies.evaluate import make_env
    from policies.registry import make_policy

    wenv = make_env("HLRelocate-v1", "low_level", 40)
    env = wenv.env
    policy = make_policy("perfect_mpc", samples=a.samples, elites=5, execute=3, cost="l1_goal")

    obs = _episode_start(wenv, policy, a.seed)
    first = _frames(env)
    first_cands = _candidate_frames(policy, obs, env, a.seed, a.samples)

    obs = _episode_start(wenv, policy, a.other)
    d = policy.act(obs, env)  # one real decision of --other, then its queued steps
    wenv.step(d.action)
    while policy.queue:
        wenv.step(policy.queue.pop(0))

    obs = _episode_start(wenv, policy, a.seed)
    later = _frames(env)
    later_cands = _candidate_frames(policy, obs, env, a.seed, a.samples)

    def diff(x, y) -> float:
        return float(np.abs(x.astype(np.float64) - y.astype(np.float64)).max())

    per_cand = [diff(x, y) for x, y in zip(first_cands, later_cands)]  # the batch and the no-motion candidate
    start = first_cands[-1]
    res = dict(
        seed=a.seed,
        other=a.other,
        frames_max_abs_diff={k: diff(first[k], later[k]) for k in first},
        candidates=len(per_cand),
        candidate_frames_max_abs_diff=max(per_cand),
        candidates_differing=int(sum(v > 0 for v in per_cand)),
        candidates_moving_the_scene=int(sum(np.abs(c - start).max() > 0.1 for c in first_cands[:-1])),
    )
    fb_env = gym.make("HLRelocate-v1", control_mode="pd_joint_pos")
    fb_env.reset(seed=a.seed)
    fb = _fallback(fb_env, a.fallback_targets)
    res.update(fallback_targets=len(fb), fallback_differing=int(sum(fb)))
    print(json.dumps(res, indent=1))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
