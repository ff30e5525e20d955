"""HLCubeToGoal-v1 (the behaviour-cloning study's setting) and its reactive expert, in the real simulator."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import hl_tasks
from hl_tasks.cube_expert import cube_expert_action
from hl_tasks.tasks import cube_to_goal as C


def _env(**kw):
    return gym.make("HLCubeToGoal-v1", obs_mode="state", sim_backend="physx_cpu", **kw)


def test_euler_angles_match_a_rotation_built_from_them():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    eul = rng.uniform([-3, -1.5, -3], [3, 1.5, 3], (50, 3))
    xyzw = Rotation.from_euler("xyz", eul).as_quat()  # extrinsic x, then y, then z (PyBullet's convention)
    wxyz = torch.as_tensor(np.roll(xyzw, 1, axis=1), dtype=torch.float64)
    np.testing.assert_allclose(C.quat_to_euler_xyz(wxyz).numpy(), eul, atol=1e-9)


def test_the_task_registers_renders_its_oblique_view_and_succeeds_at_5_cm():
    assert "HLCubeToGoal-v1" in hl_tasks.tasks.CONTROL_TASK_IDS
    env = _env()
    try:
        obs, _ = env.reset(seed=1000)
        u = env.unwrapped
        assert u.control_mode == "pd_ee_delta_pos" and env.action_space.shape == (4,)
        from mani_skill.utils.registration import REGISTERED_ENVS

        assert REGISTERED_ENVS["HLCubeToGoal-v1"].max_episode_steps == C.EPISODE_STEPS == 50
        s = u.study_state()[0].numpy()
        assert s.shape == (C.STATE_DIM,) and np.allclose(s[7:10], s[19:22])  # achieved goal = the cube
        assert abs(s[9] - C.CUBE_HALF) < 1e-4 and np.all(np.abs(s[7:9]) <= C.XY_RANGE + 1e-6)
        img = u.render_scene_camera()["rgb"][0].numpy()
        assert img.shape == (96, 96, 3)
        red = (img[..., 0] > 150) & (img[..., 1] < 80) & (img[..., 2] < 80)
        yellow = (img[..., 0] > 150) & (img[..., 1] > 150) & (img[..., 2] < 90)
        assert red.sum() >= 4 and yellow.sum() >= 4, "the cube and the goal are in view"
        goal = u.goal_position()[0]
        for d, expect in ((0.049, True), (0.051, False)):
            p = goal + torch.tensor([d, 0.0, 0.0])
            u.cube.set_pose(type(u.cube.pose).create_from_pq(p[None], torch.tensor([[1.0, 0, 0, 0]])))
            info = u.evaluate()
            assert bool(info["success"][0]) is expect and abs(float(info["obj_to_goal_dist"][0]) - d) < 1e-5
        # goals: 30% on the table, the rest 0-20 cm above a resting cube's centre
        zs = []
        for seed in range(1000, 1060):
            env.reset(seed=seed)
            zs.append(float(u.goal_position()[0, 2]))
        zs = np.array(zs) - C.CUBE_HALF
        assert 0.1 <= np.mean(zs < 1e-6) <= 0.5 and zs.max() <= C.GOAL_Z_RANGE + 1e-6
        with pytest.raises(RuntimeError, match="has no goal image"):
            u.get_goal_images()
    finally:
        env.close()


@pytest.mark.parametrize("seeds", [range(1000, 1012)])
def test_the_reactive_expert_solves_test_seeds(seeds):
    env = _env()
    u = env.unwrapped
    ok = []
    try:
        for seed in seeds:
            env.reset(seed=seed)
            for _ in range(C.EPISODE_STEPS):
                _, _, _, _, info = env.step(cube_expert_action(u.study_state()[0].numpy()))
            ok.append(bool(info["success"][0]))
    finally:
        env.close()
    assert np.mean(ok) >= 0.95, ok


def test_collect_demos_records_the_expert_state_and_image_at_every_step(tmp_path):
    from hl_tasks.collect_demos import Args, CollectError, run_collection
    from policies.bc.data import read_bc_episode

    out = tmp_path / "cube"
    m = run_collection(Args(env="HLCubeToGoal-v1", num_episodes=2, seed=1000, out=str(out), quiet=True), log=lambda *_: None)
    assert m["complete"] and m["policy"] == "expert" and m["success_rate"] == 1.0
    ep = read_bc_episode(str(out / "episodes" / "ep_000001.h5"))
    n = C.EPISODE_STEPS
    assert ep["seed"] == 1001 and ep["num_steps"] == n and ep["success"]
    assert ep["obs"].shape == (n + 1, C.STATE_DIM) and ep["rgb"].shape == (n + 1, 96, 96, 3)
    assert ep["actions"].shape == (n, 4) and np.array_equal(ep["actions"], ep["expert_actions"])
    # the expert's action is a function of the recorded state alone
    np.testing.assert_array_equal(ep["actions"][7], cube_expert_action(ep["obs"][7]))
    m = run_collection(
        Args(env="HLCubeToGoal-v1", num_episodes=3, seed=1000, out=str(out), resume=True, quiet=True), log=lambda *_: None
    )
    assert m["complete"] and m["collected_now"] == 1 and m["episodes_found"] == 3
    with pytest.raises(CollectError, match="--policy random does not apply to HLCubeToGoal-v1"):
        run_collection(Args(env="HLCubeToGoal-v1", policy="random", out=str(tmp_path / "x")), log=lambda *_: None)
    with pytest.raises(CollectError, match="--image-size do.es. not apply to the control task HLCubeToGoal-v1"):
        run_collection(Args(env="HLCubeToGoal-v1", image_size=128, out=str(tmp_path / "x")), log=lambda *_: None)


@pytest.fixture(scope="module")
def cube_demos(tmp_path_factory):
    """Expert demos 0-3 (seeds 10000-10003): index 0 is the test split, 1-3 train (policies.train.seeds)."""
    from hl_tasks.collect_demos import Args, run_collection

    out = tmp_path_factory.mktemp("cube_demos")
    run_collection(Args(env="HLCubeToGoal-v1", num_episodes=4, seed=10000, out=str(out), quiet=True), log=lambda *_: None)
    return str(out)


@pytest.mark.parametrize("name,proprio", [("bc_state", "auto"), ("bc_cnn", "auto"), ("bc_cnn", "on")])
def test_bc_models_train_on_the_cube_demos_and_run_in_the_harness(cube_demos, tmp_path, name, proprio):
    from policies.bc.checkpoint import load_bc
    from policies.bc.cube_env import CUBE_PROPRIO_INDEX
    from policies.bc.train import Args, train
    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate

    res = train(
        Args(
            model=name, data=[cube_demos], out=str(tmp_path / "m"), steps=20, eval_every=10, warmup=0, quiet=True, proprio=proprio
        )
    )
    assert res["steps"] == 20 and res["train_episodes"] == 3
    model, _ = load_bc(str(tmp_path / "m" / "last.pt"))
    cfg = model.cfg
    assert cfg.setting == "cube" and cfg.state_dim == C.STATE_DIM and cfg.action_dim == 4
    if cfg.images:  # the study's image input: the 96x96 RGB frame alone; with proprio on, the anchors' robot state too
        assert (cfg.image_size, cfg.image_channels, cfg.uses_proprio, cfg.aux_weight) == (96, 3, proprio == "on", 0.0)
        assert model.head[0].in_features == cfg.feature + (len(CUBE_PROPRIO_INDEX) if proprio == "on" else 0)
    s = evaluate(
        EvalArgs(
            policy=name,
            env="HLCubeToGoal-v1",
            out=str(tmp_path / "ev"),
            episodes=2,
            seed=1000,
            quiet=True,
            opt=[f"ckpt={tmp_path / 'm' / 'last.pt'}"],
        )
    )
    assert s["episodes"] == 2 and s["max_steps"] == C.EPISODE_STEPS and 0 <= s["avg_score"] <= C.EPISODE_STEPS


def test_the_expert_row_runs_in_the_harness(tmp_path):
    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate

    s = evaluate(
        EvalArgs(policy="cube_expert", env="HLCubeToGoal-v1", out=str(tmp_path / "ev"), episodes=3, seed=1000, quiet=True)
    )
    assert s["success_rate"] == 1.0 and s["avg_score"] > 30
    with pytest.raises(ValueError, match="acts in the BC 'cube' setting, but HLRelocate-v1 is a 'relocate' task"):
        evaluate(
            EvalArgs(policy="cube_expert", env="HLRelocate-v1", out=str(tmp_path / "ev2"), episodes=1, seed=1000, quiet=True)
        )
