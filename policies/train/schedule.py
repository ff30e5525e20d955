"""Learning-rate schedules and the exponential moving average of the weights."""

from __future__ import annotations

import copy
import math

import torch


def lr_at(step: int, lr: float, total: int, schedule: str = "cosine", warmup: int = 0, min_ratio: float = 0.0) -> float:
    """The learning rate of optimisation step ``step`` (0-based): a linear warm-up over ``warmup`` steps,
    then ``constant`` or a ``cosine`` decay from ``lr`` to ``lr * min_ratio`` at ``total``."""
    if schedule not in ("cosine", "constant"):
        raise ValueError(f"unknown schedule {schedule!r}; choose cosine or constant")
    if warmup > 0 and step < warmup:
        return lr * (step + 1) / warmup
    if schedule == "constant":
        return lr
    span = max(1, total - warmup)
    p = min(1.0, max(0.0, (step - warmup) / span))
    return lr * (min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * p)))


class EMA:
    """An exponential moving average of a model's parameters and buffers.

    ``decay`` ramps up as ``min(decay, (1 + n) / (10 + n))`` over the updates ``n``, so the average follows the
    fast early changes (as in TensorFlow's and timm's). Buffers (normalisation statistics) are copied.
    """

    def __init__(self, model: torch.nn.Module, decay: float):
        self.decay = float(decay)
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.updates = 0

    def current_decay(self) -> float:
        return min(self.decay, (1 + self.updates) / (10 + self.updates))

    def _pair(self, model: torch.nn.Module) -> None:
        """The two models' tensors, paired by name, once per source model."""
        if getattr(self, "_source", None) is not model:
            src, src_b = dict(model.named_parameters()), dict(model.named_buffers())
            pairs = [(p, src[n]) for n, p in self.model.named_parameters()]
            self._own, self._src = [p for p, _ in pairs], [q.detach() for _, q in pairs]
            self._buffers = [(b, src_b[n]) for n, b in self.model.named_buffers()]
            self._source = model

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        """One step of the average of the parameters (buffers follow in ``sync_buffers``, before the average is used)."""
        d = self.current_decay()
        self.updates += 1
        self._pair(model)
        torch._foreach_lerp_(self._own, self._src, 1.0 - d)  # own + (1 - d) (src - own) = d own + (1 - d) src

    @torch.no_grad()
    def sync_buffers(self, model: torch.nn.Module) -> None:
        """Copy the model's buffers (normalisation statistics: not averaged) into the average."""
        self._pair(model)
        for b, q in self._buffers:
            b.copy_(q)

    def state_dict(self) -> dict:
        return dict(decay=self.decay, updates=self.updates, weights=self.model.state_dict())

    def load_state_dict(self, d: dict) -> None:
        self.decay, self.updates = float(d["decay"]), int(d["updates"])
        self.model.load_state_dict(d["weights"])
