"""Training steps per second of an image-sequence model under variants of its recipe, in one process on one thread:
independent windows against runs of consecutive steps whose overlapping windows share their frames (``--run-length``),
and the anchors' levers beside the recipe (a wider LSTM, a shorter window).

    python -m hl_tasks.collect_demos --env HLCubeToGoal-v1 --num-episodes 20 --seed 10000 --out runs/demos/cube_bench
    python benchmarks/bc_shared_frames.py --data runs/demos/cube_bench [--model bc_cnn_lstm] [--steps 20] \
        [--variants run_length=1 run_length=4 run_length=4,lstm_hidden=1000 run_length=4,window=2]

A variant is a comma-separated list of the trainer's options (``policies.bc.train.Args`` fields, as field=value) set
over the recipe below. Defaults are the cube setting's recipe; a relocation folder takes --encoder keypoints
--head-hidden 256 --toggle-weight 10 --residual.

Each variant runs the trainer's own batch, loss, backward pass and Adam step (``policies.bc.train.BCFamily``); the
variants alternate (a, b, a, b, ...) so a drift of the machine hits each alike. Prints steps/s, frames encoded a
batch, parameters and the hours 40,000 steps would take.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import dataclass, field, fields

import numpy as np
import torch
import tyro


@dataclass
class Args:
    data: str
    """a converted BC folder with images (the cube setting's demos are one as collected)"""
    model: str = "bc_cnn_lstm"
    variants: list[str] = field(default_factory=lambda: ["run_length=1", "run_length=4"])
    """the settings to compare, each field=value[,field=value] of the trainer's options over the recipe"""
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


def parse_variant(text: str, fields: dict) -> dict:
    """``run_length=4,window=2`` as the trainer's options, each value of its field's type; an unknown field or a bad
    value stops with the variant named."""
    out = {}
    for part in filter(None, text.split(",")):
        key, sep, value = part.partition("=")
        if not sep or key not in fields:
            raise SystemExit(
                f"error: variant {text!r}: {part!r} is not field=value of a trainer option ({', '.join(sorted(fields))})"
            )
        if fields[key] is None:
            raise SystemExit(f"error: variant {text!r}: {key} has no default to take its type from; set it in the recipe")
        kind = type(fields[key])
        try:
            out[key] = {"True": True, "False": False}[value] if kind is bool else kind(value)
        except (KeyError, ValueError):
            raise SystemExit(f"error: variant {text!r}: {key} takes a {kind.__name__}, got {value!r}") from None
    return out


def main(args: Args) -> dict:
    from policies.bc.train import Args as TrainArgs
    from policies.bc.train import BCFamily

    torch.set_num_threads(1)
    defaults = {f.name: getattr(TrainArgs, f.name) for f in fields(TrainArgs) if hasattr(TrainArgs, f.name)}
    recipe = dict(
        model=args.model,
        data=[args.data],
        out="unused",
        random_shift=args.random_shift,
        encoder=args.encoder,
        head_hidden=args.head_hidden,
        toggle_weight=args.toggle_weight,
        residual=args.residual,
    )
    setups = {}
    for v in args.variants:
        fam = BCFamily(TrainArgs(**{**recipe, **parse_variant(v, defaults)}))
        model = fam.build_model()
        setups[v] = (fam, model, torch.optim.Adam(model.parameters(), lr=1e-4), torch.Generator().manual_seed(0))
    rng = np.random.default_rng(0)
    times = {v: [] for v in args.variants}
    frames = {v: [] for v in args.variants}

    def step(v: str) -> None:
        fam, model, opt, gen = setups[v]
        b = fam.batch(0, gen, rng)
        frames[v].append(len(b["x"]) if b["frame_index"] is not None else b["x"].shape[0] * b["x"].shape[1])
        loss, _ = fam.loss(model, b)
        opt.zero_grad()
        loss.backward()
        opt.step()

    for v in args.variants:
        for _ in range(3):
            step(v)
    for _ in range(args.rounds):
        for v in args.variants:
            t = time.perf_counter()
            for _ in range(args.steps):
                step(v)
            times[v].append((time.perf_counter() - t) / args.steps)
    out = {}
    for v in args.variants:
        sps = 1.0 / float(np.mean(times[v]))
        params = sum(p.numel() for p in setups[v][1].parameters())
        out[v] = dict(
            steps_per_second=round(sps, 2),
            frames_per_batch=float(np.mean(frames[v])),
            params=params,
            hours_40k=round(40000 / sps / 3600, 2),
        )
        print(
            f"{v}: {sps:.2f} steps/s, {np.mean(frames[v]):.0f} frames a batch, {params:,} parameters, "
            f"40,000 steps ~ {40000 / sps / 3600:.1f} h"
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
