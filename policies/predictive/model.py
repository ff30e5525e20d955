"""SVG-LP-style action-conditioned video prediction of a decomposed pick-and-place.

Per step t = 1..T, with h_t = Enc(I_t) (an 8x8 feature map at 64x64) and c_{t-1} the conditioning map
(the decomposer's low-level action a_{t-1} and the gripper state s_{t-1} = s0 + sum a_0..t-2, broadcast
over the map, plus two coordinate channels so a convolution can relate the gripper's xy to places on
the map):

* posterior ``q(z_t | I_0..t, a_0..t-1)``: ConvLSTM over [h_t, c_{t-1}]
* learned prior ``p(z_t | I_0..t-1, a_0..t-1)``: ConvLSTM over [h_{t-1}, c_{t-1}]
* predictor: ConvLSTM over [h_{t-1}, z_t, c_{t-1}] -> g_t, and I_t = Dec(g_t, skips of I_0) composited
  over I_0 (``CompositingDecoder``); with ``cfg.transport`` also over I_0 moved by the grasp
  (``policies.predictive.transport``)

Loss: per-frame squared error summed over pixels and predicted frames (the last frame weighted by
``cfg.last_weight``, 1 by default), plus beta times KL(posterior || prior). Training is teacher-forced (the
previous true frame is the input), or with ``cfg.self_feed`` fed the model's own previous prediction, as in
the rollout. At test time z is drawn from the learned prior and the rollout is
autoregressive from I_0 (each predicted frame is encoded back).
"""

from __future__ import annotations

import torch
from torch import nn

from policies.predictive.config import PredictiveConfig
from policies.predictive.networks import CompositingDecoder, ConvLSTM, Encoder, GaussianConvLSTM, coords, kl_gaussians, tile
from policies.predictive.transport import Transport, grasp_poses


def gripper_states(s0: torch.Tensor, a_low: torch.Tensor) -> torch.Tensor:
    """(B, T, 5) state before each low-level action: s0 + cumulative displacements; gripper = last command."""
    cum = torch.cumsum(a_low[..., :4], dim=1)
    pos = torch.cat([s0[:, None, :4], s0[:, None, :4] + cum[:, :-1]], dim=1)
    grip = torch.cat([s0[:, None, 4:], a_low[:, :-1, 4:]], dim=1)
    return torch.cat([pos, grip], dim=-1)


def normalize_conditioning(cfg: PredictiveConfig, a: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """[a, s] (..., 10) -> network scale: displacements / delta_scale, xy centred on the workspace."""
    c = torch.tensor(cfg.xy_center, dtype=s.dtype, device=s.device)
    s = torch.cat(
        [(s[..., :2] - c) / cfg.xy_scale, s[..., 2:3] / cfg.xy_scale, torch.sin(s[..., 3:4]), torch.cos(s[..., 3:4]), s[..., 4:]],
        -1,
    )
    a = torch.cat([a[..., :4] / cfg.delta_scale, a[..., 4:]], -1)
    return torch.cat([a, s], -1)


COND_DIM = 5 + 6 + 2  # action, normalised state (theta as sin/cos), coordinates


class SVGPredictor(nn.Module):
    kind = "svg"

    def __init__(self, cfg: PredictiveConfig):
        super().__init__()
        self.cfg = cfg
        C, H, Z, F = cfg.enc_channels[-1], cfg.hidden, cfg.z_channels, cfg.feat_size
        D = COND_DIM
        self.encoder = Encoder(cfg.enc_channels)
        self.decoder = CompositingDecoder(cfg.enc_channels, C, transport=cfg.transport)
        self.transport = Transport(cfg.image_size, cfg.transport_mask) if cfg.transport else None
        self.predictor = ConvLSTM(C + Z + D, H, C, layers=2)
        Hz = max(8, H // 2)  # the latent networks are smaller than the predictor, as in SVG-LP
        self.posterior = GaussianConvLSTM(C + D, Hz, Z)
        self.prior = GaussianConvLSTM(C + D, Hz, Z)
        self.F = F

    def _grasps(self, s0: torch.Tensor, a_low: torch.Tensor):
        """``grasp_poses`` (src, dst, held) of frames 1..T for the transport; None without it."""
        if self.transport is None:
            return None
        with torch.no_grad():  # data inputs only: nothing to differentiate
            return grasp_poses(s0, a_low)

    def _conds(self, s0: torch.Tensor, a_low: torch.Tensor, grasps) -> torch.Tensor:
        """The conditioning maps of steps 1..T, (B, T, D, F, F): the low-level action and the gripper state before
        it, broadcast, and two coordinate channels."""
        B, T = a_low.shape[:2]
        v = normalize_conditioning(self.cfg, a_low, gripper_states(s0, a_low)).flatten(0, 1)
        parts = [tile(v, self.F), coords(B * T, self.F, v)]
        return torch.cat(parts, 1).unflatten(0, (B, T))

    def _transported(self, frame0: torch.Tensor, grasps):
        """I_0 moved with the grasp and its window for frames t = 1..T, (B, T, 3, H, W) and (B, T, 1, H, W), all
        T warps in one batch; None without ``cfg.transport``."""
        if self.transport is None:
            return None
        src, dst, held = grasps
        B, T = src.shape[:2]
        with torch.no_grad():  # no parameters and data inputs: nothing to differentiate
            rep = lambda x: x[:, None].expand(-1, T, *x.shape[1:]).flatten(0, 1)  # noqa: E731 (B, ...) -> (B*T, ...)
            table = rep(self.transport.table_colour(frame0)) if self.transport.mask_objects else None  # once, not per frame
            warped, window = self.transport(rep(frame0), src.flatten(0, 1), dst.flatten(0, 1), held.flatten(0, 1), table)
            return warped.unflatten(0, (B, T)), window.unflatten(0, (B, T))

    @staticmethod
    def _at(moved, t: int) -> tuple:
        """The decoder's transport inputs of frame t + 1 (an index into ``_transported``'s output), or none."""
        return () if moved is None else (moved[0][:, t], moved[1][:, t])

    def forward(self, frames: torch.Tensor, s0: torch.Tensor, a_low: torch.Tensor, stepwise: bool = False) -> dict:
        """A training pass over a batch of sequences; returns the loss terms and the reconstructions.

        Teacher-forced (the default), every network's inputs are known in advance: the posterior, the prior
        and the predictor run over the whole sequence layer by layer (``ConvLSTM.forward_sequence``) and the
        decoder, the transport and the loss run once over all B x T frames. That gives the same numbers as
        stepping through the sequence (``stepwise=True``) in fewer and larger operations. With
        ``cfg.self_feed`` each prediction is encoded back for the next step, so the pass is step by step."""
        B, K = frames.shape[:2]
        T = K - 1
        grasps = self._grasps(s0, a_low)
        conds = self._conds(s0, a_low, grasps)
        hs, sk = self.encoder(frames.flatten(0, 1))
        feats = hs.unflatten(0, (B, K))
        skips = [s.unflatten(0, (B, K))[:, 0] for s in sk]
        f0 = frames[:, 0]
        moved = self._transported(f0, grasps)
        # the posterior's noise, one draw per step in step order: (B, T, Z, F, F)
        # drawn on the CPU whatever the device, so a seed gives the same noise everywhere
        noise = torch.randn(T, B, self.cfg.z_channels, self.F, self.F, dtype=frames.dtype).to(frames.device).transpose(0, 1)
        if stepwise or self.cfg.self_feed:
            preds, kl = self._stepwise(feats, skips, f0, moved, conds, noise)
        else:
            mu_q, lv_q = self.posterior.forward_sequence(torch.cat([feats[:, 1:], conds], 2))
            mu_p, lv_p = self.prior.forward_sequence(torch.cat([feats[:, :-1], conds], 2))
            z = mu_q + noise * (0.5 * lv_q).exp()
            g = self.predictor.forward_sequence(torch.cat([feats[:, :-1], z, conds], 2))
            kl = kl_gaussians(mu_q, lv_q, mu_p, lv_p)  # summed over the steps too
            extra = [m.flatten(0, 1) for m in moved] if moved is not None else []
            background = f0[:, None].expand(-1, T, -1, -1, -1).flatten(0, 1)
            preds = self.decoder(g.flatten(0, 1), None, background, *extra, context=self.decoder.context(skips)).unflatten(
                0, (B, T)
            )
        target = frames[:, 1:]
        err = ((preds - target) ** 2).flatten(2).sum(2)  # (B, T)
        mse = err.sum(1)
        w = torch.ones(T, dtype=err.dtype, device=err.device)
        w[-1] = self.cfg.last_weight
        loss = ((err * w).sum(1) + self.cfg.beta * kl).mean()
        return dict(loss=loss, mse=mse.mean() / (T * frames[0, 0].numel()), kl=kl.mean(), preds=preds)

    def _stepwise(self, feats, skips, f0, moved, conds, noise):
        """The training pass one step at a time: the predictions (B, T, 3, H, W) and the KL summed over steps (B,)."""
        T = conds.shape[1]
        feats = feats.unbind(1)  # one unbind: its backward is one stack, not K zero-filled copies
        ctx = self.decoder.context(skips)  # I_0's share of the decoder, once for all T frames
        sp = sq = sg = None
        kl, preds = 0.0, []
        h_prev = feats[0]
        for t in range(1, T + 1):
            c = conds[:, t - 1]
            mu_q, lv_q, sq = self.posterior(torch.cat([feats[t], c], 1), sq)
            mu_p, lv_p, sp = self.prior(torch.cat([h_prev, c], 1), sp)
            z = mu_q + noise[:, t - 1] * (0.5 * lv_q).exp()
            g, sg = self.predictor(torch.cat([h_prev, z, c], 1), sg)
            kl = kl + kl_gaussians(mu_q, lv_q, mu_p, lv_p)
            x = self.decoder(g, None, f0, *self._at(moved, t - 1), context=ctx)
            preds.append(x)
            # the next step's input: the true frame (teacher forcing) or this prediction (cfg.self_feed)
            h_prev = self.encoder(x)[0] if self.cfg.self_feed and t < T else feats[t]
        return torch.stack(preds, 1), kl

    def sample_noise(self, batch: int, T: int, generator: torch.Generator | None = None, device=None) -> torch.Tensor:
        """Standard-normal noise (B, T, Z, F, F) for ``rollout`` (one draw per sample and step), drawn on the CPU
        (``generator`` is a CPU generator) and moved to ``device``: the same draws on every device."""
        return torch.randn(batch, T, self.cfg.z_channels, self.F, self.F, generator=generator).to(device or "cpu")

    @torch.no_grad()
    def rollout(
        self,
        frame0: torch.Tensor,
        s0: torch.Tensor,
        a_low: torch.Tensor,
        noise: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
        last_only: bool = False,
    ) -> torch.Tensor:
        """Predict I_1..I_T from I_0 (B, 3, H, W) and the decomposition; returns (B, T + 1, 3, H, W)
        (or only I_T, (B, 3, H, W), with ``last_only``, which the planner uses to save memory).

        z_t ~ learned prior (``mu + sigma * noise``). Any batch size: the planner rolls out hundreds of
        candidate actions at once.
        """
        B, T = a_low.shape[:2]
        if noise is None:
            noise = self.sample_noise(B, T, generator, frame0.device)
        grasps = self._grasps(s0, a_low)
        conds = self._conds(s0, a_low, grasps)
        h, skips = self.encoder(frame0)
        out = [frame0]
        sp = sg = None
        x = frame0
        moved = self._transported(frame0, grasps)
        ctx = self.decoder.context(skips)  # I_0's share of the decoder, once for all T frames
        for t in range(1, T + 1):
            c = conds[:, t - 1]
            mu_p, lv_p, sp = self.prior(torch.cat([h, c], 1), sp)
            z = mu_p + noise[:, t - 1] * (0.5 * lv_p).exp()
            g, sg = self.predictor(torch.cat([h, z, c], 1), sg)
            x = self.decoder(g, None, frame0, *self._at(moved, t - 1), context=ctx)
            if not last_only:
                out.append(x)
            if t < T:
                h, _ = self.encoder(x)
        return x if last_only else torch.stack(out, 1)
