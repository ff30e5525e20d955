"""Building blocks: a convolutional encoder/decoder with skips, and convolutional LSTMs.

No layer depends on the batch (GroupNorm, not BatchNorm), so a batched rollout equals a loop over
its samples.
"""

from __future__ import annotations

import torch
from torch import nn


def _block(cin: int, cout: int, down: bool) -> nn.Sequential:
    conv = nn.Conv2d(cin, cout, 4, 2, 1) if down else nn.ConvTranspose2d(cin, cout, 4, 2, 1)
    return nn.Sequential(conv, nn.GroupNorm(min(8, cout), cout), nn.LeakyReLU(0.2, inplace=True))


class Encoder(nn.Module):
    """(B, 3, H, W) in [0, 1] -> feature map (B, C, H/2^k, W/2^k) and the skip maps of every level."""

    def __init__(self, channels: tuple[int, ...]):
        super().__init__()
        cs = (3,) + tuple(channels)
        self.blocks = nn.ModuleList(_block(cs[i], cs[i + 1], True) for i in range(len(channels)))

    def forward(self, x: torch.Tensor):
        skips = []
        h = x * 2 - 1
        for b in self.blocks:
            h = b(h)
            skips.append(h)
        return h, skips


class DCGANDecoder(nn.Module):
    """The published SVG decoder: 4x4 transposed convolutions with the encoder's skips.

    Feature map (B, C_in, h, w) + skips -> image (B, 3, H, W) in [0, 1]. Kept for the SVG-LP reference
    of ``benchmarks/predictive_speed.py``; the models of this package use ``CompositingDecoder``.
    """

    def __init__(self, channels: tuple[int, ...], c_in: int):
        super().__init__()
        rev = tuple(reversed(channels))
        self.inp = nn.Conv2d(c_in, rev[0], 3, 1, 1)
        ups = []
        for i in range(len(rev)):
            cin = rev[i] * 2  # concatenated skip
            cout = rev[i + 1] if i + 1 < len(rev) else rev[-1]
            ups.append(_block(cin, cout, False))
        self.ups = nn.ModuleList(ups)
        self.out = nn.Conv2d(rev[-1], 3, 3, 1, 1)

    def forward(self, h: torch.Tensor, skips: list[torch.Tensor]) -> torch.Tensor:
        x = self.inp(h)
        for up, s in zip(self.ups, reversed(skips)):
            x = up(torch.cat([x, s], dim=1))
        return torch.sigmoid(self.out(x))


class _Up(nn.Module):
    """3x3 convolution at the input resolution, then a 2x2 stride-2 transposed convolution to twice the
    resolution: several times cheaper on the CPU than convolving after an interpolation."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(cin, cout, 3, 1, 1), nn.GroupNorm(min(8, cout), cout), nn.LeakyReLU(0.2, inplace=True)
        )
        self.up = nn.ConvTranspose2d(cout, cout, 2, 2)

    def forward(self, x):
        return self.up(self.conv(x))


class CompositingDecoder(nn.Module):
    """Feature map + encoder skips of a context frame -> image, composited over that frame.

    The network draws an image ``g`` and a mask ``m`` and returns ``m * g + (1 - m) * background``
    (the background is the context frame ``I_0``), so pixels that nothing changes are copied exactly and
    the capacity goes to the arm and the moved objects (the compositing of Finn et al. 2016). The last
    level is predicted at half resolution and unfolded by a pixel shuffle (no convolution runs at full
    resolution). The mask's bias starts at -3 (m ~ 0.05): an untrained model predicts "nothing moves".

    With ``transport=True`` there is a third source, the background moved by the action
    (``policies.predictive.transport``): the last level also sees it and its window, and the three
    sources are mixed by a softmax over (drawn, background, transported) with the background's logit
    fixed at 0, which is the two-source sigmoid when the transported logit is very negative. The log of the
    window is added to the transported logit, so the moved copy of I_0 is used only around the grasp's
    new place (elsewhere it would draw a shifted ghost of the whole scene) and never before a grasp.
    """

    TRANSPORT_INPUTS = 4  # transported rgb + window, at half resolution

    def __init__(self, channels: tuple[int, ...], c_in: int, transport: bool = False):
        super().__init__()
        rev = tuple(reversed(channels))
        self.transport = transport
        self.inp = nn.Conv2d(c_in, rev[0], 3, 1, 1)
        self.ups = nn.ModuleList(_Up(rev[i] * 2, rev[i + 1]) for i in range(len(rev) - 1))
        extra = self.TRANSPORT_INPUTS if transport else 0
        outs = 5 if transport else 4  # rgb, mask (, transported mask)
        self.out = nn.Conv2d(rev[-1] * 2 + extra, outs * 4, 3, 1, 1)  # x 2x2 pixels
        with torch.no_grad():
            self.out.bias.view(outs, 4)[3] = -3.0
            if transport:
                self.out.bias.view(outs, 4)[4] = -3.0

    def context(self, skips: list[torch.Tensor]) -> list[torch.Tensor]:
        """The context frame's share of every level: each level convolves [x, skip] (and the last also the
        transported inputs), which is the sum of a convolution over x and one over the skip, and the skip's
        is the same for every frame decoded from one context frame. Computed once here, it serves all of
        them (``forward(..., context=)``): the same numbers for a fraction of the work."""
        convs = [up.conv[0] for up in self.ups] + [self.out]  # each level's input: [x, skip (, transported)], x as wide as skip
        return [
            nn.functional.conv2d(s, c.weight[:, s.shape[1] : 2 * s.shape[1]], None, padding=1)
            for c, s in zip(convs, reversed(skips))
        ]

    @staticmethod
    def _plus(y: torch.Tensor, ctx: torch.Tensor) -> torch.Tensor:
        """y (B * r, ...) + ctx (B, ...): each context map added to the r frames decoded from it (batch-major)."""
        if y.shape[0] == ctx.shape[0]:
            return y + ctx
        return (y.unflatten(0, (ctx.shape[0], -1)) + ctx[:, None]).flatten(0, 1)

    def forward(
        self,
        h: torch.Tensor,
        skips: list[torch.Tensor] | None,
        background: torch.Tensor,
        transported: torch.Tensor | None = None,
        window: torch.Tensor | None = None,
        context: list[torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """``h`` (N, C, h, w) -> image (N, 3, H, W). ``skips``: the context frame's encoder maps, or instead its
        ``context(skips)``, which may have a batch B that divides N (then frames b*r .. b*r + r - 1 of ``h``
        are decoded from context frame b); ``background`` and the transport inputs have the batch N."""
        if context is None:
            context = self.context(skips)
        x = self.inp(h)
        for up, ctx in zip(self.ups, context):
            conv, rest = up.conv[0], up.conv[1:]
            x = up.up(rest(self._plus(nn.functional.conv2d(x, conv.weight[:, : x.shape[1]], conv.bias, padding=1), ctx)))
        n = x.shape[1]
        o = self._plus(nn.functional.conv2d(x, self.out.weight[:, :n], self.out.bias, padding=1), context[-1])
        if self.transport:
            if transported is None or window is None:
                raise ValueError("a transport decoder needs the transported image and its window")
            t = nn.functional.avg_pool2d(torch.cat([transported, window], 1), 2)
            o = o + nn.functional.conv2d(t, self.out.weight[:, -self.TRANSPORT_INPUTS :], None, padding=1)
        o = nn.functional.pixel_shuffle(o, 2)
        if not self.transport:
            rgb, m = o.split([3, 1], 1)  # one split, not two slices: its backward is one op
            m = torch.sigmoid(m)
            return m * torch.sigmoid(rgb) + (1 - m) * background
        rgb, m_drawn, m_moved = o.split([3, 1, 1], 1)
        # the window is a prior on where the transported source may be used: log(window) is added to its logit
        w = torch.softmax(torch.cat([m_drawn, torch.zeros_like(m_drawn), m_moved + torch.log(window + 1e-6)], 1), 1)
        w_drawn, w_bg, w_moved = w.split(1, 1)
        return w_drawn * torch.sigmoid(rgb) + w_bg * background + w_moved * transported

    @staticmethod
    def grow_state_dict(old: dict, new: dict, prefix: str = "decoder.") -> dict:
        """Weights of a two-source decoder placed into a transport decoder's (``new``, freshly initialised):
        the old output channels see the new inputs with zero weights and the transported mask starts with
        zero weights and its initial bias, so the grown model first predicts what the old one did, but
        for a small share of the transported image."""
        out = dict(old)
        w_old, b_old = old[prefix + "out.weight"], old[prefix + "out.bias"]
        w, b = new[prefix + "out.weight"].clone(), new[prefix + "out.bias"].clone()
        n_out, n_in = w_old.shape[:2]
        w[:n_out].zero_()
        w[:n_out, :n_in] = w_old
        w[n_out:].zero_()
        b[:n_out] = b_old
        out[prefix + "out.weight"], out[prefix + "out.bias"] = w, b
        return out


class ConvLSTMCell(nn.Module):
    def __init__(self, c_in: int, c_hidden: int):
        super().__init__()
        self.c_hidden = c_hidden
        self.conv = nn.Conv2d(c_in + c_hidden, 4 * c_hidden, 3, 1, 1)

    def forward(self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None):
        if state is None:
            z = x.new_zeros(x.shape[0], self.c_hidden, x.shape[2], x.shape[3])
            state = (z, z)
        h, c = state
        return self._gates(self.conv(torch.cat([x, h], dim=1)), c)

    @staticmethod
    def _gates(z: torch.Tensor, c: torch.Tensor):
        i, f, o, g = z.chunk(4, dim=1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return h, (h, c)

    def forward_sequence(self, xs: torch.Tensor) -> torch.Tensor:
        """(B, T, C, H, W) inputs known in advance -> hidden maps (B, T, c_hidden, H, W) from a zero state: the same
        numbers as ``forward`` step by step. The convolution over [x, h] is the sum of one over x, run once for
        all T steps as one large batch, and one over h, the only part that must wait for the previous step."""
        B, T, n = xs.shape[:3]
        w = self.conv.weight
        zx = nn.functional.conv2d(xs.flatten(0, 1), w[:, :n], self.conv.bias, padding=1).unflatten(0, (B, T))
        c = xs.new_zeros(B, self.c_hidden, *xs.shape[3:])
        outs, h = [], None
        for t in range(T):  # at t = 0 the state is zero, and so is its convolution
            z = zx[:, t] if t == 0 else zx[:, t] + nn.functional.conv2d(h, w[:, n:], None, padding=1)
            h, (_, c) = self._gates(z, c)
            outs.append(h)
        return torch.stack(outs, 1)


class ConvLSTM(nn.Module):
    """Stacked ConvLSTM cells with a 1x1 output head; the state is a list (one per layer)."""

    def __init__(self, c_in: int, c_hidden: int, c_out: int, layers: int = 2):
        super().__init__()
        self.embed = nn.Conv2d(c_in, c_hidden, 3, 1, 1)
        self.cells = nn.ModuleList(ConvLSTMCell(c_hidden, c_hidden) for _ in range(layers))
        self.head = nn.Conv2d(c_hidden, c_out, 1)

    def forward(self, x: torch.Tensor, state: list | None):
        state = state or [None] * len(self.cells)
        h = self.embed(x)
        new = []
        for cell, s in zip(self.cells, state):
            h, s2 = cell(h, s)
            new.append(s2)
        return self.head(h), new

    def forward_sequence(self, xs: torch.Tensor) -> torch.Tensor:
        """(B, T, C, H, W) inputs all known in advance (teacher forcing) -> outputs (B, T, c_out, H, W) from a zero
        state, the same as ``forward`` step by step: layer by layer, each layer's input convolution batched over T."""
        B, T = xs.shape[:2]
        h = self.embed(xs.flatten(0, 1)).unflatten(0, (B, T))
        for cell in self.cells:
            h = cell.forward_sequence(h)
        return self.head(h.flatten(0, 1)).unflatten(0, (B, T))


class GaussianConvLSTM(ConvLSTM):
    """A ConvLSTM whose output is the mean and log-variance of a diagonal Gaussian map."""

    def __init__(self, c_in: int, c_hidden: int, c_z: int, layers: int = 1):
        super().__init__(c_in, c_hidden, 2 * c_z, layers)

    def forward(self, x, state):
        out, state = super().forward(x, state)
        mu, logvar = out.chunk(2, dim=1)
        return mu, logvar.clamp(-10, 10), state

    def forward_sequence(self, xs):
        mu, logvar = super().forward_sequence(xs).chunk(2, dim=2)
        return mu, logvar.clamp(-10, 10)


def fuse_network(c_in: int, width: int, c_out: int) -> nn.Sequential:
    """Three 3x3 convolutions at the feature resolution (c_in -> width -> width -> c_out, leaky ReLUs between): the
    CVAE's fuse of I_0's encoding, z and the conditioning."""
    return nn.Sequential(
        nn.Conv2d(c_in, width, 3, 1, 1),
        nn.LeakyReLU(0.2),
        nn.Conv2d(width, width, 3, 1, 1),
        nn.LeakyReLU(0.2),
        nn.Conv2d(width, c_out, 3, 1, 1),
    )


def kl_gaussians(mu_q, logvar_q, mu_p, logvar_p) -> torch.Tensor:
    """KL(q || p) of diagonal Gaussians, summed over all but the batch dimension: (B,)."""
    kl = 0.5 * (logvar_p - logvar_q + (logvar_q.exp() + (mu_q - mu_p) ** 2) / logvar_p.exp() - 1)
    return kl.flatten(1).sum(1)


def coords(batch: int, size: int, like: torch.Tensor) -> torch.Tensor:
    """(B, 2, size, size) pixel-centre coordinates in [-1, 1] (x then y): lets convolutions relate a
    broadcast gripper position to places on the map (CoordConv)."""
    r = (torch.arange(size, dtype=like.dtype, device=like.device) + 0.5) / size * 2 - 1
    yy, xx = torch.meshgrid(r, r, indexing="ij")
    return torch.stack([xx, yy])[None].expand(batch, -1, -1, -1)


def tile(v: torch.Tensor, size: int) -> torch.Tensor:
    """(B, D) -> (B, D, size, size): a vector broadcast over a feature map."""
    return v[:, :, None, None].expand(-1, -1, size, size)
