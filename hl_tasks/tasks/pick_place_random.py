"""HLPickPlaceRandom-v1: the data-collection scene for random pick-and-place."""

from __future__ import annotations

import numpy as np
from mani_skill.utils.registration import register_env

from hl_tasks.layout import sample_free_footprint
from hl_tasks.objects import OBJECT_SPECS
from hl_tasks.tasks.base import EpisodeLayout, Placement
from hl_tasks.tasks.relocate import MIN_GOAL_DISTANCE, HLRelocateEnv

RANDOM_SCENE_KINDS = ("sponge", "football", "plush", "hammer", "round_bowl")
"""Kinds the random scene draws from: never the rectangle bowl (held out)."""


@register_env("HLPickPlaceRandom-v1", max_episode_steps=600)
class HLPickPlaceRandomEnv(HLRelocateEnv):
    """**Task Description:**
    The data-collection scene: 1-3 objects drawn without replacement from the sponge, the toy
    football, the plush toy, the toy hammer and the round bowl (never the rectangle bowl), for random
    pick-and-place and babbling datasets. To keep every task goal-conditioned, the first drawn
    object has a goal position as in HLRelocate-v1; collection policies ignore it.

    **Randomizations:**
    - the number of objects (1, 2 or 3, equally likely) and their kinds
    - every object's xy and yaw over the workspace, overlap-free with a 1 cm gap; a sponge is face
      up or back side up
    - the goal xy of the first object, at least 10 cm from its start

    **Success Conditions:**
    - the first object's xy is within 3 cm of its goal, released and at rest (as in HLRelocate-v1)
    """

    object_kinds = RANDOM_SCENE_KINDS

    def _sample_layout(self, rng: np.random.RandomState) -> EpisodeLayout:
        n = 1 + int(rng.randint(3))
        kinds = [RANDOM_SCENE_KINDS[int(i)] for i in rng.permutation(len(RANDOM_SCENE_KINDS))[:n]]
        placed, placements = [], {}
        for kind in kinds:
            f = sample_free_footprint(rng, OBJECT_SPECS[kind].footprint_half, placed)
            placed.append(f)
            placements[kind] = Placement(f, bool(rng.rand() < 0.5) if kind == "sponge" else False)
        target = kinds[0]
        start = placements[target].footprint
        others = placed[1:]
        for _ in range(500):
            g = sample_free_footprint(rng, start.half, others, yaw=start.yaw)
            if np.hypot(g.x - start.x, g.y - start.y) >= MIN_GOAL_DISTANCE:
                break
        return EpisodeLayout(placements, target=target, goal_xy=(g.x, g.y))
