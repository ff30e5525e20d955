"""Training steps per second of an image-sequence model with independent windows against runs of consecutive
steps whose overlapping windows share their frames (``--run-length``), in one process on one thread.

    python -m hl_tasks.collect_demos --env HLCubeToGoal-v1 --num-episodes 20 --seed 10000 --out runs/demos/cube_bench
    python benchmarks/bc_shared_frames.py --data runs/demos/cube_bench [--model bc_cnn_lstm] [--lengths 1 4] [--steps 20]

Defaults are the cube setting's recipe; a relocation folder takes --encoder keypoints --head-hidden 256 --toggle-weight 10
--residual.

Each setting runs the trainer's own batch, loss, backward pass and Adam step (``policies.bc.train.BCFamily``); the
settings alternate (1, 4, 1, 4, ...) so a drift of the machine hits each alike. Prints steps/s, frames encoded a
batch and the hours 40,000 steps would take.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import dataclass, field

import numpy as np
import torch
import tyro


@dataclass
class Args:
    data: str
    """a converted BC folder with images (the cube setting's demos are one as collected)"""
    model: str = "bc_cnn_lstm"
    lengths: list[int] = field(default_factory=lambda: [1, 4])
    """--run-length settings to compare"""
    steps: int = 20
    """timed steps a setting a round (after 3 untimed ones)"""
    rounds: int = 2
    random_shift: int = 4
    encoder: str = "conv"
    """the cube setting's recipe (experiments/study2_table1_cube.sh): the plain CNN, head 64/32, uniform rows, no
    residual"""
    head_hidden: int = 64
    toggle_weight: float = 1.0
    residual: bool = False
    out: str | None = None
    """also write the numbers as JSON here (docs/bench/bc_shared_frames.json)"""
    note: str = ""
    """what else ran on the machine meanwhile, written beside the numbers"""


def main(args: Args) -> dict:
    from policies.bc.train import Args as TrainArgs
    from policies.bc.train import BCFamily

    torch.set_num_threads(1)
    setups = {}
    for k in args.lengths:
        fam = BCFamily(
            TrainArgs(
                model=args.model,
                data=[args.data],
                out="unused",
                run_length=k,
                random_shift=args.random_shift,
                encoder=args.encoder,
                head_hidden=args.head_hidden,
                toggle_weight=args.toggle_weight,
                residual=args.residual,
            )
        )
        model = fam.build_model()
        setups[k] = (fam, model, torch.optim.Adam(model.parameters(), lr=1e-4), torch.Generator().manual_seed(0))
    rng = np.random.default_rng(0)
    times = {k: [] for k in args.lengths}
    frames = {k: [] for k in args.lengths}

    def step(k: int) -> None:
        fam, model, opt, gen = setups[k]
        b = fam.batch(0, gen, rng)
        frames[k].append(len(b["x"]) if b["frame_index"] is not None else b["x"].shape[0] * b["x"].shape[1])
        loss, _ = fam.loss(model, b)
        opt.zero_grad()
        loss.backward()
        opt.step()

    for k in args.lengths:
        for _ in range(3):
            step(k)
    for _ in range(args.rounds):
        for k in args.lengths:
            t = time.perf_counter()
            for _ in range(args.steps):
                step(k)
            times[k].append((time.perf_counter() - t) / args.steps)
    out = {}
    for k in args.lengths:
        sps = 1.0 / float(np.mean(times[k]))
        out[k] = dict(
            steps_per_second=round(sps, 2), frames_per_batch=float(np.mean(frames[k])), hours_40k=round(40000 / sps / 3600, 2)
        )
        print(
            f"run length {k}: {sps:.2f} steps/s, {np.mean(frames[k]):.0f} frames a batch, 40,000 steps ~ {40000 / sps / 3600:.1f} h"
        )
    record = dict(
        model=args.model,
        data=args.data,
        steps_per_round=args.steps,
        rounds=args.rounds,
        random_shift=args.random_shift,
        machine=f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, 1 thread",
        note=args.note,
        results=out,
    )
    print(json.dumps(record))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(record, f, indent=1)
            f.write("\n")
    return out


if __name__ == "__main__":
    main(tyro.cli(Args))
