"""``oracle`` (the task's scripted expert, privileged state) and ``random`` (uniform pick-and-places)."""

from __future__ import annotations

import numpy as np

from hl_tasks.oracles import oracle_action
from hl_tasks.random_policies import RandomPickPlaceConfig, random_pick_place
from policies.planning.samplers import action_bounds
from policies.registry import Decision, Policy, register


@register("oracle")
class OraclePolicy(Policy):
    def act(self, obs, env) -> Decision:
        return Decision(oracle_action(env).to_array())


@register("random")
class RandomPolicy(Policy):
    """Uniform pick-and-places over the workspace (``objects=True``: the random data policy, which picks
    on an object with probability 0.8, reading the simulator state)."""

    def act(self, obs, env) -> Decision:
        if self.options.get("objects", False):
            rs = np.random.RandomState(int(self.rng.integers(2**31)))
            return Decision(random_pick_place(env, rs, RandomPickPlaceConfig()).to_array())
        lo, hi = action_bounds()
        return Decision(self.rng.uniform(lo, hi))
