"""Does the planner's cost rank the right pick-and-place above doing nothing? (RESULTS, planning round 9.)

    python benchmarks/cost_vs_noop.py --ckpt predictive --env HLPlaceRoundBowl-v1 --seeds 0-19

Per episode (the task's reset at each seed): the right pick-and-place is built from the simulator (the
target's snapped grasp from the depth image, placed at the task's goal with the grasp's yaw), its last
frame predicted by the model, and its cost against the goal image compared with the cost of the current
image (nothing moves), for each tolerance of the ``l1_tol`` cost (0 = plain l1). A ratio under 1 means the
cost prefers the right action to doing nothing; the last line counts those episodes per tolerance.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-", 1)
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", default="predictive", help="checkpoint path or shipped name (predictive, cvae)")
    ap.add_argument("--env", default="HLPlaceRoundBowl-v1", help="task id")
    ap.add_argument("--seeds", default="0-19", help="'A-B' (inclusive) or a comma list")
    ap.add_argument("--tolerances", default="0,0.02,0.05,0.1", help="comma list of l1_tol dead zones")
    ap.add_argument("--model-seed", type=int, default=0, help="seed of the model's prior noise")
    a = ap.parse_args(argv)

    from hl_tasks import geometry as G
    from policies.evaluate import make_env
    from policies.planning.costs import make_cost
    from policies.planning.predictors import LearnedPredictor, Observation, to_tensor
    from policies.planning.samplers import GraspableParts, ProposalConfig
    from policies.predictive.checkpoint import load_model

    tols = [float(t) for t in a.tolerances.split(",")]
    costs = [make_cost("l1_tol", t) for t in tols]
    model, _ = load_model(a.ckpt)
    predictor = LearnedPredictor(model, seed=a.model_seed)
    wenv = make_env(a.env, "high_level", 1)
    wins = np.zeros(len(tols), int)
    seeds = _seeds(a.seeds)
    print(f"{a.env}, {a.ckpt}: cost(right action) / cost(nothing moves), per tolerance {tols}")
    for seed in seeds:
        obs, _ = wenv.reset(seed=seed)
        env, cam = wenv.env.unwrapped, wenv.camera()
        target = G.world_to_base(env.target_centre()[0].numpy()[None])[0, :2]
        goal_xy = env._goal_xy_tensor()[0].numpy()
        goal = G.world_to_base(np.array([[goal_xy[0], goal_xy[1], 0.0]]))[0, :2]
        parts = GraspableParts(
            cam.depth_to_heightmap(obs["depth"]) > ProposalConfig().object_min_height, cam, ProposalConfig(snap_picks=True)
        )
        if not parts.parts:
            print(f"seed {seed}: no graspable object in the depth image; skipped")
            continue
        centre, _, yaw, _ = min(parts.parts.values(), key=lambda p: float(np.linalg.norm(p[0] - target)))
        x = np.array([[centre[0], centre[1], yaw, goal[0], goal[1], yaw]])
        pred = predictor.predict_last(Observation(obs["rgb"], obs["depth"], cam), x)
        g, cur = to_tensor(obs["goal_rgb"]), to_tensor(obs["rgb"])[None]
        ratios = [float(c(pred, g)[0]) / max(float(c(cur, g)[0]), 1e-12) for c in costs]
        wins += np.array(ratios) < 1.0
        print(f"seed {seed:3d} {env.target_kind(0):8s} " + " ".join(f"{r:5.2f}" for r in ratios), flush=True)
    print(
        "right action cheaper than nothing, episodes of",
        len(seeds),
        ":",
        ", ".join(f"tolerance {t}: {int(w)}" for t, w in zip(tols, wins)),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
