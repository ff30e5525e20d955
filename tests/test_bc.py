"""Behaviour cloning: converted demos, model shapes and padding, training steps, harness integration."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from policies.bc import env as E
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
    assert x.shape == (3, 5, E.POLICY_STATE_DIM) and a.shape == (3, 7)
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


def test_policy_state_appends_the_object_to_goal_vector():
    raw = np.zeros((2, E.RAW_STATE_DIM), np.float32)
    raw[:, E.GOAL_SLICE] = [0.1, 0.2]
    raw[0, E.OBJ_XY_SLICE] = [0.4, -0.2]
    x = E.policy_state(raw, [E.kind_index("football"), E.kind_index("sponge")])
    assert x.shape == (2, E.POLICY_STATE_DIM) and torch.equal(x[:, : E.RAW_STATE_DIM], torch.as_tensor(raw))
    d = x[:, E.RAW_STATE_DIM : E.RAW_STATE_DIM + 3]
    assert torch.allclose(d[0], torch.tensor([-0.3, 0.4, 0.5])) and torch.allclose(d[1], torch.tensor([0.1, 0.2, 0.05**0.5]))
    onehot = x[:, E.RAW_STATE_DIM + 6 :]
    assert onehot[0, E.kind_index("football")] == 1 and onehot[1, E.kind_index("sponge")] == 1 and torch.all(onehot.sum(1) == 1)
    assert torch.equal(E.policy_state(raw[0], E.kind_index("football")), x[0])  # one state, one kind

    # yaw of the object relative to the hand, folded by the gripper's half-turn symmetry
    def quat(yaw):
        return [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]

    raw[0, E.TCP_QUAT_SLICE], raw[0, E.OBJ_QUAT_SLICE] = quat(0.3), quat(0.3 + np.pi - 0.2)
    y = E.policy_state(raw, 0)[0, E.RAW_STATE_DIM + 3 : E.RAW_STATE_DIM + 6]
    assert torch.allclose(y, torch.tensor([-0.2, np.sin(-0.4), np.cos(-0.4)], dtype=torch.float32), atol=1e-5)
    with pytest.raises(ValueError, match="plush"):
        E.kind_index("plush")
    assert BCConfig(model="bc_state").state_dim == E.POLICY_STATE_DIM


@pytest.mark.slow
def test_gripper_toggle_rows_are_the_flips_and_the_row_after(bc_data):
    from policies.bc.data import BCDataset

    _, out, _ = bc_data
    ds = BCDataset(out)
    g, t = ds.actions[:, -1], ds.step_in_episode
    flips = [i for i in range(1, len(ds)) if t[i] > 0 and g[i] != g[i - 1]]
    assert len(flips) == 2 * ds.num_episodes  # one close and one open per relocation
    expected = sorted(set(flips) | {i + 1 for i in flips if i + 1 < len(ds) and t[i + 1] > 0})
    assert torch.nonzero(ds.gripper_toggle).flatten().tolist() == expected
    w = ds.sampling_weights(10.0)
    assert torch.all(w[ds.gripper_toggle] == 10.0) and torch.all(w[~ds.gripper_toggle] == 1.0)


@pytest.mark.parametrize("name", MODELS)
def test_forward_shapes_and_padding(name):
    cfg = BCConfig(model=name)
    m = BCModel(cfg)
    shape = (4, 64, 64) if cfg.images else (cfg.state_dim,)
    x = torch.rand(3, *((cfg.window,) if cfg.sequence else ()), *shape)
    p = torch.rand(3, len(E.PROPRIO_INDEX)) if cfg.uses_proprio else None
    mu, log_std = m(x, p)
    assert mu.shape == (3, 7) and log_std.shape == (3, 7)
    if cfg.uses_proprio:
        with pytest.raises(ValueError, match="robot state"):
            m(x)
    if cfg.sequence:  # the residual's window encoder starts at zero: at first only the current step counts
        x2 = x.clone()
        x2[:, :-1] = torch.rand_like(x2[:, :-1])
        assert torch.allclose(m(x2, p)[0], mu, atol=1e-6)
    if cfg.sequence:  # padding rows are encoded as zeros whatever the normalisation
        m.set_normalization(torch.full((cfg.state_dim,), 5.0), torch.ones(cfg.state_dim), torch.full((4,), 0.5), torch.ones(4))
        f = m._features(torch.zeros(2, *shape))
        assert torch.all(f == 0)
        x[:, :2] = 0
        mu2, _ = m(x, p)
        assert torch.isfinite(mu2).all()


def test_a_state_mlp_with_stacked_states_sees_the_previous_step_and_learns_from_it():
    torch.manual_seed(0)
    cfg = BCConfig(model="bc_state", obs_steps=2)
    assert (
        cfg.input_window == 2 and BCConfig.from_dict({k: v for k, v in cfg.to_dict().items() if k != "obs_steps"}).obs_steps == 1
    )
    m = BCModel(cfg)
    x = torch.rand(64, 2, cfg.state_dim)
    x[:4, 0] = 0  # the first step of an episode: nothing before it
    mu, log_std = m(x)
    assert mu.shape == (64, 7) and torch.isfinite(mu).all()
    x2 = x.clone()
    x2[:, 0] += 1.0
    assert not torch.allclose(m(x2)[0], mu)  # the earlier state is an input
    a = torch.tanh(3 * (x[:, 1, :7] - x[:, 0, :7]))  # actions that depend on the change between the two states
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    mse0 = m.loss(x, a)[1]["mse"]
    for _ in range(150):
        loss, parts = m.loss(x, a)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert parts["mse"] < 0.5 * mse0, (mse0, parts["mse"])
    for bad in (dict(model="bc_lstm", obs_steps=2), dict(model="bc_state", obs_steps=0)):
        with pytest.raises(ValueError, match="obs_steps"):
            BCConfig(**bad)


@pytest.mark.parametrize("name", ["bc_cnn", "bc_cnn_lstm"])
def test_first_frame_models_see_the_episode_start(name):
    torch.manual_seed(0)
    cfg = BCConfig(model=name, first_frame=True)
    m = BCModel(cfg)
    x = torch.rand(2, *((cfg.window,) if cfg.sequence else ()), 4, 64, 64)
    p = torch.rand(2, len(E.PROPRIO_INDEX))
    first = torch.rand(2, 4, 64, 64)
    mu, _ = m(x, p, first)
    assert mu.shape == (2, 7)
    assert not torch.allclose(m(x, p, torch.rand(2, 4, 64, 64))[0], mu)  # the first image is an input
    with pytest.raises(ValueError, match="first image"):
        m(x, p)
    assert (
        BCConfig.from_dict({k: v for k, v in BCConfig(model=name).to_dict().items() if k != "first_frame"}).first_frame is False
    )


def test_first_images_are_each_rows_episode_start(bc_data):
    from policies.bc.data import BCDataset

    _, out, _ = bc_data
    ds = BCDataset(out, images=True)
    starts = torch.nonzero(ds.step_in_episode == 0).flatten()
    rows = torch.tensor([1, int(starts[-1]) + 3, int(starts[-1])])
    want = ds.batch(torch.tensor([0, int(starts[-1]), int(starts[-1])]))[0]
    assert torch.equal(ds.first_images(rows), want)


@pytest.mark.slow
def test_runs_cover_every_step_alike_and_shared_frames_rebuild_the_windows(bc_data):
    from policies.bc.data import BCDataset
    from policies.bc.train import Args, BCFamily

    _, out, _ = bc_data
    ds = BCDataset(out, images=True, window=5)
    every = ds.runs_of(torch.arange(len(ds)), 4)  # every start once: each row is in exactly 4 runs, of its own demo
    assert torch.equal(torch.bincount(every.flatten(), minlength=len(ds)), torch.full((len(ds),), 4))
    assert torch.equal(ds.last_row[every], ds.last_row[every[:, :1]].expand_as(every))
    last = int(ds.last_row[0])
    assert ds.runs_of(torch.tensor([last]), 3).tolist() == [[last, 0, 1]]  # wraps to the demo's first step
    rows = ds.runs_of(torch.tensor([0, 7, last - 1]), 4).flatten()
    runs = torch.arange(3).repeat_interleave(4)
    frame_rows, index, frame_run = ds.shared_frames(rows, runs)
    x = ds.frames(frame_rows)
    rebuilt = x[index.clamp_min(0)] * (index >= 0)[..., None, None, None]
    assert torch.equal(rebuilt, ds.batch(rows)[0])  # the same windows, padding included
    assert len(frame_rows) < index.numel() and torch.equal(
        frame_run[index.clamp_min(0)][index >= 0], runs[:, None].expand_as(index)[index >= 0]
    )
    torch.manual_seed(0)
    m = BCModel(BCConfig(model="bc_cnn_lstm", first_frame=True, residual=False))  # the window decides (the study's form)
    p, first, first_u = ds.proprio(rows), ds.first_images(rows), ds.first_images(frame_rows)
    want = m(ds.batch(rows)[0], p, first)[0]
    err = (m._forward(x, p, first_u, frame_index=index)[0] - want).abs().max()  # each frame encoded once
    err_wrong = (m._forward(x, p, first_u, frame_index=index.roll(1, 1))[0] - want).abs().max()  # frames out of order
    assert err_wrong > 1e-5 and err < err_wrong / 100, (err, err_wrong)
    fam = BCFamily(Args(model="bc_cnn_lstm", data=[out], out="unused", run_length=4, random_shift=2, batch_size=8))
    b = fam.batch(0, torch.Generator().manual_seed(0), np.random.default_rng(0))
    assert b["frame_index"].shape == (8, 5) and len(b["x"]) <= 2 * 8 and torch.isfinite(fam.loss(fam.build_model(), b)[0])
    fam = BCFamily(Args(model="bc_cnn_lstm", data=[out], out="unused", run_length=4, batch_size=8, window=2, lstm_hidden=16))
    b, model = fam.batch(0, torch.Generator().manual_seed(0), np.random.default_rng(0)), fam.build_model()
    assert b["frame_index"].shape == (8, 2) and model.seq.lstm.hidden_size == 16 and model.cfg.input_window == 2
    assert torch.isfinite(fam.loss(model, b)[0])
    for bad, match in (
        (dict(model="bc_cnn", run_length=4), "one step"),
        (dict(model="bc_lstm", run_length=5), "whole number"),
        (dict(model="bc_cnn", window=2), "one step"),
        (dict(model="bc_transformer", lstm_hidden=64), "no LSTM"),
        (dict(model="bc_lstm", window=1), "at least 2 steps"),
    ):
        with pytest.raises(SystemExit, match=match):
            BCFamily(Args(data=[out], out="unused", **bad))


def test_beta_nll_gives_the_mean_the_squared_errors_gradient():
    from policies.bc.models import beta_nll

    g = torch.Generator().manual_seed(0)
    mu = torch.randn(8, 7, generator=g).requires_grad_()
    log_std = (torch.rand(8, 7, generator=g) * -4).requires_grad_()
    a = torch.randn(8, 7, generator=g)
    beta_nll(mu, log_std, a, 1.0).backward()
    torch.testing.assert_close(mu.grad, (mu - a).detach() / 8)  # (mu - a) / n, not (mu - a) / (n sigma^2)
    # the variance's fixed point is unchanged: sigma^2 = (a - mu)^2
    ls = (a - mu).detach().abs().log().requires_grad_()
    beta_nll(mu.detach(), ls, a, 1.0).backward()
    assert ls.grad.abs().max() < 1e-5
    plain = -torch.distributions.Normal(mu, log_std.exp()).log_prob(a).sum(-1).mean()
    torch.testing.assert_close(beta_nll(mu, log_std, a, 0.0), plain)


def test_keypoint_encoder_finds_a_bright_spot():
    from policies.bc.models import KeypointCNN

    enc = KeypointCNN(channels=1, size=64, feature=8, maps=1)
    with torch.no_grad():  # one channel passing the image through: its soft-argmax is the spot's position
        for conv in (c for c in enc.convs if isinstance(c, torch.nn.Conv2d)):
            conv.weight.zero_()
            conv.bias.zero_()
            conv.weight[0, 0, conv.kernel_size[0] // 2, conv.kernel_size[1] // 2] = 1.0
        enc.convs[-1].weight.mul_(50.0)
    img = torch.zeros(2, 1, 64, 64)
    img[0, 0, 10, 50] = 1.0  # row 10 (y), column 50 (x)
    img[1, 0, 40:42, 4:6] = 1.0
    kp = enc.keypoints(img)[:, 0]
    side = torch.linspace(-1, 1, 32)
    assert torch.allclose(kp[:, 0], torch.stack([side[25], side[2]]), atol=0.02)
    assert torch.allclose(kp[:, 1], torch.stack([side[5], side[20]]), atol=0.02)
    # an elongated bar: along x -> elongation (+1, 0); along the diagonal -> (0, +1) (double angle)
    bar = torch.zeros(2, 1, 64, 64)
    bar[0, 0, 30, 20:44] = 1.0
    for i in range(12):
        bar[1, 0, 20 + 2 * i, 20 + 2 * i] = 1.0
    e = enc.keypoints(bar)[:, 0, 3:5]
    assert e[0, 0] > 0.8 and abs(e[0, 1]) < 0.1 and e[1, 1] > 0.8 and abs(e[1, 0]) < 0.1, e


def test_keypoint_moments_are_the_spatial_softmax_moments_with_their_gradients():
    """The one-product form of the keypoints equals the moments written out over the grid, values and gradients."""
    from policies.bc.models import KeypointCNN

    torch.manual_seed(0)
    enc = KeypointCNN(channels=3, size=16, feature=8, maps=4)
    x = torch.rand(3, 3, 16, 16, requires_grad=True)
    kp = enc.keypoints(x)
    h = enc.convs(x).flatten(2)
    p = torch.softmax(h, dim=-1)
    lin = torch.linspace(-1, 1, 8)
    gx, gy = lin.repeat(8), lin.repeat_interleave(8)  # column (x) varies fastest, as the maps flatten
    mx, my = (p * gx).sum(-1), (p * gy).sum(-1)
    vx, vy = (p * gx * gx).sum(-1) - mx**2, (p * gy * gy).sum(-1) - my**2
    cxy = (p * gx * gy).sum(-1) - mx * my
    tot = vx + vy
    want = torch.stack([mx, my, tot.sqrt(), (vx - vy) / tot, 2 * cxy / tot, h.amax(-1)], dim=-1)
    assert torch.allclose(kp, want, atol=1e-5)
    w = torch.randn_like(kp)
    (g_kp,) = torch.autograd.grad((kp * w).sum(), x, retain_graph=True)
    (g_want,) = torch.autograd.grad((want * w).sum(), x)
    assert torch.allclose(g_kp, g_want, atol=1e-5)  # random maps have no tied maxima


def test_configs_of_earlier_checkpoints_keep_their_architecture():
    old = {
        k: v
        for k, v in BCConfig(model="bc_cnn_lstm").to_dict().items()
        if k not in ("encoder", "proprio", "residual", "aux_weight")
    }
    cfg = BCConfig.from_dict(old)
    assert (cfg.encoder, cfg.proprio, cfg.residual, cfg.aux_weight) == ("conv", False, False, 0.0)
    with pytest.raises(ValueError, match="encoder"):
        BCConfig(model="bc_cnn", encoder="resnet")


def test_configs_with_the_removed_views_load_when_off_and_are_refused_when_on():
    # checkpoints of earlier versions (the shipped bc_image among them) hold hand_camera / fovea: False
    d = dict(BCConfig(model="bc_cnn", first_frame=True).to_dict(), hand_camera=False, fovea=False)
    cfg = BCConfig.from_dict(d)
    assert cfg == BCConfig(model="bc_cnn", first_frame=True) and "hand_camera" not in cfg.to_dict()
    for key in ("hand_camera", "fovea"):
        with pytest.raises(ValueError, match=key):
            BCConfig.from_dict(dict(d, **{key: True}))
    with pytest.raises(ValueError, match="views"):  # the harness passes a policy's needs_views, always () now
        E.ControlWrapper("HLRelocate-v1", views=("hand",))


@pytest.mark.parametrize("name", MODELS)
def test_a_few_steps_lower_the_loss(name):
    torch.manual_seed(0)
    cfg = BCConfig(model=name)
    m = BCModel(cfg)
    shape = (4, 64, 64) if cfg.images else (cfg.state_dim,)
    x = torch.rand(32, *((cfg.window,) if cfg.sequence else ()), *shape)
    flat = x.reshape(32, -1)
    a = torch.tanh(flat[:, :7] * 3 - 1.5)  # actions that depend on the input
    p = torch.rand(32, len(E.PROPRIO_INDEX)) if cfg.uses_proprio else None
    st = torch.rand(32, E.POLICY_STATE_DIM) if cfg.images else None  # the image models' auxiliary target
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    loss0, parts0 = m.loss(x, a, p, st)
    for _ in range(25 if name in IMAGE_MODELS else 60):
        loss, parts = m.loss(x, a, p, st)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < float(loss0.detach()) - 0.5, (float(loss0.detach()), float(loss.detach()))
    if cfg.images:
        assert parts["aux_mse"] < parts0["aux_mse"]
        with pytest.raises(ValueError, match="training target"):
            m.loss(x, a, p)


@pytest.mark.slow
@pytest.mark.parametrize("name,first_frame,obs_steps", [("bc_lstm", False, 1), ("bc_cnn", True, 1), ("bc_state", False, 2)])
def test_train_cli_and_harness(bc_data, tmp_path, name, first_frame, obs_steps):
    import json

    from policies.bc.checkpoint import load_bc
    from policies.bc.train import Args, train
    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate

    _, out, _ = bc_data
    res = train(
        Args(
            model=name,
            data=[out],
            out=str(tmp_path / "m"),
            steps=30,
            eval_every=15,
            warmup=0,
            quiet=True,
            first_frame=first_frame,
            obs_steps=obs_steps,
        )
    )
    assert res["params"] > 0 and res["steps"] == 30 and res["steps_per_second_this_run"] > 0
    model, _ = load_bc(str(tmp_path / "m" / "best.pt"))
    assert model.cfg.model == name and model.cfg.uses_first_frame == first_frame and model.cfg.obs_steps == obs_steps
    with pytest.raises(SystemExit, match="auto-resume"):  # OUT/last.pt exists: continuing it must be asked for
        train(
            Args(
                model=name,
                data=[out],
                out=str(tmp_path / "m"),
                steps=30,
                eval_every=15,
                warmup=0,
                quiet=True,
                first_frame=first_frame,
                obs_steps=obs_steps,
            )
        )
    ev = str(tmp_path / "ev")
    # the test seeds (1000 on), outside the fixture's demo seeds: the harness refuses seeds the checkpoint trained on
    s = evaluate(
        EvalArgs(
            policy=name,
            env="HLRelocate-v1",
            out=ev,
            episodes=2,
            seed=1000,
            max_control_steps=12,
            quiet=True,
            opt=[f"ckpt={tmp_path / 'm' / 'last.pt'}"],
        )
    )
    assert s["episodes"] == 2 and s["max_steps"] == 12 and "avg_score" in s
    recs = [json.loads(line) for line in open(os.path.join(ev, "episodes.jsonl"))]
    assert all(r["steps"] == 12 and 0 <= r["score"] <= 12 for r in recs)
    import imageio.v2 as imageio

    strip = imageio.imread(os.path.join(ev, "strips", "seed_1000.png"))  # 5 rows of current | goal | (none) | later
    assert strip.shape[0] == 5 * 64 and strip.shape[1] == 4 * 64 + 3 * 2
    goal = strip[:64, 66:130]
    assert goal.std() > 1 and (goal == strip[64:128, 66:130]).all()  # the goal image, the same in every row
    assert (strip[64:128, :64] == strip[:64, -64:]).all()  # each row starts where the row above ended
    if name == "bc_state":
        return
    with pytest.raises(SystemExit, match="not bc_state"):
        evaluate(
            EvalArgs(
                policy="bc_state",
                env="HLRelocate-v1",
                out=str(tmp_path / "ev2"),
                episodes=1,
                seed=1000,
                opt=[f"ckpt={tmp_path / 'm' / 'last.pt'}"],
            )
        )


@pytest.mark.parametrize("name", ["bc_state", "bc_transformer", "bc_image"])
def test_shipped_checkpoints_load_by_name(name):
    from policies.bc.checkpoint import load_bc
    from policies.train.checkpoint_io import load_state
    from policies.train.zoo import SHIPPED

    path = SHIPPED[name].path
    data = load_state(path)
    assert "optimizer" not in data and os.path.getsize(path) < 5e6
    model, _ = load_bc(name)
    assert model.cfg.images == (name == "bc_image")
    if not model.cfg.images:
        assert model.cfg.state_dim == E.POLICY_STATE_DIM


@pytest.mark.parametrize("name", IMAGE_MODELS)
def test_bottleneck_models_decide_from_the_scene_read_out_and_learn(name):
    torch.manual_seed(0)
    cfg = BCConfig(model=name, bottleneck=True, first_frame=True)
    m = BCModel(cfg)
    n = 16
    x = torch.rand(n, *((cfg.window,) if cfg.sequence else ()), 4, 64, 64)
    p, first = torch.rand(n, len(E.PROPRIO_INDEX)), torch.rand(n, 4, 64, 64)
    assert m.head[0].in_features == len(E.AUX_INDEX) + len(E.PROPRIO_INDEX)  # the read-out and the robot state, no feature
    _, _, now, _ = m._forward(x, p, first)
    assert now.shape == (n, len(E.AUX_INDEX))
    # the head depends on the image only through the read-out: a read-out layer that ignores the image fixes the action
    with torch.no_grad():
        m.aux.weight.zero_()
    torch.testing.assert_close(m(x, p, first)[0], m(torch.rand_like(x), p, torch.rand_like(first))[0])
    m = BCModel(cfg)
    a = torch.tanh(x.reshape(n, -1)[:, :7] * 3 - 1.5)
    st = torch.rand(n, E.POLICY_STATE_DIM)
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    loss0, parts0 = m.loss(x, a, p, st, first)
    for _ in range(20):
        loss, parts = m.loss(x, a, p, st, first)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < float(loss0.detach()) - 0.5 and parts["aux_mse"] < parts0["aux_mse"]
    with pytest.raises(ValueError, match="aux_weight"):
        BCConfig(model=name, bottleneck=True, aux_weight=0.0)
    assert BCConfig.from_dict({k: v for k, v in cfg.to_dict().items() if k != "bottleneck"}).bottleneck is False


@pytest.mark.slow
def test_an_offset_conversion_merges_with_the_first_and_colliding_indices_are_refused(bc_data, tmp_path):
    from policies.bc.convert import Args, run
    from policies.bc.data import BCDataset
    from policies.bc.merge import Args as MergeArgs
    from policies.bc.merge import run as merge

    demos, out, _ = bc_data
    shifted = str(tmp_path / "shifted")
    man = run(Args(src=demos, out=shifted, index_offset=10, images=False, quiet=True), log=lambda *_: None)
    assert man["episodes"] == 2
    with pytest.raises(SystemExit, match="--index-offset 10"):
        run(Args(src=demos, out=shifted, index_offset=0, images=False, resume=True, quiet=True), log=lambda *_: None)
    merged = str(tmp_path / "merged")
    m = merge(MergeArgs(out=merged, src=(out, shifted)), log=lambda *_: None)
    assert m["episodes"] == 4 and [s["episodes"] for s in m["sources"]] == [2, 2]
    ds = BCDataset(merged)
    assert sorted(ds.episode_index) == [0, 1, 10, 11]
    assert len(ds) == len(BCDataset(out)) + len(BCDataset(shifted))
    again = merge(MergeArgs(out=merged, src=(out,)), log=lambda *_: None)  # again: links and the other source kept
    assert again["episodes"] == 4 and len(again["sources"]) == 2
    unshifted = str(tmp_path / "unshifted")
    run(Args(src=demos, out=unshifted, images=False, quiet=True), log=lambda *_: None)
    with pytest.raises(SystemExit, match="same episode index"):
        merge(MergeArgs(out=merged, src=(unshifted,)), log=lambda *_: None)


def test_temporal_ensembling_of_constant_chunks_gives_the_chunks_action_and_weights_sum_to_one():
    from policies.bc.chunking import TemporalEnsemble, ensemble_weights

    for n, decay in ((1, 0.01), (5, 0.01), (8, 0.5)):
        w = ensemble_weights(n, decay)
        assert w.sum() == pytest.approx(1.0) and np.all(np.diff(w) <= 0)  # the oldest prediction weighs most
    ens = TemporalEnsemble(4, decay=0.3)
    for t in range(6):
        ens.add(t, np.tile([0.2, -0.5, 1.0], (4, 1)))
        np.testing.assert_allclose(ens.action(t), [0.2, -0.5, 1.0])
    ens.reset()
    ens.add(0, np.arange(8.0).reshape(4, 2))  # one chunk: its own predictions, step by step
    np.testing.assert_allclose(ens.action(2), [4.0, 5.0])
    ens.add(1, np.zeros((4, 2)))
    w = ensemble_weights(2, 0.3)
    np.testing.assert_allclose(ens.action(2), w[0] * np.array([4.0, 5.0]))
    with pytest.raises(ValueError, match="no chunk covers step 9"):
        ens.action(9)


def test_a_chunking_model_masks_the_steps_past_the_demo_and_chunk_1_is_the_single_action_loss():
    torch.manual_seed(0)
    x, a = torch.randn(6, 46), torch.rand(6, 3, 7) * 2 - 1
    m = BCModel(BCConfig(model="bc_state", chunk=3))
    mask = torch.ones(6, 3, dtype=torch.bool)
    mask[:, 2] = False
    base, _ = m.loss(x, a, mask=mask)
    a2 = a.clone()
    a2[:, 2] = 5.0  # what lies past the end of the demo does not count
    assert torch.equal(m.loss(x, a2, mask=mask)[0], base)
    assert not torch.equal(m.loss(x, a2)[0], base)
    assert m.act(x).shape == (6, 3, 7)
    torch.manual_seed(0)
    single = BCModel(BCConfig(model="bc_state"))
    loss, parts = single.loss(x, a[:, 0])
    mu, log_std = single(x)
    fit, nll, ent, chunk_parts = single._chunk_terms(mu, log_std, a[:, 0], None)  # the chunk's form with one step
    assert parts["nll"] == pytest.approx(float(nll), rel=1e-6) and parts["mse"] == pytest.approx(chunk_parts["mse"], rel=1e-6)
    assert parts["entropy"] == pytest.approx(float(ent), rel=1e-6)
    assert single.act(x).shape == (6, 7)


@pytest.mark.slow
def test_checkpoints_chosen_by_rollouts_on_the_selection_seeds_and_a_chunking_policy_in_the_harness(
    bc_data, tmp_path, monkeypatch
):
    import json

    from policies.bc.train import Args, train

    _, out, _ = bc_data
    run = tmp_path / "m"
    res = train(
        Args(
            model="bc_state",
            data=[out],
            out=str(run),
            steps=20,
            eval_every=10,
            warmup=0,
            quiet=True,
            chunk=3,
            select_by="rollouts",
            select_episodes=1,
            select_last=2,
        )
    )
    sel = json.loads((run / "selection.json").read_text())
    assert [c["step"] for c in sel["candidates"]] == [10, 20] and sel["env_id"] == "HLRelocate-v1"
    assert all(c["seeds"] == [2000, 2000] for c in sel["candidates"]) and res["selection"]["chosen_step"] in (10, 20)
    card = torch.load(run / "best.pt", weights_only=True)["extra"]["card"]
    assert card["selected_by"].startswith("rollouts: success") and card["step"] == sel["chosen_step"]
    assert res["best_step"] == sel["chosen_step"] and res["selected_by"] == "rollouts"
    recs = [json.loads(line) for line in open(run / "selection" / "bc_state_HLRelocate-v1" / "step_0000010" / "episodes.jsonl")]
    assert [r["seed"] for r in recs] == [2000]

    from policies.selection import select_by_rollouts

    # run again (the rollouts resume), the selection and the run's result.json agree
    again = select_by_rollouts(str(run), "bc_state", "HLRelocate-v1", episodes=1, last=2, quiet=True)
    result = json.loads((run / "result.json").read_text())
    assert result["selection"] == again == json.loads((run / "selection.json").read_text())
    assert result["best_step"] == again["chosen_step"]

    # a snapshot whose policy raises is no candidate: the selection stops and names the error
    import shutil

    from policies.agents.bc import BCPolicy

    broken = tmp_path / "broken"
    shutil.copytree(run / "snapshots", broken / "snapshots")

    def fail(self, obs, env):
        raise RuntimeError("the model was built by other code")

    monkeypatch.setattr(BCPolicy, "act", fail)
    with pytest.raises(SystemExit, match="raised in 1 of 1 episodes .*RuntimeError: the model was built by other code"):
        select_by_rollouts(str(broken), "bc_state", "HLRelocate-v1", episodes=1, last=1, quiet=True)
    assert not (broken / "best.pt").exists()


def test_random_shift_moves_each_sample_by_at_most_the_pad_and_shares_it_across_a_window():
    from policies.bc.data import random_shift

    g = torch.Generator().manual_seed(0)
    img = torch.zeros(64, 3, 16, 16)
    img[:, :, 8, 8] = 1.0  # one bright pixel per sample
    out = random_shift(img, 2, g)
    ys, xs = (out[:, 0] == 1).nonzero()[:, 1:].T
    assert out.shape == img.shape and len(ys) == 64  # exactly one bright pixel each, none lost at this pad
    assert (ys - 8).abs().max() <= 2 and (xs - 8).abs().max() <= 2 and len({(int(a), int(b)) for a, b in zip(ys, xs)}) > 5
    win = img[:8, None].expand(8, 5, 3, 16, 16).contiguous()
    w = random_shift(win, 3, g)
    assert torch.equal(w, w[:, :1].expand_as(w))  # the frames of one window share their shift
    assert torch.equal(random_shift(img, 0, g), img)
    groups = torch.arange(64) // 4  # the shared frames of one run move together
    s = random_shift(img, 3, g, groups=groups)
    assert (
        torch.equal(s, s[::4].repeat_interleave(4, 0))
        and len({tuple(s[i, 0].nonzero()[0].tolist()) for i in range(0, 64, 4)}) > 1
    )


def test_a_mixture_head_keeps_two_modes_of_the_demos_apart_where_one_gaussian_averages_them():
    n = 256
    x = torch.zeros(n, E.POLICY_STATE_DIM)  # one state, two actions: turn left or right (half each)
    a = torch.zeros(n, 7)
    a[:, 0] = torch.where(torch.arange(n) % 2 == 0, 0.8, -0.8)
    acts = {}
    for modes in (0, 5):  # robomimic's 5 modes
        # from this all-zero input half the seeds settle on one wide mode (NLL -17.3 against -20.9): seed 0 splits
        torch.manual_seed(0)
        m = BCModel(BCConfig(model="bc_state", gmm_modes=modes))
        opt = torch.optim.Adam(m.parameters(), lr=3e-3)
        for _ in range(300):
            loss, parts = m.loss(x, a)
            opt.zero_grad()
            loss.backward()
            opt.step()
        acts[modes] = float(m.act(x[:1])[0, 0])
    assert abs(acts[0]) < 0.2  # one Gaussian: the average of the two, an action neither mode takes
    assert abs(abs(acts[5]) - 0.8) < 0.1  # the mixture: one of the demos' own actions
    mu, log_std = BCModel(BCConfig(model="bc_state", gmm_modes=5))(x[:3])
    assert mu.shape == (3, 7) and log_std.shape == (3, 7)
    with pytest.raises(ValueError, match="chunk=1 and nll_beta=0"):
        BCConfig(model="bc_state", gmm_modes=5, nll_beta=1.0)
    assert BCConfig.from_dict({k: v for k, v in BCConfig().to_dict().items() if k != "gmm_modes"}).gmm_modes == 0
