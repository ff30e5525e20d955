"""High-level pick-and-place actions: SE(2) poses on the workspace plane, in the robot base frame.

``a = (pick x, pick y, pick theta, place x, place y, place theta)``. The heights of the pick and the
place are not part of the action: they come from the scene camera's depth image at those points
(``resolve_heights``), as in the method, where a depth view gives the height.

Angles are gripper yaws (see ``geometry.tcp_down_matrix``). A parallel-jaw gripper is symmetric, so
yaws are taken modulo pi: the pick yaw is wrapped to [-pi/2, pi/2) and the object turns by
``wrap_half_pi(place theta - pick theta)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hl_tasks import geometry as G


class ActionError(ValueError):
    """A high-level action that cannot be executed as given (outside the workspace or the image)."""


@dataclass(frozen=True)
class HighLevelAction:
    pick_x: float
    pick_y: float
    pick_theta: float
    place_x: float
    place_y: float
    place_theta: float

    @classmethod
    def from_array(cls, a) -> "HighLevelAction":
        a = np.asarray(a, dtype=np.float64).reshape(-1)
        if a.shape != (6,):
            raise ActionError(f"a high-level action has 6 numbers (pick x, y, theta, place x, y, theta), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ActionError(f"high-level action has non-finite entries: {a.tolist()}")
        return cls(*map(float, a))

    def to_array(self) -> np.ndarray:
        return np.array([self.pick_x, self.pick_y, self.pick_theta, self.place_x, self.place_y, self.place_theta])

    @property
    def pick_xy(self) -> np.ndarray:
        return np.array([self.pick_x, self.pick_y])

    @property
    def place_xy(self) -> np.ndarray:
        return np.array([self.place_x, self.place_y])

    def validate(self) -> "HighLevelAction":
        """Raise ``ActionError`` naming the point that lies outside the workspace."""
        for name, xy in (("pick", self.pick_xy), ("place", self.place_xy)):
            if not G.in_workspace_base(xy):
                raise ActionError(
                    f"{name} point (x={xy[0]:.3f}, y={xy[1]:.3f}) in the base frame is outside the workspace "
                    f"x in [{G.WORKSPACE_LOW_BASE[0]:.2f}, {G.WORKSPACE_HIGH_BASE[0]:.2f}], "
                    f"y in [{G.WORKSPACE_LOW_BASE[1]:.2f}, {G.WORKSPACE_HIGH_BASE[1]:.2f}]"
                )
        return self

    def clipped(self) -> tuple["HighLevelAction", bool]:
        """The action with both points clipped into the workspace, and whether anything changed."""
        a = self.to_array()
        lo, hi = G.WORKSPACE_LOW_BASE, G.WORKSPACE_HIGH_BASE
        b = a.copy()
        b[[0, 1]] = np.clip(a[[0, 1]], lo, hi)
        b[[3, 4]] = np.clip(a[[3, 4]], lo, hi)
        return HighLevelAction(*b), bool(np.any(a != b))

    # ------------------------------------------------------------------ pixels
    def to_pixels(self, cam: G.CameraGeometry) -> np.ndarray:
        """(2, 2) scene-camera pixels (u, v) of the pick and the place points on the table."""
        pts = np.stack([G.base_to_world(np.r_[self.pick_xy, 0.0]), G.base_to_world(np.r_[self.place_xy, 0.0])])
        pts[:, 2] = G.TABLE_Z
        uv, _ = cam.world_to_pixel(pts)
        return uv

    @classmethod
    def from_pixels(cls, pick_uv, pick_theta: float, place_uv, place_theta: float, cam: G.CameraGeometry) -> "HighLevelAction":
        """The action whose pick and place points are the table points seen at the given pixels."""
        uv = np.asarray([pick_uv, place_uv], dtype=np.float64)
        if not np.all(cam.in_image(uv)):
            raise ActionError(f"pixel(s) {uv.tolist()} outside the {cam.width}x{cam.height} image")
        xyz = cam.pixel_to_table(uv)
        b = G.world_to_base(xyz)
        return cls(float(b[0, 0]), float(b[0, 1]), float(pick_theta), float(b[1, 0]), float(b[1, 1]), float(place_theta))


@dataclass(frozen=True)
class HeightConfig:
    window_m: float = 0.012
    """Half side of the square around a point whose maximum height is the surface height there (m)."""
    max_grasp_depth: float = 0.03
    """The gripper closes at most this far below the top surface at the pick (m) ..."""
    min_tcp_z: float = 0.008
    """... and never lower than this above the table (m)."""
    place_clearance: float = 0.012
    """The held object is released this far above the surface at the place (m)."""


def surface_height(heightmap: np.ndarray, cam: G.CameraGeometry, xy_base, window_m: float) -> float:
    """Highest surface (m above the table) within ``window_m`` of a base-frame point."""
    p = G.base_to_world(np.r_[np.asarray(xy_base, dtype=np.float64), 0.0])
    p[2] = G.TABLE_Z
    (u, v), _ = cam.world_to_pixel(p)
    if not cam.in_image(np.array([u, v])):
        raise ActionError(f"point {np.asarray(xy_base).tolist()} projects outside the image")
    r = max(1, int(round(window_m / cam.meters_per_pixel_at_table)))
    i, j = int(np.floor(u)), int(np.floor(v))
    win = heightmap[max(0, j - r + 1) : j + r, max(0, i - r + 1) : i + r]
    return float(win.max()) if win.size else 0.0


def resolve_heights(
    action: HighLevelAction,
    depth_m: np.ndarray | None,
    cam: G.CameraGeometry,
    cfg: HeightConfig = HeightConfig(),
    heightmap: np.ndarray | None = None,
) -> tuple[float, float]:
    """TCP heights (base frame z) of the grasp at the pick and of the release at the place.

    The grasp closes ``min(max_grasp_depth, h/2)`` below the top ``h`` seen at the pick; the object
    is assumed to rest on the table, so it hangs ``z_pick`` below the TCP and is released
    ``place_clearance`` above the surface seen at the place. ``heightmap`` (from
    ``cam.depth_to_heightmap``) replaces ``depth_m`` when many actions share one image.
    """
    hm = heightmap if heightmap is not None else cam.depth_to_heightmap(depth_m)
    h_pick = surface_height(hm, cam, action.pick_xy, cfg.window_m)
    h_place = surface_height(hm, cam, action.place_xy, cfg.window_m)
    z_pick = max(h_pick - min(cfg.max_grasp_depth, h_pick / 2), cfg.min_tcp_z)
    z_place = h_place + z_pick + cfg.place_clearance
    base_z = G.TABLE_Z - G.ROBOT_BASE_XYZ[2]
    return base_z + z_pick, base_z + z_place
