"""``oracle`` (the task's scripted expert, privileged state) and ``random`` (uniform pick-and-places)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hl_tasks.oracles import oracle_action
from hl_tasks.random_policies import RandomPickPlaceConfig, random_pick_place
from policies.options import opt
from policies.planning.samplers import action_bounds
from policies.registry import Decision, Policy, register


@register("oracle")
class OraclePolicy(Policy):
    def act(self, obs, env) -> Decision:
        return Decision(oracle_action(env).to_array())


@dataclass(frozen=True)
class RandomOptions:
    objects: bool = opt(
        False, "the random data policy instead: picks on an object with probability 0.8 (reads the simulator state)"
    )


@register("random")
class RandomPolicy(Policy):
    """Uniform pick-and-places over the workspace."""

    Options = RandomOptions

    def act(self, obs, env) -> Decision:
        if self.opts.objects:
            rs = np.random.RandomState(int(self.rng.integers(2**31)))
            return Decision(random_pick_place(env, rs, RandomPickPlaceConfig()).to_array())
        lo, hi = action_bounds()
        return Decision(self.rng.uniform(lo, hi))


@register("cube_expert")
class CubeExpertPolicy(Policy):
    """HLCubeToGoal-v1's reactive scripted expert (``hl_tasks.cube_expert``), from the study's state: the expert
    row of the behaviour-cloning study's Table 1; in panda-gym's PandaPickAndPlace-v3 with its settings there
    (``hl_tasks.panda_gym_setting.PANDA_GYM_EXPERT``)."""

    kind = "control"
    setting = "cube"
    needs_images = False
    needs_views = ()

    def reset(self, env, seed: int) -> None:
        from hl_tasks.cube_expert import CubeExpertConfig
        from hl_tasks.panda_gym_setting import PANDA_GYM_ENV_ID, PANDA_GYM_EXPERT

        super().reset(env, seed)
        self.cfg = PANDA_GYM_EXPERT if env.spec is not None and env.spec.id == PANDA_GYM_ENV_ID else CubeExpertConfig()

    def act(self, obs, env) -> Decision:
        from hl_tasks.cube_expert import cube_expert_action

        return Decision(cube_expert_action(obs["state"], self.cfg))
