"""Training steps per second of a keypoint-encoder BC model: the spatial softmax's moments as five broadcast products
and ``amax`` (the form before 2026-12-24) against one matrix product and ``max`` (today's ``KeypointCNN``).

    python -m hl_tasks.collect_demos --env HLCubeToGoal-v1 --num-episodes 20 --seed 10000 --out runs/demos/cube_bench
    python benchmarks/bc_keypoint_speed.py --data runs/demos/cube_bench [--model bc_cnn_lstm] [--run-length 4]
    python benchmarks/bc_keypoint_speed.py --data runs/bc/relocate_bench --relocate   # the relocation image recipe

``--relocate`` adds the relocation recipe of experiments/study2_relocate_image.sh (the absolute read-out as the
bottleneck, the first frame, beta-NLL 1) to a converted HLRelocate-v1 folder (64 px frames).

Both forms run the trainer's own batch, loss, backward pass and Adam step (``policies.bc.train.BCFamily``) on one
thread, alternating round by round, so a drift of the machine hits each alike. Rates are per second of the process's
own CPU time (``time.process_time``), which other jobs sharing the cores disturb far less than the wall clock; the
wall-clock rates are written beside them. The values of the two forms agree
(``tests/test_bc.py``); their gradients differ only where a map has tied maxima (``amax`` splits the gradient over
them, ``max`` gives it to one).
"""

from __future__ import annotations

import json
import os
import platform
import time
import types
from dataclasses import dataclass

import numpy as np
import torch
import tyro


@dataclass
class Args:
    data: str
    """a converted BC folder with images"""
    model: str = "bc_cnn_lstm"
    run_length: int = 4
    """--run-length of the sequence models (1 for a single-step model)"""
    steps: int = 15
    """timed steps a form a round (after 3 untimed ones)"""
    rounds: int = 3
    random_shift: int = 4
    relocate: bool = False
    """the relocation image recipe (--readout absolute --bottleneck --first-frame --nll-beta 1)"""
    out: str | None = None
    """also write the numbers as JSON here"""
    note: str = ""
    """what else ran on the machine meanwhile, written beside the numbers"""


def keypoints_elementwise(self, x: torch.Tensor) -> torch.Tensor:
    """The earlier form of ``KeypointCNN.keypoints``: the same values, five broadcast products and ``amax``."""
    h = self.convs(x).flatten(2)
    p = torch.softmax(h, dim=-1)
    gx, gy = self.moment_weights[0], self.moment_weights[1]
    mx, my = (p * gx).sum(-1), (p * gy).sum(-1)
    vx = (p * gx * gx).sum(-1) - mx * mx
    vy = (p * gy * gy).sum(-1) - my * my
    cxy = (p * gx * gy).sum(-1) - mx * my
    tot = (vx + vy).clamp_min(1e-6)
    return torch.stack([mx, my, tot.sqrt(), (vx - vy) / tot, 2 * cxy / tot, h.amax(-1)], dim=-1)


def main(args: Args) -> dict:
    from policies.bc.train import Args as TrainArgs
    from policies.bc.train import BCFamily

    torch.set_num_threads(1)
    recipe = dict(readout="absolute", bottleneck=True, first_frame=True, nll_beta=1.0) if args.relocate else {}
    setups = {}
    for form in ("elementwise", "one_product"):
        fam = BCFamily(
            TrainArgs(
                model=args.model,
                data=[args.data],
                out="unused",
                run_length=args.run_length,
                random_shift=args.random_shift,
                encoder="keypoints",
                **recipe,
            )
        )
        model = fam.build_model()
        if form == "elementwise":
            model.cnn.keypoints = types.MethodType(keypoints_elementwise, model.cnn)
        setups[form] = (fam, model, torch.optim.Adam(model.parameters(), lr=1e-4), torch.Generator().manual_seed(0))
    rng = np.random.default_rng(0)

    def step(form: str) -> None:
        fam, model, opt, gen = setups[form]
        loss, _ = fam.loss(model, fam.batch(0, gen, rng))
        opt.zero_grad()
        loss.backward()
        opt.step()

    times: dict[str, list[float]] = {form: [] for form in setups}
    walls: dict[str, list[float]] = {form: [] for form in setups}
    for form in setups:
        for _ in range(3):
            step(form)
    for _ in range(args.rounds):
        for form in setups:
            t, w = time.process_time(), time.perf_counter()
            for _ in range(args.steps):
                step(form)
            times[form].append((time.process_time() - t) / args.steps)
            walls[form].append((time.perf_counter() - w) / args.steps)
    results = {}
    for form, ts in times.items():
        sps, wall = 1.0 / float(np.mean(ts)), 1.0 / float(np.mean(walls[form]))
        results[form] = dict(
            steps_per_cpu_second=round(sps, 2), hours_40k=round(40000 / sps / 3600, 2), steps_per_wall_second=round(wall, 2)
        )
        print(f"{form}: {sps:.2f} steps per CPU second ({wall:.2f} per wall second), 40,000 steps ~ {40000 / sps / 3600:.2f} h")
    speedup = results["one_product"]["steps_per_cpu_second"] / results["elementwise"]["steps_per_cpu_second"]
    print(f"speed-up: {speedup:.2f}x")
    record = dict(
        model=args.model,
        data=args.data,
        run_length=args.run_length,
        relocate_recipe=args.relocate,
        steps_per_round=args.steps,
        rounds=args.rounds,
        machine=f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, 1 thread",
        note=args.note,
        results=results,
        speedup=round(speedup, 2),
    )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(record, f, indent=1)
            f.write("\n")
    return record


if __name__ == "__main__":
    main(tyro.cli(Args, description=__doc__))
