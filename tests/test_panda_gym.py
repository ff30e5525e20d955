"""panda-gym's PandaPickAndPlace-v3 as the cube setting's cross-check (hl_tasks.panda_gym_setting): the state in the
study's order, the expert, its demos and both kinds of model through the harness, on the real pybullet simulator."""

import numpy as np
import pytest

pytest.importorskip("panda_gym", reason="the [pandagym] extra (scripts/setup.sh installs it)")

from hl_tasks.cube_expert import cube_expert_action  # noqa: E402
from hl_tasks.panda_gym_setting import (  # noqa: E402
    EPISODE_STEPS,
    PANDA_GYM_ENV_ID,
    PANDA_GYM_EXPERT,
    make_panda_gym,
    panda_gym_state,
    sim_state,
)


def test_the_state_is_the_study_order_and_the_frame_shows_the_recoloured_cube():
    env = make_panda_gym()
    try:
        o, _ = env.reset(seed=1000)
        s = panda_gym_state(o)
        sim = env.unwrapped.sim
        assert s.shape == (25,) and s.dtype == np.float32
        np.testing.assert_allclose(s[0:3], sim.get_link_position("panda", 11), atol=1e-6)  # the TCP
        np.testing.assert_allclose(s[7:10], sim.get_base_position("object"), atol=1e-6)  # the cube
        np.testing.assert_allclose(s[19:22], s[7:10])  # achieved goal = the cube
        np.testing.assert_allclose(s[22:25], sim.get_base_position("target"), atol=1e-6)  # the goal
        st = sim_state(env)
        assert st["actors"]["object"].shape == (13,) and st["articulations"]["panda"].shape == (13 + 18,)
        np.testing.assert_allclose(st["actors"]["object"][3:7], [1, 0, 0, 0], atol=1e-6)  # wxyz, upright at reset
        f = env.render()
        assert f.shape == (96, 96, 3) and f.dtype == np.uint8
        red = (f[..., 0] > 150) & (f[..., 1] < 80) & (f[..., 2] < 80)
        yellow = (f[..., 0] > 150) & (f[..., 1] > 150) & (f[..., 2] < 80)
        assert red.sum() >= 3 and yellow.sum() >= 3, (red.sum(), yellow.sum())
    finally:
        env.close()


def test_the_reactive_expert_solves_test_seeds():
    env = make_panda_gym()
    ok = []
    try:
        for seed in range(1000, 1012):
            o, _ = env.reset(seed=seed)
            hit = False
            for _ in range(EPISODE_STEPS):
                o, _, _, _, info = env.step(cube_expert_action(panda_gym_state(o), PANDA_GYM_EXPERT))
                hit |= bool(info["is_success"])
            ok.append(hit)
    finally:
        env.close()
    assert np.mean(ok) >= 0.95, ok


def test_demos_train_both_model_kinds_that_run_in_the_harness(tmp_path):
    from hl_tasks.collect_demos import Args, CollectError, run_collection
    from policies.bc.data import BCDataError, BCDataset, read_bc_episode
    from policies.bc.train import Args as TrainArgs
    from policies.bc.train import train
    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate

    out = tmp_path / "demos"
    m = run_collection(Args(env=PANDA_GYM_ENV_ID, num_episodes=4, seed=10000, out=str(out), quiet=True), log=lambda *_: None)
    assert m["complete"] and m["policy"] == "expert" and m["success_rate"] == 1.0
    ep = read_bc_episode(str(out / "episodes" / "ep_000002.h5"))
    assert ep["seed"] == 10002 and ep["obs"].shape == (EPISODE_STEPS + 1, 25) and ep["rgb"].shape[1:] == (96, 96, 3)
    assert "depth" not in ep  # panda-gym's camera gives none
    np.testing.assert_array_equal(ep["actions"][5], cube_expert_action(ep["obs"][5], PANDA_GYM_EXPERT))
    assert BCDataset(str(out), images=True).setting == "cube"
    state_only = run_collection(
        Args(env=PANDA_GYM_ENV_ID, num_episodes=1, seed=10000, out=str(tmp_path / "s"), images=False, quiet=True),
        log=lambda *_: None,
    )
    assert state_only["complete"]
    with pytest.raises(BCDataError, match="converted without images"):
        read_bc_episode(str(tmp_path / "s" / "episodes" / "ep_000000.h5"))
    with pytest.raises(CollectError, match="--no-images is for the control tasks"):
        run_collection(Args(env="HLRelocate-v1", images=False, out=str(tmp_path / "x")), log=lambda *_: None)

    expert = evaluate(
        EvalArgs(policy="cube_expert", env=PANDA_GYM_ENV_ID, out=str(tmp_path / "ex"), episodes=2, seed=1000, quiet=True)
    )
    assert expert["success_rate"] == 1.0 and expert["avg_score"] > 30
    for name in ("bc_state", "bc_cnn"):
        run = tmp_path / name
        res = train(TrainArgs(model=name, data=[str(out)], out=str(run), steps=10, eval_every=5, warmup=0, quiet=True))
        assert res["steps"] == 10 and res["train_episodes"] == 3
        s = evaluate(
            EvalArgs(
                policy=name,
                env=PANDA_GYM_ENV_ID,
                out=str(tmp_path / f"ev_{name}"),
                episodes=1,
                seed=1000,
                quiet=True,
                opt=[f"ckpt={run / 'last.pt'}"],
            )
        )
        assert s["episodes"] == 1 and s["max_steps"] == EPISODE_STEPS and s["env_id"] == PANDA_GYM_ENV_ID
