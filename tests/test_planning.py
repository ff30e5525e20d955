"""CEM, the samplers, the visual planner (with a perfect model), visual MPC and the evaluation harness."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from policies.planning.cem import CEMConfig, GaussianSampler, cem

ENV = dict(os.environ, OMP_NUM_THREADS="1")


def test_cem_finds_the_optimum_of_a_synthetic_cost():
    target = np.array([0.3, -0.7, 1.2])

    def cost(x):
        return ((x - target) ** 2).sum(1)

    s = GaussianSampler(mean=np.zeros(3), std=np.ones(3), low=-2 * np.ones(3), high=2 * np.ones(3), min_std=1e-4)
    r = cem(cost, s, CEMConfig(samples=200, elites=20, max_iters=30, patience=3, min_improvement=1e-3))
    assert np.abs(r.best - target).max() < 0.02
    assert r.iterations <= 30 and len(r.history) == r.iterations
    assert all(a >= b for a, b in zip(r.history, r.history[1:]))  # the best cost never gets worse


def test_cem_stops_early_and_rejects_bad_configs():
    s = GaussianSampler(mean=np.zeros(2), std=np.ones(2), low=-np.ones(2), high=np.ones(2))
    r = cem(lambda x: np.zeros(len(x)), s, CEMConfig(samples=10, elites=2, max_iters=10, patience=1))
    assert r.iterations == 2 and r.stop_reason == "converged"
    r = cem(lambda x: np.abs(x).sum(1), s, CEMConfig(samples=10, elites=2, max_iters=10, cost_threshold=5.0))
    assert r.iterations == 1 and r.stop_reason == "cost_threshold"
    with pytest.raises(ValueError, match="elites"):
        cem(lambda x: x[:, 0], s, CEMConfig(samples=4, elites=5))
    with pytest.raises(ValueError, match="shape"):
        cem(lambda x: x, s, CEMConfig(samples=4, elites=2))


def test_gaussian_sampler_wraps_angles_and_stays_in_bounds():
    s = GaussianSampler(mean=np.array([0.0, 3.0]), std=np.array([5.0, 1.0]), low=np.array([-1.0, -np.pi]),
                        high=np.array([1.0, np.pi]), periodic=(1,))
    x = s.sample(1000, np.random.default_rng(0))
    assert x.min(0)[0] >= -1 and x.max(0)[0] <= 1 and np.all(np.abs(x[:, 1]) <= np.pi)
    assert (x[:, 1] < 0).mean() > 0.2  # wrapped around, not piled up at +pi


@pytest.fixture(scope="module")
def relocate_env():
    from policies.evaluate import make_env

    env = make_env("HLRelocate-v1", "high_level", 2)
    yield env
    env.close()


def test_proposal_puts_picks_on_the_target_and_places_at_its_goal(relocate_env):
    from hl_tasks import geometry as G
    from policies.planning.samplers import PickPlaceSampler

    obs, _ = relocate_env.reset(seed=3)
    u = relocate_env.env.unwrapped
    target = G.world_to_base(u.objects[u.target_kind(0)].pose.p[0].cpu().numpy())[:2]
    goal = G.world_to_base(np.r_[u._goal_xy_tensor()[0].cpu().numpy(), 0.0])[:2]
    s = PickPlaceSampler(obs["rgb"], obs["depth"], obs["goal_rgb"], relocate_env.camera(), goal_depth_m=obs["goal_depth"])
    x = s.sample(400, np.random.default_rng(0))
    near_pick = np.linalg.norm(x[:, :2] - target, axis=1) < 0.05
    assert near_pick.mean() > 0.6
    assert (np.linalg.norm(x[:, 3:5] - goal, axis=1) < 0.05).mean() > 0.6


def test_planner_with_a_perfect_model_solves_a_relocate_episode(relocate_env):
    """The simulator as the model: a failure here is a planner bug, not a model error."""
    from policies.agents.planners import PerfectPlannerPolicy
    from policies.evaluate import run_episode

    pol = PerfectPlannerPolicy(samples="10", elites="3", max_iters="2")
    rec, rows, _ = run_episode(pol, relocate_env, seed=1)
    assert rec["success"], rec
    assert rec["iterations"] >= 1 and rows[0][2] is not None  # the predicted outcome of the chosen action


def test_visual_planner_and_visual_mpc_run_in_the_harness(tmp_path):
    """Harness integration on 2 episodes each, with untrained tiny models (mechanics, not skill)."""
    from policies.predictive import PRESETS, SVGPredictor
    from policies.predictive.checkpoint import save_checkpoint

    ck = tmp_path / "tiny.pt"
    save_checkpoint(str(ck), SVGPredictor(PRESETS["tiny"]))
    for policy, opts, extra in (("visual_planner", ["samples=16", "elites=4"], ["--max-steps", "1"]),
                                ("visual_mpc", ["samples=8", "elites=2", "horizon=3"], ["--max-low-level-steps", "2"])):
        out = tmp_path / policy
        cmd = [sys.executable, "-m", "policies.evaluate", "--policy", policy, "--env", "HLRelocate-v1", "--episodes", "2",
               "--seed", "5", "--out", str(out), "--threads", "1", "--quiet", *extra, "--opt", f"ckpt={ck}", *opts]
        r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=900)
        assert r.returncode == 0, r.stderr[-3000:]
        s = json.loads((out / "summary.json").read_text())
        for key in ("policy", "env_id", "episodes", "seeds", "success_rate", "avg_cem_iterations", "avg_plan_seconds"):
            assert key in s, key
        assert s["episodes"] == 2 and s["seeds"] == [5, 6] and s["avg_cem_iterations"] >= 1
        lines = (out / "episodes.jsonl").read_text().strip().splitlines()
        assert len(lines) == 2 and {"seed", "success", "steps", "iterations", "seconds", "failure_reason"} <= set(json.loads(lines[0]))
        assert (out / "strips" / "seed_0005.png").exists() and (out / "summary.md").exists()
        # resume: nothing left to run, the same summary; without --resume the folder is refused
        r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, env=ENV, timeout=300)
        assert r.returncode == 0 and json.loads((out / "summary.json").read_text())["seeds"] == [5, 6]
        r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=300)
        assert r.returncode != 0 and "--resume" in r.stderr


def test_unknown_policy_lists_the_registered_ones(tmp_path):
    r = subprocess.run([sys.executable, "-m", "policies.evaluate", "--policy", "nope", "--env", "HLRelocate-v1", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True, env=ENV, timeout=300)
    assert r.returncode != 0 and "visual_planner" in r.stderr and "oracle" in r.stderr
