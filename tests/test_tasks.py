"""The five tasks in the real simulator with real rendering."""

import subprocess
import sys

import numpy as np
import pytest
import torch
from conftest import make_env

from hl_tasks import TASK_IDS
from hl_tasks import geometry as G

HOLD = np.r_[G.REST_QPOS[:7], 1.0].astype(np.float32)


def _state_vector(env):
    s = env.unwrapped.get_state_dict()
    return torch.cat([v.flatten() for grp in s.values() for v in grp.values()]).numpy()


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_make_reset_step_and_image_shapes(env_id):
    env = make_env(env_id, obs_mode="rgb+depth")
    try:
        for seed in (0, 1, 2):
            obs, _ = env.reset(seed=seed)
            data = obs["sensor_data"][G.SCENE_CAMERA_UID]
            assert data["rgb"].shape == (1, 64, 64, 3) and data["rgb"].dtype == torch.uint8
            assert data["depth"].shape == (1, 64, 64, 1) and data["depth"].dtype == torch.int16
            obs, reward, terminated, truncated, info = env.step(HOLD)
            assert "success" in info and not bool(info["success"])
            assert torch.isfinite(torch.as_tensor(reward)).all()
        for mode in ("pd_ee_delta_pose", "pd_ee_delta_pos"):
            assert mode in env.unwrapped.agent.supported_control_modes
    finally:
        env.close()


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_same_seed_same_episode_and_seeds_differ(env_id):
    env = make_env(env_id)
    try:
        env.reset(seed=7)
        a = _state_vector(env)
        layout_a = env.unwrapped.layouts[0]
        env.reset(seed=8)
        b = _state_vector(env)
        env.reset(seed=7)
        c = _state_vector(env)
        np.testing.assert_array_equal(a, c)
        assert env.unwrapped.layouts[0] == layout_a
        assert not np.allclose(a, b)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_solved_pose_succeeds_and_initial_state_does_not(env_id):
    env = make_env(env_id)
    try:
        for seed in (0, 1, 2):
            env.reset(seed=seed)
            u = env.unwrapped
            assert not bool(u.evaluate()["success"])
            tgt = u.objects[u.target_kind(0)]
            pose = torch.as_tensor(u._goal_target_pose(0), dtype=torch.float32)[None]
            from mani_skill.utils.structs.pose import Pose

            tgt.set_pose(Pose.create_from_pq(pose[:, :3], pose[:, 3:]))
            for _ in range(10):
                env.step(HOLD)
            info = u.evaluate()
            assert bool(info["success"]), f"{env_id} seed {seed}: {info}"
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ["HLRelocate-v1", "HLPlaceRoundBowl-v1"])
def test_goal_test_uses_the_footballs_centre_not_its_origin(env_id):
    """A football turned a quarter over has its origin (the bottom of the rest pose) a radius away from
    its centre in the plane: the goal test follows the centre (inside with the origin outside, and the
    other way round)."""
    from mani_skill.utils.structs.pose import Pose

    from hl_tasks.objects import FOOTBALL_RADIUS, OBJECT_SPECS

    env = make_env(env_id)
    try:
        seed = next(s for s in range(50) if env.reset(seed=s) and env.unwrapped.target_kind(0) == "football")
        env.reset(seed=seed)
        u = env.unwrapped
        thr = u.goal_thresh if env_id == "HLRelocate-v1" else OBJECT_SPECS["round_bowl"].inner_half_extent[0]
        goal = torch.as_tensor(u._goal_target_pose(0)[:3], dtype=torch.float32)
        q = torch.tensor([[0.7071068, 0.7071068, 0.0, 0.0]])  # a quarter turn about x: local z -> world -y
        for dy, inside in ((thr - 0.015, True), (-(thr + 0.01), False)):
            centre = goal + torch.tensor([0.0, dy, FOOTBALL_RADIUS])
            origin = centre + torch.tensor([0.0, FOOTBALL_RADIUS, 0.0])  # origin = centre - r * (local z)
            assert (torch.linalg.norm(origin[:2] - goal[:2]) <= thr) != inside  # the origin says the opposite
            u.objects["football"].set_pose(Pose.create_from_pq(origin[None], q))
            assert torch.allclose(u.target_centre()[0], centre, atol=1e-4)
            info = u.evaluate()
            key = "is_obj_at_goal" if "is_obj_at_goal" in info else "is_obj_in_bowl_footprint"
            assert bool(info[key][0]) == inside, (dy, info)
    finally:
        env.close()


def test_knocked_over_obstacle_fails_the_obstacles_task():
    from mani_skill.utils.structs.pose import Pose

    env = make_env("HLRelocateObstacles-v1")
    try:
        for seed in range(4):
            env.reset(seed=seed)
            u = env.unwrapped
            pose = torch.as_tensor(u._goal_target_pose(0), dtype=torch.float32)[None]
            u.objects[u.target_kind(0)].set_pose(Pose.create_from_pq(pose[:, :3], pose[:, 3:]))
            obstacle = u.layouts[0].extra["obstacles"][0]
            obs = u.objects[obstacle]
            p = obs.pose.p.clone()
            p[:, 2] += 0.05
            q = torch.tensor([[0.7071068, 0.7071068, 0.0, 0.0]])  # on its side
            obs.set_pose(Pose.create_from_pq(p, q))
            for _ in range(10):
                env.step(HOLD)
            info = u.evaluate()
            assert not bool(info["obstacles_upright"])
            assert not bool(info["success"]) and bool(info["fail"])
    finally:
        env.close()


def test_sim_camera_matches_the_geometry_module_and_segmentation():
    env = make_env("HLRelocate-v1", obs_mode="rgb+depth+segmentation")
    try:
        obs, _ = env.reset(seed=3)
        u = env.unwrapped
        sim_cam = u.scene_camera_geometry()
        ana = G.CameraGeometry.scene_camera(64)
        np.testing.assert_allclose(sim_cam.K, ana.K, rtol=1e-4)
        np.testing.assert_allclose(sim_cam.extrinsic, ana.extrinsic, atol=1e-5)
        # round trip through the real depth image: every table pixel back-projects onto z = 0
        d = G.depth_to_meters(obs["sensor_data"][G.SCENE_CAMERA_UID]["depth"][0].numpy())
        seg = obs["sensor_data"][G.SCENE_CAMERA_UID]["segmentation"][0, ..., 0].numpy()
        for i, j in [(3, 5), (60, 2), (31, 31), (10, 50)]:
            uv = np.array([i + 0.5, j + 0.5])
            w = sim_cam.pixel_to_world(uv, d[j, i])
            uv2, _ = sim_cam.world_to_pixel(w)
            assert np.all(np.abs(uv2 - uv) < 1.0)
        # the target object's centre projects onto the target in the segmentation image
        tgt = u.objects[u.target_kind(0)]
        centre = tgt.pose.p[0].numpy().copy()
        centre[2] = u.target_centre_z()[0].item()
        (uc, vc), _ = sim_cam.world_to_pixel(centre)
        assert seg[int(vc), int(uc)] == tgt._objs[0].per_scene_id
        # and the depth there gives back a point on the object's top, within a pixel in xy
        top = sim_cam.pixel_to_world(np.array([uc, vc]), d[int(vc), int(uc)])
        assert np.linalg.norm(top[:2] - centre[:2]) < 1.5 * sim_cam.meters_per_pixel_at_table
    finally:
        env.close()


def test_custom_image_size():
    env = make_env("HLPlaceRoundBowl-v1", obs_mode="rgb+depth", sensor_configs=dict(width=128, height=128))
    try:
        obs, _ = env.reset(seed=0)
        assert obs["sensor_data"][G.SCENE_CAMERA_UID]["rgb"].shape == (1, 128, 128, 3)
        assert env.unwrapped.scene_camera_geometry().width == 128
        assert env.unwrapped.get_goal_images()["rgb"].shape == (1, 128, 128, 3)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_goal_image_differs_where_the_object_is(env_id):
    env = make_env(env_id, obs_mode="rgb+depth")
    try:
        obs, _ = env.reset(seed=0)
        u = env.unwrapped
        rgb0 = obs["sensor_data"][G.SCENE_CAMERA_UID]["rgb"][0].numpy().astype(int)
        state_before = _state_vector(env)
        goal = u.get_goal_images()
        np.testing.assert_allclose(_state_vector(env), state_before, atol=1e-6)  # the sim state is restored
        grgb = goal["rgb"][0].numpy().astype(int)
        assert goal["depth"].shape == (1, 64, 64, 1)
        diff = np.abs(grgb - rgb0).sum(-1) > 30
        cam = u.scene_camera_geometry()
        start = u.objects[u.target_kind(0)].pose.p[0].numpy()
        end = u._goal_target_pose(0)[:3]
        for p in (start, end):
            (uu, vv), _ = cam.world_to_pixel(p + [0, 0, 0.02])
            i, j = int(uu), int(vv)
            assert diff[max(0, j - 2) : j + 3, max(0, i - 2) : i + 3].any(), f"no change near {p}"
        # far from both, the images agree
        assert diff.mean() < 0.2
    finally:
        env.close()


def test_random_scene_never_shows_the_rectangle_bowl():
    env = make_env("HLPickPlaceRandom-v1")
    try:
        counts = []
        for seed in range(50):
            env.reset(seed=seed)
            kinds = env.unwrapped.active_kinds()
            assert "rect_bowl" not in kinds
            assert 1 <= len(kinds) <= 3
            counts.append(len(kinds))
        assert "rect_bowl" not in env.unwrapped.objects
        assert set(counts) == {1, 2, 3}
    finally:
        env.close()


def test_objects_rest_after_reset():
    for env_id in TASK_IDS:
        env = make_env(env_id)
        try:
            for seed in range(3):
                env.reset(seed=seed)
                u = env.unwrapped
                before = {k: u.objects[k].pose.raw_pose.clone() for k in u.active_kinds()}
                for _ in range(20):
                    env.step(HOLD)
                for k, p in before.items():
                    assert (u.objects[k].pose.raw_pose - p).abs().max() < 2e-3, f"{env_id} {seed}: {k} moved"
        finally:
            env.close()


def test_make_by_module_prefix_in_a_fresh_process():
    code = (
        "import gymnasium as gym, sys\n"
        "assert 'hl_tasks' not in sys.modules\n"
        "env = gym.make('hl_tasks:HLRelocate-v1', obs_mode='none')\n"
        "env.reset(seed=0); print(type(env.unwrapped).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "HLRelocateEnv" in out.stdout


def test_tray_colour_option_paints_the_tray_the_round_bowls_blue_and_its_oracle_still_succeeds(tmp_path):
    from policies.evaluate import Args, evaluate

    imgs = {}
    for colour in ("orange", "blue"):
        env = make_env("HLPlaceRectBowl-v1", tray_color=colour)
        env.reset(seed=1000)
        imgs[colour] = env.unwrapped.render_scene_camera()["rgb"][0].numpy().astype(int)
        env.close()
    tray = np.abs(imgs["orange"] - imgs["blue"]).sum(-1) > 30  # the pixels that only the colour changes
    assert tray.sum() > 30
    orange, blue = imgs["orange"][tray].mean(0), imgs["blue"][tray].mean(0)
    assert orange[0] > orange[2] + 40 and blue[2] > blue[0] + 40
    env = make_env("HLPlaceRoundBowl-v1")  # the same blue as the round bowl: its pixels, under the same light
    env.reset(seed=1000)
    seg = env.unwrapped.render_scene_camera(segmentation=True)
    bowl_id = env.unwrapped.objects["round_bowl"].per_scene_id[0].item()
    bowl_px = seg["rgb"][0].numpy()[seg["segmentation"][0, ..., 0].numpy() == bowl_id].mean(0)
    env.close()
    assert np.abs(bowl_px - blue).max() < 40
    with pytest.raises(ValueError, match="unknown tray_color 'green'"):
        make_env("HLPlaceRectBowl-v1", tray_color="green")
    s = evaluate(
        Args(
            policy="oracle",
            env="HLPlaceRectBowl-v1",
            env_kwarg=["tray_color=blue"],
            episodes=2,
            out=str(tmp_path / "oracle_blue"),
            quiet=True,
            videos=False,
            strips=False,
        )
    )
    assert s["success_rate"] == 1.0
    with pytest.raises(SystemExit, match="takes no option"):
        evaluate(Args(policy="oracle", env="HLPlaceRectBowl-v1", env_kwarg=["tray_colour=blue"], out=str(tmp_path / "x")))
