"""Low-level visual MPC: visual foresight's action sequences and autograsp, the full-covariance CEM, the
blurred cost, and (on the real simulator) the simulator model whose retreat keeps the arm out of the cost."""

import numpy as np
import pytest
import torch

from hl_tasks import geometry as G
from hl_tasks.low_level_sequences import (
    RETREAT_STEPS,
    ForesightBabblingConfig,
    SequenceConfig,
    close_height_base,
    expand,
    foresight_keyframes,
    merge_runs,
    retreat_actions,
    state_box,
    step_limits,
    targets,
    with_retreat,
)
from policies.planning.cem import CEMConfig, FullCovarianceSampler, cem
from policies.planning.costs import l1_blur_cost, l1_cost


def _state(z_above_table: float, gripper: float = 0.0) -> np.ndarray:
    return np.array([0.45, 0.0, G.TABLE_Z - G.ROBOT_BASE_XYZ[2] + z_above_table, 0.0, gripper])


def test_expand_repeats_each_displacement_and_autograsp_closes_below_its_height():
    cfg = SequenceConfig(nactions=3, repeat=2, z_close=0.04)
    lim = step_limits()
    down = np.array([0.0, 0.0, -lim[2], 0.0])
    up = np.array([0.01, 0.0, lim[2], 0.0])
    x = np.concatenate([down, down, up])[None]
    a = expand(x, _state(0.12), cfg)
    assert a.shape == (1, 6, 5)
    assert np.allclose(a[0, 0, :4], down) and np.allclose(a[0, 1, :4], down) and np.allclose(a[0, 4, :4], up)
    z = targets(_state(0.12), a[0])[1:, 2]
    closes = z < close_height_base(cfg)
    assert closes.any() and not closes.all()
    first = int(np.argmax(closes))
    assert np.all(a[0, :first, 4] == 0) and np.all(a[0, first:, 4] == 1)  # closed from there on, lifted or not
    # a plan that stays high never closes; one that starts closed stays closed
    assert np.all(expand(np.zeros((1, cfg.dim)), _state(0.12), cfg)[0, :, 4] == 0)
    assert np.all(expand(np.zeros((1, cfg.dim)), _state(0.12, 1.0), cfg)[0, :, 4] == 1)


def test_targets_clip_to_the_wrappers_box_and_runs_merge_into_straight_moves():
    low, high = state_box()
    cfg = SequenceConfig(nactions=2, repeat=3)
    lim = step_limits()
    x = np.concatenate([[lim[0], 0, 0, 0], [0, lim[1], 0, 0]])[None]
    s = _state(0.12)
    k = targets(s, expand(x, s, cfg)[0])
    assert k.shape == (7, 5) and np.all(k[:, :4] >= low - 1e-12) and np.all(k[:, :4] <= high + 1e-12)
    m = merge_runs(k)
    assert len(m) == 3  # start, end of the x run, end of the y run
    assert np.allclose(m[-1], k[-1]) and np.allclose(m[1], k[3])
    edge = s.copy()
    edge[0] = high[0] - 0.06  # the x run hits the box after one step: the clipped steps are not merged away
    ke = targets(edge, expand(x, edge, cfg)[0])
    assert np.isclose(ke[3, 0], high[0]) and np.allclose(merge_runs(ke)[-1], ke[-1])


def test_sequence_config_rejects_bad_values():
    with pytest.raises(ValueError, match="nactions"):
        SequenceConfig(nactions=0)
    with pytest.raises(ValueError, match="z_close"):
        SequenceConfig(z_close=0.5)


def test_full_covariance_cem_learns_a_correlated_optimum_and_stays_in_bounds():
    target = np.array([0.4, -0.3])

    def cost(x):
        d = x - target
        return d[:, 0] ** 2 + d[:, 1] ** 2 + 4 * (d[:, 0] + d[:, 1]) ** 2

    s = FullCovarianceSampler(mean=np.zeros(2), cov=np.eye(2) * 0.25, low=-np.ones(2), high=np.ones(2), min_std=1e-4)
    r = cem(cost, s, CEMConfig(samples=100, elites=10, max_iters=20, patience=3, min_improvement=1e-4), np.random.default_rng(0))
    assert np.abs(r.best - target).max() < 0.03
    x = s.sample(500, np.random.default_rng(1))
    assert x.min() >= -1 and x.max() <= 1
    s.refit(np.array([[0.0, 0.0], [0.1, 0.1], [0.2, 0.2]]))
    assert s.cov[0, 1] > 0.5 * s.cov[0, 0]  # the elites' correlation is kept, not thrown away


def _blob(cx: float, cy: float, size: int = 64) -> torch.Tensor:
    yy, xx = torch.meshgrid(torch.arange(size), torch.arange(size), indexing="ij")
    img = torch.full((3, size, size), 0.6)
    img[:, (xx - cx) ** 2 + (yy - cy) ** 2 <= 16] = 0.1
    return img


def test_blurred_cost_falls_as_the_object_nears_its_goal_where_plain_l1_is_flat():
    goal = _blob(44, 32)
    dists = [30, 20, 12, 6, 0]
    blur = [float(l1_blur_cost(_blob(44 - d, 32)[None], goal)) for d in dists]
    plain = [float(l1_cost(_blob(44 - d, 32)[None], goal)) for d in dists]
    assert all(a > b for a, b in zip(blur, blur[1:])), blur
    assert plain[0] == pytest.approx(plain[1]) == pytest.approx(plain[2])  # no overlap: all the same
    assert blur[-1] == pytest.approx(0.0)


@pytest.fixture(scope="module")
def low_level_env():
    from policies.evaluate import make_env

    env = make_env("HLRelocate-v1", "low_level", 4)
    yield env
    env.close()


def test_simulator_model_scores_after_the_retreat_so_the_arm_does_not_count(low_level_env):
    """Two candidates that move only the arm, to two different places, cost the same; a candidate whose
    scene has the object moved costs more; the saved state is restored after every candidate."""
    from mani_skill.utils.structs import Pose

    from policies.planning.costs import make_cost
    from policies.planning.predictors import to_tensor
    from policies.planning.sim_low_level import SimulatorLowLevelModel

    obs, _ = low_level_env.reset(seed=2003)
    u = low_level_env.env.unwrapped
    model = SimulatorLowLevelModel(low_level_env.env)
    goal, cost = to_tensor(obs["goal_rgb"]), make_cost("l1_blur")
    cfg = SequenceConfig(nactions=2, repeat=1)
    lim = step_limits()
    state = obs["state"]
    obj = G.world_to_base(u.objects[u.target_kind(0)].pose.p[0].cpu().numpy())
    away = -np.sign(obj[:2] - state[:2])  # move the arm away from the object: it is never touched
    x = np.stack([np.r_[away[0] * lim[0], 0, lim[2], 0, 0, away[1] * lim[1], 0, 0], np.r_[0, 0, lim[2], lim[3], 0, 0, 0, 0]])
    qpos0 = u.agent.robot.get_qpos().clone()
    frames = model.last_frames(state, expand(x, state, cfg))
    assert torch.equal(u.agent.robot.get_qpos(), qpos0)
    c = cost(frames, goal)
    current = cost(to_tensor(obs["rgb"])[None], goal)
    assert abs(float(c[0] - c[1])) < 0.1 * float(c.mean())  # the arm's pose does not change the cost
    assert float(current[0]) > 3 * float(c.max())  # with the arm in view it would dominate the cost
    # the object at its goal costs far less; the object elsewhere costs more than where it starts
    saved = u.get_state_dict()
    target = u.objects[u.target_kind(0)]
    raw = target.pose.raw_pose.clone()
    raw[0, :2] = u._goal_xy_tensor()[0]
    target.set_pose(Pose.create(raw))
    at_goal = cost(to_tensor(model.retreat_frame())[None], goal)
    u.set_state_dict(saved)
    assert float(at_goal[0]) < 0.3 * float(c.min())


def test_perfect_mpc_solves_a_relocate_episode_within_a_small_budget(low_level_env):
    """The simulator as the model (a failure is the planner's): the target set 6 cm short of its goal and
    the hand starting 7 cm behind it, 16 candidates x 2 CEM iterations a decision, re-planned every 3
    low-level steps, 24 steps at most. (The image cost rewards moving the object, not reaching it: from
    the default start, far from the object, a budget this small finds nothing to climb.)"""
    from mani_skill.utils.structs import Pose

    from policies.registry import make_policy

    env = low_level_env
    obs, _ = env.reset(seed=2000)
    u = env.env.unwrapped
    goal = u._goal_xy_tensor()[0].cpu().numpy()
    start = u.objects[u.target_kind(0)].pose.raw_pose[0, :2].cpu().numpy()
    direction = (start - goal) / np.linalg.norm(start - goal)
    obj_xy = goal + 0.06 * direction
    hand = G.world_to_base(np.r_[obj_xy + 0.07 * direction, G.TABLE_Z + 0.05])
    saved_start = env.start.copy()
    env.start = np.r_[hand, 0.0, 0.0]
    try:
        obs, _ = env.reset(seed=2000)
        target = u.objects[u.target_kind(0)]
        raw = target.pose.raw_pose.clone()
        raw[0, :2] = torch.as_tensor(obj_xy, dtype=raw.dtype)
        target.set_pose(Pose.create(raw))
        obs = env._observation()
        policy = make_policy("perfect_mpc", samples="16", elites="4", max_iters="2", min_iters="2", execute="3")
        policy.reset(env.env, 2000)
        success = False
        for _ in range(24):
            obs, _, done, _, info = env.step(policy.act(obs, env.env).action)
            success |= bool(info["success"])
            if done:
                break
    finally:
        env.start = saved_start
    assert success, f"the object ended {info['obj_to_goal_dist'] * 100:.1f} cm from its goal"


def test_goal_weighted_cost_is_not_lowered_by_removing_the_object():
    """The symmetric costs prefer the object out of view to the object left at its start; ``l1_goal``
    does not, and still falls as the object nears its goal."""
    from policies.planning.costs import l1_goal_cost

    goal = _blob(44, 32)
    start, gone = _blob(14, 32), torch.full((3, 64, 64), 0.6)
    assert float(l1_blur_cost(gone[None], goal)) < 0.8 * float(l1_blur_cost(start[None], goal))  # the exploit
    c_start, c_gone = float(l1_goal_cost(start[None], goal)), float(l1_goal_cost(gone[None], goal))
    assert c_gone >= 0.98 * c_start
    near = [float(l1_goal_cost(_blob(44 - d, 32)[None], goal)) for d in (20, 12, 6, 0)]
    assert all(a > b for a, b in zip(near, near[1:])) and near[-1] == pytest.approx(0.0)


def test_the_retreat_opens_rises_and_ends_at_rest_and_ends_every_query_of_a_foresight_model():
    held = _state(0.05, gripper=1.0)
    k = targets(held, retreat_actions(held))  # (clipping aside, the keyframes the executor runs)
    r = retreat_actions(held)
    assert r.shape == (RETREAT_STEPS, 5) and np.all(r[:, 4] == 0)
    assert np.allclose(r[0, :4], 0)  # open in place first
    assert np.allclose(r[1, [0, 1, 3]], 0) and r[1, 2] > 0  # then straight up
    assert np.allclose(held[:4] + r[:, :4].sum(0), [*G.REST_TCP_BASE, 0.0])  # then to the rest pose
    assert k.shape == (RETREAT_STEPS + 1, 5)
    a = expand(np.zeros((4, 20)), held, SequenceConfig())
    q = with_retreat(held, a)
    assert q.shape == (4, 15 + RETREAT_STEPS, 5) and np.allclose(q[:, 15:], r)


def test_foresight_babbling_is_mpc_candidates_biased_down_with_autograsp_then_the_retreat():
    from hl_tasks.collection import foresight_config

    cfg = ForesightBabblingConfig()
    rng = np.random.RandomState(0)
    keys = [foresight_keyframes(rng, cfg) for _ in range(200)]
    assert all(k.shape == (cfg.T + 1, 5) for k in keys) and cfg.T == 2 * 15 + RETREAT_STEPS
    low, high = state_box()
    z_close = close_height_base(cfg.sequence)
    moves = np.concatenate([k[:-RETREAT_STEPS] for k in keys])
    assert np.all(moves[:, :4] >= low - 1e-9) and np.all(moves[:, :4] <= high + 1e-9)  # the MPC's box
    first_dz = np.array([k[1, 2] - k[0, 2] for k in keys])  # (the first step from the start is not yet at the floor)
    assert first_dz.mean() < -0.2 * step_limits()[2]
    closed = 0
    for k in keys:
        g = k[:-RETREAT_STEPS, 4]
        below = k[:-RETREAT_STEPS, 2] < z_close
        if below.any():  # autograsp: closed from the first step below its height, until the retreat
            first = int(np.argmax(below))
            assert np.all(g[first:] == 1) and np.all(g[:first] == 0)
            closed += 1
        assert np.allclose(k[-1], [*G.REST_TCP_BASE, 0.0, 0.0])
    assert 0.3 < closed / len(keys) < 1.0
    k = foresight_keyframes(np.random.RandomState(1), cfg, start_xy_yaw=(0.45, -0.1, 2.0))
    assert np.allclose(k[0, :2], [0.45, -0.1]) and np.isclose(k[0, 3], G.wrap_half_pi(2.0)) and k[0, 4] == 0
    assert foresight_config(18).segments == 1 and foresight_config(48).segments == 3
    with pytest.raises(ValueError, match="T must be 3 \\+ k \\* 15"):
        foresight_config(20)


def test_a_foresight_model_is_queried_with_each_candidates_retreat():
    from policies.planning.low_level import LearnedLowLevelModel
    from policies.predictive.config import PRESETS
    from policies.predictive.model import SVGPredictor

    torch.manual_seed(0)
    model = SVGPredictor(PRESETS["tiny"])
    seen = []
    rollout = model.rollout
    model.rollout = lambda frame, s0, a, **kw: seen.append(a.shape) or rollout(frame, s0, a, **kw)
    rgb = np.zeros((64, 64, 3), np.uint8)
    a = expand(np.zeros((2, 20)), _state(0.1), SequenceConfig())
    for retreat, horizon in ((False, 15), (True, 15 + RETREAT_STEPS)):
        m = LearnedLowLevelModel(model, retreat=retreat)
        m.observe(rgb)
        out = m.last_frames(_state(0.1), a)
        assert out.shape == (2, 3, 64, 64) and seen[-1] == (2, horizon, 5)
