"""Behaviour cloning: converted demos, model shapes and padding, training steps, harness integration."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from policies.bc.models import IMAGE_MODELS, MODELS, BCConfig, BCModel


@pytest.fixture(scope="module")
def bc_data(tmp_path_factory):
    from hl_tasks.collect_demos import Args as CollectArgs
    from hl_tasks.collect_demos import run_collection
    from policies.bc.convert import Args, run

    root = tmp_path_factory.mktemp("bc")
    demos = str(root / "demos")
    run_collection(CollectArgs(env="HLRelocate-v1", num_episodes=2, out=demos, quiet=True), log=lambda *_: None)
    out = str(root / "bc")
    man = run(Args(src=demos, out=out, quiet=True), log=lambda *_: None)
    return demos, out, man


@pytest.mark.slow
def test_converted_demos_replay_to_the_recorded_success(bc_data):
    from policies.bc import env as E
    from policies.bc.data import bc_episode_paths, read_bc_episode

    _, out, man = bc_data
    assert man["episodes"] == 2 and man["success_rate"] == 1.0, man
    env = E.make_bc_env("HLRelocate-v1")
    try:
        for p in bc_episode_paths(out):
            ep = read_bc_episode(p)
            assert ep["rgb"].shape == (ep["num_steps"] + 1, 64, 64, 3) and ep["obs"].shape[1] == 38
            assert np.all(np.abs(ep["actions"]) <= 1.0 + 1e-6)
            env.reset(seed=ep["seed"])
            success = False
            for a in ep["actions"]:
                o, _, _, _, info = env.step(a)
                success |= bool(info["success"][0])
            assert success == ep["success"]
            assert np.allclose(E.state_vector(o), ep["obs"][-1], atol=1e-3)
    finally:
        env.close()


@pytest.mark.slow
def test_windows_are_zero_padded_at_the_episode_start(bc_data):
    from policies.bc.data import BCDataset

    _, out, _ = bc_data
    ds = BCDataset(out, window=5)
    x, a = ds.batch(torch.tensor([0, 2, 10]))
    assert x.shape == (3, 5, 38) and a.shape == (3, 7)
    assert (x[0, :4] == 0).all() and (x[0, 4] != 0).any()
    assert (x[1, :2] == 0).all() and (x[1, 2:] != 0).any(dim=-1).all()
    assert (x[2] != 0).any(dim=-1).all()
    # the second episode's first window is padded too, not filled from the first episode
    first2 = int(ds._starts[1])
    x2, _ = ds.batch(torch.tensor([first2]))
    assert (x2[0, :4] == 0).all()
    img = BCDataset(out, images=True, window=5)
    xi, _ = img.batch(torch.tensor([1]))
    assert xi.shape == (1, 5, 4, 64, 64) and (xi[0, :3] == 0).all() and (xi[0, 3:] != 0).any()


@pytest.mark.parametrize("name", MODELS)
def test_forward_shapes_and_padding(name):
    cfg = BCConfig(model=name)
    m = BCModel(cfg)
    shape = (4, 64, 64) if cfg.images else (38,)
    x = torch.rand(3, *((cfg.window,) if cfg.sequence else ()), *shape)
    mu, log_std = m(x)
    assert mu.shape == (3, 7) and log_std.shape == (3, 7)
    if cfg.sequence:  # padding rows are encoded as zeros whatever the normalisation
        m.set_normalization(torch.full((38,), 5.0), torch.ones(38), torch.full((4,), 0.5), torch.ones(4))
        f = m._features(torch.zeros(2, *shape))
        assert torch.all(f == 0)
        x[:, :2] = 0
        mu2, _ = m(x)
        assert torch.isfinite(mu2).all()


@pytest.mark.parametrize("name", MODELS)
def test_a_few_steps_lower_the_loss(name):
    torch.manual_seed(0)
    cfg = BCConfig(model=name)
    m = BCModel(cfg)
    shape = (4, 64, 64) if cfg.images else (38,)
    x = torch.rand(32, *((cfg.window,) if cfg.sequence else ()), *shape)
    flat = x.reshape(32, -1)
    a = torch.tanh(flat[:, :7] * 3 - 1.5)  # actions that depend on the input
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    loss0, _ = m.loss(x, a)
    for _ in range(25 if name in IMAGE_MODELS else 60):
        loss, _ = m.loss(x, a)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < float(loss0.detach()) - 0.5, (float(loss0.detach()), float(loss.detach()))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["bc_lstm", "bc_cnn"])
def test_train_cli_and_harness(bc_data, tmp_path, name):
    import json

    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate
    from policies.train_bc import Args, load_bc, train

    _, out, _ = bc_data
    res = train(Args(model=name, data=out, out=str(tmp_path / "m"), steps=30, eval_every=15, quiet=True))
    assert res["params"] > 0 and res["batches_per_second_this_run"] > 0
    model, _ = load_bc(str(tmp_path / "m" / "best.pt"))
    assert model.cfg.model == name
    ev = str(tmp_path / "ev")
    s = evaluate(EvalArgs(policy=name, env="HLRelocate-v1", out=ev, episodes=2, max_control_steps=12, quiet=True,
                          opt=[f"ckpt={tmp_path / 'm' / 'last.pt'}"]))
    assert s["episodes"] == 2 and s["max_steps"] == 12 and "avg_score" in s
    recs = [json.loads(line) for line in open(os.path.join(ev, "episodes.jsonl"))]
    assert all(r["steps"] == 12 and 0 <= r["score"] <= 12 for r in recs)
    with pytest.raises(SystemExit, match="not bc_state"):
        evaluate(EvalArgs(policy="bc_state", env="HLRelocate-v1", out=str(tmp_path / "ev2"), episodes=1,
                          opt=[f"ckpt={tmp_path / 'm' / 'last.pt'}"]))
