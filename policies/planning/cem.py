"""The cross-entropy method, independent of what is sampled and how it is scored.

``cem(cost_fn, sampler, cfg)`` repeats: draw ``samples`` candidates from ``sampler``, score them with
``cost_fn`` (one batched call: the planner rolls out every candidate at once), keep the ``elites``
cheapest, ``sampler.refit(elites)``. It stops after ``max_iters`` iterations, or earlier once the best
cost falls under ``cost_threshold`` or has improved by less than ``min_improvement`` (relative) for
``patience`` iterations; ``iterations`` says how many ran, which is the efficiency figure of the study.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np


@dataclass(frozen=True)
class CEMConfig:
    samples: int = 200
    """candidates per iteration (M)"""
    elites: int = 10
    """candidates the distribution is refitted on (K)"""
    max_iters: int = 5
    min_iters: int = 1
    patience: int = 1
    """stop once the best cost improved by less than ``min_improvement`` this many iterations in a row"""
    min_improvement: float = 0.02
    cost_threshold: float = 0.0
    """stop as soon as the best cost is at most this (0: never)"""
    seed: int = 0


class Sampler(Protocol):
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray: ...

    def refit(self, elites: np.ndarray) -> None: ...


@dataclass
class GaussianSampler:
    """A diagonal Gaussian clipped to a box; ``refit`` takes the elites' mean and standard deviation
    (never below ``min_std``). ``periodic`` dimensions are angles: wrapped into their bounds."""

    mean: np.ndarray
    std: np.ndarray
    low: np.ndarray
    high: np.ndarray
    min_std: np.ndarray | float = 1e-3
    periodic: tuple[int, ...] = ()

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        x = self.mean + rng.standard_normal((n, len(self.mean))) * self.std
        return self._bound(x)

    def _bound(self, x: np.ndarray) -> np.ndarray:
        for d in self.periodic:
            span = self.high[d] - self.low[d]
            x[:, d] = self.low[d] + np.mod(x[:, d] - self.low[d], span)
        return np.clip(x, self.low, self.high)

    def refit(self, elites: np.ndarray) -> None:
        self.mean = elites.mean(0)
        self.std = np.maximum(elites.std(0), self.min_std)


@dataclass
class FullCovarianceSampler:
    """A Gaussian with a full covariance, clipped to a box; ``refit`` takes the elites' mean and
    covariance (visual foresight's CEM), with ``min_std`` added to the diagonal so it never collapses."""

    mean: np.ndarray
    cov: np.ndarray
    low: np.ndarray
    high: np.ndarray
    min_std: np.ndarray | float = 1e-3

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        x = rng.multivariate_normal(self.mean, self.cov, size=n, method="cholesky")
        return np.clip(x, self.low, self.high)

    def refit(self, elites: np.ndarray) -> None:
        self.mean = elites.mean(0)
        d = elites - self.mean
        floor = np.broadcast_to(np.asarray(self.min_std, dtype=np.float64), self.mean.shape) ** 2
        self.cov = d.T @ d / max(len(elites) - 1, 1) + np.diag(floor)


@dataclass
class CEMResult:
    best: np.ndarray
    best_cost: float
    iterations: int
    seconds: float
    history: list[float] = field(default_factory=list)
    """best cost after each iteration"""
    stop_reason: str = ""
    extra: dict = field(default_factory=dict)


def cem(
    cost_fn: Callable[[np.ndarray], np.ndarray],
    sampler: Sampler,
    cfg: CEMConfig = CEMConfig(),
    rng: np.random.Generator | None = None,
) -> CEMResult:
    if cfg.elites < 1 or cfg.elites > cfg.samples:
        raise ValueError(f"CEM needs 1 <= elites <= samples, got elites={cfg.elites}, samples={cfg.samples}")
    if cfg.max_iters < 1:
        raise ValueError(f"CEM needs max_iters >= 1, got {cfg.max_iters}")
    rng = rng if rng is not None else np.random.default_rng(cfg.seed)
    t0 = time.perf_counter()
    best, best_cost, history, stale, reason = None, np.inf, [], 0, "max_iters"
    for it in range(1, cfg.max_iters + 1):
        x = sampler.sample(cfg.samples, rng)
        c = np.asarray(cost_fn(x), dtype=np.float64)
        if c.shape != (len(x),):
            raise ValueError(f"cost_fn returned shape {c.shape} for {len(x)} candidates")
        order = np.argsort(c)
        prev = best_cost
        if c[order[0]] < best_cost:
            best, best_cost = x[order[0]].copy(), float(c[order[0]])
        history.append(best_cost)
        sampler.refit(x[order[: cfg.elites]])
        if cfg.cost_threshold > 0 and best_cost <= cfg.cost_threshold:
            reason = "cost_threshold"
            break
        if np.isfinite(prev) and (prev - best_cost) <= cfg.min_improvement * abs(prev):
            stale += 1
        else:
            stale = 0
        if it >= cfg.min_iters and it > 1 and stale >= cfg.patience:
            reason = "converged"
            break
    return CEMResult(
        best=best,
        best_cost=best_cost,
        iterations=len(history),
        seconds=time.perf_counter() - t0,
        history=history,
        stop_reason=reason,
    )
