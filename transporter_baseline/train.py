"""Train a Transporter network (``--goal`` for the goal-conditioned variant) on hl-tasks demos.

    python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/plain [--config cpu]
    python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/goal --goal
    python -m transporter_baseline.train ... --max-demos 10     # sample-efficiency runs
    python -m transporter_baseline.train ... --auto-resume      # continue OUT/last.pt if it exists

Demos whose episode index % 10 == 0 validate (pick and place pixel error of the argmaxes, no
augmentation); the rest train with random SE(2) augmentation. Every ``--val-every`` steps a row goes to
``OUT/log.csv`` and ``OUT/last.pt`` is written (state_dict + config + optimizer + step).
"""

from __future__ import annotations

import csv
import os
import sys
import time
from dataclasses import asdict, dataclass, replace
from typing import Literal

import numpy as np
import torch
import tyro

from policies.checkpoint_io import load_state
from transporter_baseline import checkpoint
from transporter_baseline.config import PRESETS, TransporterConfig
from transporter_baseline.data import TransporterDataset
from transporter_baseline.model import Transporter


@dataclass
class Args:
    data: list[str]
    out: str
    config: Literal["tiny", "cpu", "paper"] = "cpu"
    goal: bool = False
    """the goal-conditioned (goal-split) variant"""
    steps: int = 2000
    max_demos: int = 0
    """train on the first N training demos only (0: all)"""
    batch_size: int | None = None
    seed: int = 0
    val_every: int = 250
    auto_resume: bool = False
    threads: int = 2
    quiet: bool = False


@torch.no_grad()
def validate(model: Transporter, ds: TransporterDataset, ids: list[int]) -> dict:
    model.eval()
    out = dict(val_pick_px=[], val_place_px=[])
    for k in range(0, len(ids), 8):
        r = model.loss(ds.batch(ids[k:k + 8]))
        n = len(ids[k:k + 8])
        out["val_pick_px"] += [float(r["pick_px_err"])] * n
        out["val_place_px"] += [float(r["place_px_err"])] * n
    model.train()
    return {k: float(np.mean(v)) for k, v in out.items()}


def train(args: Args) -> dict:
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    cfg: TransporterConfig = replace(PRESETS[args.config], goal_conditioned=args.goal)
    if args.batch_size:
        cfg = replace(cfg, batch_size=args.batch_size)
    last = os.path.join(args.out, "last.pt")
    state = None
    if args.auto_resume and os.path.exists(last):
        state = load_state(last, what="hl-tasks Transporter")
        cfg = TransporterConfig.from_dict(state["config"])
    ds = TransporterDataset(args.data, cfg)
    val = [i for i, e in enumerate(ds.indices) if e % 10 == 0]
    tr = [i for i, e in enumerate(ds.indices) if e % 10 != 0]
    if args.max_demos:
        tr = tr[: args.max_demos]
    if not tr:
        raise SystemExit(f"error: no training demos in {args.data}")
    val = val or tr[:4]
    model = Transporter(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    step = 0
    if state is not None:
        model.load_state_dict(state["state_dict"])
        opt.load_state_dict(state["optimizer"])
        step = int(state["step"])
    log = os.path.join(args.out, "log.csv")
    fields = ["step", "train_loss", "train_pick_px", "train_place_px", "val_pick_px", "val_place_px", "seconds", "steps_per_s"]
    if state is None or not os.path.exists(log):
        with open(log, "w", newline="") as f:
            csv.writer(f).writerow(fields)
    rng = np.random.default_rng(args.seed + step)
    from tqdm import tqdm

    bar = tqdm(total=args.steps, initial=step, desc="train transporter" + ("_goal" if cfg.goal_conditioned else ""),
               disable=args.quiet, dynamic_ncols=True)
    t0, acc, row, n0 = time.time(), [], {}, step
    while step < args.steps:
        ids = rng.choice(tr, size=cfg.batch_size, replace=len(tr) < cfg.batch_size)
        r = model.loss(ds.batch(ids, rng, augment=True))
        opt.zero_grad(set_to_none=True)
        r["loss"].backward()
        opt.step()
        step += 1
        acc.append((float(r["loss"]), float(r["pick_px_err"]), float(r["place_px_err"])))
        bar.update(1)
        bar.set_postfix(loss=f"{acc[-1][0]:.3f}")
        if step % args.val_every == 0 or step == args.steps:
            v = validate(model, ds, val)
            el = time.time() - t0
            a = np.mean(acc, 0)
            row = dict(step=step, train_loss=a[0], train_pick_px=a[1], train_place_px=a[2], **v, seconds=el, steps_per_s=(step - n0) / el)
            acc = []
            with open(log, "a", newline="") as f:
                csv.writer(f).writerow([row[k] for k in fields])
            checkpoint.save(last, model, opt, step, extra=dict(args=asdict(args), train_demos=len(tr), val_demos=len(val), **v))
    bar.close()
    return row


def main(args: Args) -> int:
    print(f"done: {train(args)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
