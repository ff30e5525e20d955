"""SVG-LP-style action-conditioned video prediction of a decomposed pick-and-place.

Per step t = 1..T, with h_t = Enc(I_t) (an 8x8 feature map at 64x64):

* posterior ``q(z_t | I_0..t, a_0..t-1)``: ConvLSTM over [h_t, a_{t-1}, s_{t-1}]
* learned prior ``p(z_t | I_0..t-1, a_0..t-1)``: ConvLSTM over [h_{t-1}, a_{t-1}, s_{t-1}]
* predictor: ConvLSTM over [h_{t-1}, z_t, a_{t-1}, s_{t-1}] -> g_t, and I_t = Dec(g_t, skips of I_0)

where ``a_{t-1}`` is the decomposer's low-level action and ``s_{t-1} = s0 + sum a_0..t-2`` the gripper
state it starts from, both broadcast over the feature map. Loss: per-frame MSE summed over pixels and
predicted frames, plus beta times KL(posterior || prior). At test time z is drawn from the learned
prior and the rollout is autoregressive from I_0 (the predicted frame is encoded back).
"""

from __future__ import annotations

import torch
from torch import nn

from policies.predictive.config import PredictiveConfig
from policies.predictive.networks import ConvLSTM, Decoder, Encoder, GaussianConvLSTM, kl_gaussians, tile


def gripper_states(s0: torch.Tensor, a_low: torch.Tensor) -> torch.Tensor:
    """(B, T, 5) state before each low-level action: s0 + cumulative displacements; gripper = last command."""
    cum = torch.cumsum(a_low[..., :4], dim=1)
    pos = torch.cat([s0[:, None, :4], s0[:, None, :4] + cum[:, :-1]], dim=1)
    grip = torch.cat([s0[:, None, 4:], a_low[:, :-1, 4:]], dim=1)
    return torch.cat([pos, grip], dim=-1)


class SVGPredictor(nn.Module):
    kind = "svg"

    def __init__(self, cfg: PredictiveConfig):
        super().__init__()
        self.cfg = cfg
        C, H, Z, F = cfg.enc_channels[-1], cfg.hidden, cfg.z_channels, cfg.feat_size
        cond = cfg.action_dim + cfg.state_dim
        self.encoder = Encoder(cfg.enc_channels)
        self.decoder = Decoder(cfg.enc_channels, C)
        self.predictor = ConvLSTM(C + Z + cond, H, C, layers=2)
        self.posterior = GaussianConvLSTM(C + cond, H, Z)
        self.prior = GaussianConvLSTM(C + cond, H, Z)
        self.F = F

    def _cond(self, a_t, s_t):
        return tile(torch.cat([a_t, s_t], dim=-1), self.F)

    def forward(self, frames: torch.Tensor, s0: torch.Tensor, a_low: torch.Tensor) -> dict:
        """Teacher-forced pass over a batch of sequences; returns the loss terms and the reconstructions."""
        B, K = frames.shape[:2]
        T = K - 1
        states = gripper_states(s0, a_low)
        feats, skips = [], None
        for t in range(K):
            h, sk = self.encoder(frames[:, t])
            feats.append(h)
            if t == 0:
                skips = sk
        sp = sq = sg = None
        mse, kl, preds = 0.0, 0.0, []
        for t in range(1, T + 1):
            c = self._cond(a_low[:, t - 1], states[:, t - 1])
            mu_q, lv_q, sq = self.posterior(torch.cat([feats[t], c], 1), sq)
            mu_p, lv_p, sp = self.prior(torch.cat([feats[t - 1], c], 1), sp)
            z = mu_q + torch.randn_like(mu_q) * (0.5 * lv_q).exp()
            g, sg = self.predictor(torch.cat([feats[t - 1], z, c], 1), sg)
            x = self.decoder(g, skips)
            preds.append(x)
            mse = mse + ((x - frames[:, t]) ** 2).flatten(1).sum(1)
            kl = kl + kl_gaussians(mu_q, lv_q, mu_p, lv_p)
        loss = (mse + self.cfg.beta * kl).mean()
        return dict(loss=loss, mse=mse.mean() / (T * frames[0, 0].numel()), kl=kl.mean(), preds=torch.stack(preds, 1))

    def sample_noise(self, batch: int, T: int, generator: torch.Generator | None = None, device=None) -> torch.Tensor:
        """Standard-normal noise (B, T, Z, F, F) for ``rollout`` (one draw per sample and step)."""
        return torch.randn(batch, T, self.cfg.z_channels, self.F, self.F, generator=generator, device=device)

    @torch.no_grad()
    def rollout(self, frame0: torch.Tensor, s0: torch.Tensor, a_low: torch.Tensor, noise: torch.Tensor | None = None,
                generator: torch.Generator | None = None) -> torch.Tensor:
        """Predict I_1..I_T from I_0 (B, 3, H, W) and the decomposition; returns (B, T + 1, 3, H, W).

        z_t ~ learned prior (``mu + sigma * noise``). Any batch size: the planner rolls out hundreds of
        candidate actions at once.
        """
        B, T = a_low.shape[:2]
        if noise is None:
            noise = self.sample_noise(B, T, generator, frame0.device)
        states = gripper_states(s0, a_low)
        h, skips = self.encoder(frame0)
        out = [frame0]
        sp = sg = None
        for t in range(1, T + 1):
            c = self._cond(a_low[:, t - 1], states[:, t - 1])
            mu_p, lv_p, sp = self.prior(torch.cat([h, c], 1), sp)
            z = mu_p + noise[:, t - 1] * (0.5 * lv_p).exp()
            g, sg = self.predictor(torch.cat([h, z, c], 1), sg)
            x = self.decoder(g, skips)
            out.append(x)
            h, _ = self.encoder(x)
        return torch.stack(out, 1)
