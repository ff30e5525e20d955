"""Every approach as one policy class behind one registry, for ``policies.evaluate``.

A policy gets the harness's observation (``rgb``, ``depth`` (metres), ``goal_rgb``, ``goal_depth`` and
``camera``, a ``CameraGeometry``) and returns a ``Decision``: a pick-and-place (``kind = "high_level"``,
executed by ``HighLevelActionWrapper``) or a low-level end-effector displacement (``kind = "low_level"``,
executed by ``LowLevelActionWrapper``), with what it cost to decide.

    @dataclass(frozen=True)
    class MyOptions:
        samples: int = opt(100, "CEM candidates per iteration")

    @register("my_policy")
    class MyPolicy(Policy):
        Options = MyOptions
        def act(self, obs, env) -> Decision: ...   # self.opts.samples

Options are typed (``policies.options``): an unknown key or a bad value is an error listing the valid ones, and
each policy's defaults are its best measured settings. A policy that loads checkpoints lists them in
``checkpoints`` (names or paths), so the harness can check their training seeds against the evaluation seeds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from policies.options import NoOptions, OptionError, parse_options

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
    Options: type = NoOptions
    """the dataclass of the policy's options"""

    def __init__(self, opts=None):
        self.opts = opts if opts is not None else self.Options()
        self.options = asdict(self.opts)
        self.checkpoints: list[str] = []
        """the checkpoints (shipped names or paths) the policy runs"""

    def reset(self, env, seed: int) -> None:
        self.rng = np.random.default_rng(seed + 104729)

    def act(self, obs: dict, env) -> Decision:
        raise NotImplementedError(f"{type(self).__name__} must implement act(obs, env)")


def policy_class(name: str) -> type[Policy]:
    _load_all()
    if name not in REGISTRY:
        raise SystemExit(f"error: unknown policy {name!r}; registered: {', '.join(sorted(REGISTRY))}")
    return REGISTRY[name]


def make_policy(name: str, **options) -> Policy:
    """The registered policy ``name`` with its options (``key=value`` strings or typed values)."""
    cls = policy_class(name)
    try:
        opts = parse_options(cls.Options, options, name)
    except OptionError as e:
        raise SystemExit(f"error: {e}") from None
    return cls(opts)


def _load_all() -> None:
    """Import the modules that register policies (kept lazy: each pulls in its own models)."""
    import policies.agents  # noqa: F401
