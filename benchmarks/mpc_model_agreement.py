"""How well a learned low-level model ranks visual MPC's candidates, with the simulator as the control.

    python benchmarks/mpc_model_agreement.py --ckpt foresight --episodes 5 --seed 2000 --samples 40 [--json FILE]

For each seed (selection seeds 2000+ by default) of HLRelocate-v1, at the episode's first decision: draw
``samples`` candidates from the MPC's first CEM distribution (5 displacements x 3 steps, autograsp), score each
with the learned model (``visual_mpc --opt retreat=1``: the predicted frame after the candidate and its retreat)
and with the simulator (``perfect_mpc``'s model: the rendered frame after the same), both under the same cost
against the goal image. It reports:

- the Spearman rank correlation of the two costs over the candidates (1: the model orders them as the simulator);
- the regret of the model's choice: the simulator's cost of the model's best candidate minus the simulator's best,
  as a fraction of the simulator's spread (max - min) over the candidates (0: the model picks the best);
- the PSNR of the model's predicted frame against the simulated one, mean over the candidates.

Seeds 1000-1999 (the test seeds) are refused.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import numpy as np
import torch
import tyro


@dataclass
class Args:
    ckpt: str = "foresight"
    """the learned low-level model (a shipped name or a checkpoint path), trained on --policy foresight data"""
    env: str = "HLRelocate-v1"
    episodes: int = 5
    seed: int = 2000
    """first seed (selection seeds 2000+)"""
    samples: int = 40
    """candidates scored per seed"""
    cost: str = "l1_goal"
    json: str | None = None
    """write the per-seed numbers and their means here"""


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def main(args: Args) -> int:
    from hl_tasks.low_level_sequences import expand
    from policies.agents.planners import PerfectMPCPolicy, VisualMPCPolicy
    from policies.evaluate import make_env
    from policies.planning.predictors import to_tensor
    from policies.predictive.metrics import psnr

    if 1000 <= args.seed + args.episodes - 1 and args.seed <= 1999:
        raise SystemExit("error: seeds 1000-1999 are the test seeds; use the selection seeds 2000+")
    torch.set_num_threads(1)
    wenv = make_env(args.env, "low_level", 40)
    learned = VisualMPCPolicy(VisualMPCPolicy.Options(ckpt=args.ckpt, retreat=True, cost=args.cost))
    sim = PerfectMPCPolicy(PerfectMPCPolicy.Options(cost=args.cost))
    rows = []
    for seed in range(args.seed, args.seed + args.episodes):
        obs, _ = wenv.reset(seed=seed)
        learned.reset(wenv.env, seed)
        sim.reset(wenv.env, seed)
        state = learned._planning_state(obs, wenv.env)
        learned.observe(obs)
        rng = np.random.default_rng(seed)
        x = learned.mpc.sampler().sample(args.samples, rng)
        goal = to_tensor(obs["goal_rgb"])
        actions = expand(x, state, learned.mpc.cfg.sequence)
        f_model = learned.model.last_frames(state, actions)
        f_sim = sim.model.last_frames(state, actions)
        c_model = learned.mpc.cost_fn(f_model, goal).numpy()
        c_sim = sim.mpc.cost_fn(f_sim, goal).numpy()
        spread = float(c_sim.max() - c_sim.min())
        row = dict(
            seed=seed,
            spearman=spearman(c_model, c_sim),
            regret=float(c_sim[int(np.argmin(c_model))] - c_sim.min()) / spread if spread > 0 else 0.0,
            psnr=float(psnr(f_model, f_sim).mean()),
            sim_cost_spread=spread,
        )
        rows.append(row)
        print(json.dumps(row))
    mean = {k: float(np.nanmean([r[k] for r in rows])) for k in ("spearman", "regret", "psnr", "sim_cost_spread")}
    print("mean", json.dumps(mean))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(args=vars(args), seeds=rows, mean=mean), f, indent=1)
    wenv.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
