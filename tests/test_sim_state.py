"""The collector's fast state and success reads give exactly ManiSkill's numbers, at every control step
of real episodes (the reference is recomputed here through ManiSkill's own wrappers, so the check holds on
any machine)."""

import pickle

import numpy as np
import pytest
import torch

from hl_tasks.collection import CollectConfig, EpisodeCollector
from hl_tasks.sim_state import StateLog, state_numpy


def _slow_evaluate(u) -> dict:
    u.direct_reads = False
    try:
        return u.evaluate()
    finally:
        u.direct_reads = True


@pytest.mark.parametrize("env_id,seed", [("HLRelocateObstacles-v1", 3), ("HLPlaceRoundBowl-v1", 5)])
def test_fast_state_and_evaluate_equal_maniskill_at_every_step(env_id, seed):
    col = EpisodeCollector(CollectConfig(env_id, "oracle"))
    u = col.env.unwrapped
    checked = []
    record = col._on_step

    def on_step(action, out):
        record(action, out)
        log: StateLog = col._traj.env_states
        assert log.fast
        fast = {g: {k: v[-1] for k, v in d.items()} for g, d in log.stacked().items()}
        slow = state_numpy(col.env)
        assert fast.keys() == slow.keys()
        for g in slow:
            assert fast[g].keys() == slow[g].keys()
            for k in slow[g]:
                np.testing.assert_array_equal(fast[g][k], slow[g][k], err_msg=f"{g}/{k}")
        info, ref = out[4], _slow_evaluate(u)
        for k, v in ref.items():
            assert torch.equal(info[k], v), k
        checked.append(bool(ref["success"][0]))

    col.executor.on_step = on_step
    try:
        rec = col.collect(0, seed)
    finally:
        col.close()
    assert len(checked) == len(rec.trajectory) > 100
    assert rec.success and checked[-1] and rec.trajectory.success == checked
    pickle.dumps(rec)  # a record travels from a worker process to the writer
    states = rec.trajectory.env_states.stacked()
    assert all(v.shape[0] == len(checked) + 1 for d in states.values() for v in d.values())
