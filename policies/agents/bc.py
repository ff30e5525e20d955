"""The behaviour-cloning models as closed-loop control policies (``kind = 'control'``, ``policies.bc.env``)."""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np
import torch

from policies.bc.models import MODELS
from policies.options import opt
from policies.registry import Decision, Policy, register


@dataclass(frozen=True)
class BCOptions:
    ckpt: str | None = opt(
        None,
        "checkpoint of python -m policies.bc.train (default: the shipped bc_state, bc_transformer or bc_image holding this model)",
    )
    binary_gripper: bool = opt(True, "snap the gripper command to open / closed, as the expert's always is (False: the raw mean)")
    ensemble_decay: float = opt(
        0.01, "chunking models: weight exp(-decay * i) of the i-th oldest prediction for a step (ACT's 0.01)"
    )
    temporal_ensemble: bool = opt(
        True, "chunking models: execute the ensemble of the overlapping chunks (False: each chunk's first action)"
    )
    latch: bool = opt(
        False,
        "single-step models with the absolute read-out as their bottleneck: the goal always, and the object until the "
        "first close command, from the first frame's read-out, where the hand cannot be mistaken for the object "
        "(policies.bc.readout.latched)",
    )


class BCPolicy(Policy):
    """A behaviour-cloning model as a closed-loop controller: the mean of the Gaussian head is the action;
    sequence models see the last ``window`` observations (a state MLP with ``obs_steps`` > 1 its last states), zeros
    before the episode start."""

    kind = "control"
    Options = BCOptions

    def __init__(self, opts=None):
        super().__init__(opts)
        from policies.bc.checkpoint import load_bc

        ckpt = self.opts.ckpt or shipped_for(self.name)
        if not ckpt:
            raise SystemExit(
                f"error: policy {self.name!r} has no shipped checkpoint; pass --opt ckpt=PATH (a policies.bc.train checkpoint)"
            )
        self.model, _ = load_bc(ckpt)
        self.checkpoints = [ckpt]
        if self.model.cfg.model != self.name:
            raise SystemExit(f"error: {ckpt} holds a {self.model.cfg.model} model, not {self.name}")
        self.setting = self.model.cfg.setting
        """the BC setting the model was trained in (``policies.bc.cube_env.SETTINGS``); the harness checks the task"""
        self.needs_images = self.model.cfg.images
        self.needs_views = ()
        """the views beside the scene camera that its env must render (``policies.bc.env.ControlWrapper(views=...)``): none"""
        self.binary_gripper = self.opts.binary_gripper
        self.window: deque = deque(maxlen=self.model.cfg.input_window)
        self.first = None
        from policies.bc.chunking import TemporalEnsemble

        self.ensemble = TemporalEnsemble(self.model.cfg.chunk, self.opts.ensemble_decay)
        self.t = 0
        cfg = self.model.cfg
        if self.opts.latch and not (cfg.uses_absolute_readout and cfg.uses_bottleneck and not cfg.sequence):
            raise SystemExit(
                f"error: latch=True needs a single-step image model with the absolute read-out as its bottleneck; "
                f"{ckpt} holds {cfg.model} (readout={cfg.readout}, bottleneck={cfg.bottleneck})"
            )
        self.first_readout = None
        self.closed = False
        self.readout = None
        """the read-out the last action was decided from (with ``latch``; the closed-loop probe scores it)"""

    def reset(self, env, seed: int) -> None:
        super().reset(env, seed)
        self.window.clear()
        self.first = None
        self.ensemble.reset()
        self.t = 0
        self.first_readout = None
        self.closed = False
        self.readout = None

    def _input(self, obs) -> torch.Tensor:
        if self.model.cfg.setting == "cube":
            from policies.bc.cube_env import cube_image_input

            return cube_image_input(obs["rgb"]) if self.model.cfg.images else torch.as_tensor(obs["state"], dtype=torch.float32)
        if self.model.cfg.images:
            from policies.bc.data import camera_input

            return camera_input(obs["rgb"], obs["depth"])
        from policies.bc.env import kind_index, policy_state

        return policy_state(obs["state"], kind_index(obs["target_kind"]))

    def act(self, obs, env) -> Decision:
        t0 = time.perf_counter()
        self.window.append(self._input(obs))
        if self.first is None:  # the episode's first observation (image models with first_frame)
            self.first = self.window[-1]
        if self.model.cfg.input_window > 1:  # a sequence model's window, or the state MLP's stacked states
            w = self.model.cfg.input_window
            items = list(self.window)
            pad = [torch.zeros_like(items[0])] * (w - len(items))
            x = torch.stack(pad + items)[None]
        else:
            x = self.window[-1][None]
        p = None
        if self.model.cfg.uses_proprio:
            p = torch.as_tensor(obs["state"], dtype=torch.float32)[self.model.cfg.proprio_index][None]
        first = self.first[None] if self.model.cfg.uses_first_frame else None
        readout = None
        if self.opts.latch:
            from policies.bc.readout import latched

            with torch.no_grad():
                now = self.model.read_scene(x, first)
            if self.first_readout is None:
                self.first_readout = now
            readout = self.readout = latched(now, self.first_readout, self.closed)
        a = self.model.act(x, p, first, readout)[0].numpy()
        if self.model.cfg.chunk > 1:
            self.ensemble.add(self.t, a)
            a = self.ensemble.action(self.t).astype(np.float32) if self.opts.temporal_ensemble else a[0]
        self.t += 1
        if self.binary_gripper:  # the expert's gripper command is open (1) or closed (-1), never between
            a[-1] = 1.0 if a[-1] >= 0 else -1.0
        self.closed = self.closed or bool(a[-1] < 0)
        return Decision(a, plan_seconds=time.perf_counter() - t0)


def shipped_for(model_name: str) -> str | None:
    """The shipped checkpoint (``bc_state``, ``bc_transformer``, ``bc_image``) that holds a model of this name, if any."""
    import os

    from policies.train.checkpoint_io import load_state
    from policies.train.zoo import SHIPPED

    for name, s in SHIPPED.items():
        if s.family == "bc" and os.path.exists(s.path) and load_state(s.path)["config"]["model"] == model_name:
            return name
    return None


for _name in MODELS:
    register(_name)(type(f"BCPolicy_{_name}", (BCPolicy,), {"__doc__": BCPolicy.__doc__}))
del _name
