"""Costs of predicted frames against a goal image (lower is better), batched over candidates."""

from __future__ import annotations

from typing import Callable

import torch

CostFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def l1_cost(pred: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """Mean absolute difference per candidate: pred (N, 3, H, W), goal (3, H, W), both in [0, 1] -> (N,)."""
    return (pred - goal[None]).abs().flatten(1).mean(1)


def l2_cost(pred: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    return ((pred - goal[None]) ** 2).flatten(1).mean(1)


def l1_tolerant_cost(pred: torch.Tensor, goal: torch.Tensor, tolerance: float = 0.05) -> torch.Tensor:
    """l1 with a per-pixel dead zone: each pixel's mean absolute RGB difference less ``tolerance``
    (clamped at 0), averaged over the image. A predicted frame's static background is never exact (a
    blur of a few hundredths on every pixel); summed over 4,096 pixels that can outweigh an 8-pixel ball
    in the wrong place, so plain l1 can rank "nothing moved" above the right pick-and-place. The dead zone
    ignores those small deviations and keeps the large ones, where an object is or is not."""
    err = (pred - goal[None]).abs().mean(1)
    return (err - tolerance).clamp(min=0.0).flatten(1).mean(1)


def _blur(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """Separable Gaussian blur of (N, C, H, W) images, borders replicated."""
    r = max(1, int(round(3 * sigma)))
    k = torch.exp(-0.5 * (torch.arange(-r, r + 1, dtype=x.dtype) / sigma) ** 2)
    k = k / k.sum()
    c = x.shape[1]
    x = torch.nn.functional.pad(x, (r, r, r, r), mode="replicate")
    x = torch.nn.functional.conv2d(x, k.view(1, 1, 1, -1).expand(c, 1, 1, -1), groups=c)
    return torch.nn.functional.conv2d(x, k.view(1, 1, -1, 1).expand(c, 1, -1, 1), groups=c)


BLUR_SIGMAS = (0.0, 4.0, 12.0)


def l1_blur_cost(pred: torch.Tensor, goal: torch.Tensor, sigmas: tuple[float, ...] = BLUR_SIGMAS) -> torch.Tensor:
    """l1 averaged over several Gaussian blurs of both images (sigma in pixels; 0 is the image itself).

    Plain l1 against a goal image is flat until the object overlaps its goal: an object anywhere else
    costs the same. The blurred levels spread each object over a few pixels' neighbourhood, so an object
    nearer its goal costs less, which gives a sampling planner something to climb."""
    out = 0.0
    for s in sigmas:
        p, g = (pred, goal[None]) if s == 0 else (_blur(pred, s), _blur(goal[None], s))
        out = out + (p - g).abs().flatten(1).mean(1)
    return out / len(sigmas)


def _table_colour(goal: torch.Tensor) -> torch.Tensor:
    """(3, 1, 1): the goal image's per-channel median, the table filling most of the view."""
    return goal.flatten(1).median(1).values.view(-1, 1, 1)


def goal_object_weight(goal: torch.Tensor, threshold: float = 0.1) -> torch.Tensor:
    """(H, W) in [0, 1]: how far each goal pixel is from the table's colour, saturating at ``threshold``
    mean absolute RGB difference: where the goal image shows an object."""
    return ((goal - _table_colour(goal)).abs().mean(0) / threshold).clamp(max=1.0)


def l1_goal_cost(pred: torch.Tensor, goal: torch.Tensor, sigmas: tuple[float, ...] = BLUR_SIGMAS) -> torch.Tensor:
    """l1 counted only where the goal image shows an object (weighted by ``goal_object_weight``), on the
    image and its blurs, each level divided by its value for an empty table (1: nothing where the goal has
    it, 0: all of it): is every object where the goal has it?

    The symmetric costs are lowered by removing the object from view (one mismatched blob instead of two),
    and the simulator model finds that: a football knocked off the table costs less than one left at its
    start (docs/notebook/planning.md). Here an object anywhere but its goal costs the same, out of view or
    not, and one nearer its goal less (through the blurred levels)."""
    w0 = goal_object_weight(goal)[None, None]
    empty = _table_colour(goal).expand_as(goal)[None]
    out = 0.0
    for s in sigmas:
        p, g, e, w = (pred, goal[None], empty, w0) if s == 0 else (_blur(pred, s), _blur(goal[None], s), empty, _blur(w0, s))
        level = ((p - g).abs().mean(1, keepdim=True) * w).flatten(1).sum(1)
        out = out + level / ((e - g).abs().mean(1, keepdim=True) * w).flatten(1).sum(1).clamp(min=1e-8)
    return out / len(sigmas)


COSTS = {"l1": l1_cost, "l2": l2_cost, "l1_tol": l1_tolerant_cost, "l1_blur": l1_blur_cost, "l1_goal": l1_goal_cost}


def make_cost(name: str, tolerance: float | None = None) -> CostFn:
    """The cost ``name`` (a key of ``COSTS``); ``tolerance`` sets the dead zone of ``l1_tol`` (None: its
    default) and is refused by the others."""
    if name not in COSTS:
        raise ValueError(f"unknown cost {name!r}; expected one of {sorted(COSTS)}")
    if tolerance is None:
        return COSTS[name]
    if name != "l1_tol":
        raise ValueError(f"cost {name!r} takes no tolerance (only 'l1_tol' does); got tolerance={tolerance}")
    if not 0.0 <= tolerance < 1.0:
        raise ValueError(f"cost tolerance must be in [0, 1) (a mean absolute RGB difference in 0..1), got {tolerance}")
    return lambda pred, goal: l1_tolerant_cost(pred, goal, tolerance)
