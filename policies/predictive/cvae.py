"""CVAE baseline: (I_0, high-level action) -> the last frame I_T, with the predictor's encoder and
compositing decoder; z ~ N(0, I) at test time. With ``cfg.transport`` its decoder gets the same third
source as the predictor's: I_0 with the pick's pixels moved to the place."""

from __future__ import annotations

import torch
from torch import nn

from policies.predictive.config import PredictiveConfig
from policies.predictive.networks import CompositingDecoder, Encoder, coords, fuse_network, kl_gaussians, tile
from policies.predictive.transport import Transport, wrap_half_pi

HIGH_COND_DIM = 8 + 2  # pick and place (x, y, sin, cos) normalised, coordinates


def normalize_high_action(cfg: PredictiveConfig, a: torch.Tensor) -> torch.Tensor:
    """(B, 6) pick/place (x, y, theta) in the base frame -> (B, 8) at network scale."""
    c = torch.tensor(cfg.xy_center, dtype=a.dtype, device=a.device)
    parts = []
    for o in (0, 3):
        parts += [(a[:, o : o + 2] - c) / cfg.xy_scale, torch.sin(a[:, o + 2 : o + 3]), torch.cos(a[:, o + 2 : o + 3])]
    return torch.cat(parts, 1)


class CVAE(nn.Module):
    kind = "cvae"

    def __init__(self, cfg: PredictiveConfig):
        super().__init__()
        self.cfg = cfg
        C, Z, F, A = cfg.enc_channels[-1], cfg.z_channels, cfg.feat_size, HIGH_COND_DIM
        self.encoder = Encoder(cfg.enc_channels)
        self.decoder = CompositingDecoder(cfg.enc_channels, C, transport=cfg.transport)
        self.transport = Transport(cfg.image_size, cfg.transport_mask) if cfg.transport else None
        self.posterior = nn.Sequential(
            nn.Conv2d(2 * C + A, cfg.hidden, 3, 1, 1), nn.LeakyReLU(0.2), nn.Conv2d(cfg.hidden, 2 * Z, 3, 1, 1)
        )
        self.fuse = fuse_network(C + Z + A, 2 * cfg.hidden, C)
        self.F = F

    def _cond(self, a_high):
        v = normalize_high_action(self.cfg, a_high)
        return torch.cat([tile(v, self.F), coords(v.shape[0], self.F, v)], 1)

    def _moved(self, f0, a_high):
        """I_0 with the pick's pixels moved to the place (and the window there), or Nones."""
        if self.transport is None:
            return None, None
        src = a_high[:, 0:3]
        dst = torch.cat([a_high[:, 3:5], a_high[:, 2:3] + wrap_half_pi(a_high[:, 5:6] - a_high[:, 2:3])], 1)
        with torch.no_grad():  # no parameters and data inputs: nothing to differentiate
            return self.transport(f0, src, dst, torch.ones_like(a_high[:, 0], dtype=torch.bool))

    def _decode(self, f0, h0, skips, z, c, a_high):
        return self.decoder(self.fuse(torch.cat([h0, z, c], 1)), skips, f0, *self._moved(f0, a_high))

    def forward(self, frames: torch.Tensor, a_high: torch.Tensor, **_) -> dict:
        f0, fT = frames[:, 0], frames[:, -1]
        h0, skips = self.encoder(f0)
        hT, _ = self.encoder(fT)
        c = self._cond(a_high)
        mu, lv = self.posterior(torch.cat([h0, hT, c], 1)).chunk(2, 1)
        lv = lv.clamp(-10, 10)
        z = mu + torch.randn(mu.shape, dtype=mu.dtype).to(mu.device) * (0.5 * lv).exp()  # CPU draws on any device
        x = self._decode(f0, h0, skips, z, c, a_high)
        mse = ((x - fT) ** 2).flatten(1).sum(1)
        kl = kl_gaussians(mu, lv, torch.zeros_like(mu), torch.zeros_like(lv))
        loss = (mse + self.cfg.beta * kl).mean()
        return dict(loss=loss, mse=mse.mean() / fT[0].numel(), kl=kl.mean(), preds=x[:, None])

    @torch.no_grad()
    def predict_last(
        self,
        frame0: torch.Tensor,
        a_high: torch.Tensor,
        noise: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        B = frame0.shape[0]
        h0, skips = self.encoder(frame0)
        if noise is None:
            noise = torch.randn(B, self.cfg.z_channels, self.F, self.F, generator=generator).to(frame0.device)
        return self._decode(frame0, h0, skips, noise, self._cond(a_high), a_high)
