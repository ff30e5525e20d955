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
    s = GaussianSampler(
        mean=np.array([0.0, 3.0]),
        std=np.array([5.0, 1.0]),
        low=np.array([-1.0, -np.pi]),
        high=np.array([1.0, np.pi]),
        periodic=(1,),
    )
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
    from policies.evaluate import run_episode
    from policies.registry import make_policy

    pol = make_policy("perfect_planner", samples="10", elites="3", max_iters="2")
    rec, rows, _ = run_episode(pol, relocate_env, seed=1)
    assert rec["success"], rec
    assert rec["iterations"] >= 1 and rows[0][2] is not None  # the predicted outcome of the chosen action


def test_a_planning_decision_depends_on_its_episode_alone(relocate_env):
    """The model's noise is reseeded per episode, so a worker's earlier episodes do not change a later one's."""
    from policies.registry import make_policy

    def first_decision(pol, seed):
        obs, _ = relocate_env.reset(seed=seed)
        pol.reset(relocate_env.env, seed)
        obs["camera"] = relocate_env.camera()
        d = pol.act(obs, relocate_env.env)
        return d.action, d.info["cost"], d.predicted

    opts = dict(ckpt="cvae", samples="12", elites="3", max_iters="2")
    fresh = first_decision(make_policy("visual_planner", **opts), 5)
    busy = make_policy("visual_planner", **opts)
    first_decision(busy, 4)
    for a, b in zip(first_decision(busy, 5), fresh):  # the action, its predicted cost and frame (the model's noise)
        np.testing.assert_array_equal(a, b)


def test_visual_planner_and_visual_mpc_run_in_the_harness(tmp_path):
    """Harness integration on 2 episodes each, with untrained tiny models (mechanics, not skill)."""
    from policies.predictive import PRESETS, SVGPredictor
    from policies.train.checkpoint_io import save_model as save_checkpoint

    ck = tmp_path / "tiny.pt"
    save_checkpoint(str(ck), SVGPredictor(PRESETS["tiny"]))
    for policy, opts, extra in (
        ("visual_planner", ["samples=16", "elites=4", "cost=l1_tol", "tolerance=0.05"], ["--max-steps", "1"]),
        ("visual_mpc", ["samples=8", "elites=2", "nactions=2", "repeat=2", "execute=2"], ["--max-low-level-steps", "3"]),
    ):
        out = tmp_path / policy
        cmd = [
            sys.executable,
            "-m",
            "policies.evaluate",
            "--policy",
            policy,
            "--env",
            "HLRelocate-v1",
            "--episodes",
            "2",
            "--seed",
            "5",
            "--out",
            str(out),
            "--threads",
            "1",
            "--quiet",
            *extra,
            "--opt",
            f"ckpt={ck}",
            *opts,
        ]
        r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=900)
        assert r.returncode == 0, r.stderr[-3000:]
        s = json.loads((out / "summary.json").read_text())
        for key in ("policy", "env_id", "episodes", "seeds", "success_rate", "avg_cem_iterations", "avg_plan_seconds"):
            assert key in s, key
        assert s["episodes"] == 2 and s["seeds"] == [5, 6] and s["avg_cem_iterations"] >= 1
        lines = (out / "episodes.jsonl").read_text().strip().splitlines()
        assert len(lines) == 2 and {"seed", "success", "steps", "iterations", "seconds", "failure_reason"} <= set(
            json.loads(lines[0])
        )
        rec = json.loads(lines[0])  # every decision's action (and its predicted cost) is recorded, for tracing failures
        assert len(rec["actions"]) == len(rec["costs"]) == rec["steps"] >= 1
        assert {len(a) for a in rec["actions"]} == {6 if policy == "visual_planner" else 5}
        planned = [c for c in rec["costs"] if c is not None]  # visual_mpc executes 2 steps of each plan
        assert all(c >= 0 for c in planned) and len(planned) == (rec["steps"] if policy == "visual_planner" else 2)
        assert s["avg_decisions"] == np.mean([sum(c is not None for c in json.loads(x)["costs"]) for x in lines])
        assert (out / "strips" / "seed_0005.png").exists() and (out / "summary.md").exists()
        # resume: nothing left to run, the same summary; without --resume the folder is refused
        r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, env=ENV, timeout=300)
        assert r.returncode == 0 and json.loads((out / "summary.json").read_text())["seeds"] == [5, 6]
        r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=300)
        assert r.returncode != 0 and "--resume" in r.stderr


def test_unknown_policy_lists_the_registered_ones(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "policies.evaluate", "--policy", "nope", "--env", "HLRelocate-v1", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
    )
    assert r.returncode != 0 and "visual_planner" in r.stderr and "oracle" in r.stderr


def _synthetic_depth(cam, blocks):
    """A flat table seen by ``cam`` with boxes ``(centre xy base, half extents, yaw, height)`` on it."""
    from hl_tasks import geometry as G

    depth = np.full((cam.height, cam.width), G.SCENE_CAMERA_EYE[2] - G.TABLE_Z)
    jj, ii = np.meshgrid(np.arange(cam.height), np.arange(cam.width), indexing="ij")
    table = cam.pixel_to_table(np.stack([ii + 0.5, jj + 0.5], -1))
    xy = G.world_to_base(table)[..., :2]
    for c, half, yaw, h in blocks:
        d = xy - np.asarray(c)
        u = d[..., 0] * np.cos(yaw) + d[..., 1] * np.sin(yaw)
        v = -d[..., 0] * np.sin(yaw) + d[..., 1] * np.cos(yaw)
        if half[1] is None:  # a disc of radius half[0]
            inside = u**2 + v**2 <= half[0] ** 2
        else:
            inside = (np.abs(u) <= half[0]) & (np.abs(v) <= half[1])
        depth[inside] -= h
    return depth


def test_snapped_picks_straddle_the_graspable_objects():
    from hl_tasks import geometry as G
    from policies.planning.samplers import PickPlaceSampler, ProposalConfig

    cam = G.CameraGeometry.scene_camera(64)
    sponge = ((0.45, 0.08), (0.05, 0.0325), 0.5, 0.035)
    ball = ((0.6, -0.1), (0.03, None), 0.0, 0.06)
    tray = ((0.4, -0.1), (0.08, 0.07), 0.0, 0.03)  # wider than the gripper opens: left alone
    depth = _synthetic_depth(cam, [sponge, ball, tray])
    rgb = np.zeros((64, 64, 3), np.uint8)
    s = PickPlaceSampler(rgb, depth, None, cam, ProposalConfig(snap_picks=True))
    rng = np.random.default_rng(0)
    x = np.zeros((4, 6))
    x[:, :2] = [[0.47, 0.07], [0.43, 0.095], [0.61, -0.09], [0.42, -0.08]]
    x[:, 2] = 1.4
    x[:, 5] = 1.4 + 0.3
    y = s.parts.snap(x, rng)
    axis = np.array([np.cos(0.5), np.sin(0.5)])
    for r in (0, 1):  # onto the sponge's long axis, yaw along it (across the 6.5 cm side), the turn kept
        off = y[r, :2] - np.array(sponge[0])
        assert abs(off @ np.array([-axis[1], axis[0]])) < 0.006, off
        assert abs(G.wrap_half_pi(y[r, 2] - 0.5)) < 0.2 and abs(y[r, 5] - y[r, 2] - 0.3) < 1e-9
    assert np.linalg.norm(y[2, :2] - np.array(ball[0])) < 0.006 and y[2, 2] == 1.4  # the ball: its centre, any yaw
    np.testing.assert_array_equal(y[3], x[3])  # the tray is too wide to hold
    plain = PickPlaceSampler(rgb, depth, None, cam, ProposalConfig())
    assert plain.parts is None
    drawn = s.sample(50, rng)  # every draw that lands on the sponge is on its axis
    on = s.parts.label_at(drawn[:, :2]) == s.parts.label_at(np.array([sponge[0]]))[0]
    assert on.any()
    off = drawn[on, :2] - np.array(sponge[0])
    assert np.abs(off @ np.array([-axis[1], axis[0]])).max() < 0.006
    # a pick 1.5 cm beside the ball's edge stays as drawn, unless the margin reaches it
    beside = np.zeros((1, 6))
    beside[0, :2] = [0.6 + 0.03 + 0.015, -0.1]
    np.testing.assert_array_equal(s.parts.snap(beside, rng), beside)
    wide = PickPlaceSampler(rgb, depth, None, cam, ProposalConfig(snap_picks=True, snap_margin=0.02))
    assert np.linalg.norm(wide.parts.snap(beside, rng)[0, :2] - np.array(ball[0])) < 0.006
    np.testing.assert_array_equal(wide.parts.snap(x[3:4], rng), x[3:4])  # the tray still too wide


def test_tolerant_l1_ignores_a_blurred_background_but_not_a_misplaced_object():
    import torch

    from policies.planning.costs import make_cost

    table = torch.full((3, 16, 16), 0.6)
    goal = table.clone()
    goal[:, 2:4, 2:4] = 1.0  # the ball at its goal
    current = table.clone()
    current[:, 10:12, 10:12] = 1.0  # the ball where it starts
    right = goal + 0.04 * torch.sign(
        torch.randn(3, 16, 16, generator=torch.Generator().manual_seed(0))
    )  # right, slightly off everywhere
    frames = torch.stack([current, right])
    l1 = make_cost("l1")(frames, goal)
    tol = make_cost("l1_tol", 0.05)(frames, goal)
    assert l1[0] < l1[1]  # plain l1 prefers "nothing moved" to a slightly blurred success
    assert tol[1] == 0.0 and tol[0] > 0.0  # the dead zone prefers the success
    assert torch.allclose(make_cost("l1_tol", 0.0)(frames, goal), l1)
    with pytest.raises(ValueError, match="takes no tolerance"):
        make_cost("l2", 0.1)
    with pytest.raises(ValueError, match="unknown cost 'l3'"):
        make_cost("l3")
    with pytest.raises(ValueError, match=r"in \[0, 1\)"):
        make_cost("l1_tol", 1.5)
