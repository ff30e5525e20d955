"""Speed of the predictive model on the CPU, beside an SVG-LP reference of about the same size.

    python benchmarks/predictive_speed.py [--config small] [--transport] [--transport-mask] [--self-feed] [--threads 2] [--json FILE]

Measures training sequences per second (21 frames, batch 16, forward + backward + Adam step) and the
time of one batched prior rollout of 200 candidates x 20 frames (ours teacher-forced, as the study trains,
unless ``--self-feed``: then step by step on its own predictions), for
1. ``policies.predictive.SVGPredictor`` (convolutional-LSTM predictor, prior and posterior on the
   8x8 feature maps, actions and gripper states broadcast over the maps, the compositing decoder whose
   convolutions all run at half resolution or less), and
2. an SVG-LP reference (Denton & Fergus 2018, as published: the same encoder widths and image size,
   the DCGAN decoder of 4x4 transposed convolutions with skips, the encoder ending in a 128-vector,
   linear LSTMs for the predictor (2 x 192), prior and posterior, the actions concatenated to the
   predictor's input);
and prints the ratios. The parameter counts differ (the reference's linear layers to and from the
8x8x64 map hold most of its 2.5 M); both are printed. Targets (issue 5): rollout under 5 s on 2 cores; training at least as fast per
sequence as the reference.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import nn

from policies.predictive import PRESETS, SVGPredictor
from policies.predictive.networks import DCGANDecoder, Encoder


class _LSTM(nn.Module):
    def __init__(self, d_in, d_hidden, d_out, layers):
        super().__init__()
        self.embed = nn.Linear(d_in, d_hidden)
        self.cells = nn.ModuleList(nn.LSTMCell(d_hidden, d_hidden) for _ in range(layers))
        self.out = nn.Linear(d_hidden, d_out)

    def forward(self, x, state):
        state = state or [None] * len(self.cells)
        h = self.embed(x)
        new = []
        for c, s in zip(self.cells, state):
            h, cc = c(h, s)
            new.append((h, cc))
            h = h
        return self.out(h), new


class SVGLPReference(nn.Module):
    """SVG-LP with linear LSTMs and actions concatenated to the predictor input."""

    def __init__(self, channels=(16, 32, 64), g_dim=128, hidden=192, z_dim=10, a_dim=10):
        super().__init__()
        self.encoder = Encoder(channels)
        self.to_vec = nn.Linear(channels[-1] * 64, g_dim)
        self.from_vec = nn.Linear(g_dim, channels[-1] * 64)
        self.decoder = DCGANDecoder(channels, channels[-1])
        self.predictor = _LSTM(g_dim + z_dim + a_dim, hidden, g_dim, 2)
        self.posterior = _LSTM(g_dim, hidden, 2 * z_dim, 1)
        self.prior = _LSTM(g_dim, hidden, 2 * z_dim, 1)
        self.c, self.z_dim = channels[-1], z_dim

    def enc(self, x):
        h, s = self.encoder(x)
        return torch.tanh(self.to_vec(h.flatten(1))), s

    def dec(self, g, skips):
        return self.decoder(self.from_vec(g).view(-1, self.c, 8, 8), skips)

    def forward(self, frames, a):
        T = a.shape[1]
        feats = []
        skips = None
        for t in range(T + 1):
            g, s = self.enc(frames[:, t])
            feats.append(g)
            skips = s if t == 0 else skips
        sp = sq = sg = None
        loss = 0.0
        for t in range(1, T + 1):
            q, sq = self.posterior(feats[t], sq)
            p, sp = self.prior(feats[t - 1], sp)
            mu, lv = q.chunk(2, 1)
            mp, lp = p.chunk(2, 1)
            z = mu + torch.randn_like(mu) * (0.5 * lv).exp()
            g, sg = self.predictor(torch.cat([feats[t - 1], z, a[:, t - 1]], 1), sg)
            x = self.dec(g, skips)
            kl = 0.5 * (lp - lv + (lv.exp() + (mu - mp) ** 2) / lp.exp() - 1).sum(1)
            loss = loss + ((x - frames[:, t]) ** 2).flatten(1).sum(1) + 1e-4 * kl
        return loss.mean()

    @torch.no_grad()
    def rollout(self, f0, a):
        g, skips = self.enc(f0)
        sp = sg = None
        for t in range(a.shape[1]):
            p, sp = self.prior(g, sp)
            mp, lp = p.chunk(2, 1)
            z = mp + torch.randn_like(mp) * (0.5 * lp).exp()
            h, sg = self.predictor(torch.cat([g, z, a[:, t]], 1), sg)
            x = self.dec(h, skips)
            g, _ = self.enc(x)
        return x


def params(m):
    return sum(p.numel() for p in m.parameters())


def train_speed(step_fn, model, batch=16, T=20, iters=4):
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    frames, s0, a = torch.rand(batch, T + 1, 3, 64, 64), torch.rand(batch, 5), torch.rand(batch, T, 5)
    step_fn(model, frames, s0, a).backward()  # warm-up
    t = time.perf_counter()
    for _ in range(iters):
        opt.zero_grad()
        step_fn(model, frames, s0, a).backward()
        opt.step()
    return batch * iters / (time.perf_counter() - t)


def rollout_seconds(fn, n=200, T=20):
    f0, s0, a = torch.rand(n, 3, 64, 64), torch.rand(n, 5), torch.rand(n, T, 5)
    t = time.perf_counter()
    fn(f0, s0, a)
    return time.perf_counter() - t


@dataclass
class Args:
    config: str = "small"
    transport: bool = False
    """measure our model with the transport source (``PredictiveConfig.transport``, the shipped model's)"""
    transport_mask: bool = False
    """with ``--transport``: its object-masked window too (``PredictiveConfig.transport_mask``, the shipped model's)"""
    self_feed: bool = False
    """measure our model's training with ``PredictiveConfig.self_feed`` (each prediction encoded back, step by step;
    the shipped model's last fine-tuning stages) instead of teacher forcing"""
    threads: int = 2
    repeats: int = 3
    """measurements of each figure, ours and the reference interleaved; the medians are reported (a shared
    virtual machine's timings vary by tens of percent from one run to the next)"""
    json: str = ""


def main(args: Args) -> dict:
    if args.repeats < 1:
        raise SystemExit("error: --repeats must be at least 1")
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.transport_mask and not args.transport:
        raise SystemExit("error: --transport-mask needs --transport (the mask is part of the transport source)")
    ours = SVGPredictor(
        replace(PRESETS[args.config], transport=args.transport, transport_mask=args.transport_mask, self_feed=args.self_feed)
    )
    ref = SVGLPReference()
    ref_step = lambda m, f, s, a: m(f, torch.cat([a, s[:, None].expand(-1, a.shape[1], -1)], -1))  # noqa: E731
    runs = {k: [] for k in ("ours_train", "ref_train", "ours_roll", "ref_roll")}
    for _ in range(args.repeats):
        ours.train()
        ref.train()
        runs["ours_train"].append(train_speed(lambda m, f, s, a: m(f, s, a)["loss"], ours))
        runs["ref_train"].append(train_speed(ref_step, ref))
        ours.eval()
        ref.eval()
        runs["ours_roll"].append(rollout_seconds(lambda f, s, a: ours.rollout(f, s, a)))
        runs["ref_roll"].append(
            rollout_seconds(lambda f, s, a: ref.rollout(f, torch.cat([a, s[:, None].expand(-1, a.shape[1], -1)], -1)))
        )
    med = {k: float(np.median(v)) for k, v in runs.items()}
    ours_train, ref_train, ours_roll, ref_roll = med["ours_train"], med["ref_train"], med["ours_roll"], med["ref_roll"]
    out = dict(
        threads=args.threads,
        config=args.config,
        transport=args.transport,
        transport_mask=args.transport_mask,
        self_feed=args.self_feed,
        repeats=args.repeats,
        ours_params=params(ours),
        reference_params=params(ref),
        ours_train_seq_per_s=ours_train,
        reference_train_seq_per_s=ref_train,
        train_ratio=ours_train / ref_train,
        ours_rollout_200x20_s=ours_roll,
        reference_rollout_200x20_s=ref_roll,
        rollout_ratio=ours_roll / ref_roll,
        all_runs=runs,
        # the machine's speed drifts during a run: each repeat's ours / reference, measured back to back
        train_ratio_paired=[o / r for o, r in zip(runs["ours_train"], runs["ref_train"])],
    )
    print(f"parameters: ours {out['ours_params']:,}, SVG-LP reference {out['reference_params']:,}")
    print(
        f"training (batch 16, 21 frames; median of {args.repeats}): ours {ours_train:.1f} seq/s, reference {ref_train:.1f} seq/s, "
        f"ratio {out['train_ratio']:.2f} (per repeat: median {np.median(out['train_ratio_paired']):.2f}, "
        f"range {min(out['train_ratio_paired']):.2f}-{max(out['train_ratio_paired']):.2f})"
    )
    print(
        f"rollout 200 x 20 frames (median of {args.repeats}): ours {ours_roll:.2f} s, reference {ref_roll:.2f} s, ratio {out['rollout_ratio']:.2f}"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return out


if __name__ == "__main__":
    import tyro

    main(tyro.cli(Args, description=__doc__))
