"""Costs of predicted frames against a goal image (lower is better), batched over candidates."""

from __future__ import annotations

import torch


def l1_cost(pred: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """Mean absolute difference per candidate: pred (N, 3, H, W), goal (3, H, W), both in [0, 1] -> (N,)."""
    return (pred - goal[None]).abs().flatten(1).mean(1)


def l2_cost(pred: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    return ((pred - goal[None]) ** 2).flatten(1).mean(1)


COSTS = {"l1": l1_cost, "l2": l2_cost}
