"""The hl-tasks tasks; importing this module registers them in ManiSkill's registry."""

from hl_tasks.tasks.pick_place_random import HLPickPlaceRandomEnv
from hl_tasks.tasks.place_rect_bowl import HLPlaceRectBowlEnv
from hl_tasks.tasks.place_round_bowl import HLPlaceRoundBowlEnv
from hl_tasks.tasks.relocate import HLRelocateEnv
from hl_tasks.tasks.relocate_obstacles import HLRelocateObstaclesEnv

TASK_IDS = (
    "HLRelocate-v1",
    "HLRelocateObstacles-v1",
    "HLPlaceRoundBowl-v1",
    "HLPlaceRectBowl-v1",
    "HLPickPlaceRandom-v1",
)

__all__ = [
    "TASK_IDS",
    "HLRelocateEnv",
    "HLRelocateObstaclesEnv",
    "HLPlaceRoundBowlEnv",
    "HLPlaceRectBowlEnv",
    "HLPickPlaceRandomEnv",
]
