"""GQ-CNN baseline: crop alignment, grasp geometry, labelled grasps in the simulator, training, harness."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import torch

from hl_tasks import geometry as G
from policies.gqcnn.grasps import AntipodalConfig, aligned_crop, base_to_grasp, grasp_to_base, sample_antipodal, table_depth


def _bar_image(angle: float, size: int = 128, centre=(70.3, 52.8), half_len: float = 30.0, half_width: float = 3.0):
    """A table at 1 m with a raised bar (depth 0.95 m) through ``centre`` along image angle ``angle``."""
    jj, ii = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5, indexing="ij")
    d = np.stack([ii - centre[0], jj - centre[1]], -1)
    along = d @ np.array([np.cos(angle), np.sin(angle)])
    across = d @ np.array([-np.sin(angle), np.cos(angle)])
    img = np.full((size, size), 1.0, np.float32)
    img[(np.abs(along) <= half_len) & (np.abs(across) <= half_width)] = 0.95
    return img


@pytest.mark.parametrize("angle", [0.0, 0.5236, -1.1, 1.45])
def test_aligned_crop_makes_the_bar_horizontal_and_centred(angle):
    img = _bar_image(angle)
    crop = aligned_crop(img, (70.3, 52.8), angle, size=32)
    assert crop.shape == (32, 32)
    raised = crop < 0.975
    rows = np.nonzero(raised.any(1))[0]
    cols = np.nonzero(raised.any(0))[0]
    # the bar spans the whole crop horizontally and only ~6 px around the middle rows
    assert raised[15:17].all(), "the centre rows should lie on the bar"
    assert rows.min() >= 11 and rows.max() <= 20, (rows.min(), rows.max())
    assert cols.min() == 0 and cols.max() == 31
    # a crop along the perpendicular sees the bar as vertical instead
    perp = aligned_crop(img, (70.3, 52.8), angle + np.pi / 2, size=32) < 0.975
    assert perp[:, 15:17].all() and not perp[:, :8].any()


def test_grasp_and_base_frame_round_trip():
    cam = G.CameraGeometry.scene_camera(G.GRASP_IMAGE_SIZE)
    for tcp, yaw in (([0.45, 0.1, 0.02], 0.3), ([0.6, -0.15, 0.05], -1.2), ([0.5, 0.0, 0.01], 1.5)):
        g = base_to_grasp(np.array(tcp), yaw, cam)
        tcp2, yaw2 = grasp_to_base(g, cam)
        assert np.allclose(tcp2, tcp, atol=1e-6)
        assert abs(G.wrap_half_pi(yaw2 - yaw)) < 1e-6
    assert table_depth(cam) == pytest.approx(1.0)


def test_antipodal_sampler_grasps_a_box_across_its_narrow_side():
    cam = G.CameraGeometry.scene_camera(G.GRASP_IMAGE_SIZE)
    angle = 0.4  # the box's long side along this image angle; its narrow side (6 cm = ~15 px) across it
    img = _bar_image(angle, centre=(64.0, 64.0), half_len=13.0, half_width=7.7)
    g = sample_antipodal(img, cam, 50, np.random.default_rng(0), AntipodalConfig(perturb_prob=0.0))
    assert len(g) > 10
    across = G.wrap_half_pi(g[:, 2] - (angle + np.pi / 2))
    # within the friction cone (atan 0.5 = 0.46 rad) of the long sides; a few pairs at the corners
    assert np.mean(np.abs(across) < 0.47) > 0.75, "grasp axes should cross the narrow side"
    assert not np.any(np.abs(G.wrap_half_pi(g[:, 2] - angle)) < 0.3), "the long side (10 cm) is wider than the gripper"
    assert np.all(np.linalg.norm(g[:, :2] - 64.0, axis=1) < 14)
    assert np.all((g[:, 3] > 0.95) & (g[:, 3] <= table_depth(cam) - 0.008 + 1e-9))


def test_target_mask_marks_what_the_goal_moves_away_and_nothing_that_stays():
    from policies.gqcnn.target_mask import in_mask, target_mask

    scene, grasp = G.CameraGeometry.scene_camera(64), G.CameraGeometry.scene_camera(G.GRASP_IMAGE_SIZE)
    now = np.full((64, 64), 1.0, np.float32)
    now[30:40, 5:15] = 0.93  # a bowl that stays where it is
    goal = now.copy()
    now[10:14, 40:44] = 0.96  # the object now ...
    goal[50:54, 20:24] = 0.96  # ... and where the goal has it
    m = target_mask(now, goal, scene, grasp, dilate=0)
    assert m.shape == (128, 128) and m[20:28, 80:88].all() and m.sum() == 64
    assert not m[100:108, 40:48].any() and not m[60:80, 10:30].any()
    assert in_mask(m, np.array([[84.0, 24.0, 0.0, 0.97], [44.0, 104.0, 0.0, 0.97]])).tolist() == [True, False]
    assert target_mask(now, goal, scene, grasp, dilate=2).sum() > 64
    with pytest.raises(ValueError, match="differ in shape"):
        target_mask(now, goal[:32], scene, grasp)


def test_a_masked_grasp_planner_grasps_the_masked_object_only():
    """Two identical bars; the mask covers one: every masked plan grasps it, the unmasked ones either."""
    from policies.gqcnn.network import GQCNN, PRESETS
    from policies.gqcnn.target_mask import in_mask
    from policies.planning.cem import CEMConfig
    from policies.planning.grasp_planner import GraspPlanner, GraspPlannerConfig

    cam = G.CameraGeometry.scene_camera(G.GRASP_IMAGE_SIZE)
    img = np.minimum(
        _bar_image(0.3, centre=(40.0, 40.0), half_len=12, half_width=6),
        _bar_image(0.3, centre=(90.0, 90.0), half_len=12, half_width=6),
    )
    mask = np.zeros((128, 128), bool)
    mask[70:110, 70:110] = True
    torch.manual_seed(0)
    planner = GraspPlanner(GQCNN(PRESETS["tiny"]).eval(), GraspPlannerConfig(cem=CEMConfig(samples=30, elites=5, max_iters=2)))
    for seed in range(3):
        plan = planner.plan(img, cam, np.random.default_rng(seed), mask=mask)
        assert in_mask(mask, plan.grasp.to_array()[None])[0], plan.grasp
    unmasked = [planner.plan(img, cam, np.random.default_rng(s)).grasp.to_array()[None] for s in range(6)]
    assert not all(in_mask(mask, g)[0] for g in unmasked), "the unmasked planner should grasp either bar"


@pytest.fixture(scope="module")
def grasp_data(tmp_path_factory):
    from policies.gqcnn.generate import Args, generate
    from policies.gqcnn.scenes import load_dataset

    out = str(tmp_path_factory.mktemp("grasps"))
    args = Args(num_grasps=20, out=out, grasps_per_scene=10, envs=("HLPickPlaceRandom-v1",), seed=1, quiet=True)
    man = generate(args, log=lambda *_: None)
    return out, args, man, load_dataset(out)


@pytest.mark.slow
def test_generated_grasps_have_both_labels_and_replay_deterministically(grasp_data):
    from policies.gqcnn.generate import Args, SceneGenerator

    out, args, man, data = grasp_data
    assert man["grasps"] >= 20 and len(data["labels"]) == man["grasps"]
    assert 0 < data["labels"].sum() < len(data["labels"]), "20 grasps should hold successes and failures"
    assert data["crops"].shape[1:] == (G.GRASP_CROP_SIZE, G.GRASP_CROP_SIZE)
    assert set(data["held"][data["labels"] == 1]) - {""}, "a success names the object it lifted"
    gen = SceneGenerator(Args(**{**args.__dict__}))
    try:
        again = [gen.scene(s) for s in sorted(set(data["scene"].tolist()))]
    finally:
        gen.close()
    assert np.array_equal(np.concatenate([a.labels for a in again]), data["labels"])
    assert np.allclose(np.concatenate([a.grasps for a in again]), data["grasps"], atol=1e-5)


@pytest.mark.slow
def test_generation_resumes_and_reports_corrupt_scene_files(grasp_data, tmp_path):
    import shutil

    from policies.gqcnn.generate import Args, generate
    from policies.gqcnn.scenes import scene_files

    src, args, _, _ = grasp_data
    out = str(tmp_path / "copy")
    shutil.copytree(src, out)
    files = scene_files(out)
    with open(files[0], "wb") as f:
        f.write(b"not a zip file")
    msgs = []
    man = generate(Args(**{**args.__dict__, "out": out, "resume": True}), log=msgs.append)
    assert any("corrupt" in m and os.path.basename(files[0]) in m for m in msgs)
    assert man["grasps"] >= 20 and len(scene_files(out)) == len(files)
    with pytest.raises(SystemExit, match="--resume"):
        generate(Args(**{**args.__dict__, "out": out}))
    with pytest.raises(SystemExit, match="other settings.*grasps_per_scene"):
        generate(Args(**{**args.__dict__, "out": out, "resume": True, "grasps_per_scene": args.grasps_per_scene + 1}))


def test_gqcnn_training_lowers_the_loss_and_checkpoints_keep_normalisation(tmp_path):
    from policies.gqcnn.network import GQCNN, PRESETS, load_model
    from policies.train.checkpoint_io import save_model as save_checkpoint

    torch.manual_seed(0)
    # a learnable synthetic problem: the label says whether the gripper depth is below the crop's centre
    n = 256
    crops = 0.95 + 0.05 * torch.rand(n, 32, 32)
    depth = 0.9 + 0.1 * torch.rand(n)
    labels = (depth > crops[:, 16, 16]).long()
    model = GQCNN(PRESETS["tiny"])
    model.set_normalization(float(crops.mean()), float(crops.std()), float(depth.mean()), float(depth.std()))
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    with torch.no_grad():
        loss0 = float(torch.nn.functional.cross_entropy(model(crops, depth), labels))
    for _ in range(60):
        loss = torch.nn.functional.cross_entropy(model(crops, depth), labels)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.8 * loss0
    path = str(tmp_path / "g.pt")
    save_checkpoint(path, model, step=60)
    back, data = load_model(path)
    assert float(back.im_mean) == pytest.approx(float(crops.mean())) and float(back.depth_std) == pytest.approx(
        float(depth.std())
    )
    assert torch.allclose(back.quality(crops, depth), model.eval().quality(crops, depth), atol=1e-6)
    from policies.export_checkpoint import export

    half = str(tmp_path / "g16.pt")
    export(path, half, half=True)
    assert os.path.getsize(half) < 0.7 * os.path.getsize(path)
    small, _ = load_model(half)
    assert float(small.im_std) == pytest.approx(float(crops.std()), rel=1e-3)
    assert torch.allclose(small.quality(crops, depth), model.quality(crops, depth), atol=2e-2)


@pytest.mark.slow
def test_train_cli_and_gqcnn_policy_in_the_harness(grasp_data, tmp_path):
    from policies.evaluate import Args as EvalArgs
    from policies.evaluate import evaluate
    from policies.gqcnn.generate import DEFAULT_ENVS
    from policies.gqcnn.train import Args, train

    src, *_ = grasp_data
    res = train(Args(data=[src], out=str(tmp_path / "g"), preset="tiny", steps=20, eval_every=10, warmup=2, quiet=True))
    assert os.path.exists(tmp_path / "g" / "best.pt") and res["steps"] == 20 and "accuracy" in res["test"]
    card = torch.load(tmp_path / "g" / "best.pt", weights_only=True)["extra"]["card"]
    assert card["family"] == "gqcnn" and {e["env_id"] for e in card["training_data"]} <= set(DEFAULT_ENVS)
    out = str(tmp_path / "ev")
    s = evaluate(
        EvalArgs(
            policy="gqcnn",
            env="HLRelocate-v1",
            out=out,
            episodes=2,
            max_steps=1,
            quiet=True,
            videos=False,
            opt=[f"ckpt={tmp_path / 'g' / 'best.pt'}", "samples=20", "elites=5", "max_iters=2"],
        )
    )
    assert s["episodes"] == 2 and s["pick_success_rate"] is not None and s["avg_cem_iterations"] >= 1
    assert sum(s["pick_outcomes"].values()) >= 1
    recs = [json.loads(line) for line in open(os.path.join(out, "episodes.jsonl"))]
    assert all(len(r["pick_outcomes"]) == r["picks"] for r in recs)
