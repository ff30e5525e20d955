"""HLPlaceRoundBowl-v1: put the sponge or the football into a round bowl."""

from mani_skill.utils.registration import register_env

from hl_tasks.tasks.bowl_task import HLPlaceBowlEnv


@register_env("HLPlaceRoundBowl-v1", max_episode_steps=600)
class HLPlaceRoundBowlEnv(HLPlaceBowlEnv):
    """**Task Description:**
    Put the target object, a sponge or a toy football, into a **round bowl**: a hollow blue
    container (16 cm across, 5 cm deep) with a floor and a wall the object can rest within.
    Up to two distractor objects (the other target kind, the plush toy, the hammer) share the table.

    **Randomizations:**
    - the target kind, its pose and (sponge) flip, as in HLRelocate-v1
    - the bowl's xy and yaw over the workspace; 0-2 distractors (``num_distractors`` fixes the count)
    - all footprints are overlap-free with a 2 cm gap

    **Success Conditions:**
    - the xy of the target's geometric centre lies inside the bowl's inner footprint (``is_obj_in_bowl_footprint``)
    - its centre is below the rim (``is_obj_below_rim``)
    - it is released and at rest (``is_released``, ``is_obj_at_rest``)
    """

    bowl_kind = "round_bowl"
