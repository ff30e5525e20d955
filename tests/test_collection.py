"""Motion-planned execution, oracles and `collect_demos` in the real simulator."""

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
from conftest import make_env

from demos.reader import episode_paths, read_episode
from demos.validate import validate

PY = sys.executable
ENV = dict(os.environ, OMP_NUM_THREADS="1")


def _run(*args, timeout=600):
    return subprocess.run([PY, "-m", *args], capture_output=True, text=True, timeout=timeout, env=ENV)


@pytest.mark.parametrize(
    "env_id,seeds",
    [
        ("HLRelocate-v1", (0, 1)),
        ("HLRelocateObstacles-v1", (0, 1)),
        ("HLPlaceRoundBowl-v1", (0, 1)),
        ("HLPlaceRectBowl-v1", (0, 1)),
    ],
)
def test_oracle_action_solves_fixed_seeds(env_id, seeds):
    from hl_tasks.oracles import oracle_action
    from hl_tasks.wrappers import HighLevelActionWrapper

    env = HighLevelActionWrapper(make_env(env_id))
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            assert obs["rgb"].shape == (64, 64, 3) and obs["goal_rgb"].shape == (64, 64, 3)
            obs, reward, terminated, truncated, info = env.step(oracle_action(env))
            res = info["execution"]
            assert res.ok and res.completed, res.events
            assert info["success"] and reward == 1.0 and terminated
            assert res.rgb.shape == (21, 64, 64, 3) and res.depth.shape == (21, 64, 64)
            assert np.all(np.diff(res.frame_env_steps) >= 0)
    finally:
        env.close()


def test_the_motion_planners_random_restarts_repeat_after_an_episode_seed():
    """mplib's IK restarts draw from the C library's rand(): a seeded reset of a task reseeds it."""
    from hl_tasks.motion import PandaMotionPlanner
    from hl_tasks.seeding import seed_native_rng

    env = make_env("HLRelocate-v1", control_mode="pd_joint_pos")
    try:
        env.reset(seed=0)
        planner = PandaMotionPlanner(env).planner
        q0 = np.asarray(env.unwrapped.agent.robot.get_qpos()[0].cpu().numpy(), dtype=np.float64)
        goal = np.array([0.45, 0.2, 0.1, 0.0, 1.0, 0.0, 0.0])  # base frame, pointing down

        def draw():
            status, sols = planner.IK(goal, q0.copy())
            return status, np.asarray(sols), planner.pinocchio_model.get_random_configuration()

        seed_native_rng(3)
        s1, sols1, r1 = draw()
        seed_native_rng(3)
        s2, sols2, r2 = draw()
        _, _, r3 = draw()
        assert s1 == s2 == "Success" and np.array_equal(sols1, sols2) and np.array_equal(r1, r2)
        assert not np.array_equal(r2, r3)  # unseeded, the generator goes on
        env.reset(seed=3)  # a seeded reset of a task reseeds it as well
        assert np.array_equal(draw()[2], r1)
    finally:
        env.close()


def test_screw_plans_do_not_pile_up_log_handlers():
    """mplib's plan_screw sets up toppra's logging on every plan; the console handler is added once."""
    import logging

    from hl_tasks.motion import PandaMotionPlanner

    env = make_env("HLRelocate-v1", control_mode="pd_joint_pos")
    try:
        env.reset(seed=0)
        planner = PandaMotionPlanner(env).planner
        q0 = np.asarray(env.unwrapped.agent.robot.get_qpos()[0].cpu().numpy(), dtype=np.float64)
        counts = []
        for z in (0.15, 0.12, 0.1):
            res = planner.plan_screw(np.array([0.45, 0.1, z, 0.0, 1.0, 0.0, 0.0]), q0, time_step=0.05)
            assert res["status"] == "Success"
            counts.append(len(logging.getLogger("toppra").handlers))
        assert counts == [1, 1, 1]
    finally:
        env.close()


def test_out_of_workspace_action_is_a_clear_error_and_clipping_is_reported():
    from hl_tasks.actions import ActionError
    from hl_tasks.wrappers import HighLevelActionWrapper, HighLevelConfig

    env = HighLevelActionWrapper(make_env("HLRelocate-v1"))
    try:
        env.reset(seed=0)
        with pytest.raises(ActionError, match="outside the workspace"):
            env.step(np.array([0.05, 0.0, 0.0, 0.5, 0.0, 0.0]))
    finally:
        env.close()
    env = HighLevelActionWrapper(make_env("HLRelocate-v1"), HighLevelConfig(clip_actions=True))
    try:
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.array([0.5, 0.0, 0.0, 0.5, 0.5, 0.0]))
        assert info["clipped"]
    finally:
        env.close()


def test_grasping_nothing_is_reported_as_a_missed_grasp():
    from hl_tasks.actions import HighLevelAction
    from hl_tasks.wrappers import HighLevelActionWrapper

    env = HighLevelActionWrapper(make_env("HLRelocate-v1"))
    try:
        env.reset(seed=0)
        u = env.unwrapped
        obj = u.objects[u.target_kind(0)].pose.p[0].numpy()
        # pick the workspace corner farthest from the object
        from hl_tasks import geometry as G

        corners = [np.array([x, y]) for x in (-0.17, 0.17) for y in (-0.17, 0.17)]
        far = max(corners, key=lambda c: np.linalg.norm(c - obj[:2]))
        pick = G.world_to_base(np.r_[far, 0])[:2]
        _, _, _, _, info = env.step(HighLevelAction(pick[0], pick[1], 0.0, 0.5, 0.0, 0.0))
        assert info["execution"].status == "grasp_missed" and info["execution"].completed
        assert not info["success"]
    finally:
        env.close()


def test_collect_validate_and_replay_with_maniskill(tmp_path):
    out = tmp_path / "oracle"
    r = _run("hl_tasks.collect_demos", "--env", "HLRelocate-v1", "--num-episodes", "4", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "collected 4 oracle episode(s)" in r.stdout
    rep = validate(str(out))
    assert rep.ok, rep.problems
    eps = [read_episode(p) for p in episode_paths(str(out))]
    assert [e.seed for e in eps] == [0, 1, 2, 3]
    assert all(e.source == "oracle" and e.rgb.shape == (21, 64, 64, 3) for e in eps)
    recorded = sum(e.success for e in eps)
    assert recorded == 4
    r = _run("hl_tasks.replay_trajectory", "--traj-path", str(out / "trajectory.h5"))
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"Replayed 4 episodes, {recorded}/4" in r.stdout + r.stderr


def test_random_and_babbling_datasets_share_one_format(tmp_path):
    from demos.torch_dataset import KeyframeDataset

    for policy in ("random", "babbling"):
        out = tmp_path / policy
        r = _run(
            "hl_tasks.collect_demos",
            "--env",
            "HLPickPlaceRandom-v1",
            "--policy",
            policy,
            "--num-episodes",
            "3",
            "--out",
            str(out),
            "--quiet",
        )
        assert r.returncode == 0, r.stderr[-3000:]
        assert validate(str(out)).ok
        ds = KeyframeDataset(str(out))
        assert len(ds) + ds.skipped == 3
        item = ds[0]
        assert item["frames"].shape == (21, 3, 64, 64) and item["a_low"].shape == (20, 5) and item["s0"].shape == (5,)
        if policy == "babbling":
            assert bool(np.isnan(item["a_high"].numpy()).all()) and (item["frame_stage"] == -1).all()
        else:
            assert set(item["frame_stage"].tolist()) == {0, 1, 2, 3}


def test_foresight_babbling_records_candidates_then_the_retreat_to_rest(tmp_path):
    from demos.torch_dataset import KeyframeDataset
    from hl_tasks import geometry as G

    out = tmp_path / "foresight"
    # seeds 2 and 3 ran out of a pick-and-place's control-step budget before the retreat (FORESIGHT_STEPS_PER_KEYFRAME)
    args = (
        "--env",
        "HLPickPlaceRandom-v1",
        "--policy",
        "foresight",
        "--T",
        "33",
        "--seed",
        "2",
        "--num-episodes",
        "2",
        "--out",
        str(out),
    )
    r = _run("hl_tasks.collect_demos", *args, "--quiet")
    assert r.returncode == 0, r.stderr[-3000:]
    assert validate(str(out)).ok
    ds = KeyframeDataset(str(out))
    assert len(ds) == 2
    for i, path in enumerate(episode_paths(str(out))):
        item = ds[i]
        assert item["frames"].shape == (34, 3, 64, 64) and item["a_low"].shape == (33, 5)
        assert bool(np.isnan(item["a_high"].numpy()).all()) and (item["frame_stage"] == -1).all()
        ep = read_episode(path)
        assert ep.status == "ok" and ep.completed and len(ep.hl["keyframe_env_step"]) == 34
        assert np.allclose(ep.hl["keyframes"][-1], [*G.REST_TCP_BASE, 0.0, 0.0])
        # the retreat's last frame has no arm in it: it differs from the frame before the retreat where the arm was
        assert float((item["frames"][-1] - item["frames"][-4]).abs().mean()) > 0.005


def test_bad_inputs_are_clear_errors_and_lose_nothing(tmp_path, capsys):
    """(A worker killed mid-collection, and --resume after it: tests/test_parallel.py.)"""
    from hl_tasks.collect_demos import Args, main

    r = _run("hl_tasks.collect_demos", "--env", "NoSuchTask-v9", "--out", str(tmp_path / "x"))  # the CLI's exit code
    assert r.returncode == 1 and "unknown env id 'NoSuchTask-v9'" in r.stderr

    def refused(message: str, **kw) -> None:
        assert main(Args(**kw)) == 1
        assert message in capsys.readouterr().err

    refused("--num-episodes must be at least 1", num_episodes=0, out=str(tmp_path / "x"))
    refused("T must be 3 + k * 15 (e.g. 33), got 20", policy="foresight", T=20, out=str(tmp_path / "x"))
    refused(
        "--place-in-bowl-prob must be a probability in [0, 1], got 1.5",
        policy="random",
        place_in_bowl_prob=1.5,
        out=str(tmp_path / "x"),
    )
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    refused("cannot write to --out", out=str(blocker / "sub"))

    out = tmp_path / "ds"
    kw = dict(env="HLRelocate-v1", num_episodes=2, out=str(out), quiet=True)
    assert main(Args(**kw)) == 0
    # collecting again into the same folder without --resume refuses, and keeps what is there
    refused("pass --resume", **kw)
    assert len(episode_paths(str(out))) == 2
    # a truncated episode file is reported by name by the validator and recollected on resume
    victim = episode_paths(str(out))[1]
    good = episode_paths(str(out))[0]
    size = os.path.getsize(victim)
    with open(victim, "r+b") as f:
        f.truncate(size // 3)
    report = validate(str(out))
    assert not report.ok and any(os.path.basename(victim) in p for p in report.problems)
    mtime_good = os.path.getmtime(good)
    capsys.readouterr()
    assert main(Args(**kw, resume=True)) == 0
    said = capsys.readouterr().out
    assert "corrupt episode file" in said and os.path.basename(victim) in said
    assert os.path.getmtime(good) == mtime_good  # the good episode was kept, not rewritten
    assert validate(str(out)).ok
    assert list((out / "episodes" / "corrupt").iterdir())  # the bad file was moved aside, not deleted
    with h5py.File(victim) as f:
        assert f.attrs["episode_index"] == 1


def test_random_place_in_bowl_puts_another_object_in_the_bowl():
    from hl_tasks import geometry as G
    from hl_tasks.objects import BOWL_KINDS, OBJECT_SPECS
    from hl_tasks.random_policies import RandomPickPlaceConfig, random_pick_place
    from hl_tasks.wrappers import HighLevelActionWrapper

    def base_xy(actor):
        return G.world_to_base(np.r_[actor.pose.p[0, :2].cpu().numpy(), 0.0])[:2]

    env = HighLevelActionWrapper(make_env("HLPickPlaceRandom-v1"))
    cfg = RandomPickPlaceConfig(place_in_bowl_prob=1.0)
    inner = OBJECT_SPECS["round_bowl"].inner_half_extent[0]
    landed, tried = [], 0
    try:
        for seed in range(60):  # scenes with the round bowl and another object, until two held grasps
            env.reset(seed=seed)
            u = env.env.unwrapped
            kinds = u.active_kinds()
            if "round_bowl" not in kinds or len(kinds) < 2:
                continue
            tried += 1
            a = random_pick_place(env.env, np.random.RandomState(seed), cfg)
            bowl = base_xy(u.objects["round_bowl"])
            assert np.linalg.norm(a.place_xy - bowl) < 0.05
            near = {k: np.linalg.norm(a.pick_xy - base_xy(u.objects[k])) for k in kinds}
            picked = min(near, key=near.get)
            assert picked not in BOWL_KINDS and near[picked] < 0.05
            res = env.step(a)[-1]["execution"]
            if res.ok:  # a held object is released over the bowl and rests inside it
                landed.append(float(np.linalg.norm(base_xy(u.objects[picked]) - base_xy(u.objects["round_bowl"]))))
            if len(landed) == 2:
                break
    finally:
        env.close()
    assert len(landed) == 2, f"only {len(landed)} held grasps in {tried} scenes"
    assert max(landed) < inner, landed


def test_resume_checks_the_settings_and_reads_older_manifests_with_their_defaults(tmp_path):
    import json

    from hl_tasks.collect_demos import Args, CollectError, scan_existing

    out = tmp_path / "ds"
    (out / "episodes").mkdir(parents=True)
    old = dict(env="HLPickPlaceRandom-v1", policy="random", seed=0, image_size=64, T=20, pick_object_prob=0.8)
    (out / "manifest.json").write_text(json.dumps({"args": old}))  # written before pick_jitter / place_in_bowl_prob existed
    args = Args(env="HLPickPlaceRandom-v1", policy="random", out=str(out), resume=True)
    assert scan_existing(str(out), args, log=lambda *_: None) == set()
    args.place_in_bowl_prob = 1.0
    with pytest.raises(CollectError, match=r"place_in_bowl_prob: was 0.0, now 1.0"):
        scan_existing(str(out), args, log=lambda *_: None)
