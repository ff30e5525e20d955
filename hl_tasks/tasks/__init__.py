"""The hl-tasks tasks; importing this module registers them in ManiSkill's registry."""

from hl_tasks.tasks.cube_to_goal import HLCubeToGoalEnv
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
"""the pick-and-place tasks (goal images, oracle pick-and-places, the high-level action wrapper)"""
CONTROL_TASK_IDS = ("HLCubeToGoal-v1",)
"""closed-loop control tasks (a reactive expert, no goal image): the behaviour-cloning study's setting"""

__all__ = [
    "TASK_IDS",
    "CONTROL_TASK_IDS",
    "HLCubeToGoalEnv",
    "HLRelocateEnv",
    "HLRelocateObstaclesEnv",
    "HLPlaceRoundBowlEnv",
    "HLPlaceRectBowlEnv",
    "HLPickPlaceRandomEnv",
]
