"""Torch datasets over hl-tasks episodes, for the predictive models, planners and baselines.

``KeyframeDataset`` yields one high-level example per item::

    frames     (T + 1, 3, H, W) float32 in [0, 1]   the keyframe images I_0..I_T
    depth      (T + 1, H, W) float32 metres
    s0         (5,) float32                          start gripper state (x, y, z, theta, gripper)
    states     (T + 1, 5) float32                    the gripper state at each keyframe (states[0] is s0)
    a_low      (T, 5) float32                        low-level actions (dx, dy, dz, dtheta, gripper)
    a_high     (6,) float32                          pick (x, y, theta), place (x, y, theta); NaN for babbling
    frame_stage (T + 1,) int64                       0 approach, 1 grasp, 2 move, 3 release, -1 babbling
    success    () bool
    index      () int64                              episode index

Episodes whose sequence is incomplete (the motion planner gave up) are skipped and counted in
``skipped`` (with their file names in ``skipped_paths``), never silently.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from demos.reader import episode_paths, read_episode


class KeyframeDataset(Dataset):
    def __init__(self, dataset_dirs: str | list[str], cache: bool = True, only_success: bool = False):
        dirs = [dataset_dirs] if isinstance(dataset_dirs, str) else list(dataset_dirs)
        self.paths: list[str] = []
        self.origins: list[tuple[str, str, int]] = []
        """(dataset folder, env id, seed) of each usable episode (a checkpoint card's training data)"""
        self.skipped_paths: list[str] = []
        self._cache: dict[int, dict] = {}
        self.cache = cache
        for d in dirs:
            for p in episode_paths(d):
                ep = read_episode(p, load_images=False)
                if not ep.completed or (only_success and not ep.success):
                    self.skipped_paths.append(p)
                    continue
                self.paths.append(p)
                self.origins.append((d, ep.env_id, ep.seed))
        if not self.paths:
            raise ValueError(f"no usable episodes in {dirs} ({len(self.skipped_paths)} skipped)")

    @property
    def skipped(self) -> int:
        return len(self.skipped_paths)

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> dict:
        if i in self._cache:
            return self._cache[i]
        ep = read_episode(self.paths[i])
        hl = ep.hl
        item = dict(
            frames=torch.from_numpy(np.ascontiguousarray(hl["rgb"].transpose(0, 3, 1, 2))).float() / 255.0,
            depth=torch.from_numpy(hl["depth"].astype(np.float32) / 1000.0),
            s0=torch.from_numpy(hl["s0"].astype(np.float32)),
            states=torch.from_numpy(hl["keyframes"].astype(np.float32)),
            a_low=torch.from_numpy(hl["a_low"].astype(np.float32)),
            a_high=torch.from_numpy(hl["action_base"].astype(np.float32)),
            frame_stage=torch.from_numpy(hl["frame_stage"].astype(np.int64)),
            success=torch.tensor(ep.success),
            index=torch.tensor(ep.episode_index),
        )
        if self.cache:
            self._cache[i] = item
        return item
