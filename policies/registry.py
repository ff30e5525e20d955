"""Every approach as one policy class behind one registry, for ``policies.evaluate``.

A policy gets the harness's observation (``rgb``, ``depth`` (metres), ``goal_rgb``, ``goal_depth`` and
``camera``, a ``CameraGeometry``) and returns a ``Decision``: a pick-and-place (``kind = "high_level"``,
executed by ``HighLevelActionWrapper``) or a low-level end-effector displacement (``kind = "low_level"``,
executed by ``LowLevelActionWrapper``), with what it cost to decide.

    @register("my_policy")
    class MyPolicy(Policy):
        def act(self, obs, env) -> Decision: ...
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

REGISTRY: dict[str, type["Policy"]] = {}


def register(name: str) -> Callable[[type], type]:
    def deco(cls):
        if name in REGISTRY:
            raise ValueError(f"policy {name!r} registered twice")
        cls.name = name
        REGISTRY[name] = cls
        return cls

    return deco


@dataclass
class Decision:
    action: np.ndarray
    iterations: int = 0
    """CEM iterations spent on this decision (0 for policies that do not plan)"""
    plan_seconds: float = 0.0
    predicted: np.ndarray | None = None
    """(H, W, 3) uint8 predicted outcome of the action, where the policy has one"""
    pick_z: float | None = None
    """base-frame TCP height of the grasp, for policies that choose it (else read from the depth image)"""
    info: dict = field(default_factory=dict)


class Policy:
    name = ""
    kind = "high_level"
    plans = False
    """whether ``iterations`` means CEM iterations (reported as avg_cem_iterations)"""
    env_kwargs: dict = {}
    """extra ``gym.make`` kwargs the policy needs (e.g. a higher-resolution camera)"""

    def __init__(self, **options):
        self.options = options

    def reset(self, env, seed: int) -> None:
        self.rng = np.random.default_rng(seed + 104729)

    def act(self, obs: dict, env) -> Decision:
        raise NotImplementedError(f"{type(self).__name__} must implement act(obs, env)")


def make_policy(name: str, **options) -> Policy:
    _load_all()
    if name not in REGISTRY:
        raise SystemExit(f"error: unknown policy {name!r}; registered: {', '.join(sorted(REGISTRY))}")
    return REGISTRY[name](**options)


def _load_all() -> None:
    """Import the modules that register policies (kept lazy: each pulls in its own models)."""
    import policies.agents  # noqa: F401
