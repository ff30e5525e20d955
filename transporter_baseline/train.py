"""Train a Transporter network (``--goal`` for the goal-conditioned variant) on hl-tasks demos with the shared loop.

    python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/plain
    python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/goal --goal
    python -m transporter_baseline.train ... --max-demos 10     # sample-efficiency runs
    python -m transporter_baseline.train ... --auto-resume      # continue OUT/last.pt

Split by episode index (``policies.train.seeds``): demos with index % 10 == 5 validate (pick and place pixel
error of the argmaxes, no augmentation; their sum chooses ``best.pt``), index % 10 == 0 are the test split, the
rest train with random SE(2) augmentation.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import torch
import tyro

from policies.train import TrainArgs
from policies.train.seeds import data_entry, merge_entries, split_of
from policies.train_cli import fit_selected, run_cli
from transporter_baseline.config import PRESETS, TransporterConfig
from transporter_baseline.data import TransporterDataset
from transporter_baseline.model import Transporter


@dataclass
class Args(TrainArgs):
    config: Literal["tiny", "cpu", "paper"] = "cpu"
    """network size preset (``transporter_baseline.config.PRESETS``)"""
    goal: bool = False
    """the goal-conditioned (goal-split) variant"""
    steps: int = 1200
    batch_size: int = 4
    lr: float = 1e-3
    warmup: int = 100
    eval_every: int = 200
    max_demos: int = 0
    """train on the first N training demos only (0: all)"""


class TransporterFamily:
    name = "transporter"
    select_metric = "px_err"
    select_mode = "min"

    def __init__(self, args: Args):
        if not args.data:
            raise SystemExit("error: --data needs at least one demo folder")
        self.args = args
        self.cfg: TransporterConfig = replace(
            PRESETS[args.config], goal_conditioned=args.goal, batch_size=args.batch_size, lr=args.lr
        )
        self.ds = TransporterDataset(args.data, self.cfg)
        split = [split_of(e) for e in self.ds.indices]
        self.val = [i for i, s in enumerate(split) if s == "val"]
        self.tr = [i for i, s in enumerate(split) if s == "train"]
        if args.max_demos:
            self.tr = self.tr[: args.max_demos]
        if not self.tr:
            raise SystemExit(f"error: no training demos in {args.data}")
        self.val = self.val or self.tr[:4]
        self.entries = merge_entries([data_entry(d, env, [seed]) for d, env, seed in self.ds.origins])

    @property
    def policy_name(self) -> str:
        """the registered policy that runs this family's checkpoints (``--select-by rollouts``)"""
        return "transporter_goal" if self.args.goal else "transporter"

    def result_extras(self) -> dict:
        return dict(goal_conditioned=self.args.goal, train_demos=len(self.tr), val_demos=len(self.val))

    def build_model(self) -> Transporter:
        return Transporter(self.cfg)

    def batch(self, step: int, gen: torch.Generator, rng: np.random.Generator):
        ids = rng.choice(self.tr, size=self.args.batch_size, replace=len(self.tr) < self.args.batch_size)
        return self.ds.batch(ids, rng, augment=True)

    def loss(self, model: Transporter, b):
        r = model.loss(b)
        return r["loss"], dict(pick_px=float(r["pick_px_err"]), place_px=float(r["place_px_err"]))

    def validate(self, model: Transporter, device: torch.device) -> dict:
        from policies.train.device import to_device

        pick, place = [], []
        for k in range(0, len(self.val), 8):
            ids = self.val[k : k + 8]
            r = model.loss(to_device(self.ds.batch(ids), device))
            pick += [float(r["pick_px_err"])] * len(ids)
            place += [float(r["place_px_err"])] * len(ids)
        return dict(pick_px=float(np.mean(pick)), place_px=float(np.mean(place)), px_err=float(np.mean(pick) + np.mean(place)))

    def data_card(self) -> list[dict]:
        return self.entries


def train(args: Args) -> dict:
    return fit_selected(TransporterFamily(args), args)


def main(args: Args) -> int:
    return run_cli(train, args, ("steps", "train_demos", "val_demos", "best_step", "best_val", "steps_per_second_this_run"))


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
