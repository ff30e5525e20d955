"""The predictive model and the CVAE: shapes, batched rollouts, training steps, checkpoints, evaluation."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from policies.predictive import CVAE, PRESETS, SVGPredictor
from policies.predictive.checkpoint import load_model
from policies.predictive.metrics import psnr, ssim
from policies.predictive.model import gripper_states
from policies.train.checkpoint_io import save_model as save_checkpoint

CFG = PRESETS["tiny"]
ENV = dict(os.environ, OMP_NUM_THREADS="1")


def _batch(B=3, T=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(B, T + 1, 3, 64, 64, generator=g), torch.rand(B, 5, generator=g), torch.rand(B, T, 5, generator=g)


def test_shapes_and_dtypes_through_encoder_decoder_and_rollout():
    m = SVGPredictor(CFG)
    frames, s0, a = _batch()
    h, skips = m.encoder(frames[:, 0])
    assert h.shape == (3, CFG.enc_channels[-1], 8, 8) and [s.shape[-1] for s in skips] == [32, 16, 8]
    x = m.decoder(h, skips, frames[:, 0])
    assert x.shape == (3, 3, 64, 64) and x.dtype == torch.float32 and 0 <= x.min() and x.max() <= 1
    # the compositing decoder starts close to copying its background
    assert (x - frames[:, 0]).abs().mean() < 0.1
    out = m(frames, s0, a)
    assert out["preds"].shape == (3, 6, 3, 64, 64) and out["loss"].ndim == 0
    r = m.rollout(frames[:, 0], s0, a)
    assert r.shape == (3, 7, 3, 64, 64)
    torch.testing.assert_close(r[:, 0], frames[:, 0])
    c = CVAE(CFG)
    assert c.predict_last(frames[:, 0], torch.rand(3, 6)).shape == (3, 3, 64, 64)


def test_gripper_states_accumulate_the_actions():
    s0 = torch.tensor([[0.3, 0.0, 0.3, 0.0, 0.0]])
    a = torch.tensor([[[0.1, 0, 0, 0, 0], [0, 0.1, 0, 0, 1], [0, 0, -0.1, 0, 1]]])
    s = gripper_states(s0, a)
    torch.testing.assert_close(s[0, 2], torch.tensor([0.4, 0.1, 0.3, 0.0, 1.0]))


@pytest.mark.parametrize("transport", [False, True])
def test_batched_rollout_equals_one_by_one_under_fixed_noise(transport):
    from dataclasses import replace

    torch.manual_seed(0)
    m = SVGPredictor(replace(CFG, transport=transport)).eval()
    frames, s0, a = _batch(B=4)
    a[..., 4] = (a[..., 4] > 0.5).float()
    noise = m.sample_noise(4, a.shape[1], torch.Generator().manual_seed(3))
    batched = m.rollout(frames[:, 0], s0, a, noise=noise)
    for i in range(4):
        one = m.rollout(frames[i : i + 1, 0], s0[i : i + 1], a[i : i + 1], noise=noise[i : i + 1])
        torch.testing.assert_close(one[0], batched[i], atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("transport,mask", [(False, False), (True, True), (True, False)])
def test_the_teacher_forced_pass_over_whole_sequences_equals_stepping_through_them(transport, mask):
    """The default training pass (recurrent networks layer by layer, decoder once over all frames) gives the
    loss, predictions and gradients of the step-by-step pass, under the same seed."""
    from dataclasses import replace

    torch.manual_seed(0)
    m = SVGPredictor(replace(CFG, transport=transport, transport_mask=mask, last_weight=3.0))
    frames, s0, a = _batch(B=3, T=5)
    a = a * 0.05
    a[..., 4] = (torch.arange(5) > 1).float()
    outs = []
    for stepwise in (True, False):
        m.zero_grad()
        torch.manual_seed(1)
        out = m(frames, s0, a, stepwise=stepwise)
        out["loss"].backward()
        outs.append((out, [p.grad.clone() for p in m.parameters()]))
    (o1, g1), (o2, g2) = outs
    torch.testing.assert_close(o2["loss"], o1["loss"], rtol=1e-5, atol=1e-3)
    torch.testing.assert_close(o2["preds"], o1["preds"], rtol=0, atol=1e-5)
    assert torch.isfinite(o1["loss"]) and o1["kl"] > 0
    v1, v2 = torch.cat([g.flatten() for g in g1]), torch.cat([g.flatten() for g in g2])
    torch.testing.assert_close(v2, v1, rtol=0, atol=1e-4 * float(v1.abs().max()))  # float sums in another order


def test_the_decoders_shared_context_equals_decoding_each_frame_with_its_own_skips():
    from policies.predictive.networks import CompositingDecoder

    torch.manual_seed(0)
    m = SVGPredictor(CFG)
    for transport in (False, True):
        dec = CompositingDecoder(CFG.enc_channels, CFG.enc_channels[-1], transport=transport)
        f0 = torch.rand(2, 3, 64, 64)
        _, skips = m.encoder(f0)
        g = torch.randn(6, CFG.enc_channels[-1], 8, 8)  # three frames decoded from each of the two context frames
        rep = lambda x: x.repeat_interleave(3, 0)  # noqa: E731
        extra = (torch.rand(6, 3, 64, 64), torch.rand(6, 1, 64, 64)) if transport else ()
        want = dec(g, [rep(s) for s in skips], rep(f0), *extra)
        got = dec(g, None, rep(f0), *extra, context=dec.context(skips))
        torch.testing.assert_close(got, want, rtol=0, atol=1e-5)
        assert not torch.allclose(got[0], got[3], atol=1e-3)  # the two context frames differ


def test_z_at_the_prior_mean_is_deterministic_and_a_draw_is_not():
    from policies.predictive.batches import predict

    torch.manual_seed(0)
    frames, s0, a = _batch(B=2, T=4)
    b = dict(frames=frames, s0=s0, a_low=a, a_high=torch.rand(2, 6))
    for m in (SVGPredictor(CFG).eval(), CVAE(CFG).eval()):
        with torch.no_grad():
            m.decoder.out.bias.zero_()  # a visible drawn source, so z shows in the image
        g = torch.Generator().manual_seed(0)
        torch.testing.assert_close(predict(m, b, g, z_mean=True), predict(m, b, g, z_mean=True))
        assert not torch.allclose(predict(m, b, g), predict(m, b, g))


def test_metrics():
    x = torch.rand(2, 3, 64, 64)
    assert torch.all(psnr(x, x) > 90) and torch.allclose(ssim(x, x), torch.ones(2), atol=1e-4)
    y = (x + 0.1).clamp(0, 1)
    assert torch.all(psnr(x, y) < 30) and torch.all(ssim(x, y) < 1)


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    from demos.writer import write_episode
    from hl_tasks.collection import CollectConfig, EpisodeCollector

    out = tmp_path_factory.mktemp("pp")
    col = EpisodeCollector(CollectConfig("HLPickPlaceRandom-v1", "random", T=8))
    for i in range(3):
        write_episode(str(out), col.collect(i, 500 + i))
    col.close()
    return str(out)


@pytest.mark.parametrize("kind,transport", [("svg", False), ("cvae", False), ("svg", True), ("cvae", True)])
def test_a_few_dozen_training_steps_lower_the_loss(tiny_dataset, kind, transport):
    from dataclasses import replace

    from demos.torch_dataset import KeyframeDataset
    from policies.predictive.batches import batch_of

    torch.manual_seed(0)
    ds = KeyframeDataset(tiny_dataset)
    b = batch_of(ds, list(range(len(ds))))
    cfg = replace(CFG, transport=transport)
    m = SVGPredictor(cfg) if kind == "svg" else CVAE(cfg)
    opt = torch.optim.Adam(m.parameters(), lr=2e-3)

    def loss():
        if kind == "svg":
            return m(b["frames"], b["s0"], b["a_low"])
        return m(b["frames"], a_high=torch.nan_to_num(b["a_high"]))

    first = None
    for _ in range(40):
        out = loss()
        first = out["mse"].item() if first is None else first
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
    assert loss()["mse"].item() < 0.75 * first


def test_checkpoint_round_trip_resume_and_eval(tiny_dataset, tmp_path):
    m = SVGPredictor(CFG)
    p = tmp_path / "m.pt"
    save_checkpoint(str(p), m, step=7)
    m2, data = load_model(str(p))
    assert data["step"] == 7 and data["config"] == CFG.to_dict()
    for (_, v), (_, w) in zip(m.state_dict().items(), m2.state_dict().items()):
        torch.testing.assert_close(v, w)
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_model(str(tmp_path / "missing.pt"))
    out = tmp_path / "train"
    base = [
        sys.executable,
        "-m",
        "policies.predictive.train",
        "--data",
        tiny_dataset,
        "--out",
        str(out),
        "--config",
        "tiny",
        "--eval-every",
        "2",
        "--quiet",
        "--threads",
        "1",
        "--steps",
        "4",
        "--warmup",
        "1",
    ]
    r = subprocess.run(base + ["--stop-at", "2"], capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    r = subprocess.run(base, capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode != 0 and "--auto-resume" in r.stderr  # an existing run is never overwritten
    r = subprocess.run(base + ["--auto-resume"], capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [row["step"] for row in rows] == [2, 4] and "val_psnr_last" in rows[-1]
    assert (out / "curves.png").exists() and (out / "best.pt").exists()
    card = torch.load(out / "best.pt", weights_only=True)["extra"]["card"]
    assert card["family"] == "predictive" and card["training_data"][0]["env_id"] == "HLPickPlaceRandom-v1"
    res = tmp_path / "eval.json"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "policies.eval_prediction",
            "--ckpt",
            str(out / "last.pt"),
            "--data",
            tiny_dataset,
            "--out",
            str(res),
            "--split",
            "all",
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(res.read_text())
    for key in ("psnr_last", "ssim_last", "psnr_seq", "ssim_seq", "per_stage"):
        assert d[key] is not None, key
    assert d["examples"] == 3 and set(d["per_stage"]) == {"approach", "grasp", "move", "release"}
    assert np.isfinite(d["psnr_last"]["mean"])
    assert (tmp_path / "eval_strips.png").exists()
    # the trivial "nothing moves" baseline goes through the same evaluation
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "policies.eval_prediction",
            "--ckpt",
            "copy",
            "--data",
            tiny_dataset,
            "--out",
            str(tmp_path / "copy.json"),
            "--split",
            "all",
            "--strips",
            "0",
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    c = json.loads((tmp_path / "copy.json").read_text())
    assert c["kind"] == "copy" and c["psnr_seq"]["n"] == 3


@pytest.mark.parametrize("name", ["predictive", "cvae", "babbling"])
def test_shipped_checkpoints_load_by_name_and_stay_small(name):
    from policies.train.zoo import SHIPPED

    m, data = load_model(name)
    assert "optimizer" not in data and os.path.getsize(SHIPPED[name].path) < 5e6
    assert m.kind == ("cvae" if name == "cvae" else "svg") and data["step"] > 0
    with torch.no_grad():
        x = torch.rand(2, 3, 64, 64)
        out = m.predict_last(x, torch.zeros(2, 6)) if m.kind == "cvae" else m.rollout(x, torch.rand(2, 5), torch.zeros(2, 4, 5))
    assert torch.isfinite(out).all()


def test_export_strips_the_optimizer(tmp_path):
    from policies.export_checkpoint import export

    m = SVGPredictor(CFG)
    src, dst = tmp_path / "a.pt", tmp_path / "b.pt"
    save_checkpoint(str(src), m, torch.optim.Adam(m.parameters()), step=3)
    export(str(src), str(dst))
    assert os.path.getsize(dst) < os.path.getsize(src)
    m2, data = load_model(str(dst))
    assert "optimizer" not in data and data["step"] == 3


def test_last_weight_adds_the_last_frames_error_and_keeps_the_architecture(tiny_dataset, tmp_path):
    from dataclasses import replace

    from demos.torch_dataset import KeyframeDataset
    from policies.predictive.batches import batch_of

    ds = KeyframeDataset(tiny_dataset)
    b = batch_of(ds, list(range(len(ds))))
    m = SVGPredictor(CFG)
    m.train()
    torch.manual_seed(0)
    plain = m(b["frames"], b["s0"], b["a_low"])
    m.cfg = replace(CFG, last_weight=5.0)
    torch.manual_seed(0)  # the same posterior draws: only the loss weighting differs
    weighted = m(b["frames"], b["s0"], b["a_low"])
    last = ((plain["preds"][:, -1] - b["frames"][:, -1]) ** 2).flatten(1).sum(1).mean()
    torch.testing.assert_close(weighted["loss"], plain["loss"] + 4.0 * last)
    torch.testing.assert_close(weighted["mse"], plain["mse"])  # the logged error stays the plain average
    assert replace(CFG, last_weight=5.0, lr=1e-3).architecture() == CFG.architecture()
    # fine-tuning with another weight starts from a checkpoint of the same architecture; resuming keeps its own
    init = tmp_path / "init.pt"
    save_checkpoint(str(init), SVGPredictor(PRESETS["tiny"]), step=0)
    base = [
        sys.executable,
        "-m",
        "policies.predictive.train",
        "--data",
        tiny_dataset,
        "--config",
        "tiny",
        "--no-transport",
        "--no-transport-mask",
        "--eval-every",
        "2",
        "--quiet",
        "--threads",
        "1",
        "--steps",
        "2",
    ]
    r = subprocess.run(
        base + ["--out", str(tmp_path / "ft"), "--init", str(init), "--last-weight", "5"],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert load_model(str(tmp_path / "ft" / "last.pt"))[0].cfg.last_weight == 5.0
    r = subprocess.run(
        base + ["--out", str(tmp_path / "ft"), "--auto-resume", "--last-weight", "2"],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
    )
    assert r.returncode != 0 and "another config" in r.stderr


@pytest.mark.parametrize("self_feed", [False, True])
def test_self_feed_trains_on_the_models_own_previous_prediction(self_feed):
    from dataclasses import replace

    torch.manual_seed(0)
    cfg = replace(CFG, self_feed=self_feed)
    m = SVGPredictor(cfg)
    frames, s0, a = _batch(B=2, T=4)
    seen = []
    m.predictor.register_forward_pre_hook(lambda mod, inp: seen.append(inp[0][:, : cfg.enc_channels[-1]].detach()))
    out = m(frames, s0, a, stepwise=True)  # step by step (self-fed passes always are), so the hook sees each step
    assert len(seen) == 4 and torch.isfinite(out["loss"])
    with torch.no_grad():
        own = m.encoder(out["preds"][:, 0])[0]  # the encoding of the step-1 prediction
        true = m.encoder(frames[:, 1])[0]
        assert torch.allclose(seen[0], m.encoder(frames[:, 0])[0], atol=1e-5)  # step 1 starts from I_0 either way
    want, other = (own, true) if self_feed else (true, own)
    assert torch.allclose(seen[1], want, atol=1e-5) and not torch.allclose(seen[1], other, atol=1e-3)
    out["loss"].backward()  # the self-fed graph reaches back through the predictions
    assert all(p.grad is not None for p in m.predictor.parameters())
    assert replace(CFG, self_feed=True).architecture() == CFG.architecture()  # a training setting: --init works


def _blob_image(uv, size=64):
    img = torch.zeros(1, 3, size, size)
    u, v = int(uv[0]), int(uv[1])
    img[0, 0, v - 1 : v + 2, u - 1 : u + 2] = 1.0
    return img


def _pixel(cam, xy_base):
    from hl_tasks import geometry as G

    return cam.world_to_pixel(np.array([*(np.asarray(xy_base) + G.ROBOT_BASE_XYZ[:2]), G.TABLE_Z]))[0]


def test_transport_moves_the_grasped_pixels_rigidly_with_the_gripper():
    from hl_tasks import geometry as G
    from policies.predictive.transport import Transport

    cam = G.CameraGeometry.scene_camera(64)
    tr = Transport(64)
    src = torch.tensor([[0.45, 0.05, 0.0]])
    dst = torch.tensor([[0.55, -0.08, np.pi / 2]])  # moved and turned a quarter turn about the gripper
    img = _blob_image(_pixel(cam, [0.45 + 0.06, 0.05]))  # a mark 6 cm along +x from the grasp point
    warped, window = tr(img, src, dst, torch.tensor([True]))
    ys, xs = torch.nonzero(warped[0, 0] > 0.5, as_tuple=True)
    got = np.array([xs.float().mean() + 0.5, ys.float().mean() + 0.5])
    want = _pixel(cam, [0.55, -0.08 + 0.06])  # +x turned by +90 deg about z is +y
    assert np.abs(got - want).max() < 1.0, (got, want)
    peak = np.unravel_index(int(window[0, 0].argmax()), (64, 64))
    assert np.abs(np.array(peak[::-1]) + 0.5 - _pixel(cam, [0.55, -0.08])).max() <= 1.0
    same, none = tr(img, src, src, torch.tensor([False]))
    torch.testing.assert_close(same, img, atol=1e-5, rtol=0)  # no motion: the image itself
    assert none.abs().max() == 0  # and no window before a grasp


def test_the_masked_transport_window_moves_the_object_and_not_the_table_around_it():
    from hl_tasks import geometry as G
    from policies.predictive.transport import Transport

    cam = G.CameraGeometry.scene_camera(64)
    img = torch.full((1, 3, 64, 64), 0.65)  # table grey
    u, v = (int(c) for c in _pixel(cam, [0.45, 0.05]))
    img[0, :, v - 2 : v + 3, u - 2 : u + 3] = torch.tensor([0.95, 0.95, 0.95])[:, None, None]  # a 5x5 white object
    src, dst = torch.tensor([[0.45, 0.05, 0.0]]), torch.tensor([[0.55, -0.08, 0.0]])
    warped, plain = Transport(64)(img, src, dst, torch.tensor([True]))
    warped_m, masked = Transport(64, mask_objects=True)(img, src, dst, torch.tensor([True]))
    torch.testing.assert_close(warped_m, warped)  # the same image moved; only the window differs
    obj = warped[0].mean(0) > 0.8
    assert obj.sum() == 25
    near = torch.nn.functional.max_pool2d(obj[None, None].float(), 5, 1, 2)[0, 0].bool()  # its blurred edge + a margin
    ring = (plain[0, 0] > 0.3) & ~near
    assert ring.sum() > 20  # the plain Gaussian covers table pixels around the object ...
    assert masked[0, 0][ring].max() == 0  # ... the masked one none of them
    torch.testing.assert_close(masked[0, 0][obj], plain[0, 0][obj])  # and keeps the object's pixels


def test_grasp_poses_follow_the_gripper_while_closed_and_stay_where_it_opened():
    from policies.predictive.transport import grasp_poses

    s0 = torch.tensor([[0.3, 0.0, 0.3, 0.0, 0.0]])
    a = torch.zeros(1, 5, 5)
    a[0, 0, 0] = 0.1  # move (open)
    a[0, 1, 4] = 1.0  # close there
    a[0, 2, :2] = torch.tensor([0.05, 0.02])
    a[0, 2, 3] = 0.4
    a[0, 2, 4] = 1.0  # carry and turn
    a[0, 4, 1] = 0.1  # (open at step 3) then move away
    src, dst, held = grasp_poses(s0, a)
    assert held[0].tolist() == [False, True, True, True, True]
    torch.testing.assert_close(src[0, 1:], torch.tensor([[0.4, 0.0, 0.0]]).expand(4, -1))
    torch.testing.assert_close(dst[0, 2], torch.tensor([0.45, 0.02, 0.4]))
    torch.testing.assert_close(dst[0, 4], torch.tensor([0.45, 0.02, 0.4]))  # released: the object stays
    torch.testing.assert_close(src[0, 0], dst[0, 0])


def test_a_model_grown_with_transport_starts_as_the_model_it_came_from(tiny_dataset, tmp_path):
    from dataclasses import replace

    from policies.predictive.networks import CompositingDecoder

    torch.manual_seed(0)
    old = SVGPredictor(CFG).eval()
    new = SVGPredictor(replace(CFG, transport=True)).eval()
    new.load_state_dict(CompositingDecoder.grow_state_dict(old.state_dict(), new.state_dict()))
    frames, _, a = _batch(B=2)
    s0 = torch.tensor([[0.5, 0.0, 0.1, 0.0, 0.0], [0.45, 0.05, 0.1, 0.3, 0.0]])  # over the workspace
    a[..., :4] = (a[..., :4] - 0.5) * 0.05
    a[..., 4] = (torch.arange(a.shape[1]) >= 2).float()  # a grasp at step 2: the transport is active
    noise = old.sample_noise(2, a.shape[1], torch.Generator().manual_seed(1))
    with torch.no_grad():
        new.decoder.out.bias.view(5, 4)[4] = -50.0  # the transported source switched off
        torch.testing.assert_close(new.rollout(frames[:, 0], s0, a, noise=noise), old.rollout(frames[:, 0], s0, a, noise=noise))
        new.decoder.out.bias.view(5, 4)[4] = 5.0  # and on: the prediction changes
        assert not torch.allclose(
            new.rollout(frames[:, 0], s0, a, noise=noise), old.rollout(frames[:, 0], s0, a, noise=noise), atol=1e-3
        )
    with pytest.raises(ValueError, match="transported image"):
        new.decoder(*new.encoder(frames[:, 0]), frames[:, 0])
    # the CLI grows a checkpoint without transport when --transport True starts from it
    init = tmp_path / "init.pt"
    save_checkpoint(str(init), old, step=0)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "policies.predictive.train",
            "--data",
            tiny_dataset,
            "--config",
            "tiny",
            "--eval-every",
            "2",
            "--quiet",
            "--threads",
            "1",
            "--steps",
            "2",
            "--out",
            str(tmp_path / "grown"),
            "--init",
            str(init),
            "--transport",
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    grown, _ = load_model(str(tmp_path / "grown" / "last.pt"))
    assert grown.cfg.transport and grown.decoder.out.out_channels == 20


@pytest.mark.parametrize("flip", ["lr", "ud"])
def test_mirror_augmentation_flips_the_image_and_the_actions_together(flip):
    from hl_tasks import geometry as G
    from policies.predictive.augment import flip_batch, mirror_in_base
    from policies.predictive.cvae import CVAE
    from policies.predictive.transport import Transport, grasp_poses

    cam = G.CameraGeometry.scene_camera(64)
    M, p = mirror_in_base(flip, 64)
    q = np.array([0.42, 0.07])
    # a table point's pixel, flipped, is the pixel of its mirror image
    uv = _pixel(cam, q)
    want = _pixel(cam, p + M @ (q - p))
    flipped = np.array([64 - uv[0], uv[1]]) if flip == "lr" else np.array([uv[0], 64 - uv[1]])
    assert np.abs(flipped - want).max() < 1e-6
    # the transport of the mirrored example is the mirror image of the transport (equivariance)
    frames, _, a = _batch(B=2, T=6)
    s0 = torch.tensor([[0.45, 0.02, 0.1, 0.2, 0.0], [0.5, -0.05, 0.1, -0.4, 0.0]])
    a[..., :4] = (a[..., :4] - 0.5) * 0.06
    a[..., 4] = (torch.arange(6) >= 2).float()
    a_high = torch.tensor([[0.45, 0.02, 0.3, 0.55, -0.1, 1.2], [0.5, -0.05, -0.6, 0.4, 0.1, 0.1]])
    states = torch.stack([s0, s0 + 0.01], 1)  # the keyframes' states, where a batch holds them, mirror with s0
    b = dict(frames=frames, s0=s0, states=states, a_low=a, a_high=a_high)
    fb = flip_batch(b, flip, torch.tensor([True, False]))
    torch.testing.assert_close(fb["states"][:, 0], fb["s0"])
    torch.testing.assert_close(fb["states"][1], states[1])
    torch.testing.assert_close(fb["frames"][1], frames[1])  # unmasked examples are untouched
    torch.testing.assert_close(fb["a_high"][1], a_high[1])
    dim = -1 if flip == "lr" else -2
    tr = Transport(64)
    src, dst, held = grasp_poses(s0, a)
    fsrc, fdst, fheld = grasp_poses(fb["s0"], fb["a_low"])
    for t in (1, 5):
        w, win = tr(frames[:1, 0], src[:1, t], dst[:1, t], held[:1, t])
        fw, fwin = tr(fb["frames"][:1, 0], fsrc[:1, t], fdst[:1, t], fheld[:1, t])
        inner = (slice(None), slice(None), slice(4, 60), slice(4, 60))  # away from the border padding
        torch.testing.assert_close(fw[inner], torch.flip(w, dims=[dim])[inner], atol=2e-3, rtol=0)
        torch.testing.assert_close(fwin, torch.flip(win, dims=[dim]), atol=1e-4, rtol=0)
    cv = CVAE(replace_cfg(transport=True))
    w, _ = cv._moved(frames[:1, 0], a_high[:1])
    fw, _ = cv._moved(fb["frames"][:1, 0], fb["a_high"][:1])
    torch.testing.assert_close(fw[inner], torch.flip(w, dims=[dim])[inner], atol=2e-3, rtol=0)


def replace_cfg(**kw):
    from dataclasses import replace

    return replace(CFG, **kw)


def test_the_predictor_refuses_the_up_down_flip(tiny_dataset, tmp_path):
    from policies.predictive.train import Args, train

    with pytest.raises(SystemExit, match="lr\\+ud is for the CVAE"):
        train(Args(data=[tiny_dataset], out=str(tmp_path / "x"), config="tiny", steps=1, flips="lr+ud", quiet=True))


def test_the_tail_of_a_batch_starts_from_the_frame_and_state_before_it():
    from policies.predictive.batches import tail_of

    T = 33
    b = dict(
        frames=torch.arange(2 * (T + 1), dtype=torch.float32).reshape(2, T + 1, 1, 1, 1).expand(-1, -1, 3, 4, 4),
        states=torch.arange(2 * (T + 1) * 5, dtype=torch.float32).reshape(2, T + 1, 5),
        a_low=torch.arange(2 * T * 5, dtype=torch.float32).reshape(2, T, 5),
        a_high=torch.zeros(2, 6),
        frame_stage=torch.full((2, T + 1), -1),
    )
    b["s0"] = b["states"][:, 0]
    t = tail_of(b, 18)
    assert t["frames"].shape[1] == 19 and t["a_low"].shape[1] == 18 and t["frame_stage"].shape[1] == 19
    assert torch.equal(t["frames"][:, 0], b["frames"][:, 15]) and torch.equal(t["frames"][:, -1], b["frames"][:, -1])
    assert torch.equal(t["s0"], b["states"][:, 15]) and torch.equal(t["a_low"], b["a_low"][:, 15:])
    for bad in (0, T):
        with pytest.raises(ValueError, match=f"tail {bad}"):
            tail_of(b, bad)


def test_the_dataset_holds_each_keyframes_state(tiny_dataset):
    from demos.torch_dataset import KeyframeDataset

    it = KeyframeDataset(tiny_dataset)[0]
    assert it["states"].shape == (it["frames"].shape[0], 5) and torch.equal(it["states"][0], it["s0"])
