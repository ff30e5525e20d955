"""hl-tasks: ManiSkill3 tasks and tools for high-level (pick-and-place) robot manipulation.

``import hl_tasks`` registers the tasks in ManiSkill's registry (and in gymnasium's), so
``gym.make("HLRelocate-v1")`` works; ``gym.make("hl_tasks:HLRelocate-v1")`` works from a process
that never imported the pack.
"""

__version__ = "0.1.0"

from hl_tasks.tasks import CONTROL_TASK_IDS, TASK_IDS  # noqa: E402  (registers the envs)

__all__ = ["TASK_IDS", "CONTROL_TASK_IDS", "__version__"]
