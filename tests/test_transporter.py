"""Transporter networks: equivariance, heightmaps, overfitting a few demos, harness integration."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from hl_tasks import geometry as G
from transporter_baseline.config import PRESETS
from transporter_baseline.data import rotate_pixels, shift
from transporter_baseline.model import Transporter, pick_bin, pick_yaw, place_bin, place_rel_yaw
from transporter_baseline.networks import rotate

CFG = PRESETS["tiny"]
ENV = dict(os.environ, OMP_NUM_THREADS="1")


def _scene(n=48, r=20, c=24):
    x = torch.zeros(1, 4, n, n)
    x[0, :, r - 2 : r + 3, c - 1 : c + 2] = 1.0  # a 5x3 box on an empty (zero) table ...
    x[0, :, r + 2, c + 2 : c + 4] = 0.5  # ... with a foot: no rotational symmetry, so yaw bins cannot tie
    return x


def test_pick_and_place_maps_are_translation_equivariant():
    torch.manual_seed(0)
    m = Transporter(CFG).eval()
    x, xs = _scene(), shift(_scene(), np.array([[3, -4]]))
    n, k = x.shape[-1], 8  # away from the borders by more than the receptive field of the tiny nets
    with torch.no_grad():
        a, b = m.pick_logits(x)[0, 0], m.pick_logits(xs)[0, 0]  # bin 0: no rotation
        torch.testing.assert_close(b[k + 3 : n - k, k : n - k - 4], a[k : n - k - 3, k + 4 : n - k], atol=1e-4, rtol=1e-4)
        q = m.place_logits(x, torch.tensor([[20, 24]]))[0]
        qs = m.place_logits(xs, torch.tensor([[23, 20]]))[0]
    # the key's receptive field plus the query crop reach further than the pick network's
    k2 = k + CFG.crop // 2
    qi, qsi = q[:, k2 : n - k2 - 3, k2 + 4 : n - k2], qs[:, k2 + 3 : n - k2, k2 : n - k2 - 4]
    torch.testing.assert_close(qsi, qi, atol=1e-3, rtol=1e-3)
    i, j = np.unravel_index(int(qi.argmax()), qi.shape), np.unravel_index(int(qsi.argmax()), qsi.shape)
    assert i == j  # the argmax over the interior moves with the scene (same yaw bin, shifted pixel)


def test_pick_map_rotates_with_the_scene():
    """Rotating the scene by 90 degrees rotates the pick maps and shifts the yaw bins by R/2 (yaws over pi):
    exactly for the bins whose rotated input is another bin's input (i < R/2; beyond, the network would
    see the scene turned by another 180 degrees, and an FCN is not equivariant to that)."""
    torch.manual_seed(0)
    m = Transporter(CFG).eval()
    x = _scene()
    with torch.no_grad():
        a = m.pick_logits(x)[0]
        b = m.pick_logits(rotate(x, torch.tensor([math.pi / 2])))[0]
    R = CFG.pick_rotations
    for i in range(R // 2):
        ref = rotate(a[(i + R // 2) % R][None, None], torch.tensor([math.pi / 2]))[0, 0]
        torch.testing.assert_close(b[i][4:-4, 4:-4], ref[4:-4, 4:-4], atol=1e-3, rtol=1e-3)


def test_rotation_and_label_helpers_agree():
    x = torch.zeros(1, 1, 64, 64)
    x[0, 0, 10, 40] = 1
    for phi in (0.3, 1.2, 2.5, 4.0):
        y = rotate(x, torch.tensor([phi]))[0, 0]
        ij = np.unravel_index(int(y.argmax()), y.shape)
        assert np.abs(np.array(ij) - np.floor(rotate_pixels(np.array([10.5, 40.5]), phi, 64))).max() <= 1
    for yaw in (-1.2, 0.0, 0.7):
        assert abs(G.wrap_half_pi(pick_yaw(pick_bin(yaw, 8), 8) - yaw)) <= math.pi / 16 + 1e-9
    assert abs(place_rel_yaw(place_bin(2.0, 36), 36) - 2.0) <= math.pi / 36 + 1e-9


def test_heightmap_puts_a_rendered_object_at_its_pixel():
    from policies.evaluate import make_env

    env = make_env("HLRelocate-v1", "high_level", 1)
    obs, _ = env.reset(seed=2)
    u = env.env.unwrapped
    grid = G.WorkspaceGrid(64)
    hm, cm = grid.heightmap(obs["rgb"], obs["depth"], env.camera())
    xy = G.world_to_base(u.objects[u.target_kind(0)].pose.p[0].cpu().numpy())[:2]
    r, c = np.floor(grid.base_to_pixel(xy)).astype(int)
    assert hm[r, c] > 0.01  # the object's top at its own pixel
    blob = np.argwhere(hm > 0.01) + 0.5
    assert np.linalg.norm(blob.mean(0) - grid.base_to_pixel(xy)) < 2.0
    assert hm[hm > 0.01].size < 0.1 * hm.size
    env.close()


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    out = tmp_path_factory.mktemp("round")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "hl_tasks.collect_demos",
            "--env",
            "HLPlaceRoundBowl-v1",
            "--num-episodes",
            "4",
            "--num-procs",
            "1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    return str(out)


def test_overfits_a_handful_of_demos(demos):
    from transporter_baseline.data import TransporterDataset

    torch.manual_seed(0)
    ds = TransporterDataset(demos, PRESETS["cpu"])
    m = Transporter(PRESETS["cpu"])
    opt = torch.optim.Adam(m.parameters(), lr=2e-3)
    ids = list(range(len(ds)))
    for _ in range(120):
        r = m.loss(ds.batch(ids))
        opt.zero_grad()
        r["loss"].backward()
        opt.step()
    r = m.loss(ds.batch(ids))
    assert float(r["pick_px_err"]) < 1.5 and float(r["place_px_err"]) < 1.5, r


def test_train_cli_and_harness_integration(demos, tmp_path):
    out = tmp_path / "t"
    for goal in ([], ["--goal"]):
        o = str(out) + ("_goal" if goal else "")
        base = [
            sys.executable,
            "-m",
            "transporter_baseline.train",
            "--data",
            demos,
            "--out",
            o,
            "--config",
            "tiny",
            "--steps",
            "6",
            "--eval-every",
            "2",
            "--warmup",
            "1",
            "--threads",
            "1",
            "--quiet",
            *goal,
        ]
        r = subprocess.run(base + ["--stop-at", "4"], capture_output=True, text=True, env=ENV, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        assert len(open(os.path.join(o, "metrics.jsonl")).read().strip().splitlines()) == 2
        r = subprocess.run(base + ["--auto-resume"], capture_output=True, text=True, env=ENV, timeout=600)
        rows = [json.loads(line) for line in open(os.path.join(o, "metrics.jsonl"))]
        assert r.returncode == 0 and [row["step"] for row in rows] == [2, 4, 6] and "val_px_err" in rows[-1]
        pol = "transporter_goal" if goal else "transporter"
        ev = tmp_path / ("ev_" + pol)
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "policies.evaluate",
                "--policy",
                pol,
                "--env",
                "HLPlaceRoundBowl-v1",
                "--episodes",
                "2",
                "--max-steps",
                "1",
                "--out",
                str(ev),
                "--threads",
                "1",
                "--quiet",
                "--opt",
                f"ckpt={o}/last.pt",
            ],
            capture_output=True,
            text=True,
            env=ENV,
            timeout=600,
        )
        assert r.returncode == 0, r.stderr[-2000:]
        s = json.loads((ev / "summary.json").read_text())
        assert s["episodes"] == 2 and s["policy"] == pol and s["pick_success_rate"] is not None


@pytest.mark.parametrize("name", ["transporter", "transporter_goal"])
def test_shipped_checkpoints_load_by_name(name):
    from policies.train.zoo import SHIPPED
    from transporter_baseline.checkpoint import load

    m, data = load(name)
    assert "optimizer" not in data and os.path.getsize(SHIPPED[name].path) < 5e6
    assert m.cfg.goal_conditioned == (name == "transporter_goal") and data["step"] > 0
