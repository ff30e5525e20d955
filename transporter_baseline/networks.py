"""The Transporter's networks: fully convolutional, stride 1 (translation-equivariant by construction),
with rotations applied to the input as in the published model.

Inputs are (B, 4, H, W): RGB minus the image's median colour (the table) and the height, scaled, so
the empty table is zero and zero padding continues it (a shifted object gives a shifted output).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

IN_CHANNELS = 4


class _Res(nn.Module):
    def __init__(self, c: int, dilation: int):
        super().__init__()
        self.a = nn.Conv2d(c, c, 3, 1, dilation, dilation=dilation)
        self.b = nn.Conv2d(c, c, 3, 1, 1)

    def forward(self, x):
        return F.relu(x + self.b(F.relu(self.a(x))))


class FCN(nn.Module):
    """Stride-1 residual FCN with dilations 1, 2, 4, ... (receptive field about the whole heightmap)."""

    def __init__(self, c_in: int, width: int, blocks: int, c_out: int):
        super().__init__()
        self.inp = nn.Conv2d(c_in, width, 3, 1, 1)
        self.blocks = nn.Sequential(*[_Res(width, 2 ** (i % 4)) for i in range(blocks)])
        self.out = nn.Conv2d(width, c_out, 1)

    def forward(self, x):
        return self.out(self.blocks(F.relu(self.inp(x))))


def rotate(x: torch.Tensor, angles: torch.Tensor, center: torch.Tensor | None = None) -> torch.Tensor:
    """Rotate images (N, C, H, W) by ``angles`` (N,) radians (counter-clockwise in (row, col) =
    (y-down, x-right) display terms) about ``center`` (N, 2) (row, col) continuous coordinates
    (default: the image centre); outside is zero. Multiples of pi/2 about the centre are exact."""
    N, _, H, W = x.shape
    if center is None:
        center = x.new_tensor([H / 2, W / 2]).expand(N, 2)
    c, s = torch.cos(angles), torch.sin(angles)
    # output pixel p -> sample the input at R^-1 (p - center) + center, in normalised coordinates
    cy = center[:, 0] / H * 2 - 1
    cx = center[:, 1] / W * 2 - 1
    theta = torch.zeros(N, 2, 3, dtype=x.dtype, device=x.device)
    # grid (x, y) normalised; with square images the rotation is the same in normalised units
    theta[:, 0, 0], theta[:, 0, 1] = c, -s
    theta[:, 1, 0], theta[:, 1, 1] = s, c
    theta[:, 0, 2] = cx - (c * cx - s * cy)
    theta[:, 1, 2] = cy - (s * cx + c * cy)
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    return F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)


class Attention(nn.Module):
    """Pick scores (B, R, H, W) over R gripper yaws: the FCN runs on the input rotated by each yaw
    and its output is rotated back (ravens' rotated attention)."""

    def __init__(self, cfg, c_in: int = IN_CHANNELS, goal: bool = False):
        super().__init__()
        self.R = cfg.pick_rotations
        self.fcn = FCN(c_in, cfg.width, cfg.blocks, cfg.width if goal else 1)
        self.goal_fcn = FCN(c_in, cfg.width, cfg.blocks, cfg.width) if goal else None
        self.head = nn.Conv2d(cfg.width, 1, 1) if goal else None

    def angles(self, device=None) -> torch.Tensor:
        return torch.arange(self.R, device=device, dtype=torch.float32) * (math.pi / self.R)

    def forward(self, x: torch.Tensor, goal: torch.Tensor | None = None) -> torch.Tensor:
        B, C, H, W = x.shape
        a = self.angles(x.device).repeat(B)  # (B*R,)
        xr = rotate(x.repeat_interleave(self.R, 0), a)
        f = self.fcn(xr)
        if self.goal_fcn is not None:
            f = self.head(f * self.goal_fcn(rotate(goal.repeat_interleave(self.R, 0), a)))
        return rotate(f, -a).view(B, self.R, H, W)


class Transport(nn.Module):
    """Place scores (B, R, H, W) over R relative yaws: the features of a crop around the pick, rotated
    by each yaw (query), cross-correlated with the features of the whole scene (key)."""

    def __init__(self, cfg, c_in: int = IN_CHANNELS, goal: bool = False):
        super().__init__()
        if cfg.crop % 2 != 1:
            raise ValueError(f"the transport crop must be odd, got {cfg.crop}")
        self.R, self.crop = cfg.place_rotations, cfg.crop
        self.key = FCN(c_in, cfg.width, cfg.blocks, cfg.features)
        self.query = FCN(c_in, cfg.width, cfg.blocks, cfg.features)
        self.goal_key = FCN(c_in, cfg.width, cfg.blocks, cfg.features) if goal else None
        self.goal_query = FCN(c_in, cfg.width, cfg.blocks, cfg.features) if goal else None

    def angles(self, device=None) -> torch.Tensor:
        return torch.arange(self.R, device=device, dtype=torch.float32) * (2 * math.pi / self.R)

    def _crops(self, x: torch.Tensor, pick_rc: torch.Tensor) -> torch.Tensor:
        """(B*R, C, crop, crop): the scene rotated by each yaw about the pick, cropped around it."""
        B, C, H, W = x.shape
        a = self.angles(x.device).repeat(B)
        centre = (pick_rc.float() + 0.5).repeat_interleave(self.R, 0)
        xr = rotate(x.repeat_interleave(self.R, 0), a, centre)
        p = self.crop // 2
        xr = F.pad(xr, (p, p, p, p))
        r = pick_rc[:, 0].long().repeat_interleave(self.R) + p
        c = pick_rc[:, 1].long().repeat_interleave(self.R) + p
        idx = torch.arange(-p, p + 1, device=x.device)
        rows = (r[:, None] + idx[None])[:, :, None].expand(-1, -1, self.crop)
        cols = (c[:, None] + idx[None])[:, None, :].expand(-1, self.crop, -1)
        n = torch.arange(xr.shape[0], device=x.device)[:, None, None]
        return xr.permute(0, 2, 3, 1)[n, rows, cols].permute(0, 3, 1, 2)

    def forward(self, x: torch.Tensor, pick_rc: torch.Tensor, goal: torch.Tensor | None = None) -> torch.Tensor:
        B, C, H, W = x.shape
        p = self.crop // 2
        key = self.key(F.pad(x, (p, p, p, p)))
        q = self.query(self._crops(x, pick_rc))
        if self.goal_key is not None:
            key = key * self.goal_key(F.pad(goal, (p, p, p, p)))
            q = q * self.goal_query(self._crops(goal, pick_rc))
        return correlate(key, q.view(B, self.R, -1, self.crop, self.crop), H, W)


def correlate(key: torch.Tensor, kernels: torch.Tensor, H: int, W: int) -> torch.Tensor:
    """Cross-correlation of each sample's key (B, F, H + k - 1, W + k - 1) with its R kernels
    (B, R, F, k, k) -> (B, R, H, W), through the FFT (on the CPU, the backward pass of the equivalent
    grouped convolution with 25x25 kernels is about 100x slower)."""
    n1, n2 = key.shape[-2:]
    kf = torch.fft.rfft2(key, s=(n1, n2))
    qf = torch.fft.rfft2(kernels, s=(n1, n2))
    out = torch.fft.irfft2((kf[:, None] * qf.conj()).sum(2), s=(n1, n2))
    return out[..., :H, :W]
