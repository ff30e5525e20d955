"""HLPlaceRectBowl-v1: put the object into a rectangle bowl (the held-out task)."""

from mani_skill.utils.registration import register_env

from hl_tasks.objects import BOWL_COLORS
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

    **Options:**
    - ``tray_color="orange"`` (default) or ``"blue"``, the round bowl's colour: with blue the tray differs from the
      training bowl in shape only, so a generalization result separates shape from colour
      (``gym.make("HLPlaceRectBowl-v1", tray_color="blue")``; ``policies.evaluate --env-kwarg tray_color=blue``)
    """

    bowl_kind = "rect_bowl"

    def __init__(self, *args, tray_color: str = "orange", **kwargs):
        if tray_color not in BOWL_COLORS:
            raise ValueError(f"unknown tray_color {tray_color!r}; choose one of: {', '.join(BOWL_COLORS)}")
        self.tray_color = tray_color
        super().__init__(*args, **kwargs)

    def _builder_kwargs(self, kind: str) -> dict:
        return dict(color=self.tray_color) if kind == self.bowl_kind else {}
