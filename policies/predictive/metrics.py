"""Image metrics on (..., 3, H, W) tensors in [0, 1]: PSNR (dB) and SSIM (Gaussian window 11, sigma 1.5)."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def psnr(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    mse = ((x - y) ** 2).flatten(-3).mean(-1).clamp_min(1e-10)
    return 10 * torch.log10(1.0 / mse)


def _window(size: int = 11, sigma: float = 1.5, channels: int = 3) -> torch.Tensor:
    g = torch.exp(-((torch.arange(size) - size // 2) ** 2).float() / (2 * sigma**2))
    g = g / g.sum()
    w = g[:, None] * g[None, :]
    return w.expand(channels, 1, size, size).contiguous()


WINDOW = 11


def ssim(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(...) mean SSIM of each image pair: the mean of ``ssim_map`` over its windows and channels."""
    shape = x.shape[:-3]
    return ssim_map(x.reshape(-1, *x.shape[-3:]), y.reshape(-1, *y.shape[-3:])).flatten(1).mean(1).reshape(shape)


def ssim_map(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) pairs -> (B, 3, H - 10, W - 10): the SSIM of every 11 x 11 window (valid positions only)."""
    y = y.reshape(-1, *y.shape[-3:])
    c = x.shape[1]
    w = _window(WINDOW, channels=c).to(x)
    mu_x = F.conv2d(x, w, groups=c)
    mu_y = F.conv2d(y, w, groups=c)
    sxx = F.conv2d(x * x, w, groups=c) - mu_x**2
    syy = F.conv2d(y * y, w, groups=c) - mu_y**2
    sxy = F.conv2d(x * y, w, groups=c) - mu_x * mu_y
    c1, c2 = 0.01**2, 0.03**2
    return ((2 * mu_x * mu_y + c1) * (2 * sxy + c2)) / ((mu_x**2 + mu_y**2 + c1) * (sxx + syy + c2))
