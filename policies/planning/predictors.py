"""Outcome predictors for the planners: ``predict_last(state, actions) -> (N, 3, H, W)`` in [0, 1].

* ``LearnedPredictor``: a trained predictive model (``SVGPredictor``: each candidate pick-and-place is
  decomposed and rolled out autoregressively from I_0; ``CVAE``: the last frame directly).
* ``PerfectPredictor``: executes each candidate in the simulator from the current state, renders the
  real outcome and restores the state (slow; separates planner bugs from model errors in tests).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hl_tasks import geometry as G
from hl_tasks.actions import ActionError, HighLevelAction
from hl_tasks.wrappers import HighLevelConfig, plan_pick_place


@dataclass
class Observation:
    rgb: np.ndarray
    """(H, W, 3) uint8"""
    depth_m: np.ndarray
    """(H, W) metres"""
    camera: G.CameraGeometry


def to_tensor(rgb: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 -> (3, H, W) float in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1))).float() / 255.0


def decompose_batch(actions: np.ndarray, obs: Observation, hl_cfg: HighLevelConfig) -> tuple[np.ndarray, np.ndarray]:
    """(N, 6) base-frame pick-and-places -> s0 (N, 5) and a_low (N, T, 5), heights from the depth image."""
    hm = obs.camera.depth_to_heightmap(obs.depth_m)
    s0s, lows = [], []
    for a in actions:
        dec = plan_pick_place(HighLevelAction.from_array(a), None, obs.camera, hl_cfg, heightmap=hm).decomposition
        s0s.append(dec.s0)
        lows.append(dec.a_low)
    return np.stack(s0s), np.stack(lows)


class LearnedPredictor:
    def __init__(self, model, hl_cfg: HighLevelConfig | None = None, chunk: int = 200, seed: int = 0):
        self.model = model.eval()
        self.hl_cfg = hl_cfg or HighLevelConfig()
        self.chunk = chunk
        self.generator = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def predict_last(self, obs: Observation, actions: np.ndarray) -> torch.Tensor:
        f0 = to_tensor(obs.rgb)
        if f0.shape[-1] != self.model.cfg.image_size:
            raise ValueError(
                f"the model expects {self.model.cfg.image_size}x{self.model.cfg.image_size} images, got {tuple(f0.shape[1:])}"
            )
        outs = []
        if self.model.kind == "svg":
            s0, a_low = decompose_batch(actions, obs, self.hl_cfg)
        for k in range(0, len(actions), self.chunk):
            n = min(self.chunk, len(actions) - k)
            frame0 = f0[None].expand(n, -1, -1, -1)
            if self.model.kind == "svg":
                outs.append(
                    self.model.rollout(
                        frame0,
                        torch.from_numpy(s0[k : k + n]).float(),
                        torch.from_numpy(a_low[k : k + n]).float(),
                        generator=self.generator,
                        last_only=True,
                    )
                )
            else:
                outs.append(
                    self.model.predict_last(frame0, torch.from_numpy(actions[k : k + n]).float(), generator=self.generator)
                )
        return torch.cat(outs)


class PerfectPredictor:
    """Ground truth by simulation: run each candidate from the saved state, render, restore."""

    def __init__(self, env, hl_cfg: HighLevelConfig | None = None):
        from dataclasses import replace

        from hl_tasks.executor import KeyframeExecutor
        from hl_tasks.wrappers import default_executor_config

        self.env = env
        self.executor = KeyframeExecutor(env, replace(default_executor_config(env), render=False))
        self.hl_cfg = hl_cfg or HighLevelConfig()
        self.executed = 0

    def predict_last(self, obs: Observation, actions: np.ndarray) -> torch.Tensor:
        u = self.env.unwrapped
        state = u.get_state_dict()
        depth_mm = (obs.depth_m * 1000).astype(np.int16)
        outs = []
        for a in actions:
            try:
                plan = plan_pick_place(HighLevelAction.from_array(a), depth_mm, obs.camera, self.hl_cfg)
                self.executor.execute_decomposition(plan.decomposition, first_frame=(obs.rgb, depth_mm))
                rgb = self.executor.render()[0]
            except ActionError:
                rgb = obs.rgb
            self.executed += 1
            outs.append(to_tensor(rgb))
            u.set_state_dict(state)
            self.executor.motion.sync_base_pose()
        return torch.stack(outs)
