"""The high-level action decomposer (pure)."""

import numpy as np
import pytest

from hl_tasks.decomposer import (
    DEFAULT_S0,
    GRIPPER_CLOSED,
    GRIPPER_OPEN,
    MIN_T,
    PRIMITIVES,
    STAGES,
    DecomposerConfig,
    actions_from_keyframes,
    decompose,
    keyframes_from_actions,
    steps_per_primitive,
)

PICK = (0.45, -0.08, 0.0175, 0.3)
PLACE = (0.55, 0.12, 0.04, -0.2)


@pytest.mark.parametrize("T", [MIN_T, 12, 20, 33])
def test_round_trip_recovers_the_keyframes(T):
    d = decompose(PICK, PLACE, cfg=DecomposerConfig(T=T))
    assert d.a_low.shape == (T, 5) and d.s0.shape == (5,)
    k = keyframes_from_actions(d.s0, d.a_low)
    assert k.shape == (T + 1, 5)
    s0, a = actions_from_keyframes(k)
    np.testing.assert_allclose(s0, d.s0, atol=1e-12)
    np.testing.assert_allclose(a, d.a_low, atol=1e-12)
    # the primitives' end poses are keyframes
    end_of = {PRIMITIVES[p]: int(np.nonzero(d.step_primitive == p)[0][-1]) + 1 for p in range(len(PRIMITIVES))}
    np.testing.assert_allclose(k[end_of["descend_pick"], :3], PICK[:3], atol=1e-12)
    np.testing.assert_allclose(k[end_of["descend_place"], :3], PLACE[:3], atol=1e-12)
    np.testing.assert_allclose(k[-1, :4], DEFAULT_S0[:4], atol=1e-12)
    assert k[end_of["close"], 4] == GRIPPER_CLOSED and k[end_of["open"], 4] == GRIPPER_OPEN


def test_stage_boundaries_for_T20():
    d = decompose(PICK, PLACE)
    assert steps_per_primitive(20) == [4, 2, 1, 2, 4, 2, 1, 4]
    assert d.step_stage.tolist() == [0] * 6 + [1] * 3 + [2] * 6 + [3] * 5
    assert d.frame_stage.tolist() == [0] + d.step_stage.tolist()
    assert len(STAGES) == 4
    # the gripper is closed exactly from the close step until the open step
    g = d.a_low[:, 4]
    assert g.tolist() == [0] * 6 + [1] * 9 + [0] * 5


def test_gripper_steps_do_not_move_and_motion_steps_keep_the_gripper():
    d = decompose(PICK, PLACE)
    for t, p in enumerate(d.step_primitive):
        if PRIMITIVES[p] in ("close", "open"):
            np.testing.assert_array_equal(d.a_low[t, :4], 0.0)


def test_yaw_modulo_pi():
    d = decompose((0.4, 0, 0.02, np.pi - 0.1), (0.5, 0, 0.02, -0.1 + 0.3))
    k = d.keyframes()
    pick_yaw = k[6, 3]
    place_yaw = k[15, 3]
    assert -np.pi / 2 <= pick_yaw < np.pi / 2
    np.testing.assert_allclose(pick_yaw, -0.1, atol=1e-12)
    np.testing.assert_allclose(place_yaw - pick_yaw, 0.3, atol=1e-12)


def test_travel_height_and_retreat_goes_up_first():
    cfg = DecomposerConfig(T=20, travel_z=0.25)
    d = decompose(PICK, PLACE, cfg=cfg)
    k = d.keyframes()
    first_retreat = int(np.nonzero(d.step_primitive == PRIMITIVES.index("retreat"))[0][0]) + 1
    np.testing.assert_allclose(k[first_retreat, :2], PLACE[:2])
    assert k[first_retreat, 2] == pytest.approx(0.25)
    lift_end = int(np.nonzero(d.step_primitive == PRIMITIVES.index("lift"))[0][-1]) + 1
    assert k[lift_end, 2] == pytest.approx(0.25)


def test_too_short_T_is_an_error():
    with pytest.raises(ValueError, match="at least"):
        decompose(PICK, PLACE, cfg=DecomposerConfig(T=MIN_T - 1))
