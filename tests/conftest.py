import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session", autouse=True)
def _quiet_maniskill():
    import logging

    logging.getLogger("mani_skill").setLevel(logging.ERROR)
    yield


def make_env(env_id: str, **kwargs):
    import gymnasium as gym

    import hl_tasks  # noqa: F401

    kwargs.setdefault("obs_mode", "none")
    kwargs.setdefault("control_mode", "pd_joint_pos")
    return gym.make(env_id, **kwargs)
