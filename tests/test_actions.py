"""High-level actions: workspace checks, pixel conversions and heights from depth (pure)."""

import numpy as np
import pytest

from hl_tasks import geometry as G
from hl_tasks.actions import ActionError, HeightConfig, HighLevelAction, resolve_heights

CAM = G.CameraGeometry.scene_camera(64)


def _table_depth(cam=CAM):
    jj, ii = np.meshgrid(np.arange(cam.height), np.arange(cam.width), indexing="ij")
    pts = cam.pixel_to_table(np.stack([ii + 0.5, jj + 0.5], -1))
    _, z = cam.world_to_pixel(pts)
    return z


def test_pixel_round_trip_of_an_action():
    a = HighLevelAction(0.42, -0.1, 0.3, 0.61, 0.15, -0.4)
    uv = a.to_pixels(CAM)
    b = HighLevelAction.from_pixels(uv[0], a.pick_theta, uv[1], a.place_theta, CAM)
    np.testing.assert_allclose(b.to_array(), a.to_array(), atol=1e-9)


def test_out_of_workspace_and_out_of_image_are_errors():
    with pytest.raises(ActionError, match="pick point"):
        HighLevelAction(0.1, 0.0, 0.0, 0.5, 0.0, 0.0).validate()
    with pytest.raises(ActionError, match="place point"):
        HighLevelAction(0.5, 0.0, 0.0, 0.5, 0.35, 0.0).validate()
    with pytest.raises(ActionError, match="outside the 64x64 image"):
        HighLevelAction.from_pixels((70.0, 3.0), 0.0, (10.0, 10.0), 0.0, CAM)
    with pytest.raises(ActionError, match="6 numbers"):
        HighLevelAction.from_array([1, 2, 3])
    with pytest.raises(ActionError, match="non-finite"):
        HighLevelAction.from_array([0.5, 0, np.nan, 0.5, 0, 0])


def test_clipping_is_reported():
    a, changed = HighLevelAction(0.1, 0.0, 0.0, 0.5, 0.35, 0.0).clipped()
    assert changed
    a.validate()
    _, changed = HighLevelAction(0.5, 0.0, 0.0, 0.5, 0.1, 0.0).clipped()
    assert not changed


def test_heights_come_from_the_depth_image():
    depth = _table_depth()
    a = HighLevelAction(0.45, 0.0, 0.0, 0.55, 0.1, 0.0)
    # a 4 cm tall box under the pick point: raise the surface there
    (u, v), _ = CAM.world_to_pixel(G.base_to_world([0.45, 0.0, 0.0]))
    d = depth.copy()
    d[int(v) - 2 : int(v) + 3, int(u) - 2 : int(u) + 3] -= 0.04
    cfg = HeightConfig()
    pz, qz = resolve_heights(a, d, CAM, cfg)
    assert pz == pytest.approx(0.04 - min(cfg.max_grasp_depth, 0.02), abs=2e-3)
    assert qz == pytest.approx(pz + cfg.place_clearance, abs=2e-3)
    pz_flat, _ = resolve_heights(a, depth, CAM, cfg)
    assert pz_flat == pytest.approx(cfg.min_tcp_z)
