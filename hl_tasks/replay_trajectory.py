"""ManiSkill's trajectory replay / conversion tool, with the hl-tasks envs registered first.

    python -m hl_tasks.replay_trajectory --traj-path DIR/trajectory.h5 [ManiSkill's options]
    python -m hl_tasks.replay_trajectory --traj-path DIR/trajectory.h5 -o rgb -c pd_ee_delta_pose --save-traj

Takes exactly the arguments of ``python -m mani_skill.trajectory.replay_trajectory`` (``--help``).
ManiSkill's tool calls ``gym.make`` with the id stored in the json, which it only knows once the pack
is imported; this module imports it (also in the tool's worker processes, which re-import it).
"""

import multiprocessing as mp

from mani_skill.trajectory.replay_trajectory import main, parse_args

import hl_tasks  # noqa: F401  (registers the envs, here and in spawned workers)

if __name__ == "__main__":
    mp.set_start_method("spawn")
    main(parse_args())
