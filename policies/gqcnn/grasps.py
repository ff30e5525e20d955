"""Planar parallel-jaw grasps in the top-down depth image: representation, antipodal sampling, aligned crops.

A grasp is ``(u, v, phi, depth)``: the continuous pixel of the grasp centre (pixel centres at +0.5,
as in ``hl_tasks.geometry``), the image angle of the axis the fingers close along
(``atan2(dv, du)``, modulo pi), and the camera z-depth of the gripper's TCP at the grasp (m). The scene
camera looks straight down, so the TCP's world height is the camera height minus ``depth``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hl_tasks import geometry as G


@dataclass(frozen=True)
class Grasp2D:
    u: float
    v: float
    phi: float
    depth: float

    def to_array(self) -> np.ndarray:
        return np.array([self.u, self.v, self.phi, self.depth])

    @classmethod
    def from_array(cls, a) -> "Grasp2D":
        a = np.asarray(a, dtype=np.float64).reshape(4)
        return cls(*map(float, a))


def wrap_angle(phi):
    """Image grasp angles modulo pi, into [-pi/2, pi/2) (the gripper is symmetric under a half turn)."""
    return G.wrap_half_pi(phi)


# --------------------------------------------------------------------------- grasp <-> robot
def grasp_to_base(g: Grasp2D, cam: G.CameraGeometry) -> tuple[np.ndarray, float]:
    """Base-frame TCP position (3,) and gripper yaw of an image grasp (``geometry.tcp_down_matrix`` yaw)."""
    uv = np.array([g.u, g.v])
    d = np.array([-1.0, 1.0])[:, None] * np.array([np.cos(g.phi), np.sin(g.phi)])[None]
    ends = cam.pixel_to_world(uv[None] + d, np.full(2, g.depth))
    w = ends[1] - ends[0]  # closing direction in the world: (sin yaw, -cos yaw)
    yaw = float(G.wrap_half_pi(np.arctan2(w[0], -w[1])))
    centre = cam.pixel_to_world(uv, g.depth)
    return G.world_to_base(centre), yaw


def base_to_grasp(tcp_base, yaw: float, cam: G.CameraGeometry) -> Grasp2D:
    """The image grasp of a base-frame TCP position and gripper yaw (inverse of ``grasp_to_base``)."""
    p = G.base_to_world(np.asarray(tcp_base, dtype=np.float64))
    close = np.array([np.sin(yaw), -np.cos(yaw), 0.0]) * 0.01
    (uv, z) = cam.world_to_pixel(np.stack([p - close, p, p + close]))
    duv = uv[2] - uv[0]
    return Grasp2D(float(uv[1, 0]), float(uv[1, 1]), float(wrap_angle(np.arctan2(duv[1], duv[0]))), float(z[1]))


def table_depth(cam: G.CameraGeometry) -> float:
    """Camera z-depth of the table plane (the camera looks straight down)."""
    return float(cam.cam2world[2, 3] - G.TABLE_Z)


# --------------------------------------------------------------------------- aligned crops
def aligned_crop(depth_m: np.ndarray, uv, phi: float, size: int = G.GRASP_CROP_SIZE) -> np.ndarray:
    """(size, size) float32 crop of a depth image centred on ``uv`` and rotated so the grasp axis is horizontal.

    Crop pixel ``(i, j)`` (row, column) samples the image at ``uv + R(phi) @ (j + 0.5 - size/2, i + 0.5 - size/2)``:
    the crop's +x axis is the image direction ``(cos phi, sin phi)``. Bilinear, edges replicated.
    """
    c, s = np.cos(phi), np.sin(phi)
    R = np.array([[c, -s], [s, c]])
    off = np.full(2, 0.5 - size / 2.0)
    t = np.asarray(uv, dtype=np.float64) - 0.5 + R @ off
    M = np.concatenate([R, t[:, None]], axis=1).astype(np.float64)
    return cv2.warpAffine(
        np.asarray(depth_m, np.float32),
        M,
        (size, size),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )


def aligned_crops(depth_m: np.ndarray, grasps: np.ndarray, size: int = G.GRASP_CROP_SIZE) -> np.ndarray:
    """(n, size, size) crops of ``grasps`` (n, 4) rows ``(u, v, phi, depth)``."""
    return (
        np.stack([aligned_crop(depth_m, g[:2], g[2], size) for g in np.asarray(grasps).reshape(-1, 4)])
        if len(grasps)
        else np.zeros((0, size, size), np.float32)
    )


# --------------------------------------------------------------------------- antipodal sampling
@dataclass(frozen=True)
class AntipodalConfig:
    friction_coef: float = 0.5
    """the contact forces must lie within the friction cone, half angle atan(friction_coef)"""
    edge_threshold: float = 0.004
    """depth gradient (m a pixel) above which a pixel lies on a depth edge"""
    min_width: float = 0.01
    max_width: float = G.GRIPPER_MAX_WIDTH - 0.008
    """contact distance (m) the fingers can span, with 4 mm clearance each side"""
    depth_below_top: tuple[float, float] = (0.005, 0.035)
    """the TCP depth is drawn this far (m) below the highest point between the contacts ..."""
    min_tcp_height: float = 0.008
    """... but never closer than this (m) to the table"""
    perturb_prob: float = 0.25
    """fraction of candidates perturbed off the antipodal set (so a scorer also sees near misses)"""
    perturb_std: tuple[float, float, float] = (2.0, 0.25, 0.01)
    """standard deviations of the perturbation: centre (px), angle (rad), depth (m)"""
    max_edge_pixels: int = 1500


def depth_edges(depth_m: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (n, 2) ``(u, v)`` (centres) on depth discontinuities and their outward unit normals (n, 2).

    Gradients are taken on the image smoothed by a Gaussian (sigma 1 px), so that the staircase of a
    slanted edge still gives normals across the edge."""
    d = cv2.GaussianBlur(np.asarray(depth_m, np.float64), (5, 5), 1.0, borderType=cv2.BORDER_REPLICATE)
    gv, gu = np.gradient(d)
    mag = np.hypot(gu, gv)
    jj, ii = np.nonzero(mag > threshold)
    n = np.stack([gu[jj, ii], gv[jj, ii]], -1) / mag[jj, ii, None]  # towards larger depth: out of the object
    return np.stack([ii + 0.5, jj + 0.5], -1), n


def sample_antipodal(
    depth_m: np.ndarray, cam: G.CameraGeometry, n: int, rng: np.random.Generator, cfg: AntipodalConfig = AntipodalConfig()
) -> np.ndarray:
    """Up to ``n`` grasps (rows ``u, v, phi, depth``) on antipodal pairs of depth-edge pixels.

    A pair qualifies when the line between the two contacts lies within the friction cone of both
    inward normals and the contacts are between ``min_width`` and ``max_width`` apart. Pairs are drawn
    uniformly; the depth of each grasp is drawn below the highest point between the contacts.
    Returns fewer rows (possibly none) when the image has few antipodal pairs.
    """
    d = np.asarray(depth_m, np.float64)
    pts, normals = depth_edges(d, cfg.edge_threshold)
    if len(pts) > cfg.max_edge_pixels:
        keep = rng.choice(len(pts), cfg.max_edge_pixels, replace=False)
        pts, normals = pts[keep], normals[keep]
    if len(pts) < 2:
        return np.zeros((0, 4))
    mpp = table_depth(cam) / cam.K[0, 0]
    diff = pts[None, :, :] - pts[:, None, :]  # i -> j
    dist = np.linalg.norm(diff, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = diff / dist[..., None]
    cos_cone = np.cos(np.arctan(cfg.friction_coef))
    ok_i = np.einsum("ijk,ik->ij", axis, -normals) >= cos_cone  # finger at i pushes along +axis into the surface
    ok_j = np.einsum("ijk,jk->ij", -axis, -normals) >= cos_cone
    width = dist * mpp
    ok = ok_i & ok_j & (width >= cfg.min_width) & (width <= cfg.max_width)
    ii, jj = np.nonzero(np.triu(ok, 1))
    if len(ii) == 0:
        return np.zeros((0, 4))
    pick = rng.choice(len(ii), size=min(n, len(ii)), replace=False)
    a, b = pts[ii[pick]], pts[jj[pick]]
    centre = (a + b) / 2
    phi = wrap_angle(np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0]))
    top = np.array([_min_depth_on_segment(d, p, q) for p, q in zip(a, b)])
    deepest = table_depth(cam) - cfg.min_tcp_height
    lo = np.minimum(top + cfg.depth_below_top[0], deepest)
    hi = np.minimum(top + cfg.depth_below_top[1], deepest)
    depth = lo + rng.random(len(pick)) * (hi - lo)
    g = np.stack([centre[:, 0], centre[:, 1], phi, depth], -1)
    pert = rng.random(len(g)) < cfg.perturb_prob
    if pert.any():
        s = cfg.perturb_std
        k = int(pert.sum())
        g[pert, :2] += rng.normal(0, s[0], (k, 2))
        g[pert, 2] = wrap_angle(g[pert, 2] + rng.normal(0, s[1], k))
        g[pert, 3] = np.minimum(g[pert, 3] + rng.normal(0, s[2], k), deepest)
    g[:, 0] = np.clip(g[:, 0], 0.5, d.shape[1] - 0.5)
    g[:, 1] = np.clip(g[:, 1], 0.5, d.shape[0] - 0.5)
    return g


def _min_depth_on_segment(d: np.ndarray, a, b, samples: int = 16) -> float:
    t = np.linspace(0.0, 1.0, samples)[:, None]
    p = a[None] * (1 - t) + b[None] * t
    i = np.clip(np.floor(p[:, 0]).astype(int), 0, d.shape[1] - 1)
    j = np.clip(np.floor(p[:, 1]).astype(int), 0, d.shape[0] - 1)
    vals = d[j, i]
    vals = vals[vals > 0]
    return float(vals.min()) if len(vals) else float(d[d > 0].max())


def sample_on_objects(
    depth_m: np.ndarray,
    cam: G.CameraGeometry,
    n: int,
    rng: np.random.Generator,
    cfg: AntipodalConfig = AntipodalConfig(),
    min_height: float = 0.005,
) -> np.ndarray:
    """``n`` grasps with centres on pixels above the table (anything standing on it), uniform angles and
    depths below the surface there: mostly poor grasps, the negatives a scorer must learn to reject."""
    d = np.asarray(depth_m, np.float64)
    floor = table_depth(cam)
    jj, ii = np.nonzero((d > 0) & (d < floor - min_height))
    if len(jj) == 0:
        return np.zeros((0, 4))
    k = rng.integers(len(jj), size=n)
    top = d[jj[k], ii[k]]
    deepest = floor - cfg.min_tcp_height
    lo = np.minimum(top + cfg.depth_below_top[0], deepest)
    hi = np.minimum(top + cfg.depth_below_top[1], deepest)
    return np.stack(
        [ii[k] + rng.random(n), jj[k] + rng.random(n), wrap_angle(rng.uniform(-np.pi, np.pi, n)), lo + rng.random(n) * (hi - lo)],
        -1,
    )


def training_candidates(
    depth_m: np.ndarray,
    cam: G.CameraGeometry,
    n: int,
    rng: np.random.Generator,
    on_objects_frac: float = 0.35,
    cfg: AntipodalConfig = AntipodalConfig(),
) -> np.ndarray:
    """Candidates for a grasp dataset: antipodal ones (a part perturbed) mixed with random ones on objects, shuffled."""
    k = int(round(n * on_objects_frac))
    g = np.concatenate([sample_antipodal(depth_m, cam, n - k, rng, cfg), sample_on_objects(depth_m, cam, k, rng, cfg)])
    return g[rng.permutation(len(g))]
