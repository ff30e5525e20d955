"""Samplers of pick-and-place candidates for the CEM planner (all in the robot base frame).

``PickPlaceSampler`` is a Gaussian over (pick x, y, theta, place x, y, theta) inside the workspace. Its
first draw comes from a proposal built from the images instead of the workspace-wide Gaussian, because
a pick has to land on an object, across its narrow side, to do anything:

* picks from the pixels that stand above the table in the current depth image, weighted towards those
  where the goal is lower (something leaves) or whose colour differs from the goal image; the pick yaw
  is the major axis of the object pixels around the pick (fingers close across the narrow side) for a
  fraction ``axis_yaw_fraction`` of the draws, uniform otherwise;
* places from the pixels where the goal stands higher than the current scene (something arrives; with
  no goal depth, where the goal's colour differs);
* a fraction ``uniform_fraction`` of picks and places from the whole workspace.

From the first refit on it is a plain CEM Gaussian. With ``snap_picks`` every drawn pick that lands on
an object the gripper can span is moved onto that object's grasp line (its centre for a round one, its
major axis otherwise) with its yaw across the narrow side: a two-finger top grasp of a sponge 6.5 cm wide
in an 8 cm gripper has under a centimetre of play, finer than a 64x64 image resolves, so the model
chooses the object and the place and the depth image says how to hold it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hl_tasks import geometry as G
from policies.planning.cem import GaussianSampler

PICK_THETA = (-np.pi / 2, np.pi / 2)
PLACE_THETA = (-np.pi, np.pi)


def action_bounds() -> tuple[np.ndarray, np.ndarray]:
    lo, hi = G.WORKSPACE_LOW_BASE, G.WORKSPACE_HIGH_BASE
    return (
        np.array([lo[0], lo[1], PICK_THETA[0], lo[0], lo[1], PLACE_THETA[0]]),
        np.array([hi[0], hi[1], PICK_THETA[1], hi[0], hi[1], PLACE_THETA[1]]),
    )


@dataclass(frozen=True)
class ProposalConfig:
    uniform_fraction: float = 0.25
    object_min_height: float = 0.008
    """pixels this high above the table are objects (m)"""
    diff_threshold: float = 0.12
    """mean absolute RGB difference (0..1) that marks a pixel as changed between image and goal"""
    diff_weight: float = 4.0
    """extra weight of object pixels that differ from the goal"""
    jitter: float = 0.005
    """uniform jitter (m) around a proposed pixel"""
    axis_yaw_fraction: float = 0.6
    axis_radius: float = 0.05
    """object pixels within this radius (m) of a pick give its major axis"""
    appear_threshold: float = 0.006
    """height difference (m) between goal and current scene that marks something arriving or leaving"""
    place_theta_std: float = 0.3
    """the first draw's place yaw: pick yaw + N(0, this)"""
    min_std: tuple[float, float, float] = (0.004, 0.004, 0.05)
    """floor of the refitted standard deviation (xy m, xy m, yaw rad) for pick and place"""
    snap_picks: bool = False
    """move every drawn pick on a graspable object onto its grasp line, yaw across it (first draw and refits)"""
    round_ratio: float = 0.8
    """an object whose pixel spread along its minor axis is at least this fraction of the major one is round
    (the sponge, 6.5 x 10 cm, is 0.65): picks snap to its centre and keep their yaw"""
    snap_yaw_std: float = 0.05
    """noise (rad) on a snapped pick's yaw"""
    snap_margin: float = 0.0
    """picks up to this far (m) outside a graspable object's pixels snap to it too (0: only picks on it)"""


def _pixels_to_base(cam: G.CameraGeometry, ij: np.ndarray) -> np.ndarray:
    uv = np.stack([ij[:, 1] + 0.5, ij[:, 0] + 0.5], -1).astype(np.float64)
    return G.world_to_base(cam.pixel_to_table(uv))[:, :2]


class PickPlaceSampler(GaussianSampler):
    def __init__(
        self,
        rgb: np.ndarray,
        depth_m: np.ndarray,
        goal_rgb: np.ndarray | None,
        cam: G.CameraGeometry,
        cfg: ProposalConfig = ProposalConfig(),
        use_proposal: bool = True,
        goal_depth_m: np.ndarray | None = None,
    ):
        low, high = action_bounds()
        super().__init__(
            mean=(low + high) / 2, std=(high - low) / 4, low=low, high=high, min_std=np.array(cfg.min_std * 2), periodic=(2, 5)
        )
        self.cfg = cfg
        self.first = use_proposal
        hm = cam.depth_to_heightmap(depth_m)
        obj = hm > cfg.object_min_height
        diff = np.zeros_like(obj)
        if goal_rgb is not None:
            diff = np.abs(rgb.astype(np.float32) - goal_rgb.astype(np.float32)).mean(-1) / 255.0 > cfg.diff_threshold
        if goal_depth_m is not None:
            leaves, arrives = G.height_changes(cam, depth_m, goal_depth_m, cfg.appear_threshold)
        else:
            leaves, arrives = diff, diff
        w = obj.astype(np.float64) * (1.0 + cfg.diff_weight * (diff | leaves))
        self.pick_pts, self.pick_w = self._pool(cam, w)
        self.place_pts, self.place_w = self._pool(cam, arrives.astype(np.float64))
        if self.pick_pts is not None:
            self.pick_pts, self.pick_yaw = self._medial(self.pick_pts, self._pool(cam, obj.astype(np.float64))[0])
        self.parts = GraspableParts(obj, cam, cfg) if cfg.snap_picks else None

    @staticmethod
    def _pool(cam, w):
        ij = np.argwhere(w > 0)
        if len(ij) == 0:
            return None, None
        pts = _pixels_to_base(cam, ij)
        ok = G.in_workspace_base(pts)
        pts, ww = pts[ok], w[ij[:, 0], ij[:, 1]][ok]
        if len(pts) == 0:
            return None, None
        return pts, ww / ww.sum()

    def _medial(self, pts: np.ndarray, obj_pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each point moved onto the major axis of the object pixels around it (so the fingers, closing
        across the narrow side, straddle the object), and that axis's yaw in [-pi/2, pi/2)."""
        out, yaws = pts.copy(), np.zeros(len(pts))
        for i, p in enumerate(pts):
            q = obj_pts[np.linalg.norm(obj_pts - p, axis=1) < self.cfg.axis_radius]
            if len(q) >= 3:
                m = q.mean(0)
                v = np.linalg.eigh(np.cov((q - m).T))[1][:, -1]
                out[i] = m + np.dot(p - m, v) * v
                yaws[i] = float(G.wrap_half_pi(np.arctan2(v[1], v[0])))
        return out, yaws

    def _draw_xy(self, pts, w, n, rng):
        """(n, 2) points and the index of the pool point each came from (-1: uniform)."""
        lo, hi = self.low[:2], self.high[:2]
        out = rng.uniform(lo, hi, (n, 2))
        src = np.full(n, -1)
        if pts is None:
            return out, src
        informed = rng.random(n) >= self.cfg.uniform_fraction
        k = int(informed.sum())
        if k:
            src[informed] = rng.choice(len(pts), size=k, p=w)
            out[informed] = pts[src[informed]] + rng.uniform(-self.cfg.jitter, self.cfg.jitter, (k, 2))
        return np.clip(out, lo, hi), src

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        x = self._draw(n, rng)
        return x if self.parts is None else self._bound(self.parts.snap(x, rng))

    def _draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if not self.first:
            return super().sample(n, rng)
        x = np.empty((n, 6))
        x[:, :2], src = self._draw_xy(self.pick_pts, self.pick_w, n, rng)
        x[:, 2] = rng.uniform(*PICK_THETA, n)
        axis = (src >= 0) & (rng.random(n) < self.cfg.axis_yaw_fraction)
        if axis.any():
            x[axis, 2] = self.pick_yaw[src[axis]] + rng.normal(0, 0.1, int(axis.sum()))
        x[:, 3:5], _ = self._draw_xy(self.place_pts, self.place_w, n, rng)
        x[:, 5] = x[:, 2] + rng.normal(0, self.cfg.place_theta_std, n)
        return self._bound(x)

    def refit(self, elites: np.ndarray) -> None:
        self.first = False
        super().refit(elites)


class GraspableParts:
    """The objects of a depth image (connected pixels above the table) that a two-finger top grasp can
    span, each with its centre, major axis and whether it is round; ``snap`` moves picks onto them."""

    def __init__(self, obj_mask: np.ndarray, cam: G.CameraGeometry, cfg: ProposalConfig):
        from scipy import ndimage

        self.cam, self.cfg = cam, cfg
        self.labels, n = ndimage.label(obj_mask)
        margin_px = cfg.snap_margin / cam.meters_per_pixel_at_table
        if margin_px > 0 and n:  # background pixels within the margin take the label of the nearest object pixel
            dist, (ii, jj) = ndimage.distance_transform_edt(self.labels == 0, return_indices=True)
            self.near = np.where(dist <= margin_px, self.labels[ii, jj], 0)
        else:
            self.near = self.labels
        self.parts: dict[int, tuple[np.ndarray, np.ndarray, float, bool]] = {}
        for k in range(1, n + 1):
            ij = np.argwhere(self.labels == k)
            if len(ij) < 3:
                continue
            pts = _pixels_to_base(cam, ij)
            m = pts.mean(0)
            evals, evecs = np.linalg.eigh(np.cov((pts - m).T))
            width = float(np.sqrt(12.0 * max(evals[0], 0.0)))  # a uniform strip of width w has variance w^2 / 12
            if width > G.GRIPPER_MAX_WIDTH:
                continue  # too wide to hold across (a bowl): picks there stay as drawn
            v = evecs[:, -1]
            round_ = evals[0] >= cfg.round_ratio**2 * evals[1]
            self.parts[k] = (m, v, float(G.wrap_half_pi(np.arctan2(v[1], v[0]))), bool(round_))

    def label_at(self, xy_base: np.ndarray) -> np.ndarray:
        world = G.base_to_world(np.concatenate([xy_base, np.zeros((len(xy_base), 1))], 1))
        world[:, 2] = G.TABLE_Z
        uv, _ = self.cam.world_to_pixel(world)
        j = np.clip(np.floor(uv[:, 0]).astype(int), 0, self.labels.shape[1] - 1)
        i = np.clip(np.floor(uv[:, 1]).astype(int), 0, self.labels.shape[0] - 1)
        return self.near[i, j]

    def snap(self, x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        x = x.copy()
        for r, k in enumerate(self.label_at(x[:, :2])):
            if k not in self.parts:
                continue
            m, v, yaw, round_ = self.parts[k]
            turn = x[r, 5] - x[r, 2]  # keep the place yaw's turn relative to the pick
            if round_:
                x[r, :2] = m
            else:
                x[r, :2] = m + np.dot(x[r, :2] - m, v) * v
                x[r, 2] = yaw + rng.normal(0.0, self.cfg.snap_yaw_std)
                x[r, 5] = x[r, 2] + turn
        return x
