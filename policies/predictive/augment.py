"""Mirror augmentation of pick-and-place examples: the image flipped and the actions mirrored with it.

The scene camera looks straight down (``hl_tasks.geometry``), so flipping an image is mirroring the
table about a line through the image centre. The actions follow: positions are mirrored in the base
frame, yaws become their mirror images (a reflection turns an angle theta into 2 alpha - theta) and
yaw increments change sign. The objects are symmetric enough and the lighting even enough that a
mirrored example looks like a real one. The robot is not: its mirror image is a different arm, so
only the left-right flip is offered for models that draw the arm (``SVGPredictor``); the CVAE, which
only draws the last frame, where the arm has left the view, can take both flips.
"""

from __future__ import annotations

import numpy as np
import torch

from policies.predictive.transport import table_to_normalized, wrap_half_pi

FLIPS = {"lr": -1, "ud": -2}
"""name -> the image dimension it reverses: ``lr`` mirrors image columns, ``ud`` image rows"""


def mirror_in_base(flip: str, image_size: int) -> tuple[np.ndarray, np.ndarray]:
    """``(M, p)`` with ``xy' = p + M (xy - p)``: the base-frame reflection an image flip makes."""
    A, b = table_to_normalized(image_size)
    F = np.diag([-1.0, 1.0]) if flip == "lr" else np.diag([1.0, -1.0])
    M = np.linalg.inv(A) @ F @ A
    return M, -np.linalg.solve(A, b)


def _mirror_yaw(theta: torch.Tensor, M: torch.Tensor) -> torch.Tensor:
    c, s = torch.cos(theta), torch.sin(theta)
    return torch.atan2(M[1, 0] * c + M[1, 1] * s, M[0, 0] * c + M[0, 1] * s)


def flip_batch(batch: dict, flip: str, mask: torch.Tensor) -> dict:
    """A copy of a training batch (``frames``, ``s0``, ``a_low``, optionally ``states`` and ``a_high``) with the
    examples where ``mask`` (B,) is true mirrored by ``flip``; the others unchanged."""
    if flip not in FLIPS:
        raise ValueError(f"unknown flip {flip!r}; one of {sorted(FLIPS)}")
    frames = batch["frames"]
    M_np, p_np = mirror_in_base(flip, frames.shape[-1])
    M, p = torch.tensor(M_np, dtype=frames.dtype), torch.tensor(p_np, dtype=frames.dtype)
    out = dict(batch)
    m = mask.to(torch.bool)

    def pick(new, old):
        return torch.where(m.view(-1, *([1] * (old.ndim - 1))), new, old)

    def gripper_states(s):  # (..., 5) x, y, z, yaw, gripper: the position and the yaw mirrored
        s = s.clone()
        s[..., :2] = p + (s[..., :2] - p) @ M.T
        s[..., 3] = _mirror_yaw(s[..., 3], M)
        return s

    out["frames"] = pick(torch.flip(frames, dims=[FLIPS[flip]]), frames)
    for key in ("s0", "states"):  # the start state, and every keyframe's where the batch holds them
        if key in batch:
            out[key] = pick(gripper_states(batch[key]), batch[key])
    a = batch["a_low"].clone()
    a[..., :2] = a[..., :2] @ M.T  # displacements: the linear part only
    a[..., 3] = -a[..., 3]  # a reflection reverses turning
    out["a_low"] = pick(a, batch["a_low"])
    if "a_high" in batch:
        h = batch["a_high"].clone()
        for o in (0, 3):
            h[:, o : o + 2] = p + (h[:, o : o + 2] - p) @ M.T
            h[:, o + 2] = _mirror_yaw(h[:, o + 2], M)
        h[:, 2] = wrap_half_pi(h[:, 2])  # the pick yaw's convention
        out["a_high"] = pick(h, batch["a_high"])
    return out
