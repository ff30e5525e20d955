"""The behaviour-cloning models as closed-loop control policies (``kind = 'control'``, ``policies.bc.env``)."""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import torch

from policies.bc.models import MODELS
from policies.registry import Decision, Policy, register


class BCPolicy(Policy):
    """Option ``ckpt``: a checkpoint of ``python -m policies.train_bc`` (default: the shipped ``bc_state`` or
    ``bc_transformer`` or ``bc_image`` if it holds this model). The mean of the Gaussian head is the action; sequence models see the last
    ``window`` observations, zeros before the episode start. Option ``binary_gripper`` (default 1): the
    gripper command is snapped to open / closed, as the expert's always is (0: the raw mean).

    Options ``object_offset`` and ``goal_offset`` (metres, default 0; state models only): a perception-error probe.
    The state policy is given the object's and the goal's positions in the plane moved by a fixed offset of that
    length, in a direction drawn anew each episode from the episode's seed (the TCP-to-object vector moves with the
    object): the error of an image model's read-out of the scene, measured in docs/RESULTS.md. It tells how much
    perception error a policy that decides well tolerates."""

    kind = "control"

    def __init__(self, **options):
        super().__init__(**options)
        from policies.train_bc import load_bc

        ckpt = options.get("ckpt") or shipped_for(self.name)
        if not ckpt:
            raise SystemExit(f"error: policy {self.name!r} has no shipped checkpoint; pass --opt ckpt=PATH (a policies.train_bc checkpoint)")
        self.model, _ = load_bc(ckpt)
        if self.model.cfg.model != self.name:
            raise SystemExit(f"error: {ckpt} holds a {self.model.cfg.model} model, not {self.name}")
        self.needs_images = self.model.cfg.images
        self.needs_views = self.model.cfg.extra_views
        """the views beside the scene camera that its env must render (``policies.bc.env.ControlWrapper(views=...)``)"""
        self.binary_gripper = bool(int(options.get("binary_gripper", 1)))
        self.window: deque = deque(maxlen=self.model.cfg.input_window)
        self.first = None
        self.offsets = {k: float(options.get(k, 0.0)) for k in ("object_offset", "goal_offset")}
        if any(self.offsets.values()) and self.needs_images:
            raise SystemExit("error: object_offset / goal_offset perturb a state policy's input; this policy sees images")
        self.shift = None

    def reset(self, env, seed: int) -> None:
        super().reset(env, seed)
        self.window.clear()
        self.first = None
        angles = np.random.default_rng([seed, 7919]).uniform(0.0, 2 * np.pi, size=2)  # the same for every policy
        self.shift = {k: r * np.array([np.cos(a), np.sin(a)], np.float32) for (k, r), a in zip(self.offsets.items(), angles)}

    def _perturbed(self, state: np.ndarray) -> np.ndarray:
        """The state vector with the object and the goal moved by this episode's offsets (``object_offset``, ``goal_offset``)."""
        from policies.bc.env import GOAL_SLICE, OBJ_XY_SLICE, TCP_TO_OBJ_SLICE

        x = np.array(state, np.float32, copy=True)
        x[OBJ_XY_SLICE] += self.shift["object_offset"]
        x[TCP_TO_OBJ_SLICE][:2] += self.shift["object_offset"]
        x[GOAL_SLICE] += self.shift["goal_offset"]
        return x

    def _input(self, obs) -> torch.Tensor:
        if self.model.cfg.images:
            from policies.bc.data import camera_input

            missing = [v for v in self.needs_views if f"{v}_rgb" not in obs]
            if missing:
                raise ValueError(f"this image policy sees the {missing} view(s) beside the scene camera: run it in an env "
                                 f"made with them (policies.bc.env.ControlWrapper(views={self.needs_views}))")
            more = [obs[f"{v}_{k}"] for v in self.needs_views for k in ("rgb", "depth")]
            return camera_input(obs["rgb"], obs["depth"], *more)
        from policies.bc.env import kind_index, policy_state

        state = self._perturbed(obs["state"]) if any(self.offsets.values()) else obs["state"]
        return policy_state(state, kind_index(obs["target_kind"]))

    def act(self, obs, env) -> Decision:
        t0 = time.perf_counter()
        self.window.append(self._input(obs))
        if self.first is None:  # the episode's first observation (image models with first_frame)
            self.first = self.window[-1]
        if self.model.cfg.sequence:
            w = self.model.cfg.input_window
            items = list(self.window)
            pad = [torch.zeros_like(items[0])] * (w - len(items))
            x = torch.stack(pad + items)[None]
        else:
            x = self.window[-1][None]
        p = None
        if self.model.cfg.uses_proprio:
            from policies.bc.env import proprio

            p = proprio(obs["state"])[None]
        first = self.first[None] if self.model.cfg.uses_first_frame else None
        a = self.model.act(x, p, first)[0].numpy()
        if self.binary_gripper:  # the expert's gripper command is open (1) or closed (-1), never between
            a[-1] = 1.0 if a[-1] >= 0 else -1.0
        return Decision(a, plan_seconds=time.perf_counter() - t0)


def shipped_for(model_name: str) -> str | None:
    """The shipped checkpoint (``bc_state``, ``bc_transformer``, ``bc_image``) that holds a model of this name, if any."""
    import os

    from policies.checkpoint_io import load_state
    from policies.train_bc import SHIPPED, SHIPPED_DIR

    for name, f in SHIPPED.items():
        path = os.path.join(SHIPPED_DIR, f)
        if os.path.exists(path) and load_state(path)["config"]["model"] == model_name:
            return name
    return None


for _name in MODELS:
    register(_name)(type(f"BCPolicy_{_name}", (BCPolicy,), {"__doc__": BCPolicy.__doc__}))
del _name
