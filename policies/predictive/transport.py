"""Action-driven transport of I_0: the picked object moves with the gripper (a spatial transformer).

A pick-and-place moves the pixels of the grasped object rigidly with the gripper. The models' optional
third compositing source (``PredictiveConfig.transport``) is ``I_0`` warped by the rigid motion the
gripper made since it closed: translated by the gripper's displacement on the table and rotated by its
change of yaw about it, as the scene camera (``hl_tasks.geometry``) sees the table plane. It comes with
a window, a Gaussian around the place the transported grasp point is now. The network still decides
where to use it (its mask), so a grasp that misses can leave the object where it was; the transform
itself has no parameters (in the spirit of the spatial-transformer predictor of Finn et al. 2016, with
the transform given by the action instead of learned).

Poses are ``(x, y, theta)`` in the robot's base frame, as in the decomposer. With several grasps in a
sequence (babbling), the transport follows the latest one, from ``I_0``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from hl_tasks import geometry as G

WINDOW_SIGMA_M = 0.04
"""standard deviation of the window around the transported grasp point (metres on the table)"""
OBJECT_DIFF = (0.04, 0.10)
"""with ``mask_objects``: a transported pixel whose mean absolute RGB difference (0..1) from the table's colour
is below the first value is table (weight 0), above the second an object (weight 1), linear between"""


def table_to_normalized(image_size: int) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` with ``n = A @ xy_base + b``: a table point's image position in grid_sample's normalised
    coordinates (``align_corners=False``: -1 and 1 are the image's edges). Exact for the top-down scene
    camera, whose image plane is parallel to the table."""
    cam = G.CameraGeometry.scene_camera(image_size)
    pts = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]])
    world = G.base_to_world(np.concatenate([pts, np.zeros((3, 1))], 1))
    world[:, 2] = G.TABLE_Z
    uv, _ = cam.world_to_pixel(world)
    n = uv / np.array([cam.width, cam.height]) * 2 - 1
    A = np.stack([(n[1] - n[0]) / 0.1, (n[2] - n[0]) / 0.1], 1)
    b = n[0] - A @ pts[0]
    return A, b


def wrap_half_pi(a: torch.Tensor) -> torch.Tensor:
    """Angles to [-pi/2, pi/2) (a two-finger grasp is symmetric under a half turn): the torch form of
    ``hl_tasks.geometry.wrap_half_pi``."""
    return torch.remainder(a + torch.pi / 2, torch.pi) - torch.pi / 2


def grasp_poses(s0: torch.Tensor, a_low: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """For frames 1..T: the pose of the latest grasp ``src`` (B, T, 3), the pose the grasped object has
    now ``dst`` (B, T, 3) (the gripper's while closed, then frozen where it opened), and whether any grasp
    happened yet ``held`` (B, T) (before the first, ``src = dst``)."""
    pose = s0[:, None, :4] + torch.cumsum(a_low[..., :4], 1)  # keyframe after each step
    xyt = torch.cat([pose[..., :2], pose[..., 3:4]], -1)
    closed = a_low[..., 4] > 0.5
    src = xyt[:, 0].clone()
    dst = xyt[:, 0].clone()
    held = torch.zeros_like(closed[:, 0])
    was_closed = s0[:, 4] > 0.5
    srcs, dsts, helds = [], [], []
    for t in range(a_low.shape[1]):
        c = closed[:, t]
        new = c & ~was_closed
        src = torch.where(new[:, None], xyt[:, t], src)
        dst = torch.where(c[:, None], xyt[:, t], dst)
        held = held | c
        was_closed = c
        srcs.append(torch.where(held[:, None], src, xyt[:, t]))
        dsts.append(torch.where(held[:, None], dst, xyt[:, t]))
        helds.append(held)
    return torch.stack(srcs, 1), torch.stack(dsts, 1), torch.stack(helds, 1)


class Transport(torch.nn.Module):
    """``(image, src, dst, held) -> (warped image, window)``: ``image`` (B, 3, H, W) with the content at
    ``src`` moved rigidly to ``dst`` (B, 3 poses); the window (B, 1, H, W) is a Gaussian at ``dst``,
    zero where ``held`` is false. With ``mask_objects`` the window is also zero on the transported pixels
    that look like the table (its colour: the image's median, the table fills most of the view), so only
    the grasped object moves, not the table around it (a Gaussian alone pastes the pick's surroundings
    over the place: over a bowl, table grey)."""

    def __init__(self, image_size: int, mask_objects: bool = False):
        super().__init__()
        self.mask_objects = mask_objects
        A, b = table_to_normalized(image_size)
        self.register_buffer("A", torch.tensor(A, dtype=torch.float32), persistent=False)
        self.register_buffer("b", torch.tensor(b, dtype=torch.float32), persistent=False)
        self.size = image_size
        r = (torch.arange(image_size, dtype=torch.float32) + 0.5) / image_size * 2 - 1
        self.register_buffer("r", r, persistent=False)  # pixel centres, normalised
        self.sigma_n = float(WINDOW_SIGMA_M * np.abs(np.linalg.det(A)) ** 0.5)

    @staticmethod
    def table_colour(image: torch.Tensor) -> torch.Tensor:
        """(B, 3, 1, 1) the table's colour in each image: its median (the table fills most of the view)."""
        return image.flatten(2).median(-1).values[..., None, None]

    def forward(self, image, src, dst, held, table: torch.Tensor | None = None):
        """``table``: ``table_colour(image)`` where the caller transports the same image several times (with
        ``mask_objects``; None: computed here)."""
        A, b = self.A.to(image.dtype), self.b.to(image.dtype)
        d = dst[:, 2] - src[:, 2]
        c, s = torch.cos(-d), torch.sin(-d)
        R = torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)  # (B, 2, 2) rotation by -d
        M = A @ R @ torch.linalg.inv(A)  # output normalised coords -> input normalised coords
        off = -(M @ b) - (A @ R @ dst[:, :2, None])[..., 0] + src[:, :2] @ A.T + b
        theta = torch.cat([M, off[..., None]], -1)
        grid = F.affine_grid(theta, list(image.shape), align_corners=False)
        warped = F.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=False)
        centre = dst[:, :2] @ A.T + b  # (B, 2)
        r = self.r.to(image.dtype)
        gx = torch.exp(-0.5 * ((r[None] - centre[:, :1]) / self.sigma_n) ** 2) * held.to(image.dtype)[:, None]
        gy = torch.exp(-0.5 * ((r[None] - centre[:, 1:]) / self.sigma_n) ** 2)
        window = (gy[:, :, None] * gx[:, None, :])[:, None]  # separable Gaussian
        if self.mask_objects:
            table = self.table_colour(image) if table is None else table
            lo, hi = OBJECT_DIFF
            obj = ((warped - table).abs().mean(1, keepdim=True) - lo).div(hi - lo).clamp(0, 1)
            window = window * F.max_pool2d(obj, 3, stride=1, padding=1)  # one pixel of margin around the object
        return warped, window
