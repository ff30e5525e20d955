"""Behaviour cloning: converted demos, model shapes and padding, training steps, harness integration."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from policies.bc.models import IMAGE_MODELS, MODELS, BCConfig, BCModel
from policies.bc import env as E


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
    assert torch.allclose(d[0], torch.tensor([-0.3, 0.4, 0.5])) and torch.allclose(d[1], torch.tensor([0.1, 0.2, 0.05 ** 0.5]))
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
    assert BCConfig.from_dict({k: v for k, v in BCConfig(model=name).to_dict().items() if k != "first_frame"}).first_frame is False


def test_first_images_are_each_rows_episode_start(bc_data):
    from policies.bc.data import BCDataset

    _, out, _ = bc_data
    ds = BCDataset(out, images=True)
    starts = torch.nonzero(ds.step_in_episode == 0).flatten()
    rows = torch.tensor([1, int(starts[-1]) + 3, int(starts[-1])])
    want = ds.batch(torch.tensor([0, int(starts[-1]), int(starts[-1])]))[0]
    assert torch.equal(ds.first_images(rows), want)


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
            conv.weight.zero_(); conv.bias.zero_()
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


def test_configs_of_earlier_checkpoints_keep_their_architecture():
    old = {k: v for k, v in BCConfig(model="bc_cnn_lstm").to_dict().items() if k not in ("encoder", "proprio", "residual", "aux_weight")}
    cfg = BCConfig.from_dict(old)
    assert (cfg.encoder, cfg.proprio, cfg.residual, cfg.aux_weight) == ("conv", False, False, 0.0)
    with pytest.raises(ValueError, match="encoder"):
        BCConfig(model="bc_cnn", encoder="resnet")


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
@pytest.mark.parametrize("name,first_frame", [("bc_lstm", False), ("bc_cnn", True)])
def test_train_cli_and_harness(bc_data, tmp_path, name, first_frame):
    import json

    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate
    from policies.train_bc import Args, load_bc, train

    _, out, _ = bc_data
    res = train(Args(model=name, data=out, out=str(tmp_path / "m"), steps=30, eval_every=15, quiet=True, first_frame=first_frame))
    assert res["params"] > 0 and res["batches_per_second_this_run"] > 0
    model, _ = load_bc(str(tmp_path / "m" / "best.pt"))
    assert model.cfg.model == name and model.cfg.uses_first_frame == first_frame
    ev = str(tmp_path / "ev")
    s = evaluate(EvalArgs(policy=name, env="HLRelocate-v1", out=ev, episodes=2, max_control_steps=12, quiet=True,
                          opt=[f"ckpt={tmp_path / 'm' / 'last.pt'}"]))
    assert s["episodes"] == 2 and s["max_steps"] == 12 and "avg_score" in s
    recs = [json.loads(line) for line in open(os.path.join(ev, "episodes.jsonl"))]
    assert all(r["steps"] == 12 and 0 <= r["score"] <= 12 for r in recs)
    with pytest.raises(SystemExit, match="not bc_state"):
        evaluate(EvalArgs(policy="bc_state", env="HLRelocate-v1", out=str(tmp_path / "ev2"), episodes=1,
                          opt=[f"ckpt={tmp_path / 'm' / 'last.pt'}"]))


@pytest.mark.parametrize("name", ["bc_state", "bc_transformer", "bc_image"])
def test_shipped_checkpoints_load_by_name(name):
    from policies.checkpoint_io import load_state
    from policies.train_bc import SHIPPED, SHIPPED_DIR, load_bc

    path = os.path.join(SHIPPED_DIR, SHIPPED[name])
    data = load_state(path)
    assert "optimizer" not in data and os.path.getsize(path) < 5e6
    model, _ = load_bc(name)
    assert model.cfg.images == (name == "bc_image")
    if not model.cfg.images:
        assert model.cfg.state_dim == E.POLICY_STATE_DIM


@pytest.mark.parametrize("single,seq", [("bc_state", "bc_lstm"), ("bc_cnn", "bc_cnn_transformer")])
def test_a_sequence_model_initialised_from_the_single_step_model_starts_as_it(tmp_path, single, seq):
    from policies.checkpoint_io import save_model
    from policies.train_bc import init_weights

    torch.manual_seed(0)
    src = BCModel(BCConfig(model=single))
    src.set_normalization(torch.rand(E.POLICY_STATE_DIM), torch.rand(E.POLICY_STATE_DIM) + 0.5, torch.rand(4), torch.rand(4) + 0.5)
    save_model(str(tmp_path / "a.pt"), src)
    dst = BCModel(BCConfig(model=seq))
    info = init_weights(dst, str(tmp_path / "a.pt"))
    assert "head.0.weight" in info["copied"] and any(k.startswith("seq.") for k in info["kept"])
    shape = (4, 64, 64) if src.cfg.images else (E.POLICY_STATE_DIM,)
    x = torch.rand(3, 5, *shape)
    p = torch.rand(3, len(E.PROPRIO_INDEX))
    assert torch.allclose(dst(x, p)[0], src(x[:, -1], p)[0], atol=1e-5)
    with pytest.raises(SystemExit, match="input"):
        init_weights(BCModel(BCConfig(model="bc_cnn" if single == "bc_state" else "bc_state")), str(tmp_path / "a.pt"))


def test_random_shift_moves_whole_windows_and_keeps_padding():
    from policies.bc.data import random_shift

    x = torch.zeros(64, 3, 4, 16, 16)
    x[:, 1:, :, 8, 8] = 1.0  # a dot in frames 1-2; frame 0 is padding
    y = random_shift(x, 2, torch.Generator().manual_seed(0))
    assert y.shape == x.shape and torch.all(y[:, 0] == 0)
    pos = [torch.nonzero(y[i, 1, 0]).tolist() for i in range(64)]
    assert all(len(p) == 1 and abs(p[0][0] - 8) <= 2 and abs(p[0][1] - 8) <= 2 for p in pos)
    assert all(torch.equal(y[i, 1], y[i, 2]) for i in range(64))  # one shift for the whole window
    assert len({tuple(p[0]) for p in pos}) > 10  # and different shifts across samples
    assert torch.equal(random_shift(x, 0), x)


@pytest.mark.slow
def test_dagger_rollouts_are_labelled_by_the_teacher(tmp_path):
    from policies.bc.dagger import Args, run
    from policies.bc.data import BCDataset, read_bc_episode
    from policies.bc.env import kind_index, policy_state
    from policies.train_bc import load_bc

    out = str(tmp_path / "dg")
    res = run(Args(student="bc_image", teacher="bc_state", out=out, episodes=1, seed=2000, steps=5, quiet=True), log=lambda *_: None)
    assert res["rollouts"] == 1
    e = read_bc_episode(os.path.join(out, "episodes", "ep_002000.h5"))
    assert e["num_steps"] == 5 and e["teacher_labels"] and e["rgb"].shape[0] == 6
    teacher, _ = load_bc("bc_state")
    x = policy_state(e["obs"][:-1], kind_index(e["target_kind"]))
    want = teacher.act(x).numpy()
    want[:, -1] = np.where(want[:, -1] >= 0, 1.0, -1.0)  # the policy snaps the gripper command
    np.testing.assert_allclose(e["expert_actions"], want, atol=1e-5)
    assert len(BCDataset(out, images=True)) == 5  # counted although the 5-step rollout did not succeed
    with pytest.raises(SystemExit, match="--resume"):
        run(Args(student="bc_image", teacher="bc_state", out=out, episodes=1, seed=2000, steps=5, quiet=True), log=lambda *_: None)
    assert run(Args(student="bc_image", teacher="bc_state", out=out, episodes=1, seed=2000, steps=5, quiet=True, resume=True),
               log=lambda *_: None)["skipped"] == 1
    with pytest.raises(SystemExit, match="test seeds"):
        run(Args(student="bc_image", out=out, episodes=10, seed=995, quiet=True), log=lambda *_: None)
    with pytest.raises(SystemExit, match="state model"):
        run(Args(student="bc_state", out=out, episodes=1, seed=3000, quiet=True), log=lambda *_: None)


@pytest.mark.parametrize("name", ["bc_cnn", "bc_cnn_transformer"])
def test_hand_camera_models_encode_the_second_view(name):
    torch.manual_seed(0)
    cfg = BCConfig(model=name, hand_camera=True, first_frame=True)
    m = BCModel(cfg)
    assert cfg.views == 2 and m.image_mean.shape == (8,)
    lead = (2, cfg.window) if cfg.sequence else (2,)
    x = torch.rand(*lead, 8, 64, 64)
    p = torch.rand(2, len(E.PROPRIO_INDEX))
    first = torch.rand(2, 8, 64, 64)
    mu, _ = m(x, p, first)
    assert mu.shape == (2, 7)
    x2 = x.clone()
    x2[..., 4:, :, :] = torch.rand_like(x2[..., 4:, :, :])  # another hand view, the same scene view
    assert not torch.allclose(m(x2, p, first)[0], mu)
    with pytest.raises(ValueError, match="channels"):
        m(x[..., :4, :, :], p, first)
    st = torch.rand(2, E.POLICY_STATE_DIM)
    loss, parts = m.loss(x, torch.rand(2, 7) * 2 - 1, p, st, first)
    assert torch.isfinite(loss) and "aux_mse" in parts
    assert BCConfig.from_dict({k: v for k, v in BCConfig(model=name).to_dict().items() if k != "hand_camera"}).hand_camera is False
    assert BCConfig(model="bc_state", hand_camera=True).views == 1  # state models see no camera


@pytest.mark.slow
def test_hand_camera_added_by_replay_equals_the_converters_and_mismatches_are_reported(bc_data, tmp_path):
    import shutil

    import h5py

    from policies.bc.add_hand_camera import Args as HandArgs
    from policies.bc.add_hand_camera import main as hand_main
    from policies.bc.add_hand_camera import run as add_hand
    from policies.bc.convert import Args, run
    from policies.bc.data import BCDataError, BCDataset, bc_episode_paths, read_bc_episode

    demos, out, _ = bc_data
    data = str(tmp_path / "bc")
    shutil.copytree(out, data)
    with pytest.raises(BCDataError, match="add_hand_camera"):
        BCDataset(data, images=True, hand=True)
    res = add_hand(HandArgs(data=data, all=True, quiet=True), log=lambda *_: None)
    assert res["written"] == 2 and not res["failed"] and res["worst_scene_difference"] <= 1.0
    for p in bc_episode_paths(data):
        e = read_bc_episode(p, load_images=True, hand=True)
        assert e["hand_rgb"].shape == e["rgb"].shape and e["hand_depth"].shape == e["depth"].shape
        assert e["hand_rgb"][0].std() > 0 and np.abs(e["hand_rgb"][0].astype(int) - e["hand_rgb"][-20].astype(int)).mean() > 1
    assert add_hand(HandArgs(data=data, all=True, quiet=True), log=lambda *_: None)["written"] == 0  # done: skipped

    conv = str(tmp_path / "conv")  # the converter recording the view while it converts gives (nearly) the same frames
    run(Args(src=demos, out=conv, num_episodes=1, hand_camera=True, quiet=True), log=lambda *_: None)
    a = read_bc_episode(bc_episode_paths(conv)[0], load_images=True, hand=True)
    b = read_bc_episode(bc_episode_paths(data)[0], load_images=True, hand=True)
    assert a["hand_rgb"].shape == b["hand_rgb"].shape
    diff = np.abs(a["hand_rgb"].astype(int) - b["hand_rgb"].astype(int))
    # the replay sets the float32 states the converter stored: at most an edge pixel moves
    assert diff.mean() < 0.5 and (diff.max(-1) > 30).mean() < 0.01, (diff.mean(), (diff.max(-1) > 30).mean())

    bad = str(tmp_path / "bad")  # a recorded state moved: the replay no longer reproduces the scene frame
    shutil.copytree(out, bad)
    p = bc_episode_paths(bad)[0]
    with h5py.File(p, "a") as f:
        g = f["traj/env_states/actors"]
        for name in g:
            if name not in ("goal_site",):
                g[name][:, 0] += 0.05
    assert hand_main(HandArgs(data=bad, all=True, quiet=True, check_every=5)) == 1
    with h5py.File(p, "r") as f:
        assert "hand_rgb" not in f["traj"]


@pytest.mark.slow
def test_hand_camera_model_trains_and_runs_in_the_harness(bc_data, tmp_path):
    import shutil

    from policies.bc.add_hand_camera import Args as HandArgs
    from policies.bc.add_hand_camera import run as add_hand
    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate
    from policies.train_bc import Args, load_bc, train

    _, out, _ = bc_data
    data = str(tmp_path / "bc")
    shutil.copytree(out, data)
    add_hand(HandArgs(data=data, quiet=True), log=lambda *_: None)
    train(Args(model="bc_cnn", data=data, out=str(tmp_path / "m"), steps=20, eval_every=10, quiet=True, hand_camera=True))
    model, _ = load_bc(str(tmp_path / "m" / "last.pt"))
    assert model.cfg.uses_hand_camera
    s = evaluate(EvalArgs(policy="bc_cnn", env="HLRelocate-v1", out=str(tmp_path / "ev"), episodes=2, max_control_steps=8, quiet=True,
                          opt=[f"ckpt={tmp_path / 'm' / 'last.pt'}"]))
    assert s["episodes"] == 2 and s["max_steps"] == 8
    with pytest.raises(SystemExit, match="hand-camera"):
        train(Args(model="bc_state", data=data, out=str(tmp_path / "s"), steps=2, quiet=True, hand_camera=True))


def test_fovea_follows_the_other_views_on_the_channel_axis():
    torch.manual_seed(0)
    cfg = BCConfig(model="bc_cnn", hand_camera=True, fovea=True)
    assert cfg.extra_views == ("hand", "fovea") and cfg.views == 3
    m = BCModel(cfg)
    x, p = torch.rand(2, 12, 64, 64), torch.rand(2, len(E.PROPRIO_INDEX))
    mu, _ = m(x, p)
    for lo in (4, 8):  # each view's channels reach the output
        x2 = x.clone()
        x2[:, lo: lo + 4] = torch.rand_like(x2[:, lo: lo + 4])
        assert not torch.allclose(m(x2, p)[0], mu)
    with pytest.raises(ValueError, match="hand.*fovea"):
        m(x[:, :8], p)
    assert BCConfig(model="bc_cnn", fovea=True).extra_views == ("fovea",)
    assert BCConfig.from_dict({k: v for k, v in BCConfig(model="bc_cnn").to_dict().items() if k != "fovea"}).fovea is False
    assert BCConfig(model="bc_state", fovea=True).views == 1
    with pytest.raises(ValueError, match="rgb, depth pair"):
        from policies.bc.data import camera_input

        camera_input(np.zeros((64, 64, 3), np.uint8), np.zeros((64, 64), np.int16), np.zeros((64, 64, 3), np.uint8))


def test_a_bottleneck_model_grown_with_the_fovea_starts_as_the_model_it_came_from(tmp_path):
    from policies.checkpoint_io import save_model
    from policies.train_bc import init_weights

    torch.manual_seed(0)
    src = BCModel(BCConfig(model="bc_cnn", first_frame=True, bottleneck=True))
    src.set_normalization(torch.rand(E.POLICY_STATE_DIM), torch.rand(E.POLICY_STATE_DIM) + 0.5, torch.rand(4), torch.rand(4) + 0.5)
    path = str(tmp_path / "src.pt")
    save_model(path, src)
    grown = BCModel(BCConfig(model="bc_cnn", first_frame=True, bottleneck=True, fovea=True))
    grown.set_normalization(torch.zeros(E.POLICY_STATE_DIM), torch.ones(E.POLICY_STATE_DIM), torch.full((8,), 0.3), torch.full((8,), 2.0))
    info = init_weights(grown, path)
    assert info["grown"] == ["aux.weight", "image_mean", "image_std"] and "fovea_cnn.fc.weight" in info["kept"]
    assert torch.equal(grown.image_mean[:4], src.image_mean) and torch.equal(grown.image_mean[4:], torch.full((4,), 0.3))
    x, first, p = torch.rand(3, 4, 64, 64), torch.rand(3, 4, 64, 64), torch.rand(3, len(E.PROPRIO_INDEX))
    xf = torch.cat([x, torch.rand(3, 4, 64, 64)], dim=1)
    assert torch.allclose(grown(xf, p, first)[0], src(x, p, first)[0], atol=1e-6)
    st = torch.rand(3, E.POLICY_STATE_DIM)
    loss, _ = grown.loss(xf, torch.rand(3, 7) * 2 - 1, p, st, first)
    loss.backward()
    assert grown.aux.weight.grad[:, 128:].abs().sum() > 0  # the new view's read-out weights learn from zero


@pytest.mark.slow
def test_fovea_added_by_replay_sees_the_hand_and_a_fovea_model_trains_and_runs_in_the_harness(bc_data, tmp_path):
    import shutil

    from policies.bc.add_hand_camera import Args as HandArgs
    from policies.bc.add_hand_camera import run as add_view
    from policies.bc.data import BCDataError, BCDataset, bc_episode_paths, read_bc_episode
    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate
    from policies.train_bc import Args, load_bc, train

    _, out, _ = bc_data
    data = str(tmp_path / "bc")
    shutil.copytree(out, data)
    with pytest.raises(BCDataError, match="--view fovea"):
        BCDataset(data, images=True, views=("fovea",))
    res = add_view(HandArgs(data=data, view="fovea", quiet=True), log=lambda *_: None)
    assert res["written"] == 2 and not res["failed"]
    from hl_tasks import geometry as G

    over = 0
    for p in bc_episode_paths(data):
        e = read_bc_episode(p, load_images=True, views=("fovea",))
        assert e["fovea_rgb"].shape == (e["num_steps"] + 1, G.FOVEA_CROP_SIZE, G.FOVEA_CROP_SIZE, 3)
        tcp = e["obs"][:, 18:21]  # world TCP position
        low = (tcp[:, 2] < 0.08) & (np.abs(tcp[:, :2]).max(1) > 0.05)  # near the table, away from the image centre
        for i in np.flatnonzero(low):
            # the window is centred below the TCP: the fingers, or what is between them, cover its centre (the
            # table is 1 m below the camera; a window put elsewhere, or with its axes swapped, shows the table)
            c = G.FOVEA_CROP_SIZE // 2
            assert e["fovea_depth"][i, c - 2: c + 2, c - 2: c + 2].max() < 990, i
            over += 1
    assert over >= 10
    train(Args(model="bc_cnn", data=data, out=str(tmp_path / "m"), steps=20, eval_every=10, quiet=True, fovea=True))
    model, _ = load_bc(str(tmp_path / "m" / "last.pt"))
    assert model.cfg.extra_views == ("fovea",)
    s = evaluate(EvalArgs(policy="bc_cnn", env="HLRelocate-v1", out=str(tmp_path / "ev"), episodes=2, max_control_steps=8, quiet=True,
                          opt=[f"ckpt={tmp_path / 'm' / 'last.pt'}"]))
    assert s["episodes"] == 2 and s["max_steps"] == 8
    with pytest.raises(SystemExit, match="--fovea"):
        train(Args(model="bc_state", data=data, out=str(tmp_path / "s"), steps=2, quiet=True, fovea=True))


def test_perception_offsets_move_the_object_and_the_goal_by_their_length_and_only_for_state_policies():
    from policies.registry import make_policy

    raw = np.arange(E.RAW_STATE_DIM, dtype=np.float32) / 100
    p = make_policy("bc_state", object_offset=0.012, goal_offset=0.008)
    p.reset(None, 1000)
    y = p._perturbed(raw)
    d_obj, d_goal = y[E.OBJ_XY_SLICE] - raw[E.OBJ_XY_SLICE], y[E.GOAL_SLICE] - raw[E.GOAL_SLICE]
    assert np.linalg.norm(d_obj) == pytest.approx(0.012, abs=1e-6) and np.linalg.norm(d_goal) == pytest.approx(0.008, abs=1e-6)
    np.testing.assert_allclose(y[E.TCP_TO_OBJ_SLICE][:2] - raw[E.TCP_TO_OBJ_SLICE][:2], d_obj, atol=1e-7)  # moves with the object
    rest = np.ones(E.RAW_STATE_DIM, bool)
    for s in (E.OBJ_XY_SLICE, E.GOAL_SLICE):
        rest[s] = False
    rest[E.TCP_TO_OBJ_SLICE.start:E.TCP_TO_OBJ_SLICE.start + 2] = False
    np.testing.assert_array_equal(y[rest], raw[rest])
    p.reset(None, 1000)
    np.testing.assert_array_equal(p._perturbed(raw), y)  # fixed by the seed
    p.reset(None, 1001)
    assert not np.allclose(p._perturbed(raw), y)  # another direction in another episode
    with pytest.raises(SystemExit, match="sees images"):
        make_policy("bc_cnn", ckpt="bc_image", object_offset=0.01)


@pytest.mark.parametrize("name", IMAGE_MODELS)
def test_bottleneck_models_decide_from_the_scene_read_out_and_learn(name):
    torch.manual_seed(0)
    cfg = BCConfig(model=name, bottleneck=True, first_frame=True)
    m = BCModel(cfg)
    n = 16
    x = torch.rand(n, *((cfg.window,) if cfg.sequence else ()), 4, 64, 64)
    p, first = torch.rand(n, len(E.PROPRIO_INDEX)), torch.rand(n, 4, 64, 64)
    assert m.head[0].in_features == len(E.AUX_INDEX) + len(E.PROPRIO_INDEX)  # the read-out and the robot state, no feature
    _, _, now = m._forward(x, p, first)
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
