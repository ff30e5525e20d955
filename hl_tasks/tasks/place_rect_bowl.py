"""HLPlaceRectBowl-v1: put the object into a rectangle bowl (the held-out task)."""

from mani_skill.utils.registration import register_env

from hl_tasks.tasks.bowl_task import HLPlaceBowlEnv


@register_env("HLPlaceRectBowl-v1", max_episode_steps=600)
class HLPlaceRectBowlEnv(HLPlaceBowlEnv):
    """**Task Description:**
    Put the target object, a sponge or a toy football, into a **rectangle bowl**: a hollow orange
    tray (22 cm x 15 cm outside, 5 cm deep). This is the held-out task of the generalization study:
    no training data of any approach may show the rectangle bowl (``HLPickPlaceRandom-v1`` never
    draws it).

    **Randomizations:**
    - the target kind, its pose and (sponge) flip, as in HLRelocate-v1
    - the tray's xy and yaw over the workspace; 0-2 distractors (``num_distractors`` fixes the count)

    **Success Conditions:**
    - the xy of the target's geometric centre lies inside the tray's inner rectangle (``is_obj_in_bowl_footprint``)
    - its centre is below the rim (``is_obj_below_rim``)
    - it is released and at rest (``is_released``, ``is_obj_at_rest``)
    """

    bowl_kind = "rect_bowl"
