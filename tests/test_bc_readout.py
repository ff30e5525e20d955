"""The absolute scene read-out of image BC models: its targets, its loss, and the features computed from it."""

from __future__ import annotations

import math

import pytest
import torch

from hl_tasks.objects import TARGET_KINDS
from policies.bc import env as E
from policies.bc import readout as R
from policies.bc.models import BCConfig, BCModel


def _yaw_quat(yaw: torch.Tensor) -> torch.Tensor:
    """wxyz quaternions of turns about +z (a top-down hand is a turn about x as well: add it)."""
    return torch.stack([torch.cos(yaw / 2), torch.zeros_like(yaw), torch.zeros_like(yaw), torch.sin(yaw / 2)], -1)


def _states(n: int, seed: int = 0) -> torch.Tensor:
    """Raw policy states (n, POLICY_STATE_DIM) with real quaternions: the object turned about z, the hand pointing
    down (a half-turn about x, then a turn about z)."""
    raw, kinds = _raw_states(n, seed)
    return E.policy_state(raw, kinds)


def _raw_states(n: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """The env's raw states (n, RAW_STATE_DIM) behind ``_states`` and the kinds' indices (n,)."""
    g = torch.Generator().manual_seed(seed)
    raw = torch.rand(n, E.RAW_STATE_DIM, generator=g) * 0.4 - 0.2
    obj_yaw = torch.rand(n, generator=g) * 2 * math.pi - math.pi
    hand_yaw = torch.rand(n, generator=g) * 2 * math.pi - math.pi
    raw[:, E.OBJ_QUAT_SLICE] = _yaw_quat(obj_yaw)
    down = torch.tensor([0.0, 1.0, 0.0, 0.0])  # wxyz: a half-turn about x
    qz = _yaw_quat(hand_yaw)
    w1, x1, y1, z1 = qz.unbind(-1)
    w2, x2, y2, z2 = down
    raw[:, E.TCP_QUAT_SLICE] = torch.stack(
        [w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
         w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], -1)  # fmt: skip
    raw[:, E.TCP_TO_OBJ_SLICE] = raw[:, 28:31] - raw[:, 18:21]
    kinds = torch.randint(len(TARGET_KINDS), (n,), generator=g)
    return raw, kinds


def test_features_computed_from_exact_read_outs_are_the_state_models_input():
    st = _states(64)
    mean, std = st.mean(0), st.std(0).clamp_min(1e-3)
    target, _ = R.absolute_targets(st, mean, std)
    got = R.scene_features(target, E.proprio(st), mean, std)
    want = (st[:, E.AUX_INDEX] - mean[E.AUX_INDEX]) / std[E.AUX_INDEX]
    # the folded yaw may sit on the other side of +-pi/2 exactly at the fold; away from it all 16 numbers agree
    away = (st[:, 41].abs() < math.pi / 2 - 1e-3)[:, None]
    torch.testing.assert_close(got * away, want * away, atol=1e-4, rtol=1e-4)
    assert away.float().mean() > 0.9


def test_a_footballs_yaw_carries_no_loss_and_a_sponges_does():
    st = _states(32, seed=1)
    mean, std = st.mean(0), st.std(0).clamp_min(1e-3)
    target, weight = R.absolute_targets(st, mean, std)
    football = st[:, -len(TARGET_KINDS) + TARGET_KINDS.index("football")] > 0.5
    assert football.any() and (~football).any()
    assert torch.all(weight[football][:, R.YAW_COLUMNS] == 0) and torch.all(weight[~football][:, R.YAW_COLUMNS] == 1)
    turned = target.clone()
    turned[:, R.YAW_COLUMNS] = -turned[:, R.YAW_COLUMNS]
    only_balls = torch.where(football[:, None], turned, target)
    assert float(R.absolute_loss(only_balls, st, mean, std)) == 0.0
    assert float(R.absolute_loss(turned, st, mean, std)) > 0.1
    dec = R.decode_absolute(target, mean, std)
    from hl_tasks.tasks.base import quat_yaw

    yaw = quat_yaw(st[:, E.OBJ_QUAT_SLICE])
    torch.testing.assert_close(torch.sin(2 * dec["yaw"]), torch.sin(2 * yaw), atol=1e-5, rtol=0)
    assert torch.all(dec["yaw"].abs() <= math.pi / 2 + 1e-6)
    torch.testing.assert_close(dec["object"], st[:, 28:31], atol=1e-5, rtol=0)


@pytest.mark.parametrize("name", ["bc_cnn", "bc_cnn_lstm"])
def test_an_absolute_bottleneck_decides_from_its_read_out_and_the_robot_state_and_learns(name):
    torch.manual_seed(0)
    cfg = BCConfig(model=name, bottleneck=True, readout="absolute")
    m = BCModel(cfg)
    st = _states(16, seed=2)
    m.set_normalization(st.mean(0), st.std(0))
    n = len(st)
    x = torch.rand(n, *((cfg.window,) if cfg.sequence else ()), 4, 64, 64)
    p = E.proprio(st)
    assert m.aux.out_features == R.ABSOLUTE_DIM
    assert m.head[0].in_features == len(E.AUX_INDEX) + len(E.PROPRIO_INDEX)
    with torch.no_grad():
        assert m.read_scene(x[:, -1] if cfg.sequence else x).shape == (n, R.ABSOLUTE_DIM)
    with torch.no_grad():
        m.aux.weight.zero_()  # a read-out that ignores the image: the action no longer depends on it
    torch.testing.assert_close(m(x, p)[0], m(torch.rand_like(x), p)[0])
    m = BCModel(cfg)
    m.set_normalization(st.mean(0), st.std(0))
    a = torch.tanh(x.reshape(n, -1)[:, :7] * 3 - 1.5)
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    loss0, parts0 = m.loss(x, a, p, st)
    for _ in range(30):
        loss, parts = m.loss(x, a, p, st)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert parts["aux_mse"] < parts0["aux_mse"] and float(loss.detach()) < float(loss0.detach()) - 0.5
    # the action's loss does not reach the encoder: it learns from the read-out's error alone
    m.zero_grad()
    m(x, p)[0].sum().backward()
    assert all(q.grad is None or float(q.grad.abs().sum()) == 0 for q in [*m.cnn.parameters(), *m.aux.parameters()])
    assert float(m.head[0].weight.grad.abs().sum()) > 0


def test_read_out_options_are_checked_and_earlier_checkpoints_keep_the_relative_read_out():
    with pytest.raises(ValueError, match="unknown read-out"):
        BCConfig(model="bc_cnn", readout="hand")
    with pytest.raises(ValueError, match="aux_weight > 0"):
        BCConfig(model="bc_cnn", readout="absolute", aux_weight=0.0)
    with pytest.raises(ValueError, match="proprio"):
        BCConfig(model="bc_cnn", readout="absolute", bottleneck=True, proprio=False)
    cfg = BCConfig(model="bc_cnn", readout="absolute")
    assert BCConfig.from_dict({k: v for k, v in cfg.to_dict().items() if k != "readout"}).readout == "relative"
    assert BCModel(cfg).aux.out_features == R.ABSOLUTE_DIM  # an auxiliary loss only, no bottleneck
    assert BCModel(BCConfig(model="bc_cnn")).aux.out_features == len(E.AUX_INDEX)


def test_a_latched_read_out_keeps_the_goal_and_until_the_first_close_the_object_of_the_first_frame():
    g = torch.Generator().manual_seed(3)
    now, first = torch.randn(4, R.ABSOLUTE_DIM, generator=g), torch.randn(4, R.ABSOLUTE_DIM, generator=g)
    before, after = R.latched(now, first, object_moved=False), R.latched(now, first, object_moved=True)
    torch.testing.assert_close(before[:, :7], first[:, :7])  # goal xy, object xyz, the yaw's double angle
    torch.testing.assert_close(after[:, R.GOAL_COLUMNS], first[:, R.GOAL_COLUMNS])
    torch.testing.assert_close(after[:, R.OBJECT_COLUMNS], now[:, R.OBJECT_COLUMNS])
    torch.testing.assert_close(before[:, R.KIND_COLUMNS], now[:, R.KIND_COLUMNS])
    assert not torch.equal(now, before)  # the input is not changed in place


def test_a_bottleneck_model_decides_from_a_given_read_out_as_from_its_own():
    torch.manual_seed(0)
    st = _states(8, seed=4)
    m = BCModel(BCConfig(model="bc_cnn", bottleneck=True, readout="absolute", first_frame=True, chunk=4))
    m.set_normalization(st.mean(0), st.std(0))
    x, first, p = torch.rand(8, 4, 64, 64), torch.rand(8, 4, 64, 64), E.proprio(st)
    with torch.no_grad():
        own = m.read_scene(x, first)
        torch.testing.assert_close(m.act(x, p, first, own), m.act(x, p, first))
        other = own + 0.5
        assert not torch.allclose(m.act(x, p, first, other), m.act(x, p, first))
    seq = BCModel(BCConfig(model="bc_cnn_lstm", bottleneck=True, readout="absolute"))
    with pytest.raises(ValueError, match="takes a read-out"):
        seq(torch.rand(2, seq.cfg.window, 4, 64, 64), E.proprio(st[:2]), None, torch.zeros(2, R.ABSOLUTE_DIM))


def test_the_latch_option_acts_on_the_first_frames_object_until_the_policy_closes(tmp_path):
    import numpy as np

    from policies.registry import make_policy
    from policies.train.checkpoint_io import save_model

    torch.manual_seed(0)
    st = _states(16, seed=5)
    raw, _ = _raw_states(16, seed=5)
    m = BCModel(BCConfig(model="bc_cnn", bottleneck=True, readout="absolute", first_frame=True))
    m.set_normalization(st.mean(0), st.std(0))
    with torch.no_grad():
        m.mu.bias[-1] = 50.0  # the gripper command: open
    save_model(str(tmp_path / "open.pt"), m)
    with torch.no_grad():
        m.mu.bias[-1] = -50.0  # closed
    save_model(str(tmp_path / "closes.pt"), m)
    rng = np.random.default_rng(0)

    def obs():
        return dict(
            rgb=rng.integers(0, 256, (64, 64, 3), dtype=np.uint8),
            depth=rng.integers(500, 1500, (64, 64)).astype(np.int16),
            state=raw[0].numpy(),
        )

    for name, closes in (("open.pt", False), ("closes.pt", True)):
        pol = make_policy("bc_cnn", ckpt=str(tmp_path / name), latch=True)
        pol.reset(None, 0)
        pol.act(obs(), None)
        first = pol.readout.clone()
        pol.act(obs(), None)  # another frame: the model's own read-out of it differs
        torch.testing.assert_close(pol.readout[:, R.GOAL_COLUMNS], first[:, R.GOAL_COLUMNS])
        same_object = torch.allclose(pol.readout[:, R.OBJECT_COLUMNS], first[:, R.OBJECT_COLUMNS])
        assert same_object != closes  # latched until the first close command, the current read-out after it
    with pytest.raises(SystemExit, match="latch=True needs a single-step image model"):
        save_model(str(tmp_path / "relative.pt"), BCModel(BCConfig(model="bc_cnn", bottleneck=True)))
        make_policy("bc_cnn", ckpt=str(tmp_path / "relative.pt"), latch=True)
