"""Overlap-free random placement of object footprints on the workspace (pure numpy, no simulator).

Footprints are oriented rectangles (centre, yaw, half extents); two objects overlap when their
rectangles, grown by a gap, intersect (separating-axis test).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hl_tasks.geometry import WORKSPACE_HIGH_WORLD, WORKSPACE_LOW_WORLD


@dataclass(frozen=True)
class Footprint:
    x: float
    y: float
    yaw: float
    half: tuple[float, float]

    def corners(self, grow: float = 0.0) -> np.ndarray:
        hx, hy = self.half[0] + grow, self.half[1] + grow
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        R = np.array([[c, -s], [s, c]])
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        return local @ R.T + np.array([self.x, self.y])


def footprints_overlap(a: Footprint, b: Footprint, gap: float = 0.0) -> bool:
    ca, cb = a.corners(gap / 2), b.corners(gap / 2)
    for poly in (ca, cb):
        for k in range(4):
            edge = poly[(k + 1) % 4] - poly[k]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = ca @ axis, cb @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def inside_workspace(f: Footprint, margin: float = 0.0) -> bool:
    c = f.corners()
    return bool(np.all(c >= WORKSPACE_LOW_WORLD + margin) and np.all(c <= WORKSPACE_HIGH_WORLD - margin))


class PlacementError(RuntimeError):
    """No overlap-free placement was found within the allowed number of tries."""


def sample_free_footprint(
    rng: np.random.RandomState,
    half: tuple[float, float],
    placed: list[Footprint],
    gap: float = 0.01,
    yaw: float | None = None,
    tries: int = 500,
    region_low=None,
    region_high=None,
) -> Footprint:
    """Sample a footprint uniformly inside the workspace (or a sub-region) that overlaps none of ``placed``."""
    lo = WORKSPACE_LOW_WORLD if region_low is None else np.asarray(region_low)
    hi = WORKSPACE_HIGH_WORLD if region_high is None else np.asarray(region_high)
    for _ in range(tries):
        th = rng.uniform(-np.pi, np.pi) if yaw is None else yaw
        x, y = rng.uniform(lo, hi)
        f = Footprint(float(x), float(y), float(th), half)
        if inside_workspace(f) and not any(footprints_overlap(f, p, gap) for p in placed):
            return f
    raise PlacementError(f"could not place a footprint of half extents {half} among {len(placed)} objects")
