"""CVAE baseline: (I_0, high-level action) -> the last frame I_T, with the predictor's encoder/decoder."""

from __future__ import annotations

import torch
from torch import nn

from policies.predictive.config import PredictiveConfig
from policies.predictive.networks import Decoder, Encoder, kl_gaussians, tile


class CVAE(nn.Module):
    kind = "cvae"

    def __init__(self, cfg: PredictiveConfig):
        super().__init__()
        self.cfg = cfg
        C, Z, F, A = cfg.enc_channels[-1], cfg.z_channels, cfg.feat_size, cfg.high_action_dim
        self.encoder = Encoder(cfg.enc_channels)
        self.decoder = Decoder(cfg.enc_channels, C)
        self.posterior = nn.Sequential(nn.Conv2d(2 * C + A, cfg.hidden, 3, 1, 1), nn.LeakyReLU(0.2), nn.Conv2d(cfg.hidden, 2 * Z, 3, 1, 1))
        self.fuse = nn.Sequential(nn.Conv2d(C + Z + A, cfg.hidden, 3, 1, 1), nn.LeakyReLU(0.2), nn.Conv2d(cfg.hidden, C, 3, 1, 1))
        self.F = F

    def _decode(self, h0, skips, z, a):
        return self.decoder(self.fuse(torch.cat([h0, z, tile(a, self.F)], 1)), skips)

    def forward(self, frames: torch.Tensor, a_high: torch.Tensor, **_) -> dict:
        f0, fT = frames[:, 0], frames[:, -1]
        h0, skips = self.encoder(f0)
        hT, _ = self.encoder(fT)
        mu, lv = self.posterior(torch.cat([h0, hT, tile(a_high, self.F)], 1)).chunk(2, 1)
        lv = lv.clamp(-10, 10)
        z = mu + torch.randn_like(mu) * (0.5 * lv).exp()
        x = self._decode(h0, skips, z, a_high)
        mse = ((x - fT) ** 2).flatten(1).sum(1)
        kl = kl_gaussians(mu, lv, torch.zeros_like(mu), torch.zeros_like(lv))
        loss = (mse + self.cfg.beta * kl).mean()
        return dict(loss=loss, mse=mse.mean() / fT[0].numel(), kl=kl.mean(), preds=x[:, None])

    @torch.no_grad()
    def predict_last(self, frame0: torch.Tensor, a_high: torch.Tensor, noise: torch.Tensor | None = None,
                     generator: torch.Generator | None = None) -> torch.Tensor:
        B = frame0.shape[0]
        h0, skips = self.encoder(frame0)
        if noise is None:
            noise = torch.randn(B, self.cfg.z_channels, self.F, self.F, generator=generator, device=frame0.device)
        return self._decode(h0, skips, noise, a_high)
