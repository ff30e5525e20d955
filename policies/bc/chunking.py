"""Temporal ensembling of action chunks (Zhao et al. 2023, ACT): a chunking model predicts the next K actions at
every step; the action executed at step t averages every prediction made for t by the chunks of steps t-K+1..t,
weighted ``exp(-decay * i)`` with i = 0 for the oldest (ACT's ordering: older predictions weigh more, and with
ACT's decay of 0.01 the weights are close to uniform)."""

from __future__ import annotations

from collections import deque

import numpy as np


def ensemble_weights(n: int, decay: float) -> np.ndarray:
    """Weights of ``n`` predictions, oldest first, summing to one."""
    if n < 1:
        raise ValueError("ensemble_weights needs at least one prediction")
    w = np.exp(-decay * np.arange(n))
    return w / w.sum()


class TemporalEnsemble:
    def __init__(self, chunk: int, decay: float = 0.01):
        if chunk < 1:
            raise ValueError(f"chunk must be at least 1, got {chunk}")
        self.chunk, self.decay = chunk, float(decay)
        self.chunks: deque = deque(maxlen=chunk)

    def reset(self) -> None:
        self.chunks.clear()

    def add(self, t: int, actions: np.ndarray) -> None:
        """The chunk (K, A) predicted at step ``t`` (for steps t..t+K-1)."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape[0] != self.chunk:
            raise ValueError(f"a chunk of {actions.shape[0]} actions, expected {self.chunk}")
        self.chunks.append((int(t), actions))

    def action(self, t: int) -> np.ndarray:
        """The ensembled action for step ``t`` from the chunks that cover it (oldest first)."""
        preds = [c[t - t0] for t0, c in self.chunks if 0 <= t - t0 < self.chunk]
        if not preds:
            raise ValueError(f"no chunk covers step {t}")
        w = ensemble_weights(len(preds), self.decay)
        return (w[:, None] * np.stack(preds)).sum(0)
