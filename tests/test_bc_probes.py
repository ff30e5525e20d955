"""The read-out probes of the relocation setting: the hand-made segmentation on rendered first frames, and the
bias / jitter split of closed-loop errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policies.bc import probes as P


def test_bias_and_jitter_split_a_constant_offset_from_a_wobble():
    const = np.tile([0.03, -0.04], (10, 1))
    r = P.bias_and_jitter(const)
    assert r["bias"] == pytest.approx(0.05) and r["jitter"] == pytest.approx(0.0, abs=1e-12)
    wobble = np.array([[0.01, 0.0], [-0.01, 0.0]] * 5)
    r = P.bias_and_jitter(wobble)
    assert r["bias"] == pytest.approx(0.0, abs=1e-12) and r["jitter"] == pytest.approx(0.01)
    r = P.bias_and_jitter(const + wobble)
    assert r["rms"] == pytest.approx(math.hypot(r["bias"], r["jitter"]))


def test_half_turn_errors_fold_the_parallel_grippers_symmetry():
    assert P.half_turn_error(0.1, 0.1 + math.pi) == pytest.approx(0.0, abs=1e-9)
    assert P.half_turn_error(-1.5, 1.5) == pytest.approx(math.pi - 3.0)
    assert P.half_turn_error(0.0, math.pi / 2) == pytest.approx(math.pi / 2)


def test_the_hand_made_segmentation_finds_goal_object_yaw_and_kind_on_rendered_first_frames():
    from hl_tasks import geometry as G

    frames = P.render_first_frames("HLRelocate-v1", [30000, 30002, 30006], quiet=True)  # a football, two sponges
    cam = G.CameraGeometry.scene_camera()
    seg = [P.segment_scene(frames["rgb"][i], frames["depth"][i], cam) for i in range(3)]
    err = P.scene_errors(
        np.stack([s["goal"] for s in seg]),
        np.stack([s["object"] for s in seg]),
        np.array([s["yaw"] for s in seg]),
        np.array([s["sponge"] for s in seg]),
        frames["state"],
    )
    assert err["goal_cm"]["mean"] < 0.5 and err["object_cm"]["mean"] < 0.5
    assert err["sponge_yaw_deg"]["n"] == 2 and err["sponge_yaw_deg"]["mean"] < 3.0
    assert err["kind_accuracy"] == 1.0 and err["missing"] == 0
    # a constant guess is far worse: the probe's scale
    chance = P.chance_errors(frames["state"][::-1].copy(), frames["state"])
    assert chance["goal_cm"]["mean"] > 3.0


def test_the_closed_loop_probe_refuses_the_test_seeds():
    with pytest.raises(SystemExit, match="test seeds"):
        P.closed_loop_probe(P.ClosedLoopArgs(ckpt="bc_image", episodes=2, seed=1999))


def test_the_closed_loop_probe_scores_the_shipped_image_models_read_out(tmp_path):
    res = P.closed_loop_probe(P.ClosedLoopArgs(ckpt="bc_image", episodes=1, seed=2000, steps=12, out=str(tmp_path), quiet=True))
    assert res["episodes"] == 1 and res["per_episode"][0]["steps"] == 12
    for q in P.QUANTITIES:
        m = res["metres"][q]
        assert 0 <= m["bias"] <= m["rms"] + 1e-9 and m["rms"] == pytest.approx(math.hypot(m["bias"], m["jitter"]), rel=1e-6)
        assert m["rms"] < 0.5  # metres: a read-out of this table's scene, not noise of another scale
    assert (tmp_path / "summary.json").exists()
