"""The one definition of the workspace, the robot base and the scene camera.

Every part of the pack (tasks, decomposer, executor, teleop, heightmaps, planners) reads its
geometry from here, so workspace bounds and pixel sizes are never repeated.

Frames
------
* **world**: ManiSkill's scene frame. The workspace surface (a plain matte table) is the plane z = 0.
* **base**: the Panda's base frame. The robot stands at ``ROBOT_BASE_XYZ`` in the world with no
  rotation, so ``base = world - ROBOT_BASE_XYZ``. High-level actions are expressed in this frame.
* **camera (OpenCV)**: x right, y down, z forward along the optical axis.

Pixels
------
Pixel coordinates are continuous ``(u, v)`` = (column, row). The pixel with integer indices
``(i, j)`` covers ``[i, i+1) x [j, j+1)``; its centre is ``(i + 0.5, j + 0.5)``. This matches
SAPIEN's ``intrinsic_cv`` (principal point at ``(W/2, H/2)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------- robot and workspace
ROBOT_BASE_XYZ = np.array([-0.5, 0.0, 0.0])
"""World position of the Panda base (identity orientation)."""

WORKSPACE_CENTER_WORLD = np.array([0.0, 0.0])
WORKSPACE_HALF_EXTENT = np.array([0.2, 0.2])
"""The workspace is a 0.4 m x 0.4 m square of the table, centred in front of the robot."""

WORKSPACE_LOW_WORLD = WORKSPACE_CENTER_WORLD - WORKSPACE_HALF_EXTENT
WORKSPACE_HIGH_WORLD = WORKSPACE_CENTER_WORLD + WORKSPACE_HALF_EXTENT
WORKSPACE_LOW_BASE = WORKSPACE_LOW_WORLD - ROBOT_BASE_XYZ[:2]
WORKSPACE_HIGH_BASE = WORKSPACE_HIGH_WORLD - ROBOT_BASE_XYZ[:2]

TABLE_Z = 0.0
"""Height of the workspace surface in the world frame."""

# Arm joint positions of the rest pose: the hand is high and behind the workspace, out of the
# scene camera's view, so frames I_0 and I_T show only the objects.
REST_QPOS = np.array([0.0, -0.8, 0.0, -2.8, 0.0, 2.0, np.pi / 4, 0.04, 0.04])

# --------------------------------------------------------------------------- scene camera
SCENE_CAMERA_UID = "scene_camera"
VIEW_CAMERA_UID = "scene_camera_view"
"""The scene camera's pose at a higher resolution (teleop), created with ``view_camera_size=N``."""
SCENE_CAMERA_EYE = np.array([0.0, 0.0, 1.0])
SCENE_CAMERA_TARGET = np.array([0.0, 0.0, 0.0])
SCENE_CAMERA_UP = np.array([1.0, 0.0, 0.0])
"""Image 'up' points away from the robot (+x world), so the robot is at the bottom edge."""
SCENE_CAMERA_VIEW_HALF_WIDTH = 0.25
"""Half the side of the square of table the camera sees (m): the workspace plus a 5 cm margin."""
SCENE_CAMERA_FOV = 2.0 * float(np.arctan(SCENE_CAMERA_VIEW_HALF_WIDTH / SCENE_CAMERA_EYE[2]))
DEFAULT_IMAGE_SIZE = 64
CAMERA_NEAR, CAMERA_FAR = 0.01, 10.0

GRASP_IMAGE_SIZE = 128
"""Side of the scene camera's depth image for grasp planning (the view camera at this size): 3.9 mm a pixel."""
GRASP_CROP_SIZE = 32
"""Side of the GQ-CNN's aligned depth crop (pixels of the grasp image): 12.5 cm of table."""
GRIPPER_MAX_WIDTH = 0.08
"""Opening of the Panda's fingers (m)."""

FOVEA_RENDER_SIZE = 192
"""Side of the view camera's image that the fovea is cut from (behaviour cloning): 0.26 cm of table a pixel, a
third of the scene camera's 0.78 cm at ``DEFAULT_IMAGE_SIZE``."""
FOVEA_CROP_SIZE = 64
"""Side of the fovea (pixels of the ``FOVEA_RENDER_SIZE`` image): 16.7 cm of table around the point below the TCP.
It equals ``DEFAULT_IMAGE_SIZE``: the fovea follows the scene image on a BC model's channel axis."""


def fovea_origin(tcp_world, render_size: int = FOVEA_RENDER_SIZE, crop: int = FOVEA_CROP_SIZE) -> tuple[int, int]:
    """(row, col) of the top-left pixel of the fovea: the ``crop`` x ``crop`` window of the scene camera's
    ``render_size`` image centred (to the nearest pixel) on the table point below the TCP (world xyz; only x and y
    are used). It can lie partly outside the image (``crop_window`` pads with zeros)."""
    p = np.asarray(tcp_world, dtype=np.float64).reshape(-1)[:3].copy()
    p[2] = TABLE_Z
    uv, _ = CameraGeometry.scene_camera(render_size).world_to_pixel(p)
    return int(np.floor(uv[1] - crop / 2 + 0.5)), int(np.floor(uv[0] - crop / 2 + 0.5))


def crop_window(img: np.ndarray, row: int, col: int, size: int) -> np.ndarray:
    """The ``size`` x ``size`` window of ``img`` (H, W, ...) whose top-left pixel is (row, col); the parts outside
    the image are zeros."""
    h, w = img.shape[:2]
    out = np.zeros((size, size) + img.shape[2:], img.dtype)
    r0, c0, r1, c1 = max(row, 0), max(col, 0), min(row + size, h), min(col + size, w)
    if r0 < r1 and c0 < c1:
        out[r0 - row : r1 - row, c0 - col : c1 - col] = img[r0:r1, c0:c1]
    return out


HUMAN_CAMERA_EYE = np.array([0.45, -0.7, 0.7])
HUMAN_CAMERA_TARGET = np.array([-0.2, 0.0, 0.12])
HUMAN_CAMERA_SIZE = 512


def look_at_matrix(eye, target, up) -> np.ndarray:
    """4x4 camera-to-world pose in SAPIEN's camera convention (x forward, y left, z up)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    left = np.cross(up, forward)
    n = np.linalg.norm(left)
    if n < 1e-9:
        raise ValueError("look_at: 'up' is parallel to the viewing direction")
    left /= n
    true_up = np.cross(forward, left)
    T = np.eye(4)
    T[:3, :3] = np.stack([forward, left, true_up], axis=1)
    T[:3, 3] = eye
    return T


# --------------------------------------------------------------------------- eye-in-hand camera
HAND_CAMERA_UID = "hand_camera"
"""An eye-in-hand camera (robomimic's second view), created with ``hand_camera_size=N``; behaviour cloning only."""
HAND_CAMERA_LINK = "panda_hand"
"""The link it rides on: its z axis points from the hand to the fingertips (the TCP is 0.1034 m along it)."""
HAND_CAMERA_POSE_IN_HAND = look_at_matrix([0.07, 0.0, 0.02], [0.0, 0.0, 0.13], [1.0, 0.0, 0.0])
"""Beside the fingers (offset 7 cm along the hand's x, across the fingers' closing axis y, so they do not cover
the view), looking obliquely at a point 2.7 cm past the TCP: the fingertips are at the bottom of the image and an
object between them just above. Being oblique, the image position of an object depends on its height as well as
on its offset from the fingers (docs/notebook/bc.md, round 6)."""
HAND_CAMERA_FOV = 1.4
"""rad (80 degrees): the fingers and 15-20 cm of table below the hand"""


# SAPIEN camera axes (forward, left, up) expressed from OpenCV axes (right, down, forward).
_SAPIEN_FROM_CV = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def world_to_base(p_world) -> np.ndarray:
    p = np.asarray(p_world, dtype=np.float64)
    return p - ROBOT_BASE_XYZ[: p.shape[-1]]


def base_to_world(p_base) -> np.ndarray:
    p = np.asarray(p_base, dtype=np.float64)
    return p + ROBOT_BASE_XYZ[: p.shape[-1]]


def in_workspace_base(xy_base, tol: float = 1e-9) -> np.ndarray:
    xy = np.asarray(xy_base, dtype=np.float64)
    return np.all((xy >= WORKSPACE_LOW_BASE - tol) & (xy <= WORKSPACE_HIGH_BASE + tol), axis=-1)


@dataclass(frozen=True)
class CameraGeometry:
    """Pinhole model of a camera: intrinsics ``K`` and world-to-camera OpenCV extrinsics."""

    width: int
    height: int
    K: np.ndarray  # (3, 3)
    extrinsic: np.ndarray  # (3, 4) world -> camera (OpenCV)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def scene_camera(cls, width: int = DEFAULT_IMAGE_SIZE, height: int | None = None) -> "CameraGeometry":
        """The scene camera computed from its configuration alone (no simulator needed)."""
        height = width if height is None else height
        fy = (height / 2.0) / np.tan(SCENE_CAMERA_FOV / 2.0)
        K = np.array([[fy, 0.0, width / 2.0], [0.0, fy, height / 2.0], [0.0, 0.0, 1.0]])
        cam2world = look_at_matrix(SCENE_CAMERA_EYE, SCENE_CAMERA_TARGET, SCENE_CAMERA_UP)
        R_cv = cam2world[:3, :3] @ _SAPIEN_FROM_CV
        extr = np.concatenate([R_cv.T, (-R_cv.T @ cam2world[:3, 3])[:, None]], axis=1)
        return cls(int(width), int(height), K, extr)

    @classmethod
    def from_sensor_param(cls, param: dict, width: int, height: int) -> "CameraGeometry":
        """From ``obs['sensor_param'][uid]`` (or ``camera.get_params()``) of a ManiSkill camera."""
        K = _np0(param["intrinsic_cv"])
        extr = _np0(param["extrinsic_cv"])
        return cls(int(width), int(height), K.astype(np.float64), extr[:3, :4].astype(np.float64))

    # ------------------------------------------------------------------ projections
    @property
    def cam2world(self) -> np.ndarray:
        R, t = self.extrinsic[:, :3], self.extrinsic[:, 3]
        T = np.eye(4)
        T[:3, :3] = R.T
        T[:3, 3] = -R.T @ t
        return T

    def world_to_pixel(self, p_world) -> tuple[np.ndarray, np.ndarray]:
        """Project world points (..., 3) to continuous pixels (..., 2) and camera depth (...)."""
        p = np.asarray(p_world, dtype=np.float64)
        pc = p @ self.extrinsic[:, :3].T + self.extrinsic[:, 3]
        z = pc[..., 2]
        if np.any(z <= 0):
            raise ValueError("world_to_pixel: point behind the camera")
        uvw = pc @ self.K.T
        return uvw[..., :2] / z[..., None], z

    def pixel_to_world(self, uv, depth) -> np.ndarray:
        """Back-project continuous pixels (..., 2) with camera z-depth in metres (...) to world (..., 3)."""
        uv = np.asarray(uv, dtype=np.float64)
        d = np.asarray(depth, dtype=np.float64)
        x = (uv[..., 0] - self.K[0, 2]) / self.K[0, 0] * d
        y = (uv[..., 1] - self.K[1, 2]) / self.K[1, 1] * d
        pc = np.stack([x, y, d], axis=-1)
        T = self.cam2world
        return pc @ T[:3, :3].T + T[:3, 3]

    def pixel_to_table(self, uv, table_z: float = TABLE_Z) -> np.ndarray:
        """Intersect the viewing ray of pixels (..., 2) with the horizontal plane z = table_z."""
        uv = np.asarray(uv, dtype=np.float64)
        T = self.cam2world
        ray_c = np.stack(
            [(uv[..., 0] - self.K[0, 2]) / self.K[0, 0], (uv[..., 1] - self.K[1, 2]) / self.K[1, 1], np.ones(uv.shape[:-1])],
            axis=-1,
        )
        ray_w = ray_c @ T[:3, :3].T
        o = T[:3, 3]
        s = (table_z - o[2]) / ray_w[..., 2]
        return o + ray_w * s[..., None]

    def in_image(self, uv) -> np.ndarray:
        uv = np.asarray(uv, dtype=np.float64)
        return (uv[..., 0] >= 0) & (uv[..., 0] < self.width) & (uv[..., 1] >= 0) & (uv[..., 1] < self.height)

    def depth_to_heightmap(self, depth_m: np.ndarray) -> np.ndarray:
        """Height above the table (m) of every pixel of a depth image (invalid depth 0 -> 0)."""
        h, w = depth_m.shape[:2]
        if (w, h) != (self.width, self.height):
            raise ValueError(f"depth image is {w}x{h}, camera is {self.width}x{self.height}")
        jj, ii = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
        uv = np.stack([ii + 0.5, jj + 0.5], axis=-1)
        pts = self.pixel_to_world(uv, depth_m)
        hm = pts[..., 2] - TABLE_Z
        hm[depth_m <= 0] = 0.0
        return np.clip(hm, 0.0, None)

    @property
    def meters_per_pixel_at_table(self) -> float:
        d = self.cam2world[2, 3] - TABLE_Z
        return float(d / self.K[0, 0])


@dataclass(frozen=True)
class WorkspaceGrid:
    """An orthographic top-down grid over the workspace (the Transporter's heightmap), ``size`` x ``size``.

    Row ``i`` is base x = x_high - (i + 0.5) * pixel_size (far side at the top, as in the scene camera),
    column ``j`` is base y = y_high - (j + 0.5) * pixel_size. (row, col) = -(x, y) + const keeps the
    handedness, so a yaw theta in the base frame is the angle theta + pi of the grid's (row, col)
    frame; a parallel-jaw yaw is defined modulo pi, so it is the same number.
    """

    size: int = DEFAULT_IMAGE_SIZE

    @property
    def pixel_size(self) -> float:
        return float(2 * WORKSPACE_HALF_EXTENT[0] / self.size)

    def base_to_pixel(self, xy_base) -> np.ndarray:
        """Base-frame xy (..., 2) -> continuous (row, col) (..., 2); pixel centres at integers + 0.5."""
        xy = np.asarray(xy_base, dtype=np.float64)
        return np.stack(
            [(WORKSPACE_HIGH_BASE[0] - xy[..., 0]) / self.pixel_size, (WORKSPACE_HIGH_BASE[1] - xy[..., 1]) / self.pixel_size], -1
        )

    def pixel_to_base(self, rc) -> np.ndarray:
        """(row, col) (..., 2) -> base xy: integer indices are taken at pixel centres, floats as continuous."""
        if np.issubdtype(np.asarray(rc).dtype, np.integer):
            rc = np.asarray(rc) + 0.5
        rc = np.asarray(rc, dtype=np.float64)
        return np.stack(
            [WORKSPACE_HIGH_BASE[0] - rc[..., 0] * self.pixel_size, WORKSPACE_HIGH_BASE[1] - rc[..., 1] * self.pixel_size], -1
        )

    def heightmap(
        self, rgb: np.ndarray, depth_m: np.ndarray, cam: "CameraGeometry", supersample: int = 2
    ) -> tuple[np.ndarray, np.ndarray]:
        """Reproject a camera's RGB-D into the grid: (size, size) heights above the table (m, the highest
        point per cell) and (size, size, 3) uint8 colours of those points. Each camera pixel is sampled
        ``supersample``^2 times so that the grid has no holes."""
        h, w = depth_m.shape
        k = supersample
        sub = (np.arange(k) + 0.5) / k
        jj, ii = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
        vv = (jj[:, :, None, None] + sub[None, None, :, None]) * np.ones((1, 1, 1, k))
        uu = (ii[:, :, None, None] + sub[None, None, None, :]) * np.ones((1, 1, k, 1))
        d = np.broadcast_to(depth_m[:, :, None, None], vv.shape)
        pts = cam.pixel_to_world(np.stack([uu, vv], -1), d)
        col = np.broadcast_to(rgb[:, :, None, None, :], vv.shape + (3,)).reshape(-1, 3)
        valid = d.reshape(-1) > 0
        pts, col = pts.reshape(-1, 3)[valid], col[valid]
        rc = np.floor(self.base_to_pixel(world_to_base(pts)[:, :2])).astype(int)
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < self.size) & (rc[:, 1] >= 0) & (rc[:, 1] < self.size)
        rc, z, col = rc[inside], np.clip(pts[inside, 2] - TABLE_Z, 0.0, None), col[inside]
        hm = np.zeros((self.size, self.size))
        cm = np.zeros((self.size, self.size, 3), np.uint8)
        order = np.argsort(z)  # the highest point of a cell is written last
        hm[rc[order, 0], rc[order, 1]] = z[order]
        cm[rc[order, 0], rc[order, 1]] = col[order]
        return hm, cm


def depth_to_meters(depth) -> np.ndarray:
    """ManiSkill camera depth (int16/uint16 millimetres, or float metres) to float metres."""
    d = np.asarray(depth)
    if d.ndim == 3 and d.shape[-1] == 1:
        d = d[..., 0]
    if np.issubdtype(d.dtype, np.integer):
        return d.astype(np.float64) / 1000.0
    return d.astype(np.float64)


def _np0(x) -> np.ndarray:
    if hasattr(x, "cpu"):
        x = x.cpu().numpy()
    x = np.asarray(x)
    return x[0] if x.ndim == 3 else x


# --------------------------------------------------------------------------- gripper poses
REST_TCP_BASE = np.array([0.3023, 0.0, 0.3172])
"""TCP position (base frame) at ``REST_QPOS``, measured in the simulator; its yaw is 0."""

TRAVEL_Z = 0.20
"""Default TCP height (above the table) when carrying an object: clears the tallest obstacle."""


def tcp_down_matrix(xyz_world, yaw: float) -> np.ndarray:
    """4x4 world pose of a top-down Panda TCP at ``xyz_world`` with gripper yaw ``yaw``.

    Yaw is the direction of the TCP x axis in the table plane; the fingers close along
    ``(sin yaw, -cos yaw)``, so yaw equal to an object's long-axis yaw grasps across its narrow side.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    T[:3, 3] = xyz_world
    return T


def wrap_half_pi(a):
    """Wrap angles to [-pi/2, pi/2): a parallel-jaw gripper is symmetric under a half turn."""
    return (np.asarray(a, dtype=np.float64) + np.pi / 2) % np.pi - np.pi / 2


def height_changes(
    cam: CameraGeometry, depth_m: np.ndarray, goal_depth_m: np.ndarray, threshold: float
) -> tuple[np.ndarray, np.ndarray]:
    """Where something leaves (the scene stands more than ``threshold`` m above the goal's) and where something
    arrives (the goal stands that much above the scene), from the current and goal depth images of ``cam``."""
    hm, ghm = cam.depth_to_heightmap(depth_m), cam.depth_to_heightmap(goal_depth_m)
    return hm > ghm + threshold, ghm > hm + threshold
