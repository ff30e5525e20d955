"""Pure geometry: camera model, frames, workspace (no simulator)."""

import numpy as np
import pytest

from hl_tasks import geometry as G


def test_look_at_axes_are_orthonormal():
    T = G.look_at_matrix(G.SCENE_CAMERA_EYE, G.SCENE_CAMERA_TARGET, G.SCENE_CAMERA_UP)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R[:, 0], [0, 0, -1], atol=1e-12)  # looks straight down


def test_look_at_rejects_parallel_up():
    with pytest.raises(ValueError, match="parallel"):
        G.look_at_matrix([0, 0, 1], [0, 0, 0], [0, 0, 1])


@pytest.mark.parametrize("size", [64, 128, 256])
def test_pixel_world_round_trip(size):
    cam = G.CameraGeometry.scene_camera(size)
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-0.2, 0.2, (50, 2)), rng.uniform(0.0, 0.15, 50)]
    uv, z = cam.world_to_pixel(pts)
    back = cam.pixel_to_world(uv, z)
    np.testing.assert_allclose(back, pts, atol=1e-9)
    assert np.all(cam.in_image(uv))


def test_workspace_fits_in_image_and_robot_is_at_the_bottom():
    cam = G.CameraGeometry.scene_camera(64)
    corners = np.array([[x, y, 0.0] for x in (-0.2, 0.2) for y in (-0.2, 0.2)])
    uv, _ = cam.world_to_pixel(corners)
    assert np.all(cam.in_image(uv))
    (u_far, v_far), _ = cam.world_to_pixel([0.2, 0.0, 0.0])
    (u_near, v_near), _ = cam.world_to_pixel([-0.2, 0.0, 0.0])
    assert v_near > v_far  # the robot side (-x) is at the bottom of the image


def test_pixel_to_table_hits_the_plane():
    cam = G.CameraGeometry.scene_camera(64)
    p = cam.pixel_to_table(np.array([[10.5, 40.5], [32.0, 32.0]]))
    np.testing.assert_allclose(p[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(p[1, :2], [0.0, 0.0], atol=1e-12)


def test_heightmap_of_flat_table_is_zero():
    cam = G.CameraGeometry.scene_camera(32)
    jj, ii = np.meshgrid(np.arange(32), np.arange(32), indexing="ij")
    table = cam.pixel_to_table(np.stack([ii + 0.5, jj + 0.5], -1))
    _, z = cam.world_to_pixel(table)
    hm = cam.depth_to_heightmap(z)
    np.testing.assert_allclose(hm, 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="32x32"):
        cam.depth_to_heightmap(np.zeros((16, 16)))


def test_frames_and_workspace():
    p = np.array([0.1, -0.05, 0.02])
    np.testing.assert_allclose(G.base_to_world(G.world_to_base(p)), p)
    assert G.in_workspace_base(G.world_to_base([0.0, 0.0])[:2])
    assert not G.in_workspace_base(G.world_to_base([0.25, 0.0])[:2])


def test_tcp_down_matrix_closes_across_yaw():
    T = G.tcp_down_matrix([0, 0, 0.1], np.pi / 2)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)  # approach straight down
    np.testing.assert_allclose(T[:3, 1], [1, 0, 0], atol=1e-12)  # fingers close along (sin, -cos)
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)


def test_wrap_half_pi():
    a = np.array([-np.pi, -np.pi / 2, 0.0, np.pi / 2 - 1e-9, np.pi / 2, 3.0])
    w = G.wrap_half_pi(a)
    assert np.all((w >= -np.pi / 2) & (w < np.pi / 2))
    np.testing.assert_allclose(np.cos(2 * w), np.cos(2 * a), atol=1e-9)


def test_fovea_window_is_centred_below_the_tcp_and_pads_outside_the_image():
    s, c = G.FOVEA_RENDER_SIZE, G.FOVEA_CROP_SIZE
    assert G.fovea_origin([0.0, 0.0, 0.3]) == (s // 2 - c // 2,) * 2  # the height of the TCP does not move the window
    px = 2 * G.SCENE_CAMERA_VIEW_HALF_WIDTH / s
    r, col = G.fovea_origin([0.05, 0.0, 0.2])  # +x world is up in the image
    assert (r, col) == (round(s / 2 - 0.05 / px) - c // 2, s // 2 - c // 2)
    r, col = G.fovea_origin([0.0, 0.05, 0.2])  # +y world is to the left
    assert (r, col) == (s // 2 - c // 2, round(s / 2 - 0.05 / px) - c // 2)
    img = np.arange(6 * 5 * 2).reshape(6, 5, 2)
    out = G.crop_window(img, -1, 3, 3)
    assert out.shape == (3, 3, 2) and out.dtype == img.dtype
    assert np.all(out[0] == 0) and np.all(out[:, 2] == 0)  # the row above and the column right of the image
    assert np.array_equal(out[1:, :2], img[0:2, 3:5])
    assert np.all(G.crop_window(img, 10, 10, 3) == 0)
